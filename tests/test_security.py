"""Security of scenes, checkpoints and output folders (docs/security.md).

- code from a scene (a [[membrane]] law_file, a gmsh script as mesh.file) runs only with
  --allow-code / allow_code=True; `rockfall check` never runs it: each file would create a
  marker file when executed, and the marker's absence proves it did not run;
- a checkpoint is data only: a pickle with a payload, a truncated, garbage or forged file
  gives one error line (exit 2) and runs nothing; a checkpoint of another scene or of other
  CSV files is refused;
- a non-empty output folder is refused unless --overwrite (which deletes rockfall outputs only,
  never through a link) or --restart; scene.name cannot lead outside out/;
- output files replace planted symbolic links instead of following them, and no temporary
  file is left after a run, an interrupted run or an interrupted write.
"""
import os
import pickle
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from coupling import checkpoint as ckpt
from coupling.atomic_files import TEMP_PATTERN, atomic_write, write_text
from coupling.outputs import RunOutputs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPHERE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
SMALL = ["time.end=0.02", "mesh.divisions=[4,4]", "output.plots=false", "output.xdmf=false",
         "output.progress=false", "output.checkpoint_interval=0.01"]
LAW = open(os.path.join(ROOT, "demos", "custom_law.py")).read()


def cli(*args, sets=SMALL, cwd=ROOT, timeout=300):
    setargs = [a for s in sets for a in ("--set", s)]
    return subprocess.run([sys.executable, "-m", "coupling.cli", *args, *setargs], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def one_error_line(r, *words):
    """Exit 2 with exactly one stderr line `rockfall: error: ...` containing every word."""
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rockfall: error: "), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def temps(folder):
    return [n for n in os.listdir(folder) if TEMP_PATTERN.match(n)]


# -- code consent ------------------------------------------------------------------------
@pytest.fixture
def law_scene(tmp_path):
    """The custom_material scene with a law file that creates `marker` when executed."""
    marker = tmp_path / "law_ran"
    (tmp_path / "marked_law.py").write_text(f"open({str(marker)!r}, 'w').close()\n" + LAW)
    text = open(os.path.join(ROOT, "demos", "custom_material.toml")).read()
    (tmp_path / "law.toml").write_text(text.replace('"custom_law.py"', '"marked_law.py"'))
    return tmp_path / "law.toml", marker


LAW_SETS = ["time.end=0.004", "mesh.divisions=[4,4]", "output.plots=false", "output.xdmf=false",
            "output.progress=false"]


def test_law_file_refused_without_consent_and_never_run_by_check(law_scene, tmp_path):
    scene, marker = law_scene
    r = cli("run", str(scene), "--out", str(tmp_path / "o"), sets=LAW_SETS)
    one_error_line(r, str(scene), "[[membrane]] 0.law_file", "runs code", "--allow-code")
    assert not marker.exists()
    assert not (tmp_path / "o" / "rocks.csv").exists()
    r = cli("check", str(scene), sets=LAW_SETS)
    assert r.returncode == 0, r.stderr
    assert "not run by check: [[membrane]] 0.law_file" in r.stdout and "not computed" in r.stdout
    assert not marker.exists()
    r = cli("sweep", str(scene), "--vary", "dem.friction=0.3", "--out", str(tmp_path / "sw"), sets=LAW_SETS)
    one_error_line(r, "law_file", "--allow-code")
    assert not marker.exists()
    r = cli("sweep", str(scene), "--vary", "dem.friction=0.3", "--out", str(tmp_path / "sw"), "--jobs", "1",
            "--allow-code", sets=LAW_SETS)             # the flag reaches the sweep's runs
    assert r.returncode == 0, r.stdout + r.stderr
    assert marker.exists() and (tmp_path / "sw" / "run_0" / "summary.json").exists()
    marker.unlink()
    r = cli("run", str(scene), "--out", str(tmp_path / "o"), "--allow-code", sets=LAW_SETS)
    assert r.returncode == 0, r.stderr
    assert marker.exists()                          # consent given: it ran


def test_law_file_python_api_needs_allow_code(law_scene):
    from coupling.scene import SceneError, load_scene
    from coupling.simulation import Simulation
    scene, marker = law_scene
    with pytest.raises(SceneError, match="runs code; pass --allow-code"):
        Simulation(load_scene(str(scene), LAW_SETS), out=None)
    assert not marker.exists()


GEO = """SystemCall "touch {marker}";
Point(1) = {{-1, 0, -1, 0.5}}; Point(2) = {{1, 0, -1, 0.5}}; Point(3) = {{1, 0, 1, 0.5}}; Point(4) = {{-1, 0, 1, 0.5}};
Line(1) = {{1, 2}}; Line(2) = {{2, 3}}; Line(3) = {{3, 4}}; Line(4) = {{4, 1}};
Curve Loop(1) = {{1, 2, 3, 4}}; Plane Surface(1) = {{1}};
Physical Surface("net") = {{1}}; Physical Curve("boundary") = {{1, 2, 3, 4}};
Mesh 2;
"""
GEO_SCENE = """[scene]
name = "geo"
[time]
end = 0.002
[mesh]
generator = "file"
file = "{file}"
[[membrane]]
name = "net"
group = "net"
thickness = 8.6e-3
density = 581.4
[[support]]
group = "boundary"
[output]
plots = false
xdmf = false
progress = false
"""


@pytest.mark.parametrize("name", ["net.geo", "net.msh"])   # a script named .msh is still a script
def test_gmsh_script_refused_without_consent_and_never_run_by_check(tmp_path, name):
    marker = tmp_path / "geo_ran"
    (tmp_path / name).write_text(GEO.format(marker=marker))
    (tmp_path / "geo.toml").write_text(GEO_SCENE.format(file=name))
    r = cli("run", str(tmp_path / "geo.toml"), "--out", str(tmp_path / "o"), sets=())
    one_error_line(r, "[mesh].file", name, "runs code", "--allow-code")
    r = cli("check", str(tmp_path / "geo.toml"), sets=())
    assert r.returncode == 0, r.stderr
    assert "not run by check: [mesh].file" in r.stdout and "cannot count its nodes" in r.stdout
    assert not marker.exists()
    r = cli("run", str(tmp_path / "geo.toml"), "--out", str(tmp_path / "o"), "--allow-code", sets=())
    assert r.returncode == 0, r.stderr
    assert marker.exists()


def test_msh_is_read_without_running_its_options_file(tmp_path):
    """gmsh executes `<mesh>.opt` next to a file it opens; a .msh is read from a private copy."""
    import gmsh
    from meshes.gmsh_io import read_msh
    plain = tmp_path / "plain.geo"
    plain.write_text(GEO.format(marker="unused").split("\n", 1)[1])
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.open(str(plain))
    gmsh.write(str(tmp_path / "net.msh"))
    gmsh.finalize()
    marker = tmp_path / "opt_ran"
    (tmp_path / "net.msh.opt").write_text(f'SystemCall "touch {marker}";\n')
    X, groups = read_msh(tmp_path / "net.msh")
    assert set(groups) == {"net", "boundary"} and len(X) > 4
    assert not marker.exists()


# -- checkpoints ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished small run with its checkpoint (module-wide; copy before changing it)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    r = cli("run", SPHERE, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _copy(src, dst):
    shutil.copytree(src, dst, symlinks=True)
    return dst


def _restart(out, *extra):
    return cli("run", SPHERE, "--restart", str(out), sets=[s for s in SMALL if not s.startswith("time.end")]
               + ["time.end=0.03"] + list(extra))


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _bad_checkpoints(tmp_path, good):
    marker = tmp_path / "payload_ran"
    data = good.read_bytes()
    arrays = {"header": np.frombuffer(b'{"format": "rockfall-checkpoint", "version": 3, "scene_hash": "x", '
                                      b'"data": {"$a": "nope"}}', np.uint8)}
    forged = tmp_path / "forged.npz"
    np.savez(forged, **arrays)
    obj = tmp_path / "object.npz"
    np.savez(obj, header=np.array([_Payload(marker)], dtype=object))
    return marker, {
        "pickle with a payload": pickle.dumps({"version": 2, "x": _Payload(marker)}),
        "truncated": data[: len(data) // 2],
        "garbage": os.urandom(4096),
        "empty": b"",
        "object array": obj.read_bytes(),
        "forged header": forged.read_bytes(),
    }


def test_crafted_checkpoints_refused_and_never_executed(finished, tmp_path):
    marker, cases = _bad_checkpoints(tmp_path, finished / ckpt.FILE)
    for name, blob in cases.items():
        out = _copy(finished, tmp_path / name.replace(" ", "_"))
        (out / ckpt.FILE).write_bytes(blob)
        line = one_error_line(_restart(out), ckpt.FILE)
        assert "checkpoint" in line, (name, line)
        assert not marker.exists(), name
    # the old pickle checkpoint is not read at all
    out = _copy(finished, tmp_path / "old_pickle")
    os.remove(out / ckpt.FILE)
    (out / "checkpoint.pkl").write_bytes(cases["pickle with a payload"])
    one_error_line(_restart(out), "checkpoint.pkl is the old pickle format")
    assert not marker.exists()


def test_checkpoint_of_another_scene_refused(finished, tmp_path):
    out = _copy(finished, tmp_path / "other")
    one_error_line(_restart(out, "rock.0.velocity=[0,-3,0]"), "another scene", "rock.0")


def test_stale_checkpoint_never_restarted_into_other_csvs(finished, tmp_path):
    """The same scene run to an earlier end in another folder, given the finished run's
    checkpoint: its CSVs are not the checkpoint's (shorter), so the restart is refused; a CSV
    changed by one byte before the checkpoint's size is refused too."""
    other = tmp_path / "short"
    r = cli("run", SPHERE, "--out", str(other), sets=[s for s in SMALL if not s.startswith("time.end")]
            + ["time.end=0.01"])
    assert r.returncode == 0, r.stderr
    shutil.copy(finished / ckpt.FILE, other / ckpt.FILE)
    before = (other / "rocks.csv").read_bytes()
    one_error_line(_restart(other), "rocks.csv", "does not hold the rows the checkpoint was taken with")
    assert (other / "rocks.csv").read_bytes() == before            # not cut back either
    out = _copy(finished, tmp_path / "tampered")
    e = bytearray((out / "energy.csv").read_bytes())
    e[len(e) // 2] = ord("7") if e[len(e) // 2] != ord("7") else ord("8")
    (out / "energy.csv").write_bytes(bytes(e))
    one_error_line(_restart(out), "energy.csv", "does not hold the rows")


# -- output folders ------------------------------------------------------------------------
def test_nonempty_folder_refused_and_overwrite_clears_it(finished, tmp_path):
    out = _copy(finished, tmp_path / "reuse")
    (out / "stale_probe.csv").write_text("old\n")
    one_error_line(cli("run", SPHERE, "--out", str(out)), "not empty", "--overwrite")
    victim = tmp_path / "victim.csv"
    victim.write_text("keep me\n")
    os.symlink(victim, out / "link.csv")
    os.symlink(tmp_path, out / "dirlink")
    r = cli("run", SPHERE, "--out", str(out), "--overwrite")
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(out))
    assert "stale_probe.csv" not in names and "link.csv" not in names and "dirlink" not in names
    assert {"rocks.csv", "energy.csv", "summary.json", ckpt.FILE} <= names
    assert victim.read_text() == "keep me\n"                      # the link was not followed
    for f in ("rocks.csv", "energy.csv"):
        assert (out / f).read_bytes() == (finished / f).read_bytes()
    # a file rockfall does not write is neither deleted nor accepted
    (out / "thesis.txt").write_text("mine\n")
    one_error_line(cli("run", SPHERE, "--out", str(out), "--overwrite"), "thesis.txt")
    assert (out / "thesis.txt").exists() and (out / "rocks.csv").exists()


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/rockfall_abs_escape", ".hidden", "a/b"])
def test_scene_name_cannot_leave_the_output_root(tmp_path, name):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    r = cli("run", SPHERE, sets=SMALL + [f"scene.name={name!r}".replace("'", '"')], cwd=work)
    one_error_line(r, "scene.name", "--out")
    assert not os.path.exists(tmp_path / "escaped") and not os.path.exists("/tmp/rockfall_abs_escape")
    assert not (work / "out").exists() or not any((work / "out").rglob("*.csv"))


def test_planted_symlinks_are_not_followed(finished, tmp_path):
    victim = tmp_path / "victim.json"
    victim.write_text("precious\n")
    out = _copy(finished, tmp_path / "planted")
    os.remove(out / "summary.json")
    os.symlink(victim, out / "summary.json")
    r = _restart(out)
    assert r.returncode == 0, r.stderr
    assert victim.read_text() == "precious\n"
    assert not os.path.islink(out / "summary.json") and '"steps"' in (out / "summary.json").read_text()
    # a link at a CSV a restart appends to: refused, the target untouched
    out = _copy(finished, tmp_path / "planted_csv")
    shutil.copy(out / "rocks.csv", victim)
    before = victim.read_bytes()
    os.remove(out / "rocks.csv")
    os.symlink(victim, out / "rocks.csv")
    one_error_line(_restart(out), "rocks.csv", "symbolic link")
    assert victim.read_bytes() == before
    # a new table never opens an existing name (also a dangling link)
    new = tmp_path / "new"
    new.mkdir()
    os.symlink(tmp_path / "nowhere.csv", new / "energy.csv")
    with pytest.raises(FileExistsError):
        RunOutputs(str(new), [])
    assert not (tmp_path / "nowhere.csv").exists()
    # an atomic write replaces a link instead of writing through it
    os.symlink(victim, new / "x.json")
    write_text(new / "x.json", "new\n")
    assert victim.read_bytes() == before and (new / "x.json").read_text() == "new\n"


# -- atomic writes and temporary files --------------------------------------------------------
def test_no_temp_files_after_a_run_with_every_output(tmp_path):
    out = tmp_path / "all"
    sets = [s for s in SMALL if not s.startswith("output.")] + ["output.progress=false"]
    r = cli("run", SPHERE, "--out", str(out), sets=sets)             # plots, XDMF, checkpoint
    assert r.returncode == 0, r.stderr
    names = set(os.listdir(out))
    assert {"structure.xdmf", "structure.h5", "energy.png", ckpt.FILE, "summary.json"} <= names
    assert not temps(out)
    assert b"\r" not in (out / "rocks.csv").read_bytes()            # LF line endings
    xdmf = (out / "structure.xdmf").read_text()
    assert ">structure.h5:/" in xdmf and ".tmp-" not in xdmf         # points at the final h5


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_no_temp_files_after_an_interrupted_run(tmp_path, sig):
    out = tmp_path / "cut"
    sets = [s for s in SMALL if not s.startswith(("time.end", "output.xdmf"))] + ["time.end=5", "output.xdmf=true"]
    setargs = [a for s in sets for a in ("--set", s)]
    p = subprocess.Popen([sys.executable, "-m", "coupling.cli", "run", SPHERE, "--out", str(out)] + setargs,
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / ckpt.FILE).exists() and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.02)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 3 and "interrupted by" in err, err
    assert not temps(out)
    assert (out / "structure.xdmf").exists() and (out / "structure.h5").exists()


def test_interrupted_atomic_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "summary.json"
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target, "w") as f:
            f.write("half")
            raise KeyboardInterrupt
    assert target.read_text() == "old\n" and not temps(tmp_path)
    # SIGTERM in the middle of a write: the process ends (143) and removes its temporary file
    code = ("import os, signal, sys; sys.path.insert(0, %r)\n"
            "from coupling.atomic_files import atomic_write\n"
            "with atomic_write(%r, 'w') as f:\n"
            "    f.write('half'); os.kill(os.getpid(), signal.SIGTERM)\n"
            "    import time; time.sleep(30)\n") % (ROOT, str(target))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 143, r.stderr
    assert target.read_text() == "old\n" and not temps(tmp_path)


def test_stale_temps_removed_on_restart(finished, tmp_path):
    """Temporary files a SIGKILL left (the only case that can) are removed by a restart."""
    out = _copy(finished, tmp_path / "stale")
    (out / ".checkpoint.npz.tmp-99999-0123abcd").write_bytes(b"x")
    (out / ".structure.tmp-99999-0123abcd.h5").write_bytes(b"x")
    r = _restart(out)
    assert r.returncode == 0, r.stderr
    assert not temps(out)
