"""The optional outputs across a restart: a run stopped at half time and continued with
--restart writes reactions.csv, probes.csv, contacts.csv and the rock frames exactly as the
uninterrupted run (appended, not duplicated); a bad [[probe]] is a one-line error, exit 2."""
import filecmp
import os
import subprocess
import sys

import pytest

from coupling.scene import load_scene
from coupling.simulation import RunStopped, Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
BASE = ["time.end=0.3", "output.plots=false", "output.xdmf=false", "output.progress=false",
        "mesh.divisions=[10,10]", "output.contacts=true", "output.xdmf_interval=0.02",
        "output.interval=0.001"]
PROBE = '\n[[probe]]\nname = "centre"\npoint = [0.0, 0.0, 0.0]\n'
FILES = ("reactions.csv", "probes.csv", "contacts.csv", "rocks.pvd", "reactions_filtered.csv")


def _scene(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(open(SCENE).read() + PROBE)
    return str(p)


def _run(scene, out, **kw):
    sim = Simulation(load_scene(scene, BASE), out=str(out))
    try:
        return sim.run(progress=False, **kw)
    finally:
        sim.destroy()


def test_restart_continues_every_output(tmp_path):
    scene = _scene(tmp_path)
    ref = tmp_path / "ref"
    s0 = _run(scene, ref)
    out = tmp_path / "run"
    with pytest.raises(RunStopped, match="--restart"):
        _run(scene, out, stop_after=0.15)
    s1 = _run(scene, out, restart=str(out))
    assert s1["restarts"] == 1
    for f in FILES:
        assert filecmp.cmp(ref / f, out / f, shallow=False), f
    frames = sorted(os.listdir(ref / "rocks"))
    assert len(frames) >= 15 and frames == sorted(os.listdir(out / "rocks"))
    for f in frames:
        assert filecmp.cmp(ref / "rocks" / f, out / "rocks" / f, shallow=False), f
    for k in ("peak_reactions", "peak_reactions_filtered", "contact_impulses"):
        assert s1[k] == s0[k], k
    assert s0["contact_impulses"]["sphere|net"][1] > 100.0      # the sphere hit the net


def test_bad_probe_is_a_one_line_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(open(SCENE).read() + '\n[[probe]]\nnodes = [1]\ngroup = "boundary"\n')
    r = subprocess.run([sys.executable, "-m", "coupling.cli", "run", str(p), "--out", str(tmp_path / "o"),
                        "--set", "time.end=0.01"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rockfall: error: ") and "[[probe]] 0" in lines[0], r.stderr
