"""`rockfall static SCENE`: the static analysis from a scene without time.end."""
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scene_without_time(tmp_path):
    """demos/net_sag.toml (a pinned 4 m net, 2 kN at its centre) with its [time] table cut."""
    src = open(os.path.join(ROOT, "demos", "net_sag.toml")).read().splitlines()
    out, skip = [], False
    for line in src:
        if line.startswith("["):
            skip = line.strip() == "[time]"
        if not skip:
            out.append(line)
    path = tmp_path / "net.toml"
    path.write_text("\n".join(out) + "\n")
    return path


def rockfall(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "rockfall")
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_static_command_writes_equilibrium(tmp_path):
    """The supports carry weight + load (membrane 4x4 m x 8.6 mm x 581.4 kg/m3: 784.8 N, plus
    2 kN) to 1e-6, per-node reactions sum to the total, the displacement file holds a real
    sag with the centre lowest, and the summary says it converged."""
    scene = scene_without_time(tmp_path)
    out = tmp_path / "out"
    r = rockfall("static", str(scene), "--out", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["analysis"] == "static"
    total = 4.0 * 4.0 * 8.6e-3 * 581.4 * 9.81 + 2000.0
    R = np.array(summary["reaction_N"])
    assert abs(R[1] - total) <= 1e-6 * total and np.abs(R[[0, 2]]).max() <= 1e-6 * total
    rows = np.loadtxt(out / "reactions.csv", delimiter=",", skiprows=1)
    assert np.abs(rows[:, 1:].sum(axis=0) - R).max() <= 1e-6 * total
    with np.load(out / "displacement.npz") as d:
        U, X = d["u"], d["X"]
    centre = int(np.argmin(np.linalg.norm(X - np.array([0.0, 0.0, 0.0]), axis=1)))
    assert U[:, 1].min() == U[centre, 1] < -0.05


def test_static_command_needs_a_structure(tmp_path):
    """A scene with only rocks: one error line naming the file, exit 2."""
    r = rockfall("static", os.path.join(ROOT, "demos", "rock_on_slope.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rockfall: error:") and "structure" in lines[0]
