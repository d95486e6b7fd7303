"""demos/brake_pressure.toml (a brake and a pressure) and the scene keys it uses."""
import os

import numpy as np
import pytest

from coupling.outputs import read_csv
from coupling.scene import SceneError, load_scene, validate
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEMO = os.path.join(ROOT, "demos", "brake_pressure.toml")


def test_demo_runs_brakes_yield_and_energy_closes(tmp_path):
    sc = load_scene(DEMO, ["output.plots=false", "output.checkpoint_interval=0.0", "output.progress=false"])
    sim = Simulation(sc, out=str(tmp_path))
    kinds = {c.name: type(c).__name__ for c in sim.structure.components}
    assert kinds == {"net": "Membrane", "brake_front": "Brake", "brake_back": "Brake", "pressure0": "FollowerPressure"}
    summary = sim.run()
    e = read_csv(str(tmp_path / "energy.csv"))
    # the brakes slid: plastic work booked, and their force stayed at the (hardened) plateau
    b = sim.structure.components[1]
    dp = b.plastic_elongation()
    assert e["plastic_work:brake_front"][-1] > 100.0
    assert dp.max() > 0
    cap = 8.0e3 + 2.0e4 * (dp / b.L_rest).max()
    assert summary["peak_forces"]["brake_front"] <= cap * (1 + 1e-6)
    assert summary["peak_forces"]["brake_front"] > 0.99 * 8.0e3
    # symmetric scene: both brakes work alike
    assert e["plastic_work:brake_back"][-1] == pytest.approx(e["plastic_work:brake_front"][-1], rel=1e-6)
    # the follower pressure's work is booked as external work and the balance closes
    assert max(e["external_work"]) > 1e3
    assert summary["max_energy_balance_error"] < 1e-3
    sim.destroy()


BASE = {"time": {"end": 0.01}, "mesh": {"generator": "rectangle", "size": [2.0, 2.0], "divisions": [4, 4]},
        "membrane": [{"group": "net"}], "support": [{"group": "edge_v0"}]}


def _build(extra):
    from coupling.build_structure import build_structure, load_mesh
    from mpi4py import MPI
    sc = validate({**BASE, **extra}, "s.toml")
    X, groups = load_mesh(sc)
    s, _ = build_structure(sc, X, groups, MPI.COMM_WORLD)
    return s


def test_scene_keys_reach_the_components():
    s = _build({"sliding_cable": [{"group": "line_u0", "friction_rule": "resultant", "unstretched_length": 1.99}],
                "truss": [{"group": "line_u1", "A": 1e-4, "E": 1e11, "initial_strain": 1e-3}]})
    s.finalize()
    cab, tr = s.components[2], s.components[1]
    assert cab.cable.friction_normal == "resultant" and cab.cable.L == 1.99
    assert tr.initial_strain == 1e-3
    assert np.allclose(tr.axial_force(), 1e11 * 1e-4 * 1e-3, rtol=1e-10)
    s.destroy()


@pytest.mark.parametrize("extra, msg", [
    ({"truss": [{"group": "line_u1", "A": 1e-4, "law": "bogus", "law_params": {"E": 1.0}}]},
     "unknown truss law 'bogus' (known: bilinear, brake, linear)"),
    ({"truss": [{"group": "line_u1", "A": 1e-4}]}, "[[truss]] 0.E: required"),
    ({"truss": [{"group": "line_u1", "A": 1e-4, "law": "brake", "E": 1e9, "law_params": {"E": 1e9, "plateau_force": 1.0}}]},
     "[[truss]] 0.E: give the law's parameters in law_params"),
    ({"truss": [{"group": "line_u1", "A": 1e-4, "law": "brake", "law_params": {"E": 1e9}}]},
     "parameter 'plateau_force'"),
    ({"truss": [{"group": "line_u1", "A": 1e-4, "E": 1e9, "unstretched_length": 2.0, "initial_strain": 0.1}]},
     "give unstretched_length or initial_strain, not both"),
    ({"sliding_cable": [{"group": "line_u0", "friction_rule": "tangent"}]}, "friction_rule: must be one of bisector, resultant"),
    ({"pressure": [{"group": "net", "pressure": 1.0, "follower": True, "direction": [0, 1, 0]}]}, "no direction"),
    ({"pressure": [{"group": "line_u0", "pressure": 1.0}]}, "holds lines, expected triangles"),
    ({"line_load": [{"group": "line_u0", "force": [0, -1.0, 0]}]}, "nodes outside every [[truss]]"),
])
def test_bad_keys_are_one_line_errors(extra, msg):
    with pytest.raises(SceneError) as e:
        _build(extra)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_restart_continues_the_brakes_and_the_pressure(tmp_path):
    """Stopped after the brakes began to slide and restarted: the brakes' plastic state comes
    back through the checkpoint (structure displacement and plastic work as uninterrupted to
    1e-12; the follower pressure's work to round-off: its previous evaluation point is rebuilt
    from u and v)."""
    from coupling.simulation import RunStopped
    sets = ["time.end=0.16", "output.plots=false", "output.progress=false", "output.checkpoint_interval=0.05"]

    def go(out, **kw):
        sim = Simulation(load_scene(DEMO, sets), out=str(out))
        try:
            sim.run(progress=False, **kw)
            return sim.structure.displacement(), read_csv(str(out / "energy.csv"))
        finally:
            sim.destroy()

    U0, e0 = go(tmp_path / "full")
    out = tmp_path / "cut"
    with pytest.raises(RunStopped, match="--restart"):
        go(out, stop_after=0.08)
    U1, e1 = go(out, restart=str(out))
    assert e0["plastic_work:brake_front"][len(e0["t"]) // 2] > 0       # sliding before the cut
    assert np.abs(U1 - U0).max() <= 1e-12 * np.abs(U0).max()
    assert e1["t"] == e0["t"]
    for k in ("plastic_work:brake_front", "plastic_work:brake_back", "strain:net"):
        assert np.allclose(e1[k], e0[k], rtol=1e-9, atol=0), k
    assert np.allclose(e1["external_work"], e0["external_work"], rtol=1e-9, atol=0)


def test_dead_pressure_and_line_load_from_a_scene_are_the_resultant_loads():
    """[[pressure]] (dead, along a fixed direction and along the oriented normal) and
    [[line_load]] become nodal loads whose sums are pressure x area and force x length."""
    s = _build({"truss": [{"group": "line_u1", "A": 1e-4, "E": 1e11}],
                "pressure": [{"group": "net", "pressure": 100.0, "direction": [0.0, 0.0, 2.0]},
                             {"group": "net", "pressure": 50.0, "towards": [0.0, -1.0, 0.0]}],
                "line_load": [{"group": "line_u1", "force": [0.0, -10.0, 0.0]}]})
    s.finalize()
    total = s.f_load.reshape(-1, 3).sum(axis=0)
    # the default rectangle: 2 m x 2 m in the xz plane (axis_u = x, axis_v = z)
    area = 4.0
    n = np.array([0.0, -1.0, 0.0])                  # the normal oriented towards -y
    expected = np.array([0.0, 0.0, 100.0 * area]) + 50.0 * area * n + np.array([0.0, -10.0 * 2.0, 0.0])
    assert np.allclose(total, expected, rtol=1e-12, atol=1e-9)
    s.destroy()


@pytest.mark.skipif(__import__("shutil").which("mpirun") is None, reason="mpirun not installed")
def test_demo_two_ranks_equal_one_rank(tmp_path):
    """Brakes (element state, plastic work) and the follower pressure (its work) on 2 ranks:
    the same energy.csv (to its 10 digits) and peak brake forces (1e-10) as on one."""
    import json
    import subprocess
    import sys
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    res, en = {}, {}
    for n in (1, 2):
        out = tmp_path / f"r{n}"
        cmd = ["mpirun", "-n", str(n), sys.executable, "-m", "coupling.cli", "run", DEMO, "--out", str(out),
               "--set", "time.end=0.1", "--set", "output.plots=false"]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert r.returncode == 0, r.stdout + r.stderr
        res[n] = json.load(open(out / "summary.json"))
        en[n] = read_csv(str(out / "energy.csv"))
    assert res[2]["ranks"] == 2
    assert en[1]["plastic_work:brake_front"][-1] > 0
    for k in en[1]:
        if k != "balance_error":
            a, b = np.array(en[1][k]), np.array(en[2][k])
            assert np.abs(a - b).max() <= 1e-9 * max(np.abs(a).max(), 1e-30), k
    for k, v in res[1]["peak_forces"].items():
        assert res[2]["peak_forces"][k] == pytest.approx(v, rel=1e-10)
