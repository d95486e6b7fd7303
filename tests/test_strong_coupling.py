"""Strong (iterative, implicit-contact) DEM-FEM coupling: DEM save/restore, the structure's
predicted step, agreement with the weak scheme, stability beyond the contact-net-node limit."""
import json
import math
import os
import warnings

import numpy as np
import pytest

from coupling.scene import load_scene
from coupling.simulation import RunStopped, Simulation
from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
# the demo's sphere started just above the net with the same impact speed (~4.2 m/s): the
# contact runs from ~0.005 s to ~0.2 s, the rock has rebounded by 0.22 s
NEAR = ["rock.0.position=[0.1,0.32,0.05]", "rock.0.velocity=[0,-4.2,0]", "time.end=0.22",
        "output.plots=false", "output.xdmf=false", "output.progress=false", "output.interval=0.002"]
STIFF = ["dem.young=3e10", "time.force_dt=true"]      # concrete on the net: a stiff contact


# ---------------------------------------------------------------- DEM save / restore
def _bumpy_net(n=6, h=0.1):
    k = np.arange(-n, n + 1) * h
    X, Z = np.meshgrid(k, k, indexing="ij")
    nodes = np.stack([X.ravel(), 0.03 * np.sin(3 * X.ravel()) * np.cos(2 * Z.ravel()), Z.ravel()], axis=1)
    m = 2 * n + 1
    tris = []
    for i in range(2 * n):
        for j in range(2 * n):
            a, b, c, d = i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1
            tris += [[a, b, c], [a, c, d]]
    return nodes, np.array(tris)


def _flatten(obj, out, path=""):
    """Every array / scalar of a save_state snapshot, keyed by its path (for exact comparison)."""
    if isinstance(obj, dict):
        for k in sorted(obj, key=str):
            _flatten(obj[k], out, f"{path}/{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _flatten(v, out, f"{path}[{i}]")
    else:
        out[path] = obj
    return out


def _same(a, b):
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype and \
            np.array_equal(a, b, equal_nan=True) and a.tobytes() == b.tobytes()
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) == type(b) and a == b


def test_dem_save_restore_reproduces_steps_bitwise():
    """Three rocks (a cluster hits a moving bumpy triangle set, a sphere falls on it, another
    hits a plane): restore + the same steps give the same state to the last bit, whether the
    snapshot is taken before the contacts (pair-list rebuilds and new contacts follow) or with
    triangle, sphere-pair and plane histories all active; a snapshot restores repeatedly."""
    rock = ContactMaterial(1e7, 0.25, friction=0.4, restitution=0.6)
    s = DemSystem(gravity=(0, -9.81, 0))
    cl = Cluster.from_spheres([[0, 0, 0], [0.12, 0.04, 0.0], [-0.08, 0.0, 0.1]], [0.1, 0.08, 0.07],
                              density=2500.0)
    s.add_rock(cl, rock, position=(0.0, 0.16, 0.0), velocity=(0.8, -2.0, 0.3), angular_velocity=(3, 1, -5))
    s.add_rock(Cluster.sphere(0.09, density=2500.0), rock, position=(0.55, 0.3, 0.02),
               velocity=(1.5, -1.0, 0.0), angular_velocity=(0, 0, 4))
    s.add_rock(Cluster.sphere(0.08, density=2500.0), rock, position=(0.01, 0.45, 0.0), velocity=(0, -5.0, 0))
    s.add_plane((0.7, 0, 0), (-1.0, 0.0, 0.1), ContactMaterial(1e7, 0.25))
    nodes, tris = _bumpy_net()
    vel = np.zeros_like(nodes)
    vel[:, 1] = -0.5 * np.cos(nodes[:, 0])
    net = s.add_triangle_set(nodes, tris, ContactMaterial(1e7, 0.25), velocities=vel)
    ts = s.triangle_sets[net]
    dt = 2e-5

    def advance(k0, k1):
        for k in range(k0, k1):
            s.set_triangle_nodes(np.ascontiguousarray(nodes + ((k + 1) * dt) * vel), vel.copy(), net)
            s.step(dt)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k0 = 0
        for k_snap, k_end in ((1500, 2300), (2300, 2900)):
            advance(k0, k_snap)
            rebuilds = ts.n_rebuilds
            snap = s.save_state()
            before = _flatten(s.save_state(), {})
            advance(k_snap, k_end)
            if k_snap == 1500:
                assert ts.n_rebuilds > rebuilds                 # pair list rebuilt after the snapshot
            else:   # all contact histories were active at the snapshot
                assert ts.n_contacts > 0 and s._ss_h[1].shape[0] > 0 and s.plane_active.any()
            ref = _flatten(s.save_state(), {})
            ref_e = s.energy_balance()
            f_ref = s.triangle_node_forces(net).copy()
            assert np.abs(f_ref).sum() > 0
            for _ in range(2):
                s.restore_state(snap)
                assert all(_same(before[k], v) for k, v in _flatten(s.save_state(), {}).items())
                advance(k_snap, k_end)
                got = _flatten(s.save_state(), {})
                assert got.keys() == ref.keys()
                bad = [k for k in ref if not _same(ref[k], got[k])]
                assert not bad, bad[:5]
                assert s.energy_balance() == ref_e
                assert np.array_equal(s.triangle_node_forces(net), f_ref)
            k0 = k_end
    with pytest.raises(ValueError, match="added after"):
        s.add_rock(Cluster.sphere(0.05, density=2500.0), rock, position=(2, 2, 2))
        s.restore_state(snap)


# ---------------------------------------------------------------- structure predicted step
def test_begin_finish_step_equals_step_and_is_affine():
    from meshes.flat_net import rectangle
    from structure_fenicsx.membrane import Membrane
    from structure_fenicsx.structure import Structure
    net = dict(thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)

    def build():
        X, cells, edge = rectangle(6, 6, 2.0, 2.0)
        s = Structure(X)
        s.add(Membrane(cells, prestress=(2e4, 2e4, 0.0), **net))
        s.fix(edge)
        s.damping = 2.0
        s.gravity = np.array([0, 0, -9.81])
        s.add_point_load([20], [0.0, 3.0, -40.0])
        s.finalize()
        return s

    a, b = build(), build()
    dt = 0.8 * a.stable_dt()[0]
    rng = np.random.default_rng(3)
    for k in range(40):
        F = rng.standard_normal(a.state.u.shape) * 50.0
        F0 = rng.standard_normal(a.state.u.shape) * 50.0
        a.state.f_ext[:] = F
        a.step(dt)
        b.state.f_ext[:] = F0                  # begin with another f_ext, change it, commit
        u_n = b.state.u.copy()
        v0, g = b.begin_step(dt)
        v_pred = v0 + g * (F - F0)
        u_pred = u_n + dt * v_pred
        b.state.f_ext[:] = F
        b.finish_step(dt)
        assert np.array_equal(a.state.u, b.state.u) and np.array_equal(a.state.v, b.state.v)
        assert np.allclose(b.state.v, v_pred, rtol=0, atol=1e-12 * (1 + np.abs(v_pred).max()))
        assert np.allclose(b.state.u, u_pred, rtol=0, atol=1e-13 * (1 + np.abs(u_pred).max()))
        ea, eb = a.energies(), b.energies()
        assert ea == eb and ea["interface_work"] != 0.0
    with pytest.raises(RuntimeError, match="begin_step"):
        b.finish_step(dt)
    a.destroy()
    b.destroy()


# ---------------------------------------------------------------- coupled runs
def _run(tmp_path, extra, strong=False, name="run"):
    """Run the scene through Simulation.run, with coupling.scheme = "strong" if asked."""
    sets = NEAR + list(extra) + (['coupling.scheme="strong"'] if strong else [])
    sim = Simulation(load_scene(SCENE, sets), out=str(tmp_path / name))
    limit = sim._contact_node_dt()          # at the initial impact speed, as _choose_dt reports it
    coupler = sim.strong
    if coupler is not None:
        coupler.keep_history = True
    stopped = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            summary = sim.run(progress=False)
        except RunStopped as e:
            stopped = str(e)
            summary = json.load(open(tmp_path / name / "summary.json"))
    info = dict(sim=sim, summary=summary, stopped=stopped, coupler=coupler,
                limit=limit, structure_dt=sim.limits["structure"], nsub=sim.subcycles)
    rows = np.genfromtxt(tmp_path / name / "rocks.csv", delimiter=",", names=True, dtype=None, encoding=None)
    info["vy"] = np.array(rows["vy"], float)
    info["pos"] = np.array(summary["final_positions"]["sphere"])
    sim.destroy()
    return info


def test_weak_and_strong_agree_at_small_dt(tmp_path):
    """dt = 5e-5 with the demo's soft contact: final rock position (relative to its travel),
    rebound speed and peak net displacement within 1 % (measured 0.8 %, 0.6 %, 0.25 %: the
    strong scheme gives the net each contact impulse one step early, a first-order shift that
    vanishes with dt: 0.2 % / 0.16 % / 0.06 % at dt = 1e-5)."""
    w = _run(tmp_path, ["time.dt=5e-5"], name="weak")
    st = _run(tmp_path, ["time.dt=5e-5"], strong=True, name="strong")
    assert w["stopped"] is None and st["stopped"] is None
    travel = np.linalg.norm(w["pos"] - np.array([0.1, 0.32, 0.05]))
    assert travel > 0.05
    assert w["vy"][-1] > 1.0 and st["vy"][-1] > 1.0            # both rebounded
    assert np.linalg.norm(st["pos"] - w["pos"]) <= 0.01 * travel
    uw, us = w["summary"]["max_net_displacement"], st["summary"]["max_net_displacement"]
    assert uw > 0.1 and abs(us - uw) <= 0.01 * uw
    assert abs(st["vy"][-1] - w["vy"][-1]) <= 0.01 * abs(w["vy"][-1])
    # the iteration report: one DEM evaluation per step in free flight, more in contact,
    # every step converged to the tolerance
    c = st["coupler"]
    its = np.array([h[0] for h in c.history])
    res = np.array([h[1] for h in c.history])
    assert len(its) == st["summary"]["steps"] == c.steps
    assert its.sum() == c.total_iterations and its.max() == c.max_iterations_used
    assert its[:50].max() == 1                                # free flight before the contact
    assert its.max() > 1 and its.max() < c.max_iterations
    assert c.not_converged == 0 and (res <= c.tolerance).all() and c.max_residual == res.max()
    summ = c.summary()
    assert summ["scheme"] == "strong" and 1.0 < summ["mean_iterations"] < 5.0


def test_strong_stable_where_weak_blows_up(tmp_path):
    """Stiff contact (E = 3e10): the explicit net dashpot's contact-net-node limit is ~2.8e-5
    s, the net's own ~3.4e-4 s. At dt = 1e-4 (3.5x the contact limit) the weak scheme with the
    explicit dashpot blows up; the strong one stays bounded, conserves energy to < 2 % and
    rebounds like a fine weak run (dt = 2e-5)."""
    dt = 1e-4
    w = _run(tmp_path, STIFF + [f"time.dt={dt}", "coupling.net_dashpot=explicit"], name="weak")
    assert w["limit"] < dt / 3 and dt < 0.5 * w["structure_dt"]
    blew = w["stopped"] is not None or w["summary"]["max_energy_balance_error"] > 0.5
    assert blew, w["summary"]
    st = _run(tmp_path, STIFF + [f"time.dt={dt}"], strong=True, name="strong")
    ref = _run(tmp_path, STIFF + ["time.dt=2e-5", "coupling.net_dashpot=explicit"], name="ref")   # weak, below the limit
    assert ref["stopped"] is None and st["stopped"] is None
    assert st["summary"]["max_energy_balance_error"] < 0.02
    assert np.isfinite(st["pos"]).all()
    v_in = 4.2
    assert 0.5 * v_in < st["vy"][-1] < 1.0 * v_in                      # a sane rebound
    assert abs(st["vy"][-1] - ref["vy"][-1]) <= 0.03 * v_in
    u_s, u_r = st["summary"]["max_net_displacement"], ref["summary"]["max_net_displacement"]
    assert abs(u_s - u_r) <= 0.03 * u_r
    c = st["coupler"]
    assert c.max_iterations_used > 2
    res = np.array([h[1] for h in c.history])
    assert np.isfinite(res).all() and (res[res > c.tolerance] < 1e-2).all()
