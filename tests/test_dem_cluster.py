"""Mass properties of sphere clusters (union, overlaps counted once) and the cluster files."""
import math
import os

import numpy as np
import pytest

from dem.cluster import Cluster, union_volume_properties
from dem.cluster_io import read_cluster_file
from dem.generators import PAPER_ROCKS, fill_box, fill_ellipsoid

HERE = os.path.dirname(os.path.abspath(__file__))
CLUSTERS = os.path.join(HERE, "..", "meshes", "clusters")


def lens_union_exact(R, d):
    """Volume and second moments J_xx, J_yy (about the union's centroid, per unit density) of
    two spheres of radius R at x = 0 and x = d, by inclusion-exclusion with the lens."""
    Vs = 4.0 / 3.0 * math.pi * R ** 3
    a = d / 2.0                                   # lens between x = a - (R - a) .. R
    # solid of revolution about x: dV = pi rho^2 dx, J_xx = int x^2 dV, J_yy = int rho^2/4 dV
    xg, wg = np.polynomial.legendre.leggauss(40)
    # cap of sphere 0 beyond x = a (x in [a, R]), rho^2 = R^2 - x^2
    x = a + (R - a) * (xg + 1) / 2
    w = wg * (R - a) / 2
    rho2 = R * R - x * x
    Vcap = np.sum(w * math.pi * rho2)
    Jx_cap0 = np.sum(w * math.pi * rho2 * x * x)      # about x = 0
    Jy_cap = np.sum(w * math.pi * rho2 * rho2 / 4)
    # the lens is this cap plus its mirror about x = a
    Vl = 2 * Vcap
    xc_cap = np.sum(w * math.pi * rho2 * x) / Vcap
    Jx_cap_c = Jx_cap0 - Vcap * xc_cap ** 2           # about the cap's own centroid
    Jx_lens = 2 * (Jx_cap_c + Vcap * (xc_cap - a) ** 2)  # about x = a
    Jy_lens = 2 * Jy_cap
    V = 2 * Vs - Vl
    # spheres about x = a: J_xx = Vs R^2/5 + Vs a^2 each; J_yy = Vs R^2 / 5 each
    Jxx = 2 * (Vs * R * R / 5 + Vs * a * a) - Jx_lens
    Jyy = 2 * Vs * R * R / 5 - Jy_lens
    return V, Jxx, Jyy


def test_single_sphere_volume_and_inertia_converge():
    R, rho = 0.1, 1000.0
    V = 4.0 / 3.0 * math.pi * R ** 3
    I = 0.4 * rho * V * R * R
    errs = []
    for n in (20, 40, 80, 160):
        c = Cluster.from_spheres([[0.013, -0.02, 0.3]], [R], density=rho, resolution=n)
        ev = abs(c.volume / V - 1)
        ei = np.abs(c.inertia / I - 1).max()
        assert ev < 5.0 / n ** 2 and ei < 5.0 / n ** 2, (n, ev, ei)
        assert np.allclose(c.com, [0.013, -0.02, 0.3], atol=1e-12)
        errs.append(max(ev, ei))
    assert errs[-1] < errs[0] / 20


def test_two_overlapping_spheres_lens():
    R, d = 0.1, 0.1
    V, Jxx, Jyy = lens_union_exact(R, d)
    # summing sphere inertias would be wrong by the lens: make sure the test can tell
    assert (2 * 4 / 3 * math.pi * R ** 3 - V) / V > 0.1
    errs = []
    for n in (20, 40, 80, 160):
        vol, com, Iu = union_volume_properties([[0, 0, 0], [d, 0, 0]], [R, R], n)
        # inertia per unit density from J: I_xx = J_yy + J_zz = 2 Jyy, I_yy = Jxx + Jzz
        ev = abs(vol / V - 1)
        ex = abs(Iu[0, 0] / (2 * Jyy) - 1)
        ey = abs(Iu[1, 1] / (Jxx + Jyy) - 1)
        assert max(ev, ex, ey) < 8.0 / n ** 2, (n, ev, ex, ey)
        assert np.allclose(com, [d / 2, 0, 0], atol=1e-12)
        errs.append(max(ev, ex, ey))
    assert errs[-1] < errs[0] / 5


def test_measured_mass_and_principal_frame():
    # an L-shaped, rotated cluster: principal moments sorted, frame proper, geometry kept
    c0 = np.array([[0, 0, 0], [0.2, 0, 0], [0.4, 0, 0], [0, 0.2, 0], [0, 0.3, 0.1]])
    r = np.array([0.12, 0.12, 0.1, 0.11, 0.08])
    cl = Cluster.from_spheres(c0, r, mass=278.0, resolution=100)
    assert cl.mass == pytest.approx(278.0, rel=1e-14)
    assert cl.inertia[0] <= cl.inertia[1] <= cl.inertia[2]
    assert np.linalg.det(cl.rotation) == pytest.approx(1.0, abs=1e-12)
    back = cl.com + cl.positions @ cl.rotation.T
    assert np.allclose(back, c0, atol=1e-12)
    # the inertia tensor in the principal frame is diagonal (re-integrated on a grid aligned
    # with the principal axes: off-diagonals vanish to the integration accuracy 8/n^2)
    _, _, J = union_volume_properties(cl.positions, cl.radii, 200)
    Ip = cl.density * J
    assert np.abs(Ip - np.diag(np.diag(Ip))).max() < 8.0 / 200 ** 2 * cl.inertia.max()
    assert np.allclose(np.diag(Ip), cl.inertia, rtol=2 * 8.0 / 100 ** 2)


@pytest.mark.parametrize("name", sorted(PAPER_ROCKS))
def test_paper_cluster_files(name):
    shape, dims, mass, _ = PAPER_ROCKS[name]
    path = os.path.join(CLUSTERS, f"{name}.csv")
    centres, radii, meta = read_cluster_file(path)
    assert 50 <= len(radii) <= 100
    assert meta["mass_kg"] == mass
    lo = (centres - radii[:, None]).min(axis=0)
    hi = (centres + radii[:, None]).max(axis=0)
    assert np.allclose(hi - lo, dims, rtol=1e-4)
    cl = Cluster.from_file(path)
    assert cl.mass == pytest.approx(mass)
    # a solid block: the union fills most of its bounding box
    assert 0.75 < cl.volume / np.prod(dims) <= 1.0


def test_generators_fill_shapes():
    c, r = fill_box((0.75, 0.51, 0.48), 100)
    assert len(r) <= 100 and len(r) >= 60
    c, r = fill_ellipsoid((0.8, 0.5, 0.4), 80)
    assert 40 <= len(r) <= 80
    q = (((c / (np.array([0.4, 0.25, 0.2]) - r[:, None])) ** 2).sum(axis=1))
    assert q.max() <= 1.0 + 1e-9     # every sphere inside the ellipsoid
