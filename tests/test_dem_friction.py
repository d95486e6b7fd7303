"""Coulomb friction: a cluster sliding down an incline decelerates at g (sin th - mu cos th)."""
import math

import numpy as np
import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.quaternion import quat_from_axis_angle
from dem.system import DemSystem

TH = math.radians(20.0)
MU = 0.5
N = np.array([-math.sin(TH), math.cos(TH), 0.0])      # incline normal, surface rises along +x
DOWN = -np.array([math.cos(TH), math.sin(TH), 0.0])   # down-slope direction


def incline_mesh(L=6.0, n=40):
    """Inclined triangle mesh through the origin (n x n squares, alternating diagonals)."""
    u = np.linspace(-L / 2, L / 2, n + 1)
    U, W = np.meshgrid(u, u, indexing="ij")
    t = np.array([math.cos(TH), math.sin(TH), 0.0])
    nodes = U.ravel()[:, None] * t + W.ravel()[:, None] * np.array([0, 0, 1.0])
    m = n + 1
    tris = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1
            tris += [[a, b, c], [a, c, d]] if (i + j) % 2 == 0 else [[a, b, d], [b, c, d]]
    return nodes, np.array(tris)


@pytest.mark.parametrize("wall", ["plane", "triangles"])
def test_sliding_deceleration(wall):
    rock = ContactMaterial(1e8, 0.25, friction=MU, restitution=0.3)
    surface = ContactMaterial(math.inf, 0.25)
    r = 0.1
    cl = Cluster.from_spheres([[-0.1, 0, -0.1], [0.1, 0, -0.1], [-0.1, 0, 0.1], [0.1, 0, 0.1],
                               [0, 0.08, 0]], [r] * 5, density=2500.0, resolution=80)
    s = DemSystem()
    # base layer (input y = 0) parallel to the incline, resting on it, sliding down at 2 m/s
    pos = N * (r + cl.com[1]) + 0.5 * DOWN
    s.add_rock(cl, rock, position=pos, orientation=quat_from_axis_angle((0, 0, 1), TH),
               velocity=2.0 * DOWN)
    if wall == "plane":
        s.add_plane((0, 0, 0), N, surface)
    else:
        s.add_triangle_wall(*incline_mesh(), surface)
    dt = 2e-5
    t, v = [], []
    for k in range(int(1.0 / dt)):
        s.step(dt)
        if k % 250 == 0:
            t.append(s.time)
            v.append(s.vel[0] @ DOWN)
    t, v = np.array(t), np.array(v)
    sel = t > 0.2
    a = np.polyfit(t[sel], v[sel], 1)[0]
    expected = 9.81 * (math.sin(TH) - MU * math.cos(TH))
    assert expected < 0 and v[-1] > 0.3       # still sliding at the end
    assert a == pytest.approx(expected, rel=0.01)
    assert np.abs(s.angular_velocities[0]).max() < 1e-3   # slides, does not tumble
