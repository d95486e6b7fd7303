"""Stiff and extreme cases: each either runs stably with the energy balance within 1 %
(`max_energy_balance_error` of the summary) or is refused with a clear message (a one-line
SceneError, or a RunStopped naming the step). Coarse nets (8 x 8 on 4 m), short end times, no
plots or XDMF. The measured numbers are in docs/validation.md "Stiff and extreme cases"."""
import csv
import os
import re

import numpy as np
import pytest

from coupling.scene import SceneError, load_scene
from coupling.simulation import RunStopped, Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SON = os.path.join(ROOT, "demos", "sphere_on_net.toml")
BASE = ["output.plots=false", "output.xdmf=false", "output.progress=false", "output.checkpoint_interval=0"]
COARSE = ["mesh.divisions=[8,8]"]

ROPES = "\n".join(f"""[[truss]]
name = "rope_{e}"
group = "line_{e}"
E = 1.1e11
A = 1.16e-4
no_compression = true
""" for e in ("u0", "u1", "v0", "v1"))

NET_8X8 = """[mesh]
generator = "rectangle"
size = [4.0, 4.0]
divisions = [8, 8]
origin = [-2.0, 0.0, -2.0]
[[membrane]]
name = "net"
group = "net"
prestress = [2.0e4, 2.0e4, 0.0]
"""    # the coarse 4 m demo net (0.5 m elements)

ROPE_NET = f"""# a 4 m net hung from four edge ropes, pinned at the corners, hit by a sphere
[scene]
name = "rope_net"
[time]
end = 0.3
[output]
interval = 0.005
{NET_8X8}{ROPES}
[[support]]
group = "corners"
[dem]
young = 1.0e6
restitution = 0.6
friction = 0.4
[[rock]]
name = "sphere"
radius = 0.3
mass = 100.0
position = [0.1, 0.6, 0.05]
velocity = [0.0, -3.0, 0.0]
"""

NET_ONLY = f"""# the sphere-on-net net without the sphere, sagging under gravity
[scene]
name = "net_only"
[time]
end = 0.2
{NET_8X8}[[support]]
group = "boundary"
"""


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenes")
    (d / "rope_net.toml").write_text(ROPE_NET)
    (d / "net_only.toml").write_text(NET_ONLY)
    return {"son": SON, "rope": str(d / "rope_net.toml"), "net": str(d / "net_only.toml")}


def run(scene, sets, out):
    """('ok', summary) or ('refused', message) or ('stopped', message)."""
    try:
        sim = Simulation(load_scene(scene, BASE + sets), out=str(out))
    except SceneError as e:
        return "refused", str(e)
    try:
        return "ok", sim.run(progress=False)
    except RunStopped as e:
        return "stopped", str(e)
    finally:
        sim.destroy()


CASES = {
    # name: (scene, overrides)
    "concrete E_DE = 3e10, weak": ("son", COARSE + ["dem.young=3e10", "time.end=0.3"]),
    "concrete E_DE = 3e10, strong": ("son", COARSE + ["dem.young=3e10", "time.end=0.3", 'coupling.scheme="strong"']),
    "impact at 30 m/s": ("son", COARSE + ["rock.0.velocity=[0,-30,0]", "rock.0.position=[0.1,0.35,0.05]", "time.end=0.1"]),
    "edge ropes": ("rope", []),
    "edge ropes 10x stiffer": ("rope", [f"truss.{i}.E=1.1e12" for i in range(4)]),
    "net 100x stiffer": ("son", COARSE + ["membrane.0.Ex=2.3e9", "membrane.0.Ey=1.4e10", "membrane.0.G=8.1e9", "time.end=0.3"]),
    "grazing impact": ("son", COARSE + ["rock.0.velocity=[8,-1,0]", "rock.0.position=[-1.5,0.35,0.05]", "time.end=0.3"]),
    "impact on a vertex": ("son", COARSE + ["rock.0.position=[0,0.6,0]", "rock.0.velocity=[0,-3,0]", "time.end=0.3"]),
    # a light centre node (0.42 kg) under a 100 kg sphere landing at rest with e = 0.3: the
    # per-term dashpots of the funnel's faces, edges and vertex once drove this node at the
    # Nyquist frequency (+46 % energy); the pocket's one dashpot, shared by its positive
    # terms, removed it
    "damped landing on a vertex, fine net": ("son", ["rock.0.position=[0.0001,0.31,0.0002]", "rock.0.velocity=[0,0,0]",
                                                     "structure.damping=10.0", "dem.restitution=0.3", "time.end=0.5"]),
    "impact on an edge": ("son", COARSE + ["rock.0.position=[0.25,0.6,0]", "rock.0.velocity=[0,-3,0]", "time.end=0.3"]),
    "starts 5 mm into the net": ("son", COARSE + ["rock.0.position=[0,0.295,0]", "rock.0.velocity=[0,0,0]", "time.end=0.2"]),
    "dt = 0.8 x stable": ("son", COARSE + ["time.end=0.6", "time.dt=0.8x"]),
    "dt = 1.2 x stable": ("son", COARSE + ["time.end=0.6", "time.dt=1.2x"]),
}


def _resolve_dt(scene, sets, tmp_path):
    """time.dt=<f>x -> f times the scene's stable step."""
    out = []
    for s in sets:
        m = re.fullmatch(r"time\.dt=([0-9.]+)x", s)
        if m:
            sim = Simulation(load_scene(scene, BASE + [x for x in sets if not x.startswith("time.dt")]), out=None)
            stable = sim.stable_dt
            sim.destroy()
            s = f"time.dt={float(m.group(1)) * stable!r}"
        out.append(s)
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_case_stable_within_1_percent_or_refused(case, scenes, tmp_path):
    key, sets = CASES[case]
    sets = _resolve_dt(scenes[key], sets, tmp_path)
    status, res = run(scenes[key], sets, tmp_path / "out")
    print(case, status, res if status != "ok" else res["max_energy_balance_error"])
    if status == "ok":
        assert res["max_energy_balance_error"] <= 0.01, res["max_energy_balance_error"]
        for p in res["final_positions"].values():
            assert np.isfinite(p).all()
    else:
        assert "\n" not in res and len(res) < 400
        if status == "stopped":
            assert re.search(r"at step \d+", res)
    expected = {"dt = 1.2 x stable": "refused", "concrete E_DE = 3e10, strong": "stopped"}
    if case in expected:
        if expected[case]:
            assert status == expected[case], (status, res)
    else:
        assert status == "ok", (status, res)


def test_dt_1_2x_refused_unless_forced_and_forced_blows_up(scenes, tmp_path):
    sim = Simulation(load_scene(scenes["net"], BASE), out=None)
    stable = sim.stable_dt
    sim.destroy()
    dt = f"time.dt={1.2 * stable!r}"
    status, msg = run(scenes["net"], [dt], tmp_path / "a")
    assert status == "refused" and "time.dt" in msg and "stable step" in msg and "force_dt" in msg
    status, msg = run(scenes["net"], [dt, "time.force_dt=true", "time.end=2.0"], tmp_path / "b")
    assert status == "stopped", msg
    # the growing mode trips the energy check (or the blow-up check) first, naming the step
    assert re.search(r"(blow-up|energy balance error \S+) at step \d+", msg), msg


def test_rock_resting_10_s_no_creep_no_energy_growth(tmp_path):
    """A sphere put on the net at rest (damped net): after it settles, over 5 s -> 10 s its
    height drifts by < 2 mm and the energy balance does not grow."""
    sets = COARSE + ["time.end=10.0", "rock.0.position=[0,0.3,0]", "rock.0.velocity=[0,0,0]",
                     "structure.damping=10.0", "dem.restitution=0.3", "output.interval=0.05"]
    status, s = run(SON, sets, tmp_path / "rest")
    assert status == "ok", s
    assert s["max_energy_balance_error"] <= 0.01
    rows = list(csv.DictReader(open(tmp_path / "rest" / "rocks.csv")))
    y = [float(r["y"]) for r in rows if float(r["t"]) >= 5.0]
    assert abs(y[-1] - y[0]) < 2e-3, (y[0], y[-1])
    e = [float(r["balance_error"]) for r in csv.DictReader(open(tmp_path / "rest" / "energy.csv"))
         if float(r["t"]) >= 5.0]
    assert abs(e[-1] - e[0]) < 1e-4, (e[0], e[-1])


def test_overlap_start_pushes_the_net_at_the_first_step(tmp_path):
    """A rock that starts 20 mm into the net: the interface force of t_0 reaches the net's
    first step (before the fix the net saw zero force for one step and the energy balance
    failed at +99 %); the rock is pushed out and the net moves from the first step."""
    sets = COARSE + ["rock.0.position=[0,0.28,0]", "rock.0.velocity=[0,0,0]", "time.end=0.05",
                     "time.dt=2.5e-5", "output.interval=2.5e-5"]
    sim = Simulation(load_scene(SON, BASE + sets), out=str(tmp_path / "ov"))
    try:
        s = sim.run(progress=False)
    finally:
        sim.destroy()
    assert s["max_energy_balance_error"] <= 0.01
    rows = list(csv.DictReader(open(tmp_path / "ov" / "energy.csv")))
    assert float(rows[0]["strain"]) > 10.0           # the contact spring's energy at t_0 is counted
    assert float(rows[1]["kinetic_structure"]) > 0.0  # the net moved in the first step
