"""The sliding cable as a component of the structure (global nodal state, integrator, relax)."""
import numpy as np
import pytest

from structure_fenicsx.dynamic_relaxation import relax
from structure_fenicsx.sliding_cable import SlidingCableComponent
from structure_fenicsx.structure import Structure

E_R, A_R = 1.13e11, 1.645e-4
P = 1.0e5          # 100 kN on the ring


def ring_structure(E, reverse=False, friction=0.0):
    """Anchors at x = 0 and 10 m, ring node started off-centre at x = 3 m on the 10.5 m rope."""
    x_ring = 3.0
    # ring position on the ellipse |r - a| + |r - b| = 10.5 (rope unstretched, taut)
    def length(y):
        return np.hypot(x_ring, y) + np.hypot(10 - x_ring, y)
    lo, hi = 0.0, 5.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if length(mid) < 10.5 else (lo, mid)
    X = np.array([[0.0, 0.0, 0.0], [x_ring, -lo, 0.0], [10.0, 0.0, 0.0]])
    s = Structure(X)
    path = [2, 1, 0] if reverse else [0, 1, 2]
    cab = s.add(SlidingCableComponent(path, E=E, A=A_R, density=7850.0, friction=friction, unstretched_length=10.5))
    s.fix([0, 2])
    s.add_point_mass([1], 50.0)
    s.add_point_load([1], (0.0, -P, 0.0))
    s.finalize()
    return s, cab


def extensible_equilibrium(E):
    """Symmetric ring: 2 N d / sqrt(25 + d^2) = P with N = E A eps l / L, l = 2 sqrt(25 + d^2)."""
    def resid(d):
        l = 2 * np.hypot(5.0, d)
        N = E * A_R * (l * l - 10.5 ** 2) / (2 * 10.5 ** 2) * l / 10.5
        return 2 * N * d / np.hypot(5.0, d) - P
    lo, hi = np.sqrt(5.25 ** 2 - 25) * 0.999, 5.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if resid(mid) > 0 else (mid, hi)
    d = 0.5 * (lo + hi)
    l = 2 * np.hypot(5.0, d)
    return d, E * A_R * (l * l - 10.5 ** 2) / (2 * 10.5 ** 2) * l / 10.5


@pytest.mark.parametrize("reverse", [False, True])
def test_ring_inextensible_limit(reverse):
    s, cab = ring_structure(E_R * 100, reverse)      # strain ~1e-4: within 0.1 % of the limit
    dt = 0.8 * s.stable_dt()[0]
    ok, steps, res = relax(s, dt, tol=1e-9, max_steps=400000)
    assert ok
    U = s.displacement()
    x = s.state.X + U
    angle = np.degrees(np.arctan2(-x[1, 1], x[1, 0]))
    cab.pull_displacement()
    N = cab.tension()
    assert x[1, 0] == pytest.approx(5.0, abs=0.005 * 10)      # midpoint
    assert angle == pytest.approx(17.75, rel=0.005)
    assert N == pytest.approx(163.98e3, rel=0.005)
    s.destroy()


def test_ring_real_rope_extensible_equilibrium():
    s, cab = ring_structure(E_R)
    dt = 0.8 * s.stable_dt()[0]
    ok, steps, res = relax(s, dt, tol=1e-10, max_steps=400000)
    assert ok
    x = s.state.X + s.displacement()
    d, N_exact = extensible_equilibrium(E_R)
    cab.pull_displacement()
    assert x[1, 0] == pytest.approx(5.0, abs=1e-6)
    assert -x[1, 1] == pytest.approx(d, rel=1e-6)
    assert cab.tension() == pytest.approx(N_exact, rel=1e-6)
    # the supports carry the load
    assert s.reactions()[1] == pytest.approx(P + 50.0 * 0.0, rel=1e-8)
    s.destroy()


def test_bad_path():
    with pytest.raises(ValueError, match="at least two"):
        SlidingCableComponent([3], E=E_R, A=A_R, density=7850)
    with pytest.raises(ValueError, match="repeats node 1"):
        SlidingCableComponent([0, 1, 1, 2], E=E_R, A=A_R, density=7850)
    s = Structure(np.eye(3))
    s.add(SlidingCableComponent([0, 1, 5], E=E_R, A=A_R, density=7850))
    with pytest.raises(ValueError, match="node 5 does not exist"):
        s.finalize()
