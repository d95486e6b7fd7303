"""rocks.pvd + rocks/*.vtu (coupling/rock_vtk.py) read back with the standard library's XML
parser: one frame per structure.xdmf frame at the same times; in each, the rock's spheres with
the cluster file's radii and geometry about the centre of mass of rocks.csv, and its velocity."""
import os
import re
import xml.etree.ElementTree as ET

import numpy as np

from coupling.outputs import read_csv
from coupling.scene import load_scene
from coupling.simulation import Simulation
from dem.cluster import Cluster
from dem.cluster_io import read_cluster_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "cluster_on_net.toml")
CLUSTER = os.path.join(ROOT, "meshes", "clusters", "t089.csv")


def _arrays(piece):
    out = {}
    for da in piece.iter("DataArray"):
        vals = np.array(da.text.split(), float)
        k = int(da.get("NumberOfComponents", "1"))
        out[da.get("Name")] = vals.reshape(-1, k) if k > 1 else vals
    return out


def test_rock_frames_match_rocks_csv_and_the_cluster(tmp_path):
    out = tmp_path / "run"
    sim = Simulation(load_scene(SCENE, ["time.end=0.06", "output.xdmf_interval=0.01", "output.plots=false",
                                        "output.progress=false", "mesh.divisions=[8,8]"]), out=str(out))
    try:
        sim.run(progress=False)
    finally:
        sim.destroy()
    xdmf_times = sorted({float(v) for v in re.findall(r'<Time Value="([^"]+)"', open(out / "structure.xdmf").read())})
    sets = ET.parse(out / "rocks.pvd").getroot().find("Collection").findall("DataSet")
    times = [float(d.get("timestep")) for d in sets]
    assert len(times) == len(xdmf_times) >= 6
    assert np.abs(np.subtract(times, xdmf_times)).max() <= 1e-9
    rocks = read_csv(out / "rocks.csv")
    centres, radii, _ = read_cluster_file(CLUSTER)
    com = Cluster.from_file(CLUSTER, mass=278.0).com
    d_file = np.linalg.norm(centres - com, axis=1)
    pair_file = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    moved = 0.0
    for t, d in zip(times, sets):
        piece = ET.parse(out / d.get("file")).getroot().find("UnstructuredGrid").find("Piece")
        a = _arrays(piece)
        n = int(piece.get("NumberOfPoints"))
        assert n == len(radii) == int(piece.get("NumberOfCells")) == 96
        assert np.array_equal(a["types"], np.ones(n)) and np.array_equal(a["connectivity"], np.arange(n))
        assert np.abs(a["radius"] - radii).max() <= 1e-12
        assert np.array_equal(a["rock"], np.zeros(n))
        row = int(np.argmin(np.abs(np.array(rocks["t"]) - t)))
        assert abs(rocks["t"][row] - t) <= 1e-9
        pos = np.array([rocks[k][row] for k in ("x", "y", "z")])
        vel = np.array([rocks[k][row] for k in ("vx", "vy", "vz")])
        w = np.array([rocks[k][row] for k in ("wx", "wy", "wz")])
        x = a["Points"]
        assert np.abs(np.linalg.norm(x - pos, axis=1) - d_file).max() <= 1e-8
        assert np.abs(np.linalg.norm(x[:, None] - x[None], axis=2) - pair_file).max() <= 1e-8
        assert np.abs(a["velocity"] - vel).max() <= 1e-8 * max(1.0, np.abs(vel).max())
        assert np.abs(a["angular_velocity"] - w).max() <= 1e-8
        sv = vel + np.cross(w, x - pos)
        assert np.abs(a["sphere_velocity"] - sv).max() <= 1e-7
        moved = max(moved, float(np.linalg.norm(pos - [rocks[k][0] for k in ("x", "y", "z")])))
    assert moved > 0.03                                 # the frames follow a moving rock
