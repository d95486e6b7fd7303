"""Checkpoint and restart (coupling/checkpoint.py): a run interrupted at half time and
continued with `--restart DIR` equals the uninterrupted run (final rock position, structure
displacement to 1e-12; measured: bit for bit), and its output files are appended to, not
duplicated (the CSV files equal the uninterrupted run's byte for byte)."""
import filecmp
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from coupling import checkpoint as ckpt
from coupling.scene import load_scene
from coupling.simulation import RunStopped, Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
BASE = ["time.end=0.3", "output.plots=false", "output.xdmf=false", "output.progress=false",
        "mesh.divisions=[10,10]"]
FILES = ("rocks.csv", "energy.csv", "forces.csv")


def _sim(out, extra=()):
    return Simulation(load_scene(SCENE, BASE + list(extra)), out=str(out))


def _run(out, extra=(), **kw):
    sim = _sim(out, extra)
    try:
        summary = sim.run(progress=False, **kw)
        U = sim.structure.displacement()
    finally:
        sim.destroy()
    return summary, U


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("uninterrupted")
    s, U = _run(out)
    return out, s, U


def _assert_equal(ref, out, s, U):
    ref_out, ref_s, ref_U = ref
    p0 = np.array(ref_s["final_positions"]["sphere"])
    p1 = np.array(s["final_positions"]["sphere"])
    assert np.abs(p1 - p0).max() <= 1e-12 * np.abs(p0).max()
    assert np.abs(U - ref_U).max() <= 1e-12 * np.abs(ref_U).max()
    assert abs(s["max_net_displacement"] - ref_s["max_net_displacement"]) <= 1e-12
    assert s["steps"] == ref_s["steps"]
    assert abs(s["max_energy_balance_error"] - ref_s["max_energy_balance_error"]) <= 1e-12
    for f in FILES:                                  # appended, not duplicated
        assert filecmp.cmp(ref_out / f, out / f, shallow=False), f


def test_stop_at_half_time_and_restart_equals_uninterrupted(reference, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RunStopped, match="--restart"):
        _run(out, stop_after=0.15)
    ck = ckpt.load(str(out))
    assert 0.15 <= ck["loop"]["step"] * ck["dt"] < 0.15 + 2 * ck["dt"]
    s, U = _run(out, restart=str(out))
    assert s["restarts"] == 1
    _assert_equal(reference, out, s, U)


def test_crash_after_checkpoint_restart_truncates_outputs(reference, tmp_path, monkeypatch):
    """A run killed between checkpoints: the rows written after the last checkpoint are cut
    back on restart, so nothing is duplicated."""
    out = tmp_path / "crash"
    calls = {"n": 0}
    orig = Simulation._dem_advance

    def crashing(self, *a):
        calls["n"] += 1
        if self.dt * calls["n"] > 0.23:            # after the checkpoint at 0.2 s
            raise KeyboardInterrupt
        return orig(self, *a)

    monkeypatch.setattr(Simulation, "_dem_advance", crashing)
    sim = _sim(out)
    with pytest.raises(KeyboardInterrupt):
        sim.run(progress=False)
    sim.destroy()
    monkeypatch.setattr(Simulation, "_dem_advance", orig)
    ck = ckpt.load(str(out))
    assert abs(ck["loop"]["step"] * ck["dt"] - 0.2) < ck["dt"]
    assert os.path.getsize(out / "rocks.csv") > ck["files"]["rocks"]["size"]     # rows past the checkpoint
    s, U = _run(out, restart=str(out))
    _assert_equal(reference, out, s, U)


def test_restart_extends_end_time_cli(reference, tmp_path):
    """`rockfall run --restart DIR --set time.end=...` continues a finished run."""
    out = tmp_path / "cli"
    sets = [a for k in BASE if not k.startswith("time.end") for a in ("--set", k)]
    cmd = [sys.executable, "-m", "coupling.cli", "run", SCENE, "--out", str(out)] + sets
    r = subprocess.run(cmd + ["--set", "time.end=0.15"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "coupling.cli", "run", SCENE, "--restart", str(out)] + sets +
                       ["--set", "time.end=0.3"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "restart from" in r.stdout
    s = json.load(open(out / "summary.json"))
    p0 = np.array(reference[1]["final_positions"]["sphere"])
    assert np.abs(np.array(s["final_positions"]["sphere"]) - p0).max() <= 1e-12 * np.abs(p0).max()
    for f in FILES:
        assert filecmp.cmp(reference[0] / f, out / f, shallow=False), f
    # a changed dt is refused with one line
    r = subprocess.run([sys.executable, "-m", "coupling.cli", "run", SCENE, "--restart", str(out)] + sets +
                       ["--set", "time.end=0.4", "--set", "time.dt=1e-4"], capture_output=True, text=True,
                       cwd=ROOT, timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "dt" in r.stderr, r.stderr


def test_strong_coupling_restart(tmp_path):
    extra = ["coupling.scheme=\"strong\"", "time.end=0.2"]
    ref_out = tmp_path / "ref"
    s0, U0 = _run(ref_out, extra)
    out = tmp_path / "strong"
    with pytest.raises(RunStopped):
        _run(out, extra, stop_after=0.1)
    s1, U1 = _run(out, extra, restart=str(out))
    p0, p1 = (np.array(s["final_positions"]["sphere"]) for s in (s0, s1))
    assert np.abs(p1 - p0).max() <= 1e-12 * np.abs(p0).max()
    assert np.abs(U1 - U0).max() <= 1e-12 * np.abs(U0).max()
    assert s1["coupling"]["total_iterations"] == s0["coupling"]["total_iterations"]


MPIRUN = shutil.which("mpirun")


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed")
def test_restart_on_two_ranks_equals_one_rank(reference, tmp_path):
    """Interrupted on 2 ranks, restarted on 2 ranks: the 1-rank uninterrupted result."""
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    out = tmp_path / "mpi"
    sets = [a for k in BASE if not k.startswith("time.end") for a in ("--set", k)]
    base = [MPIRUN, "-n", "2", sys.executable, "-m", "coupling.cli", "run", SCENE] + sets
    r = subprocess.run(base + ["--out", str(out), "--set", "time.end=0.15"], env=env, capture_output=True,
                       text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(base + ["--restart", str(out), "--set", "time.end=0.3"], env=env, capture_output=True,
                       text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.load(open(out / "summary.json"))
    assert s["ranks"] == 2
    p0 = np.array(reference[1]["final_positions"]["sphere"])
    assert np.abs(np.array(s["final_positions"]["sphere"]) - p0).max() <= 1e-10 * np.abs(p0).max()
    assert abs(s["max_net_displacement"] - reference[1]["max_net_displacement"]) <= 1e-10


def test_restart_through_the_sliding_cable_and_dead_load(tmp_path):
    """The coarse attenuator (dead-load relaxation, a sliding top rope with friction, posts,
    ropes, rigid walls): stopped after the impact began and restarted, equal to the
    uninterrupted run (rock position and structure displacement to 1e-12)."""
    t092 = os.path.join(ROOT, "demos", "t092.toml")
    sets = ["barrier.mesh_size=1.0", "time.end=0.16", "output.plots=false", "output.xdmf=false",
            "output.progress=false", "output.checkpoint_interval=0.05"]

    def go(out, **kw):
        sim = Simulation(load_scene(t092, sets), out=str(out))
        try:
            s = sim.run(progress=False, **kw)
            return s, sim.structure.displacement()
        finally:
            sim.destroy()

    s0, U0 = go(tmp_path / "full")
    out = tmp_path / "cut"
    with pytest.raises(RunStopped, match="--restart"):
        go(out, stop_after=0.08)
    s1, U1 = go(out, restart=str(out))
    p0 = np.array(s0["final_positions"]["T092"])
    p1 = np.array(s1["final_positions"]["T092"])
    assert s0["max_net_displacement"] > 0.05                  # the rock is in the net by then
    assert np.abs(p1 - p0).max() <= 1e-12 * np.abs(p0).max()
    assert np.abs(U1 - U0).max() <= 1e-12 * np.abs(U0).max()
    assert s1["peak_forces"]["top_rope"] == pytest.approx(s0["peak_forces"]["top_rope"], rel=1e-12)


def test_sigkill_at_random_points_then_restart_equals_uninterrupted(reference, tmp_path):
    """`rockfall run` killed with SIGKILL at random moments after a checkpoint exists (seeded),
    each time continued with --restart until it finishes: the CSV files equal the
    uninterrupted run's byte for byte and no temporary file is left in the folder."""
    import random
    import signal
    import time
    from coupling.atomic_files import TEMP_PATTERN
    rng = random.Random(17)
    out = tmp_path / "killed"
    sets = [a for k in BASE + ["output.checkpoint_interval=0.02"] for a in ("--set", k)]
    base = [sys.executable, "-m", "coupling.cli", "run", SCENE] + sets
    kills = 0
    for attempt in range(12):
        cmd = base + (["--restart", str(out)] if (out / ckpt.FILE).exists() else ["--out", str(out), "--overwrite"])
        p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if kills < 3:
            before = os.path.getmtime(out / ckpt.FILE) if (out / ckpt.FILE).exists() else None
            deadline = time.monotonic() + 120
            while p.poll() is None and time.monotonic() < deadline:    # until a new checkpoint
                if (out / ckpt.FILE).exists() and os.path.getmtime(out / ckpt.FILE) != before:
                    break
                time.sleep(0.01)
            time.sleep(rng.uniform(0.0, 0.6))
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                kills += 1
        _, err = p.communicate(timeout=300)
        if p.returncode == 0:
            break
        assert p.returncode == -signal.SIGKILL, err.decode()
    assert p.returncode == 0 and kills >= 1
    for f in FILES:
        assert filecmp.cmp(reference[0] / f, out / f, shallow=False), f
    assert not [n for n in os.listdir(out) if TEMP_PATTERN.match(n)]
