"""`rockfall sweep` from any directory: the scene and --out are relative to the caller's cwd."""
import csv
import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SKIP_DIRS = {".git", ".venv", "__pycache__", ".pytest_cache"}


def file_times(top):
    """{path relative to top: mtime_ns} of every file outside SKIP_DIRS."""
    out = {}
    for d, dirs, files in os.walk(top):
        dirs[:] = [x for x in dirs if x not in SKIP_DIRS]
        for f in files:
            p = os.path.join(d, f)
            out[os.path.relpath(p, top)] = os.stat(p).st_mtime_ns
    return out


def files_written_since(top, before):
    """Files under top that are new or changed against the snapshot `before` (file_times):
    a snapshot, not a time window, so a file an earlier test wrote just before is not counted."""
    return sorted(p for p, t in file_times(top).items() if before.get(p) != t)


@pytest.mark.parametrize("absolute_scene", [False, True])
def test_sweep_from_another_directory_keeps_its_outputs_there(tmp_path, absolute_scene):
    """A DEM-only scene (a rock falling for 0.02 s), two runs; relative --out always."""
    shutil.copy(os.path.join(ROOT, "demos", "rock_on_slope.toml"), tmp_path / "scene.toml")
    scene = str(tmp_path / "scene.toml") if absolute_scene else "scene.toml"
    before = file_times(ROOT)
    cmd = [sys.executable, "-m", "coupling.cli", "sweep", scene,
           "--vary", "dem.friction=0.2,0.4", "--set", "time.end=0.02", "--out", "res", "--jobs", "2"]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = list(csv.DictReader(open(tmp_path / "res" / "sweep.csv")))
    assert [r["dem.friction"] for r in rows] == ["0.2", "0.4"]
    assert all(not r.get("error") for r in rows), rows
    for i in range(2):
        rocks = list(csv.DictReader(open(tmp_path / "res" / f"run_{i}" / "rocks.csv")))
        assert abs(float(rocks[-1]["t"]) - 0.02) <= 0.01    # output interval 0.01 s
        # free fall from rest in y over the short run: y = 6 - g t^2 / 2
        t = float(rocks[-1]["t"])
        assert abs(float(rocks[-1]["y"]) - (6.0 - 0.5 * 9.81 * t * t)) <= 1e-6
    assert files_written_since(ROOT, before) == []
