"""Rigid walls: infinite planes (here) and rigid triangle meshes (a static TriangleSet).

A plane is a half-space boundary: point p0 and unit normal n pointing into the free side.  A
sphere with signed distance d = (c - p0).n < r is in contact with overlap r - d; the contact
point is the centre's projection on the plane.  The contact law (`contact_force`, the default
law's; dem.contact_laws.kernels binds another) with R* = r, m* = rock mass.  The
tangential history is a dense (n_spheres, n_planes, 3) array, zeroed when a contact ends.
"""
import math
from dataclasses import dataclass

import numba
import numpy as np

from .contact_laws.hertz_mindlin import force as contact_force
from .contact_material import ContactMaterial
from .rigid_body import add_force_at, point_velocity


@dataclass
class Plane:
    """Infinite rigid plane through `point` (m) with unit `normal` towards the free side."""
    point: np.ndarray
    normal: np.ndarray
    material: ContactMaterial
    name: str = "plane"

    def __post_init__(self):
        self.point = np.asarray(self.point, dtype=float).reshape(3)
        n = np.asarray(self.normal, dtype=float).reshape(3)
        ln = float(np.linalg.norm(n))
        if not (ln > 0 and math.isfinite(ln)):
            raise ValueError(f"{self.name}: normal {self.normal} must be a non-zero vector")
        self.normal = n / ln


def rigid_triangle_wall(nodes, triangles, material, name="triangle wall"):
    """A rigid (static) triangle mesh wall; returns a dem.triangle_set.TriangleSet."""
    from .triangle_set import TriangleSet
    return TriangleSet(nodes, triangles, material, moving=False, name=name)


@numba.njit(cache=True)
def plane_contacts(dt, p0, pn, sph_x, sph_r, sph_rock, pos, vel, omega, mass, par,
                   force, torque, xi, active, acc):
    """Contact forces of all spheres against all planes for one step.

    p0, pn (n_planes,3): points (m) and unit normals; par (n_rocks, n_planes, n_params): the
    law's pair parameters; xi (n_spheres, n_planes, 4) tangential springs + their energy; active (n_spheres, n_planes)
    contact flags.  acc (3,): += normal dissipation, += friction dissipation, = elastic energy
    (J).  Returns the largest approach speed (m/s) of contacts that started this step."""
    e_el = 0.0
    max_rate = 0.0
    for s in range(sph_x.shape[0]):
        ir = sph_rock[s]
        r = sph_r[s]
        for p in range(p0.shape[0]):
            nx = pn[p, 0]
            ny = pn[p, 1]
            nz = pn[p, 2]
            d = (sph_x[s, 0] - p0[p, 0]) * nx + (sph_x[s, 1] - p0[p, 1]) * ny + \
                (sph_x[s, 2] - p0[p, 2]) * nz
            if d >= r:
                if active[s, p]:
                    active[s, p] = False
                    xi[s, p, 0] = 0.0
                    xi[s, p, 1] = 0.0
                    xi[s, p, 2] = 0.0
                    xi[s, p, 3] = 0.0
                continue
            Px = sph_x[s, 0] - d * nx
            Py = sph_x[s, 1] - d * ny
            Pz = sph_x[s, 2] - d * nz
            rx = Px - pos[ir, 0]
            ry = Py - pos[ir, 1]
            rz = Pz - pos[ir, 2]
            vx, vy, vz = point_velocity(vel, omega, ir, rx, ry, rz)
            vn = vx * nx + vy * ny + vz * nz
            if not active[s, p]:
                active[s, p] = True
                if -vn > max_rate:
                    max_rate = -vn
            fn, f0, f1, f2, d_n, d_t, el = contact_force(
                r - d, -vn, vx - vn * nx, vy - vn * ny, vz - vn * nz, nx, ny, nz,
                xi[s, p], r, mass[ir], par[ir, p], dt)
            acc[0] += d_n
            acc[1] += d_t
            e_el += el
            add_force_at(force, torque, ir, rx, ry, rz, fn * nx + f0, fn * ny + f1, fn * nz + f2)
    acc[2] = e_el
    return max_rate
