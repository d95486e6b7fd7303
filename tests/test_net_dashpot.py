"""The implicit net dashpot (coupling.net_dashpot): its solve, its step limit, and the physics
it must keep against the explicit dashpot run at the explicit dashpot's own small step."""
import os

import numpy as np
import pytest

from coupling.net_dashpot import clipped_solve
from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation
from dem.contact_laws.hertz_mindlin import hertz_contact_duration, hertz_peak_force

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
QUIET = ["output.plots=false", "output.xdmf=false", "output.progress=false"]


def test_clipped_solve_meets_the_kkt_conditions():
    """x >= lo, A x = b where x > lo, A x >= b where x = lo (to 1e-12 relative), on random
    SPD systems of 1-8 dashpots with some bounds active."""
    rng = np.random.default_rng(3)
    active = 0
    for _ in range(300):
        K = int(rng.integers(1, 9))
        M = rng.normal(size=(K, K))
        A = M @ M.T + 0.1 * np.eye(K)
        b = rng.normal(size=K)
        lo = -np.abs(rng.normal(size=K)) * 0.3
        x = np.empty(K)
        clipped_solve(A, b, lo, x)
        g = A @ x - b
        tol = 1e-12 * (np.abs(A).max() * np.abs(x).max() + np.abs(b).max())
        assert np.all(x >= lo)
        assert np.all(np.abs(g[x > lo]) <= tol)
        assert np.all(g[x == lo] >= -tol)
        active += int((x == lo).sum())
    assert active > 50                      # the clip was exercised


def test_positive_part_of_a_3x3_block_matches_the_eigendecomposition():
    """The added inertia's blocks (coupling.net_dashpot._positive_part3, Jacobi rotations):
    the negative eigenvalues set to zero, as numpy's eigh gives it, to 1e-13 of the largest
    entry, over magnitudes 1e-3-1e7 N/m; a semi-definite block is kept."""
    from coupling.net_dashpot import _positive_part3
    rng = np.random.default_rng(5)
    for _ in range(500):
        M = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-3, 7)
        S = 0.5 * (M + M.T)
        lam, Q = np.linalg.eigh(S)
        X = S.copy()
        _positive_part3(X)
        assert np.abs(X - (Q * np.maximum(lam, 0.0)) @ Q.T).max() <= 1e-13 * np.abs(S).max()
    S = M @ M.T
    X = S.copy()
    _positive_part3(X)
    assert np.abs(X - S).max() <= 1e-13 * np.abs(S).max()


def _sim(tmp_path, name, extra):
    sc = load_scene(SCENE, QUIET + list(extra))
    return Simulation(sc, out=str(tmp_path / name))


def test_contact_no_longer_limits_a_fine_net(tmp_path):
    """128 x 128 net: the explicit dashpot's node limit is ~11x below the net's own step; the
    implicit one's is above it, and the auto step is time.safety x the net's (dt/dt_net 0.8)."""
    extra = ["mesh.divisions=[128,128]"]
    imp = _sim(tmp_path, "i", extra)
    exp = _sim(tmp_path, "e", extra + ["coupling.net_dashpot=explicit"])
    try:
        dt_net = imp.dt_net
        assert exp.limits["contact-net node"] < 0.15 * dt_net
        assert exp.binding_limit == "structure+contact"
        assert imp.limits["contact-net node"] > 10 * dt_net
        assert imp.limits["structure+contact"] > dt_net
        assert imp.binding_limit == "structure:net"
        assert imp.dt_over_net == pytest.approx(0.8, rel=1e-12)
    finally:
        imp.destroy()
        exp.destroy()


def _impact(tmp_path, name, n, e, E, mode, extra=()):
    """The sphere at 4 m/s just above an n x n net; returns the rock's rows, the 5 ms means of
    its contact force (from the contact impulses), the rebound speed, the energy balance."""
    import csv
    sim = _sim(tmp_path, name, [f"mesh.divisions=[{n},{n}]", "rock.0.position=[0.1,0.32,0.05]",
                                "rock.0.velocity=[0,-4,0]", "time.end=0.3", f"dem.restitution={e}",
                                f"dem.young={E}", f"coupling.net_dashpot={mode}",
                                "output.contacts=true", "output.interval=0.005"] + list(extra))
    try:
        s = sim.run(progress=False)
    finally:
        sim.destroy()
    out = tmp_path / name
    rows = list(csv.DictReader(open(out / "rocks.csv")))
    t = np.array([float(r["t"]) for r in rows])
    y = np.array([float(r["y"]) for r in rows])
    c = list(csv.DictReader(open(out / "contacts.csv")))
    J = np.array([[float(r[k]) for k in ("Jx", "Jy", "Jz")] for r in c])
    tc = np.array([float(r["t"]) for r in c])
    F = np.linalg.norm(np.diff(J, axis=0), axis=1) / np.diff(tc)
    return dict(t=t, y=y, F=F.max(), v=float(rows[-1]["vy"]), bal=s["max_energy_balance_error"],
                dt=s["dt"])


def _agree(a, b):
    """(trajectory, peak force, rebound) of run a relative to run b: max |dy| over b's bounce
    depth + rebound height, and the relative differences."""
    span = b["y"].max() - b["y"].min()
    traj = np.abs(a["y"] - np.interp(a["t"], b["t"], b["y"])).max() / span
    return traj, a["F"] / b["F"] - 1, a["v"] / b["v"] - 1


@pytest.mark.parametrize("e,E", [(0.6, 1e6), (0.3, 1e6), (0.6, 1e8), (0.3, 1e8)])
def test_implicit_dashpot_matches_the_explicit_one_at_its_small_step(tmp_path, e, E):
    """24 x 24 net, the sphere at 4 m/s. At the explicit dashpot's own auto step (2.6-40x
    below the implicit one's) both dashpots give the same rock: trajectory, peak contact force
    (5 ms means) and rebound speed within 0.5 % (measured <= 0.12 %). At its own auto step
    (dt / dt_net = 0.8) the implicit run keeps trajectory, rebound and energy balance within
    1 % of the explicit one (measured <= 0.17 %, 0.12 %, 0.06 %) and the peak force within
    2 %: measured +1.5 % for e = 0.6, E = 1e6, the membrane's own step error at Courant 0.8
    (the same run at dt = 1e-4 is +0.3 % from the converged peak, the explicit run +0.5 %)."""
    b = _impact(tmp_path, "exp", 24, e, E, "explicit")
    a = _impact(tmp_path, "imp", 24, e, E, "implicit")
    same = _impact(tmp_path, "same", 24, e, E, "implicit", [f"time.dt={b['dt']!r}"])
    assert a["dt"] > 2.5 * b["dt"] and a["dt"] / same["dt"] > 2.5
    assert max(abs(x) for x in _agree(same, b)) <= 0.005
    traj, F, v = _agree(a, b)
    assert traj <= 0.01 and abs(v) <= 0.01 and abs(F) <= 0.02
    assert a["v"] > 1.0
    assert a["bal"] <= 0.01 and b["bal"] <= 0.01 and same["bal"] <= 0.01


def test_sphere_on_a_heavy_flat_net_is_a_hertz_contact(tmp_path):
    """A 100 kg sphere at 1 m/s on a net of 2.5e5 kg nodes (no gravity): with e = 1 the Hertz
    peak force and contact time (measured to a step), with e = 0.6 the restitution, each
    within 1 %, at the auto step (bound by the contact resolution limit, 50 steps per contact).
    Measured: -0.02 %, -0.8 % (steps of 1.6 % of it), -0.28 %."""
    E, nu, R, m, v = 1e8, 0.25, 0.3, 100.0, 1.0
    Es = E / (1 - nu ** 2)
    res = {}
    for e in (1.0, 0.6):
        sim = _sim(tmp_path, f"h{e}", ["mesh.divisions=[8,8]", "gravity.vector=[0,0,0]",
                                       "membrane.0.thickness=10.0", "membrane.0.density=1e5",
                                       "rock.0.position=[0.1,0.301,0.05]", f"rock.0.velocity=[0,{-v},0]",
                                       "time.end=0.03", f"dem.restitution={e}", f"dem.young={E}",
                                       "dem.friction=0"])
        try:
            if e < 1:
                assert sim.binding_limit == "contact-net resolution"
            Fmax, t_on, t_off = 0.0, None, None
            for k in range(sim.n_steps):
                sim.weak_step()
                parts = sim.dem.partner_forces()
                F = float(np.linalg.norm(parts[0][2])) if parts else 0.0
                Fmax = max(Fmax, F)
                if F > 0 and t_on is None:
                    t_on = sim.dem.time
                if F == 0 and t_on is not None and t_off is None:
                    t_off = sim.dem.time
            res[e] = (Fmax, t_off - t_on, sim.dem.vel[0, 1] / v, sim.dt)
        finally:
            sim.destroy()
    Fmax, tc, _, dt = res[1.0]
    assert Fmax == pytest.approx(hertz_peak_force(R, Es, m, v), rel=0.01)
    assert tc == pytest.approx(hertz_contact_duration(R, Es, m, v), rel=0.01 + dt / tc)
    assert res[0.6][2] == pytest.approx(0.6, rel=0.01)


def test_net_dashpot_key_refused_where_it_does_not_apply(tmp_path):
    """coupling.net_dashpot set with the strong scheme, or in a scene without rocks: one line
    naming the key (SceneError)."""
    sc = load_scene(SCENE, QUIET + ["coupling.scheme=strong", "coupling.net_dashpot=implicit"])
    with pytest.raises(SceneError, match=r"coupling\.net_dashpot: \"implicit\" does not apply: the strong"):
        Simulation(sc, out=str(tmp_path / "a"))
    p = tmp_path / "norock.toml"
    p.write_text(open(SCENE).read().split("[[rock]]")[0])
    sc = load_scene(str(p), QUIET + ["coupling.net_dashpot=explicit"])
    with pytest.raises(SceneError, match=r"coupling\.net_dashpot: \"explicit\" does not apply: the scene has no rocks"):
        Simulation(sc, out=str(tmp_path / "b"))


def test_deep_soft_contact_on_light_nodes_is_stable_at_the_auto_step(tmp_path):
    """A thin (0.3 mm) 48 x 48 net under the elastic, frictionless sphere: the contact's node
    stiffness (its geometric part ~ F d / h^2 on 4 g nodes) exceeds what the net's own step
    allows (without its added inertia the run stops at t = 0.26 s, balance +12.7 %). With it
    the run at the auto step (dt / dt_net 0.8) keeps the energy balance within 1e-3 and gives
    the run at a quarter of the step's trajectory within 0.5 % and peak force within 2 %
    (measured 0.06 %, 0.75 %); the rebound speed, 1.05 m/s (the thin net keeps the rest),
    within 5 % (measured 2.7 %: the auto step's own error; 0.03 % at half of it)."""
    extra = ["dem.friction=0.0", "membrane.0.thickness=3e-4"]
    a = _impact(tmp_path, "a", 48, 1.0, 1e6, "implicit", extra)
    b = _impact(tmp_path, "b", 48, 1.0, 1e6, "implicit", extra + [f"time.dt={a['dt'] / 4!r}"])
    assert a["bal"] <= 1e-3 and b["bal"] <= 1e-3
    assert a["v"] > 0.5                    # it rebounds
    traj, F, v = _agree(a, b)
    assert traj <= 0.005 and abs(F) <= 0.02 and abs(v) <= 0.05, (traj, F, v)


def test_stiff_damped_pocket_is_stable_at_the_auto_step(tmp_path):
    """96 x 96 net, the sphere with E_DE = 1e8, e = 0.3 and the demo's friction: a deep pocket
    with ~100 contact terms. Its dashpot is shared by the positive terms, each share on its
    own term's nodes (dem.triangle_contact); one dashpot at the pocket's average point tied
    all its nodes to one overdamped rate and stopped this run at t = 0.07 s (balance
    +13.7 %). At the auto step the whole impact keeps the energy balance within 1e-3
    (measured 1.3e-4) and the rock rebounds (3.29 m/s; the run at half the step: 3.29 m/s,
    trajectory within 0.02 %, peak force 0.28 %)."""
    a = _impact(tmp_path, "a", 96, 0.3, 1e8, "implicit")
    assert a["bal"] <= 1e-3, a["bal"]
    assert a["v"] > 2.0, a["v"]
