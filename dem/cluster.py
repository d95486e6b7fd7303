"""Rigid clusters of spheres and their mass properties.

A cluster is a union of possibly overlapping spheres.  Its volume, centre of mass and inertia
tensor are integrated over the UNION (each point of space counted once): midpoint rule over a
uniform grid of columns in x and y, and along each column the exact union of the spheres'
chords, integrated analytically in z.  Summing the spheres' own inertias would count overlaps
twice.  Each column cell also carries its own second moment h^2/12 in x and y.  Accuracy (n =
`resolution` columns across the larger x/y extent): second order, relative error of volume and
inertia below 8/n^2 (typically 2-6/n^2, depending on how the grid meets the surface) for a
sphere and for the two-sphere lens union (tests), i.e. ~3e-4 at the default n = 160.

The cluster is then expressed in its principal frame: positions relative to the centre of mass,
rotated so that the inertia tensor is diag(I1 <= I2 <= I3).  ``rotation`` maps principal-frame
vectors back to the input frame (x_input = com + rotation @ x_principal), so a rock placed with
orientation quat_from_matrix(rotation) at position com reproduces the input geometry.
"""
import math
from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(cache=True)
def _column_moments(centres, radii, lo, h, nx, ny):
    """Moments of the union of spheres: midpoint rule over an nx x ny grid of columns in x, y
    (cell size h, origin lo), exact integration along z of the union of the spheres' chords.

    Returns (volume, first moments (3,), second moments J_ab = int x_a x_b dV (3,3)), all
    relative to lo (m^3, m^4, m^5)."""
    ns = centres.shape[0]
    z0 = np.empty(ns)
    z1 = np.empty(ns)
    vol = 0.0
    s1 = np.zeros(3)
    J = np.zeros((3, 3))
    a = h * h
    for i in range(nx):
        x = (i + 0.5) * h
        for j in range(ny):
            y = (j + 0.5) * h
            m = 0
            for s in range(ns):
                dx = lo[0] + x - centres[s, 0]
                dy = lo[1] + y - centres[s, 1]
                q = radii[s] * radii[s] - dx * dx - dy * dy
                if q > 0.0:
                    w = math.sqrt(q)
                    z0[m] = centres[s, 2] - lo[2] - w
                    z1[m] = centres[s, 2] - lo[2] + w
                    m += 1
            if m == 0:
                continue
            # union of the chords: sort by start (insertion sort, few chords), then merge
            for p in range(1, m):
                u = z0[p]
                v = z1[p]
                k = p - 1
                while k >= 0 and z0[k] > u:
                    z0[k + 1] = z0[k]
                    z1[k + 1] = z1[k]
                    k -= 1
                z0[k + 1] = u
                z1[k + 1] = v
            L = 0.0
            Z1 = 0.0
            Z2 = 0.0
            cs = z0[0]
            ce = z1[0]
            for p in range(1, m + 1):
                if p < m and z0[p] <= ce:
                    if z1[p] > ce:
                        ce = z1[p]
                    continue
                L += ce - cs
                Z1 += 0.5 * (ce * ce - cs * cs)
                Z2 += (ce * ce * ce - cs * cs * cs) / 3.0
                if p < m:
                    cs = z0[p]
                    ce = z1[p]
            vol += a * L
            s1[0] += a * x * L
            s1[1] += a * y * L
            s1[2] += a * Z1
            # a column cell of width h also has its own second moment h^2/12 in x and y
            J[0, 0] += a * (x * x + h * h / 12.0) * L
            J[1, 1] += a * (y * y + h * h / 12.0) * L
            J[2, 2] += a * Z2
            J[0, 1] += a * x * y * L
            J[0, 2] += a * x * Z1
            J[1, 2] += a * y * Z1
    J[1, 0] = J[0, 1]
    J[2, 0] = J[0, 2]
    J[2, 1] = J[1, 2]
    return vol, s1, J


def union_volume_properties(centres, radii, resolution=160):
    """Volume (m^3), centroid (3,) (m) and inertia tensor per unit density (3,3) (m^5, about
    the centroid, input axes) of the union of spheres, by column integration with `resolution`
    columns across the larger x/y bounding-box extent."""
    centres = np.ascontiguousarray(centres, dtype=float).reshape(-1, 3)
    radii = np.ascontiguousarray(radii, dtype=float).reshape(-1)
    if int(resolution) < 4:
        raise ValueError(f"integration resolution {resolution} must be >= 4")
    lo = (centres - radii[:, None]).min(axis=0)
    hi = (centres + radii[:, None]).max(axis=0)
    h = float((hi - lo)[:2].max()) / int(resolution)
    n = np.maximum(np.ceil((hi - lo)[:2] / h).astype(np.int64), 1)
    # centre the column grid on the box so the discretisation is symmetric
    lo = lo.copy()
    lo[:2] = 0.5 * (lo[:2] + hi[:2]) - 0.5 * n * h
    vol, s1, J0 = _column_moments(centres, radii, lo, h, int(n[0]), int(n[1]))
    c_rel = s1 / vol
    J = J0 - vol * np.outer(c_rel, c_rel)       # second moments about the centroid
    inertia = np.trace(J) * np.eye(3) - J
    return vol, lo + c_rel, inertia


@dataclass
class Cluster:
    """A rigid rock made of spheres, in its principal frame.

    Attributes (SI):
      positions (n,3) m: sphere centres relative to the centre of mass, principal axes;
      radii (n,) m; mass kg; inertia (3,) kg m^2: principal moments I1 <= I2 <= I3;
      volume m^3 (of the union of spheres); density kg/m^3 (= mass / volume);
      com (3,) m and rotation (3,3): input-frame centre of mass and principal axes
      (x_input = com + rotation @ x_principal); name: for messages.
    """
    positions: np.ndarray
    radii: np.ndarray
    mass: float
    inertia: np.ndarray
    volume: float
    density: float
    com: np.ndarray
    rotation: np.ndarray
    name: str = "cluster"

    @classmethod
    def from_spheres(cls, centres, radii, *, density=None, mass=None, resolution=160,
                     name="cluster"):
        """Build a cluster from sphere centres (n,3) and radii (n,) in m and either a density
        (kg/m^3) or a measured mass (kg; the density then follows from the union volume).
        Raises ValueError on bad input."""
        c = np.asarray(centres, dtype=float)
        r = np.asarray(radii, dtype=float).reshape(-1)
        if c.ndim == 1 and c.size == 3:
            c = c.reshape(1, 3)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"{name}: sphere centres must have shape (n, 3), got {c.shape}")
        if c.shape[0] != r.shape[0] or r.shape[0] == 0:
            raise ValueError(f"{name}: {c.shape[0]} centres but {r.shape[0]} radii")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"{name}: sphere centres must be finite")
        for i, ri in enumerate(r):
            if not (ri > 0 and math.isfinite(ri)):
                raise ValueError(f"{name}: sphere {i} radius {ri} must be > 0")
        if (density is None) == (mass is None):
            raise ValueError(f"{name}: give exactly one of density or mass")
        vol, com, J = union_volume_properties(c, r, resolution)
        if density is not None:
            if not (density > 0 and math.isfinite(density)):
                raise ValueError(f"{name}: density {density} must be > 0")
            rho = float(density)
        else:
            if not (mass > 0 and math.isfinite(mass)):
                raise ValueError(f"{name}: mass {mass} must be > 0")
            rho = float(mass) / vol
        Iw = rho * J
        evals, evecs = np.linalg.eigh(Iw)       # ascending I1 <= I2 <= I3
        if np.linalg.det(evecs) < 0:
            evecs[:, 2] *= -1.0                 # proper rotation
        pos = (c - com) @ evecs
        return cls(positions=np.ascontiguousarray(pos), radii=r.copy(), mass=rho * vol,
                   inertia=evals.copy(), volume=vol, density=rho, com=com, rotation=evecs,
                   name=name)

    @classmethod
    def sphere(cls, radius, *, density=None, mass=None, name="sphere"):
        """A single sphere with analytic mass properties (no voxelisation)."""
        if not (radius > 0 and math.isfinite(radius)):
            raise ValueError(f"{name}: radius {radius} must be > 0")
        if (density is None) == (mass is None):
            raise ValueError(f"{name}: give exactly one of density or mass")
        vol = 4.0 / 3.0 * math.pi * radius ** 3
        if density is not None and not (density > 0 and math.isfinite(density)):
            raise ValueError(f"{name}: density {density} must be > 0")
        if mass is not None and not (mass > 0 and math.isfinite(mass)):
            raise ValueError(f"{name}: mass {mass} must be > 0")
        m = density * vol if density is not None else float(mass)
        I = 0.4 * m * radius ** 2
        return cls(positions=np.zeros((1, 3)), radii=np.array([float(radius)]), mass=m,
                   inertia=np.array([I, I, I]), volume=vol, density=m / vol,
                   com=np.zeros(3), rotation=np.eye(3), name=name)

    @classmethod
    def from_file(cls, path, *, density=None, mass=None, resolution=160):
        """Read a cluster file (see dem.cluster_io); density/mass override the file's."""
        from .cluster_io import read_cluster_file
        centres, radii, meta = read_cluster_file(path)
        if density is None and mass is None:
            density = meta.get("density_kg_m3")
            mass = meta.get("mass_kg")
            if density is not None and mass is not None:
                density = None                  # a measured mass wins over a nominal density
            if density is None and mass is None:
                raise ValueError(f"cluster file {path}: no mass_kg or density_kg_m3 given")
        return cls.from_spheres(centres, radii, density=density, mass=mass,
                                resolution=resolution, name=str(path))

    @property
    def n_spheres(self):
        return self.radii.shape[0]

    @property
    def bounding_radius(self):
        """Radius (m) of the sphere about the centre of mass enclosing all spheres."""
        return float((np.linalg.norm(self.positions, axis=1) + self.radii).max())
