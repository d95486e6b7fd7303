"""[[probe]] -> probes.csv: a free-falling rope follows u = g t^2 / 2, v = g t (central
difference integrates a constant acceleration exactly), a supported node stays at zero, and
probes select nodes by id, group and nearest point."""
import numpy as np
import pytest

from coupling.outputs import read_csv
from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation

SCENE = """
[time]
end = 0.2
dt = 1e-4
[gravity]
vector = [0.0, -9.81, 0.0]
[output]
interval = 0.01
plots = false
xdmf = false
progress = false
[mesh]
generator = "rectangle"
size = [2.0, 1.0]
divisions = [4, 2]
[[truss]]
name = "free_rope"
group = "line_u0"
E = 1.0e9
A = 1.0e-4
[[truss]]
name = "held_rope"
group = "line_u1"
E = 1.0e9
A = 1.0e-4
[[support]]
group = "edge_u1"
[[probe]]
name = "mid"
point = [1.02, 0.01, 0.0]
[[probe]]
name = "held"
group = "edge_u1"
[[probe]]
nodes = [0, 4]
"""


def _run(tmp_path, text=SCENE):
    p = tmp_path / "probe.toml"
    p.write_text(text)
    sim = Simulation(load_scene(str(p)), out=str(tmp_path / "out"))
    try:
        sim.run(progress=False)
        X = sim.X
    finally:
        sim.destroy()
    return read_csv(tmp_path / "out" / "probes.csv"), X


def test_free_fall_and_held_probes(tmp_path):
    c, X = _run(tmp_path)
    probe = np.array(c["probe"])
    node = np.array(c["node"], int)
    t = np.array(c["t"])
    U = np.array([c[k] for k in ("ux", "uy", "uz")]).T
    V = np.array([c[k] for k in ("vx", "vy", "vz")]).T
    # 'mid': the node nearest (1.02, 0.01, 0): node 2 at (1, 0, 0)
    assert set(node[probe == "mid"]) == {2} and np.allclose(X[2], [1.0, 0.0, 0.0])
    assert set(node[probe == "probe2"]) == {0, 4}
    assert set(node[probe == "held"]) == {10, 11, 12, 13, 14}
    free = (probe == "mid") | (probe == "probe2")
    g = 9.81
    assert t[free].max() >= 0.19
    assert np.abs(U[free, 1] + 0.5 * g * t[free] ** 2).max() <= 1e-9
    assert np.abs(V[free, 1] + g * t[free]).max() <= 1e-9
    assert np.abs(U[free][:, [0, 2]]).max() <= 1e-12 and np.abs(V[free][:, [0, 2]]).max() <= 1e-12
    held = probe == "held"
    assert held.sum() == 5 * len(set(t))
    assert np.abs(U[held]).max() == 0.0 and np.abs(V[held]).max() == 0.0


def test_probe_needs_exactly_one_selector(tmp_path):
    bad = SCENE.replace('name = "mid"\npoint', 'name = "mid"\nnodes = [1]\npoint')
    with pytest.raises(SceneError, match=r"\[\[probe\]\] 0: give exactly one"):
        _run(tmp_path, bad)
