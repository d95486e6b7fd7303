"""The paper's free-fall check (eq. 18): from 12 m with v_y = -12.08 m/s and v_z = 10.01 m/s
a rock reaches the ground after 0.76 s, 7.6 m away horizontally. Checked with the DEM's
integrator (T092 cluster, no walls) and with the plots' reference parabola."""
import math
import os

import numpy as np

from coupling.plots import free_fall
from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_free_fall_from_12_m():
    g = 9.81
    t_exact = (-12.08 + math.sqrt(12.08 ** 2 + 2 * g * 12.0)) / g
    assert round(t_exact, 2) == 0.76 and round(10.01 * t_exact, 1) == 7.6     # the paper's numbers
    cl = Cluster.from_file(os.path.join(ROOT, "meshes", "clusters", "t092.csv"), mass=626.0)
    d = DemSystem(gravity=(0.0, -g, 0.0))
    d.add_rock(cl, ContactMaterial(1e6, 0.25, 0.4, 0.6), position=(0.0, 12.0, 0.0),
               velocity=(0.0, -12.08, 10.01), angular_velocity=(22.0, 0.0, 0.0))
    dt = 5e-5
    y_old, t = 12.0, 0.0
    while True:
        d.step(dt)
        t += dt
        y = d.pos[0, 1]
        if y <= 0.0:
            t_cross = t - dt * y / (y - y_old)          # linear interpolation of the crossing
            break
        y_old = y
    z_cross = 10.01 * t_cross
    assert abs(t_cross - t_exact) <= 1e-9
    assert abs(d.pos[0, 2] - 10.01 * t) <= 1e-9 * 10
    assert abs(z_cross - 10.01 * t_exact) <= 1e-8
    p = free_fall([0.0, 12.0, 0.0], [0.0, -12.08, 10.01], [0.0, -g, 0.0], [t_exact])
    assert abs(p[0, 1]) <= 1e-12 and abs(p[0, 2] - 7.6) <= 0.01
