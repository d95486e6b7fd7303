"""DEM-only demo: the T089 block (meshes/clusters/t089.csv, 278 kg) bouncing down a rigid, bumpy
35-degree slope made of triangles onto a flat run-out (an infinite plane).

The slope descends along +z (the paper's horizontal axis towards the net), y is vertical.  The
rock starts 1 m above the slope top with the paper's T089 spin (10 rad/s) and DEM parameter
set C (mu = 0.4, e = 0.3, E_DE = 2e6 Pa).  Printed every 0.25 s: centre of mass (m), velocity
(m/s), angular velocity (rad/s, world), number of contacts; at the end the energy balance
(kinetic + potential + contact elastic + dissipated, which should stay constant).

Run: .venv/bin/python demos/dem_slope.py   (about half a minute, most of it JIT on first run)
"""
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

from dem.cluster import Cluster                    # noqa: E402
from dem.hertz_mindlin import ContactMaterial      # noqa: E402
from dem.system import DemSystem                   # noqa: E402

SLOPE_DEG = 35.0
LENGTH = 12.0          # horizontal length of the slope (m)
WIDTH = 4.0            # across the slope, x in [-2, 2] (m)
H = 0.25               # triangle size (m)
BUMP = 0.04            # amplitude of the random bumps (m)


def slope_mesh(seed=3):
    """Triangles of y = -tan(th) z + bumps over z in [0, LENGTH], x in [-W/2, W/2]."""
    nz, nx = int(LENGTH / H), int(WIDTH / H)
    z = np.linspace(0.0, LENGTH, nz + 1)
    x = np.linspace(-WIDTH / 2, WIDTH / 2, nx + 1)
    Z, X = np.meshgrid(z, x, indexing="ij")
    rng = np.random.default_rng(seed)
    Y = -math.tan(math.radians(SLOPE_DEG)) * Z + BUMP * rng.uniform(-1, 1, Z.shape)
    nodes = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    m = nx + 1
    tris = []
    for i in range(nz):
        for j in range(nx):
            a, b, c, d = i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1
            tris += [[a, b, c], [a, c, d]]
    return nodes, np.array(tris)


def main():
    rock = Cluster.from_file(os.path.join(HERE, "..", "meshes", "clusters", "t089.csv"))
    mat = ContactMaterial(2e6, 0.25, friction=0.4, restitution=0.3, name="T089 (set C)")
    ground = ContactMaterial(2e6, 0.25, name="ground")
    s = DemSystem(gravity=(0.0, -9.81, 0.0))
    s.add_rock(rock, mat, position=(0.0, 1.0, 0.5), velocity=(0.0, 0.0, 2.0),
               angular_velocity=(10.0, 0.0, 0.0), name="T089")
    nodes, tris = slope_mesh()
    s.add_triangle_wall(nodes, tris, ground, name="slope")
    y_end = -math.tan(math.radians(SLOPE_DEG)) * LENGTH
    s.add_plane((0.0, y_end, 0.0), (0.0, 1.0, 0.0), ground, name="run-out")
    dt, why = s.recommended_time_step(impact_speed=15.0)
    dt = min(dt, 5e-5)                 # the paper's step, if the contact allows it
    print(f"rock: {rock.n_spheres} spheres, {rock.mass:.0f} kg, principal inertia "
          f"{np.round(rock.inertia, 2)} kg m^2")
    print(f"slope: {len(tris)} triangles; dt = {dt:.2e} s (contact duration at 15 m/s "
          f"{why['contact_duration'] * 1e3:.1f} ms, {why['limited_by']} limit "
          f"{why['dt']:.2e} s)")
    e0 = s.energy_balance()["total"]
    print("   t(s)    x(m)    y(m)    z(m)   vy(m/s)  vz(m/s)  wx(rad/s) contacts")
    t_end, every = 4.0, 0.25
    n_out = int(round(every / dt))
    for k in range(int(round(t_end / dt))):
        s.step(dt)
        if (k + 1) % n_out == 0:
            x, v, w = s.pos[0], s.vel[0], s.omega[0]
            nc = s.triangle_sets[0].n_contacts + int(s.plane_active.sum())
            print(f"{s.time:7.2f} {x[0]:7.2f} {x[1]:7.2f} {x[2]:7.2f} {v[1]:8.2f} {v[2]:8.2f} "
                  f"{w[0]:9.2f} {nc:5d}")
    b = s.energy_balance()
    print(f"energy (J): kinetic {b['kinetic']:.0f}, potential {b['potential']:.0f}, elastic "
          f"{b['elastic']:.1f}, dissipated {b['dissipated']:.0f} (dashpot "
          f"{s.dissipated_normal:.0f}, friction {s.dissipated_friction:.0f}); balance error "
          f"{b['total'] - e0:.1f} J of {abs(e0):.0f}")


if __name__ == "__main__":
    main()
