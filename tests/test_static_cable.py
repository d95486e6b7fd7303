"""Static solve through the sliding cable: its consistent tangent, a rope over a ring (with and
without friction), and the static solver's unstressed-start and round-off defects."""
import math

import numpy as np
import pytest

from structure_fenicsx import static_solver
from structure_fenicsx.sliding_cable import SlidingCable, SlidingCableComponent
from structure_fenicsx.sliding_cable.tangent import dense_tangent, finite_difference_tangent
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

ROPE = dict(E=1.13e11, A=1.645e-4)           # the paper's top rope [Pa], [m2]


@pytest.mark.parametrize("mu", [0.0, 0.25])
def test_tangent_equals_finite_differences_of_the_force(mu):
    """K = d f_int / dx (taut chains, fixed friction state) against central differences of
    f_int with h = 1e-6 L: the difference error is O(h^2 K'') ~ 1e-10 relative, so 1e-7 is a
    margin of 1000 that still catches any missing term (the geometric term N H_s alone is
    ~1e-2 of the axial one here)."""
    rng = np.random.default_rng(3)
    X = np.c_[np.linspace(0.0, 10.0, 8), np.zeros(8), np.zeros(8)]
    x = X + rng.normal(scale=0.3, size=X.shape)
    mus = mu if mu == 0.0 else np.array([0.0, mu, 0.0, 0.0, mu, 0.0])
    cable = SlidingCable(X, rho=7850.0, mu=mus, unstretched_length=9.5, prestress=1e6, **ROPE)
    assert cable.n_chains == (1 if mu == 0.0 else 3)
    K = dense_tangent(cable, x)
    K_fd = finite_difference_tangent(cable, x)
    assert np.abs(K - K_fd).max() <= 1e-7 * np.abs(K).max()
    assert np.abs(K - K.T).max() <= 1e-12 * np.abs(K).max()      # a potential force
    # a slack chain adds nothing (no compression)
    slack = SlidingCable(X, rho=7850.0, unstretched_length=20.0, **ROPE)
    assert np.abs(dense_tangent(slack, X)).max() == 0.0


def ring_structure(E, mu=0.0, load=(0.0, -1e5, 0.0)):
    """Rope of unstretched length 10.5 m between anchors 10 m apart, through a ring at node 2
    that starts on the chord (the rope slack: an unstressed start); a load on the ring."""
    X = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    s = Structure(X)
    rope = s.add(SlidingCableComponent([0, 2, 1], E=E, A=ROPE["A"], density=7850.0, friction=mu,
                                       unstretched_length=10.5, name="rope"))
    s.fix([0, 1])
    s.fix([2], "z")
    s.add_point_load([2], load)
    s.finalize()
    return s, rope


def ring_angle_and_force(E, A, P=1e5, span=10.0, L=10.5):
    """Exact symmetric equilibrium: half-angle a below the chord, l = span / cos a,
    lam = l / L, N = A E (lam^2 - 1) lam / 2 (the cable's Green-Lagrange law), and vertical
    equilibrium of the ring 2 N sin a = P. g(a) = 2 N sin a - P rises with a: bisection."""
    lo, hi = math.acos(span / L), math.radians(80.0)

    def N(a):
        lam = span / math.cos(a) / L
        return A * 0.5 * E * (lam * lam - 1.0) * lam
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2.0 * N(mid) * math.sin(mid) < P else (lo, mid)
    return math.degrees(lo), N(lo)


def test_rope_over_a_ring_inextensible_limit():
    """Inextensible rope: cos a = 10 / 10.5 -> a = 17.75 deg, N = 50 kN / sin a = 163.98 kN.
    With EA = 1.86e11 N (the paper's rope 1e4 x stiffer) the stretch N / EA ~ 9e-7 moves a by
    2e-4 deg: 17.75 and 163.98 hold to their printed digits (+-0.005). The single ring node
    has no discretisation error; the exact extensible answer is met to 1e-8."""
    E = ROPE["E"] * 1e4
    s, rope = ring_structure(E)
    ok, its, res = static_solver.solve(s, tol=1e-10)
    assert ok and res <= 1e-6 * 1e5
    x = s.state.X[2] + s.displacement()[2]
    a = math.degrees(math.atan2(-x[1], 5.0))
    N = rope.tension()
    assert abs(x[0] - 5.0) <= 1e-9 and abs(N[0] - N[1]) <= 1e-9 * N[0]   # free sliding: symmetric
    assert a == pytest.approx(17.75, abs=0.005)
    assert N[0] / 1e3 == pytest.approx(163.98, abs=0.005)
    a_ex, N_ex = ring_angle_and_force(E, ROPE["A"])
    assert a == pytest.approx(a_ex, rel=1e-8) and N[0] == pytest.approx(N_ex, rel=1e-8)
    s.destroy()


def test_rope_over_a_ring_paper_rope():
    """The paper's rope (EA = 1.86e7 N) stretches 0.8 %: a = 19.14 deg, N = 152.5 kN, the
    exact extensible answer to 1e-8; the supports carry the load (reaction = 100 kN)."""
    s, rope = ring_structure(ROPE["E"])
    ok, its, res = static_solver.solve(s, tol=1e-10)
    assert ok
    x = s.state.X[2] + s.displacement()[2]
    a = math.degrees(math.atan2(-x[1], 5.0))
    a_ex, N_ex = ring_angle_and_force(ROPE["E"], ROPE["A"])
    assert a == pytest.approx(a_ex, rel=1e-8)
    assert rope.tension()[0] == pytest.approx(N_ex, rel=1e-8)
    R = s.reactions()
    assert R[1] == pytest.approx(1e5, rel=1e-9) and abs(R[0]) <= 1e-9 * 1e5
    s.destroy()


@pytest.mark.parametrize("load_steps", [1, 10])
def test_rope_over_a_ring_with_friction(load_steps):
    """mu = 0.25 at the ring, a load pulling it sideways (30 kN) and down (100 kN). Applied at
    once, the ring slides until the tension jump reaches the Coulomb limit
    |N_a - N_b| = mu (N_a + N_b) sin(theta/2) (theta the rope's turning angle at the ring)
    and stops there: equality to 1e-7 (the friction fixed point is closed to 1e-12 of the
    rope length, ~1e-5 N of tension). In ten load steps the ring slips early and may stick
    later: the law holds as an inequality. Both: rope conserved, load carried, a real slip
    (tension ratio far from 1); the two load paths end in different equilibria (friction)."""
    s, rope = ring_structure(ROPE["E"], mu=0.25, load=(3e4, -1e5, 0.0))
    solver = static_solver.StaticSolver(s)
    ok, its, res = solver.solve(tol=1e-10, load_steps=load_steps, friction_tol=1e-12)
    assert ok and solver.info["friction_iterations"] >= 1
    solver.destroy()
    x = s.state.X + s.displacement()
    ea = (x[2] - x[0]) / np.linalg.norm(x[2] - x[0])
    eb = (x[1] - x[2]) / np.linalg.norm(x[1] - x[2])
    theta = math.acos(float(ea @ eb))
    Na, Nb = rope.tension()
    limit = 0.25 * (Na + Nb) * math.sin(theta / 2)
    assert Na / Nb > 1.1
    if load_steps == 1:
        assert abs(Na - Nb) == pytest.approx(limit, rel=1e-7)
    else:
        assert abs(Na - Nb) <= limit * (1 + 1e-7)
    assert rope.cable.chain_unstretched_lengths.sum() == pytest.approx(10.5, rel=1e-14)
    R = s.reactions()
    assert np.abs(R + np.array([3e4, -1e5, 0.0])).max() <= 1e-6 * 1e5       # R = -load
    s.destroy()


def test_unstressed_rope_start_converges():
    """A no-compression rope at its rest length (zero tangent: a singular Newton matrix, which
    made MUMPS fail) holding 1 kN: the regularised solve finds the exact stretch,
    E A (l^2 - L^2) / (2 L^2) l / L = F."""
    L, F, E, A = 2.0, 1e3, 1.1e11, 1.16e-4
    s = Structure(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -L]]))
    s.add(Truss(np.array([[0, 1]]), E=E, A=A, density=7850.0, no_compression=True))
    s.fix([0])
    s.fix([1], "xy")
    s.add_point_load([1], (0.0, 0.0, -F))
    s.finalize()
    ok, its, res = static_solver.solve(s, tol=1e-10)
    l = L - s.displacement()[1, 2]
    assert ok
    assert E * A * (l ** 2 - L ** 2) / (2 * L ** 2) * l / L == pytest.approx(F, rel=1e-9)
    s.destroy()


def test_failure_is_reported_not_raised():
    """With too few iterations for the slack ring (an unstressed start needs the regularised
    path) the solve reports failure with its residual; no PETSc error escapes."""
    s, rope = ring_structure(ROPE["E"])
    ok, its, res = static_solver.solve(s, tol=1e-10, max_it=1)
    assert not ok and res > 1e3
    s.destroy()


def stiff_chain(E, offset):
    """20 prestressed bars (30.3 m, S_pre = 100 MPa) between two supports, hanging under
    gravity, rotated and shifted by `offset` [m] (far from the origin: more position
    round-off)."""
    n = 20
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    X = (np.c_[np.linspace(0, 30.3, n + 1), np.zeros(n + 1), np.zeros(n + 1)] + offset) @ R.T
    s = Structure(X)
    s.add(Truss(np.c_[np.arange(n), np.arange(1, n + 1)], E=E, A=1.16e-4, density=7850.0,
                prestress=1e8))
    s.fix([0, n])
    s.gravity = np.array([0.0, 0.0, -9.81])
    s.finalize()
    return s


def test_stiff_rope_converges_at_round_off():
    """A rope 100x stiffer than steel (E = 1.1e13 Pa) far from the origin: the floating-point
    residual floor (~4e-7 N: EA ~ 1e9 N times position round-off) lies above the default
    target 1e-10 x the weight (~6e-9 N), so the solve used to run to max_it at the exact
    answer and report failure. Now it converges; the reactions carry the weight (1e-9) and
    the displacement equals that of the same rope near the origin (1e-8 of the sag)."""
    far = stiff_chain(1.1e13, [1000.0, 2000.0, 50.0])
    near = stiff_chain(1.1e13, [0.0, 0.0, 0.0])
    for s in (far, near):
        ok, its, res = static_solver.solve(s, tol=1e-10)
        assert ok
        W = s.total_mass() * 9.81
        assert np.linalg.norm(s.reactions() - np.array([0.0, 0.0, W])) <= 1e-9 * W
    Uf, Un = far.displacement(), near.displacement()
    assert np.abs(Uf).max() > 0.005                                 # a real sag (8 mm)
    assert np.abs(Uf - Un).max() <= 1e-8 * np.abs(Uf).max()
    far.destroy()
    near.destroy()
