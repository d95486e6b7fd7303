"""Scene files: every problem is one line naming the file, the key and the problem; exit 2."""
import os
import subprocess
import sys

import pytest

from coupling.scene import SceneError, load_scene, schema_markdown

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NET = """
[time]
end = 0.01
[mesh]
generator = "rectangle"
size = [1.0, 1.0]
divisions = [4, 4]
[[membrane]]
group = "net"
[[support]]
group = "boundary"
"""


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def rockfall(*args, cwd=None):
    exe = os.path.join(os.path.dirname(sys.executable), "rockfall")
    cmd = [exe] if os.path.exists(exe) else [sys.executable, "-m", "coupling.cli"]
    return subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=cwd or ROOT, timeout=300)


@pytest.mark.parametrize("extra,match", [
    ("[time]\nend = 0.01\nfoo = 1\n", r"\[time\]\.foo: unknown key"),
    ("[time]\nend = \"soon\"\n", r"\[time\]\.end: must be a number"),
    ("[time]\nend = -1.0\n", r"\[time\]\.end: must be > 0"),
    ("[time]\nend = 1.0\n[gravity]\nvector = [0, 1]\n", r"\[gravity\]\.vector: must be a list of 3 numbers"),
    ("[time]\nend = 1.0\n[[rock]]\nradius = 0.1\nposition = [0,0,0]\n", r"\[\[rock\]\] 0: give exactly one of 'mass' and 'density'"),
    ("[time]\nend = 1.0\n[[rock]]\nradius = -0.1\nmass = 1.0\nposition = [0,0,0]\n", r"\[\[rock\]\] 0\.radius: must be > 0"),
    ("[time]\nend = 1.0\n[[rock]]\nradius = 0.1\nmass = 1.0\nposition = [0,0,0]\nrestitution = 1.5\n", r"restitution: must be in \(0, 1\]"),
    ("[tme]\nend = 1.0\n", r"\[tme\]: unknown section"),
    ("[time]\nend = 1.0\n", "declares nothing to simulate"),
])
def test_bad_scene_values(tmp_path, extra, match):
    with pytest.raises(SceneError, match=match):
        load_scene(write(tmp_path, extra))


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(write(tmp_path, "[time\nend = 1"))
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(str(tmp_path / "nope.toml"))


def test_overrides(tmp_path):
    sc = load_scene(write(tmp_path, NET), ["time.end=0.5", "membrane.0.thickness=0.01"])
    assert sc["time"]["end"] == 0.5 and sc["membrane"][0]["thickness"] == 0.01
    with pytest.raises(SceneError, match="unknown key"):
        load_scene(write(tmp_path, NET), ["time.ende=0.5"])


@pytest.mark.parametrize("extra,match", [
    ("[[point_load]]\nnodes = [999]\nforce = [0, 0, 1]\n", r"\[\[point_load\]\] 0\.nodes: node 999 does not exist"),
    ("[[truss]]\ngroup = \"cables\"\nE = 1e11\nA = 1e-4\n", r"group 'cables' is not in the mesh"),
    ("[[truss]]\ngroup = \"boundary\"\nE = 1e11\nA = 1e-4\n", r"group 'boundary' holds nodes, expected lines"),
])
def test_bad_references_one_line_via_cli(tmp_path, extra, match):
    import re
    r = rockfall("check", write(tmp_path, NET + extra))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rockfall: error: ") and re.search(match, lines[0]), r.stderr
    assert "Traceback" not in r.stderr


def test_missing_mesh_file_and_dt_above_stable(tmp_path):
    r = rockfall("check", write(tmp_path, NET.replace('generator = "rectangle"', 'generator = "file"\nfile = "nope.msh"')))
    assert r.returncode == 2 and "[mesh].file: file not found: nope.msh" in r.stderr
    r = rockfall("check", write(tmp_path, NET.replace("end = 0.01", "end = 0.01\ndt = 0.01")))
    assert r.returncode == 2 and "time.dt: 0.01 s is above the stable step" in r.stderr
    r = rockfall("check", write(tmp_path, NET.replace("end = 0.01", "end = 0.01\ndt = 0.01\nforce_dt = true")))
    assert r.returncode == 0, r.stderr


def test_docs_are_generated_from_the_schema():
    with open(os.path.join(ROOT, "docs", "scene.md")) as f:
        assert f.read() == schema_markdown(), "docs/scene.md is stale: run .venv/bin/python -m coupling.scene_docs"


def test_every_numeric_key_states_its_accepted_range():
    """Each number, vector and integer key carries a range check, and docs/scene.md shows it."""
    from coupling.scene import ARRAYS, TABLES, Range
    md = schema_markdown()
    for group in (TABLES, ARRAYS):
        for sec, schema in group.items():
            for k, spec in schema.items():
                if spec.kind in ("float", "int", "vec3", "vec2", "ints2", "ints", "float_or_str", "params"):
                    assert isinstance(spec.check, Range), (sec, k)
                    assert spec.check.text in md, (sec, k)


@pytest.mark.parametrize("extra,match", [
    # every vector element must be finite (a NaN used to pass as a blow-up at step 0)
    ("[time]\nend = 1.0\n[[rock]]\nradius = 0.1\nmass = 1.0\nposition = [0, nan, 0]\n", r"\[\[rock\]\] 0\.position: must be finite"),
    # an integer too large for a float in a float key (used to raise OverflowError)
    ("[time]\nend = 1" + "0" * 400 + "\n", r"\[time\]\.end: must be finite"),
    # node ids beyond int64 (used to raise OverflowError in numpy)
    ("[time]\nend = 1.0\n[[support]]\nnodes = [99999999999999999999999]\n[[rock]]\nradius = 0.1\nmass = 1.0\nposition = [0, 1, 0]\n",
     r"\[\[support\]\] 0\.nodes: an integer of 23 digits is out of range"),
    # an array-of-tables key given a scalar (used to raise TypeError)
    ("rock = 5\n[time]\nend = 1.0\n", r"\[\[rock\]\]: must be an array of tables \(got 5\)"),
    # the range bounds: just inside passes, just outside is refused (below)
    ("[time]\nend = 1.0\n[[rock]]\nradius = 1.0e4\nmass = 1.0\nposition = [0, 1e6, 0]\n", None),
    ("[time]\nend = 1.0\n[[rock]]\nradius = 1.01e4\nmass = 1.0\nposition = [0, 0, 0]\n", r"\[\[rock\]\] 0\.radius: must be in \[0\.0001, 10000\] \(got 10100\)"),
    ("[time]\nend = 1.0\n[[rock]]\nradius = 1.0\nmass = 1.0\nposition = [0, 1.01e6, 0]\n", r"\[\[rock\]\] 0\.position: every element's magnitude must be <= 1e\+06"),
])
def test_values_checked_where_read(tmp_path, extra, match):
    if match is None:
        load_scene(write(tmp_path, extra))
        return
    with pytest.raises(SceneError, match=match):
        load_scene(write(tmp_path, extra))


def test_set_on_a_value_and_deep_nesting(tmp_path):
    with pytest.raises(SceneError, match=r"--set: time\.end\.x: time\.end is a value \(0\.01\), not a table"):
        load_scene(write(tmp_path, NET), ["time.end.x=1"])
    with pytest.raises(SceneError, match=r"not valid TOML for a scene: arrays or tables nested too deeply"):
        load_scene(write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n" + NET))
    with pytest.raises(SceneError, match=r"line 4: not valid UTF-8 \(byte 0xff\)"):
        p = tmp_path / "u.toml"
        p.write_bytes(b"[time]\nend = 1.0\n[scene]\nname = \"\xff\"\n")
        load_scene(str(p))
