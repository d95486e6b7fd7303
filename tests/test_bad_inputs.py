"""The malformed-input corpus: every scene under tests/bad_inputs/ carries one fault (its first
lines say which and the text the error must contain). On both `rockfall check` and
`rockfall run` each must give exit 2 and exactly one stderr line `rockfall: error: FILE: ...`
that names the file and the key, with no traceback; the same for the --set cases below.

The CLI runs in-process (`coupling.cli.main(argv)`, stderr captured at the file-descriptor
level so that nothing printed by a library escapes); a handful of cases run as subprocesses
with a timeout, for the exit status of the real console script, the --debug traceback and
the internal-error code.
"""
import glob
import os
import re
import subprocess
import sys

import pytest

from coupling import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "tests", "bad_inputs")
FILES = sorted(glob.glob(os.path.join(CORPUS, "*.toml")))
DEMO_NET = os.path.join(ROOT, "demos", "sphere_on_net.toml")
DEMO_DEM = os.path.join(ROOT, "demos", "rock_on_slope.toml")
SMALL = ["--set", "time.end=0.002", "--set", "output.plots=false", "--set", "output.xdmf=false"]


def expected(path):
    """The text the error line must contain (the corpus file's `# expect:` line)."""
    with open(path, "rb") as f:
        for line in f.read().decode("utf-8", "replace").splitlines()[:3]:
            if line.startswith("# expect: "):
                return line[len("# expect: "):]
    raise AssertionError(f"{path}: no '# expect:' line")


def run_cli(capfd, argv):
    capfd.readouterr()
    code = cli.main(argv)
    out, err = capfd.readouterr()
    return code, out, err


def assert_one_line_error(code, err, fname, needle, code_expected=2):
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == code_expected, (code, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    line = lines[0]
    assert line.startswith(f"rockfall: error: {fname}: "), line
    assert needle in line, (needle, line)


def test_corpus_size_and_spread():
    """At least 60 faults, covering every section of the schema."""
    from coupling.scene import ARRAYS, TABLES
    assert len(FILES) >= 60
    text = "".join(expected(f) for f in FILES)
    for sec in list(TABLES) + list(ARRAYS):
        if sec == "scene" or sec in TABLES:
            assert f"[{sec}]" in text or f"{sec}." in text, sec
        else:
            assert f"[[{sec}]]" in text, sec


@pytest.mark.parametrize("path", FILES, ids=[os.path.basename(f)[:-5] for f in FILES])
def test_bad_scene_check_and_run(path, capfd, tmp_path):
    needle = expected(path)
    code, _, err = run_cli(capfd, ["check", path])
    assert_one_line_error(code, err, path, needle)
    code, out, err = run_cli(capfd, ["run", path, "--out", str(tmp_path / "out")])
    assert_one_line_error(code, err, path, needle)


SET_CASES = [
    (DEMO_DEM, ["rock=5"], "[[rock]]: must be an array of tables"),
    (DEMO_NET, ["time.end.x=1"], "--set: time.end.x: time.end is a value (0.6), not a table"),
    (DEMO_NET, ["rock.0.radius.x=1"], "--set: rock.0.radius.x: rock.0.radius is a value (0.3), not a table"),
    (DEMO_NET, ["time.end=" + "[" * 3000 + "]" * 3000], "--set: time.end: the value is nested too deeply"),
    (DEMO_NET, ["time.end"], "--set: 'time.end': expected KEY=VALUE"),
    (DEMO_NET, ["rock.3.radius=1"], "--set: rock.3.radius: '3' is not an index of the 1 entries"),
    (DEMO_NET, ["point_load.0.force=[0,0,1]"], "--set: point_load.0.force: the scene has no [[point_load]]"),
    (DEMO_NET, ["rock.0.radius=nan"], "[[rock]] 0.radius: must be finite"),
    (DEMO_NET, ["gravity.vector=[0,nan,0]"], "[gravity].vector: must be finite"),
    (DEMO_NET, ["membrane.0.thickness=1e300"], "[[membrane]] 0.thickness: must be in"),
    (DEMO_NET, ["mesh.divisions=[99999999999999999999999,4]"], "[mesh].divisions: an integer of 23 digits is out of range"),
    (DEMO_NET, ["time.dt=1e-300", "time.force_dt=true"], "[time].dt: must be in"),
    (DEMO_NET, ["time.dt=1e-9", "time.force_dt=true"], "time.dt: time.end = 0.6 s at dt = 1e-09 s needs 6e+08 steps"),
    (DEMO_NET, ["rock.0.position=[0.1,0.05,0.05]"], "[[rock]] 0.position: the rock starts 0.25 m inside 'net'"),
    (DEMO_NET, ["time.end=\"soon\""], "[time].end: must be a number"),
    (DEMO_NET, ["output.interval=-1"], "[output].interval: must be > 0"),
    (DEMO_NET, ["nosuch.key=1"], "[nosuch]: unknown section"),
    (DEMO_NET, ["rock.0.velocity=[0,-1e300,0]"], "[[rock]] 0.velocity: every element's magnitude must be"),
    (DEMO_DEM, ["wall.1.normal=[0,0,0]"], "[[wall]] 1.normal: its length must be"),
    (DEMO_NET, ["mesh.divisions=[4000,4000]"], "[mesh].divisions: 4000 x 4000 squares make"),
    (DEMO_NET, ["structure.sub_steps=3"], "structure.sub_steps: 3 does not apply: the scene has no component"),
    (DEMO_NET, ["structure.sub_steps=\"yes\""], "[structure].sub_steps: must be a number or \"auto\" or \"off\""),
]


@pytest.mark.parametrize("scene,sets,needle", SET_CASES, ids=[" ".join(s)[:40] for _, s, _ in SET_CASES])
def test_bad_set_check_and_run(scene, sets, needle, capfd, tmp_path):
    argv = [a for s in sets for a in ("--set", s)]
    code, _, err = run_cli(capfd, ["check", scene] + argv)
    assert_one_line_error(code, err, scene, needle)
    code, _, err = run_cli(capfd, ["run", scene, "--out", str(tmp_path / "out")] + argv)
    assert_one_line_error(code, err, scene, needle)


def test_unreadable_and_missing_scene_files(capfd, tmp_path):
    """errno problems name the file: a missing file, a directory, an unreadable file."""
    missing = str(tmp_path / "nope.toml")
    code, _, err = run_cli(capfd, ["check", missing])
    assert_one_line_error(code, err, missing, "scene file not found")
    code, _, err = run_cli(capfd, ["check", str(tmp_path)])
    assert_one_line_error(code, err, str(tmp_path), "cannot read the scene file: Is a directory")
    if os.geteuid() != 0:       # root reads any file
        p = tmp_path / "locked.toml"
        p.write_text("[time]\nend = 1.0\n")
        p.chmod(0)
        code, _, err = run_cli(capfd, ["check", str(p)])
        assert_one_line_error(code, err, str(p), "cannot read the scene file: Permission denied")


def rockfall(*args, env=None, timeout=120):
    exe = os.path.join(os.path.dirname(sys.executable), "rockfall")
    cmd = [exe] if os.path.exists(exe) else [sys.executable, "-m", "coupling.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=ROOT, timeout=timeout, env=env)


@pytest.mark.parametrize("name", ["deep_nesting", "time_dt_too_many_steps", "point_load_nan", "rock_deep_in_net"])
def test_console_script_exit_2_no_traceback(name, tmp_path):
    """The installed console script (a separate process, with a timeout: no hang)."""
    path = os.path.join(CORPUS, name + ".toml")
    for argv in (["check", path], ["run", path, "--out", str(tmp_path / "o")]):
        r = rockfall(*argv)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"rockfall: error: {path}: "), r.stderr
        assert expected(path) in lines[0]


def test_debug_shows_the_traceback():
    path = os.path.join(CORPUS, "rock_radius_huge.toml")
    r = rockfall("check", path, "--debug")
    assert r.returncode != 0 and "Traceback" in r.stderr and "SceneError" in r.stderr


def test_internal_error_exit_4_with_hint(capfd, monkeypatch):
    """An exception that is no input problem (a bug) is exit 4 with a hint to report it, one
    line; --debug re-raises it."""
    def broken(args):
        raise TypeError("unsupported operand")
    monkeypatch.setattr(cli, "cmd_check", broken)
    code, _, err = run_cli(capfd, ["check", DEMO_NET])
    lines = err.strip().splitlines()
    assert code == 4 and len(lines) == 1, err
    assert lines[0].startswith("rockfall: error: internal error: TypeError: unsupported operand; please report it")
    assert "--debug" in lines[0]
    with pytest.raises(TypeError):
        cli.main(["check", DEMO_NET, "--debug"])


def test_run_stopped_is_exit_3(capfd, tmp_path):
    """A run stopped by its speed check is exit 3 with one line (not an input error): the
    rock starts at 2 m/s, below checks.max_speed = 2.05 m/s, and free fall passes it
    within 0.1 s (sqrt(2^2 + (9.81 x 0.1)^2) = 2.23 m/s)."""
    code, _, err = run_cli(capfd, ["run", DEMO_DEM, "--out", str(tmp_path / "o")] + SMALL +
                           ["--set", "time.end=0.1", "--set", "checks.max_speed=2.05"])
    lines = [x for x in err.splitlines() if x.startswith("rockfall: error:")]
    assert code == 3 and len(lines) == 1 and "run stopped: blow-up at step" in lines[0], err
    assert "Traceback" not in err


def test_argument_errors_are_one_line(capfd):
    with pytest.raises(SystemExit) as e:
        cli.main(["check", DEMO_NET, "--bogus"])
    err = capfd.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and err.startswith("rockfall: error: "), err


def test_threads_pinned_unless_set():
    """The CLI pins BLAS/OpenMP pools to one thread before numpy loads, but keeps a user's
    choice."""
    code = ("import os, sys; import coupling.cli, numpy; "
            "print(os.environ['OMP_NUM_THREADS'], os.environ['OPENBLAS_NUM_THREADS'], os.environ['MKL_NUM_THREADS'])")
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert r.stdout.split() == ["1", "1", "1"], r.stderr
    env["OPENBLAS_NUM_THREADS"] = "2"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert r.stdout.split() == ["1", "2", "1"], r.stderr


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(ROOT, "demos", "*.toml"))),
                         ids=lambda p: os.path.basename(p))
def test_demo_scenes_pass_check(path, capfd):
    """Every demo passes check; one whose user law is code (law_file) is checked without
    running it, so its stable steps and dt are said to be not computed."""
    code, out, err = run_cli(capfd, ["check", path])
    assert code == 0, err
    from coupling.scene import load_scene
    if any(m["law_file"] for m in load_scene(path)["membrane"]):
        assert "not run by check: [[membrane]] 0.law_file" in out, out
        assert "stable steps and dt: not computed" in out, out
    else:
        assert re.search(r"dt: \S+ s \((auto|given)\), steps: \d+", out), out
