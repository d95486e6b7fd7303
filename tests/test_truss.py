"""Truss/rope element: Green-Lagrange bar, no-compression switch, wave speed."""
import numpy as np
import pytest

from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

STEEL = dict(E=2.1e11, A=2.01e-3, density=7850.0)


def chain(n, L=8.0, direction=(1.0, 0.0, 0.0)):
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    X = np.linspace(0, L, n + 1)[:, None] * d[None, :]
    cells = np.column_stack([np.arange(n), np.arange(1, n + 1)])
    return X, cells


def build(X, cells, **kw):
    s = Structure(X)
    t = s.add(Truss(cells, **{**STEEL, **kw}))
    return s, t


@pytest.mark.parametrize("no_compression", [False, True])
def test_static_stretch_force(no_compression):
    L = 3.0
    X, cells = chain(1, L, (1.0, 2.0, -0.5))
    s, t = build(X, cells, no_compression=no_compression)
    s.finalize()
    d = X[1] / np.linalg.norm(X[1])
    for l in (3.3, 3.01, 4.5):                 # current lengths [m]
        s.state.u[3:6] = (l - L) * d if s.state.n_owned == 2 else s.state.u[3:6]
        f = s.internal_force().reshape(-1, 3)
        N = STEEL["E"] * STEEL["A"] * (l ** 2 - L ** 2) / (2 * L ** 2) * l / L
        assert np.linalg.norm(f[1]) == pytest.approx(N, rel=1e-12)
        assert f[1] @ d > 0 and np.allclose(f[0], -f[1], rtol=1e-14, atol=0)   # pulls the ends together
        assert t.axial_force()[0] == pytest.approx(N, rel=1e-12)
    s.destroy()


def test_slack_rope_carries_exactly_zero_force():
    X, cells = chain(4, 2.0)
    s, t = build(X, cells, no_compression=True, prestress=5e6)
    s.finalize()
    # shorten the rope by 2 %: strain -0.02 overcomes the prestress (5e6 Pa vs E*0.02 = 4.2e9 Pa)
    s.state.u[:] = (-0.02 * X).ravel()
    assert np.all(s.internal_force() == 0.0)
    assert np.all(t.axial_force() == 0.0)
    t.pull_displacement()
    e_slack = t.strain_energy()
    s.state.u[:] = (-0.03 * X).ravel()
    t.pull_displacement()
    assert t.strain_energy() == e_slack     # slack: no further energy change, no stiffness
    # the same rope without the switch pushes back
    s2, t2 = build(X, cells, no_compression=False, prestress=5e6)
    s2.finalize()
    s2.state.u[:] = (-0.02 * X).ravel()
    assert np.abs(s2.internal_force()).max() > 1e5
    s.destroy(); s2.destroy()


def test_rigid_motion_zero_force():
    X, cells = chain(5, 4.0, (0.3, 1.0, 0.2))
    s, t = build(X, cells)
    s.finalize()
    th = 1.1
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    s.state.u[:] = (X @ R.T + np.array([1.0, -3.0, 2.0]) - X).ravel()
    f = s.internal_force()
    assert np.abs(f).max() <= 1e-10 * STEEL["E"] * STEEL["A"]
    s.destroy()


def test_wave_arrives_at_L_over_c():
    """A step force on one free end of a free bar: the far (free) end starts moving at L/c.
    Arrival = where the far end's velocity reaches half of the analytic jump 2F/(rho A c),
    interpolated linearly between half-step samples; at 0.8x the stable step it must be within
    one element's transit time L_e/c of L/c. (At exactly the stable step the scheme is exact:
    the crossing lands on L/c to 2 % of a transit.)"""
    n, L = 100, 10.0
    X, cells = chain(n, L)
    F = 1e5
    c = np.sqrt(STEEL["E"] / STEEL["density"])
    v_jump = 2 * F / (STEEL["density"] * STEEL["A"] * c)
    arrivals = {}
    for frac in (0.8, 1.0):
        s, t = build(X, cells)
        s.add_point_load([0], (-F, 0.0, 0.0))
        s.finalize()
        dt = frac * s.stable_dt()[0]
        v_old = 0.0
        for k in range(int(1.5 * L / c / dt)):
            s.step(dt)
            v = -s.state.v[3 * n] / v_jump
            if v >= 0.5:
                arrivals[frac] = s.time - 0.5 * dt - dt * (v - 0.5) / (v - v_old)
                break
            v_old = v
        s.destroy()
    transit = (L / n) / c
    assert abs(arrivals[0.8] - L / c) <= transit
    assert abs(arrivals[1.0] - L / c) <= 0.05 * transit


def test_bad_input():
    X, cells = chain(2)
    for kw, msg in ((dict(E=0.0), "E"), (dict(A=-1.0), "A"), (dict(density=-5.0), "density")):
        with pytest.raises(ValueError, match=msg):
            build(X, cells, **kw)
    with pytest.raises(ValueError, match="repeats node"):
        build(X, np.array([[0, 1], [1, 1]]))
    X[2] = X[1]
    s, t = build(X, cells)
    with pytest.raises(ValueError, match="element 1 .*zero length"):
        s.finalize()
