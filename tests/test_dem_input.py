"""Bad input raises ValueError with a one-line message naming the item."""
import math

import numpy as np
import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial, damping_ratio
from dem.system import DemSystem

ROCK = ContactMaterial(1e7, 0.25, friction=0.4, restitution=0.6)


def write(tmp_path, text, name="x.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("text,match", [
    ("# mass_kg = 10\nx,y,z,radius\n0,0,0,0.1\n0,0,0.1,-0.1\n", r"x\.csv line 4: radius -0\.1 must be > 0"),
    ("# mass_kg = 10\nx,y,z,radius\n0,0,0\n", r"x\.csv line 3: expected 4 values"),
    ("# mass_kg = 10\nx,y,z,radius\n0,0,a,0.1\n", r"x\.csv line 3: .* not four numbers"),
    ("# mass_kg = -3\nx,y,z,radius\n0,0,0,0.1\n", r"x\.csv line 1: mass_kg -3.0 must be > 0"),
    ("x,y,r\n0,0,0,0.1\n", r"x\.csv line 1: expected header"),
    ("# mass_kg = 10\nx,y,z,radius\n", r"x\.csv: no spheres"),
    ("x,y,z,radius\n0,0,0,0.1\n", r"x\.csv: no mass_kg or density_kg_m3"),
])
def test_bad_cluster_files(tmp_path, text, match):
    with pytest.raises(ValueError, match=match) as exc:
        Cluster.from_file(write(tmp_path, text))
    assert "\n" not in str(exc.value)


def test_missing_cluster_file(tmp_path):
    with pytest.raises(ValueError, match="cluster file .*nope.csv: cannot be read"):
        Cluster.from_file(str(tmp_path / "nope.csv"))


def test_bad_spheres_and_mass():
    with pytest.raises(ValueError, match="rockA: sphere 1 radius -0.1 must be > 0"):
        Cluster.from_spheres([[0, 0, 0], [1, 0, 0]], [0.1, -0.1], mass=1.0, name="rockA")
    with pytest.raises(ValueError, match="rockA: sphere 0 radius 0.0 must be > 0"):
        Cluster.from_spheres([[0, 0, 0]], [0.0], mass=1.0, name="rockA")
    with pytest.raises(ValueError, match="rockA: mass 0 must be > 0"):
        Cluster.from_spheres([[0, 0, 0]], [0.1], mass=0, name="rockA")
    with pytest.raises(ValueError, match="rockA: density -5 must be > 0"):
        Cluster.from_spheres([[0, 0, 0]], [0.1], density=-5, name="rockA")
    with pytest.raises(ValueError, match="exactly one of density or mass"):
        Cluster.from_spheres([[0, 0, 0]], [0.1])
    with pytest.raises(ValueError, match="sphere: radius -1 must be > 0"):
        Cluster.sphere(-1, density=1000)


def test_bad_materials():
    with pytest.raises(ValueError, match="net: Young's modulus -1 must be > 0"):
        ContactMaterial(-1, 0.3, name="net")
    with pytest.raises(ValueError, match="net: Young's modulus 0 must be > 0"):
        ContactMaterial(0, 0.3, name="net")
    with pytest.raises(ValueError, match="net: Poisson ratio 0.5 must be in"):
        ContactMaterial(1e6, 0.5, name="net")
    for e in (0.0, -0.2, 1.01, math.nan):
        with pytest.raises(ValueError, match="restitution .* must be in \\(0, 1\\]"):
            ContactMaterial(1e6, 0.3, friction=0.4, restitution=e, name="rock")
        with pytest.raises(ValueError, match="restitution"):
            damping_ratio(e)
    with pytest.raises(ValueError, match="rock: friction -0.1 must be >= 0"):
        ContactMaterial(1e6, 0.3, friction=-0.1, name="rock")


def test_bad_system_input():
    s = DemSystem()
    cl = Cluster.sphere(0.1, density=1000)
    with pytest.raises(ValueError, match="rock 0: rock material needs friction and restitution"):
        s.add_rock(cl, ContactMaterial(1e7, 0.3))
    with pytest.raises(ValueError, match="net: triangle 1 has a node id outside 0..2"):
        s.add_triangle_set(np.eye(3), [[0, 1, 2], [0, 1, 3]], ROCK, name="net")
    with pytest.raises(ValueError, match="net: triangle 0 is degenerate"):
        s.add_triangle_set([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], ROCK, name="net")
    for bad in (-0.01, float("nan"), "0.1"):
        with pytest.raises(ValueError, match="net: skin .* must be a finite number >= 0"):
            s.add_triangle_set(np.eye(3), [[0, 1, 2]], ROCK, name="net", skin=bad)
    with pytest.raises(ValueError, match="slope: normal .* must be a non-zero vector"):
        s.add_plane((0, 0, 0), (0, 0, 0), ROCK, name="slope")
    with pytest.raises(ValueError, match="gravity must be three finite numbers"):
        DemSystem(gravity=(0, 1))
    s.add_rock(cl, ROCK)
    with pytest.raises(ValueError, match="time step -1 must be > 0"):
        s.step(-1)
    s.add_triangle_set(np.eye(3), [[0, 1, 2]], ROCK, name="net")
    with pytest.raises(ValueError, match=r"net: node positions must have shape \(3, 3\)"):
        s.set_triangle_nodes(np.zeros((4, 3)), np.zeros((4, 3)))
