"""The contact terms' node stiffness blocks (dem.contact_hessian) against central differences
of the distance and of the Hertz potential, for vertices, edges and faces with the closest point
inside the feature."""
import math

import numpy as np
import pytest

from dem.contact_hessian import add_node_block, distance_hessian


def _distance(C, P):
    """Distance from C to the affine hull of the points P (1, 2 or 3) and its closest point."""
    if len(P) == 1:
        return np.linalg.norm(C - P[0]), P[0]
    A = (P[1:] - P[0]).T
    t = np.linalg.lstsq(A, C - P[0], rcond=None)[0]
    Q = P[0] + A @ t
    return np.linalg.norm(C - Q), Q


def _case(k, rng):
    """A feature of k nodes and a centre above an interior point of it."""
    X = rng.normal(size=(k, 3))
    if k == 3:
        X[:, 2] *= 0.2
    w = rng.uniform(0.2, 1.0, size=k)
    w /= w.sum()
    P = w @ X
    if k == 1:
        n = rng.normal(size=3)
    else:
        A = (X[1:] - X[0]).T
        n = rng.normal(size=3)
        n -= A @ np.linalg.lstsq(A, n, rcond=None)[0]
    n /= np.linalg.norm(n)
    d = rng.uniform(0.3, 2.0)
    return X, w, P + d * n, n, d


def _second_differences(fun, X, j, eps):
    """d2 fun / dx_j2 (3, 3) by central differences of fun(Y) over the node positions Y."""
    F = np.zeros((3, 3))
    for a in range(3):
        for b in range(3):
            def f(sa, sb):
                Y = X.copy()
                Y[j, a] += sa * eps
                Y[j, b] += sb * eps
                return fun(Y)
            F[a, b] = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / (4 * eps * eps)
    return F


@pytest.mark.parametrize("k", [1, 2, 3])
def test_distance_hessian_matches_central_differences(k):
    rng = np.random.default_rng(7 + k)
    eps = 1e-4
    for _ in range(20):
        X, w, C, n, d = _case(k, rng)
        nodes = np.arange(k, dtype=np.int64)
        for j in range(k):
            D = np.zeros((3, 3))
            distance_hessian(X, nodes, k, j, n, d, w[j], D)
            F = _second_differences(lambda Y: _distance(C, Y)[0], X, j, eps)
            assert np.abs(D - F).max() <= 1e-5 * (1.0 + np.abs(F).max()), (k, j, D, F)


def test_node_block_is_the_hessian_of_the_hertz_term():
    """H_j of c phi(r - d) against second differences of the potential itself (face, edge,
    vertex; c = +1 and -1 as the inclusion-exclusion coefficients take)."""
    rng = np.random.default_rng(3)
    Es, R = 5.5e5, 0.3
    phi = lambda delta: 8.0 / 15.0 * Es * math.sqrt(R) * max(delta, 0.0) ** 2.5
    eps = 1e-5
    for k in (1, 2, 3):
        for coef in (1.0, -1.0):
            X, w, C, n, d = _case(k, rng)
            X *= 0.05
            C = w @ X + 0.28 * n
            d = 0.28
            r = 0.3
            delta = r - d
            fe = 4.0 / 3.0 * Es * math.sqrt(R) * delta ** 1.5
            kn = 2.0 * Es * math.sqrt(R * delta)
            nodes = np.arange(k, dtype=np.int64)
            for j in range(k):
                D = np.zeros((3, 3))
                distance_hessian(X, nodes, k, j, n, d, w[j], D)
                H = np.zeros((3, 3))
                add_node_block(H, coef, kn, fe, w[j], n, D)
                F = _second_differences(lambda Y: coef * phi(r - _distance(C, Y)[0]), X, j, eps)
                assert np.abs(H - F).max() <= 1e-4 * np.abs(F).max(), (k, j, coef)


def _net_case(bowl):
    """A 0.3 m sphere pressed 3 cm into a 0.05 m grid (flat, or a bowl of radius 0.4 m around
    it, which gives saddle terms); the DEM with its node stiffness exported."""
    from dem.cluster import Cluster
    from dem.hertz_mindlin import ContactMaterial
    from dem.system import DemSystem
    from tests.test_dem_triangles import grid_mesh
    y = (lambda X, Z: (X ** 2 + Z ** 2) / (2 * 0.4)) if bowl else None
    nodes, tris = grid_mesh(n=6, h=0.05, y=y)
    s = DemSystem(gravity=(0, 0, 0))
    s.add_rock(Cluster.sphere(0.3, density=2500.0), ContactMaterial(1e6, 0.25, friction=0.4, restitution=0.6),
               position=(0.011, 0.3 - 0.03, 0.007))
    s.add_triangle_set(nodes, tris, ContactMaterial(1e7, 0.25))
    ts = s.triangle_sets[0]
    ts.export_dashpots = True
    return s, ts


@pytest.mark.parametrize("bowl", [False, True])
def test_exported_node_stiffness_is_the_node_force_derivative(bowl):
    """TriangleSet.node_stiffness summed per node = -d(node force)/d(node position) (central
    differences of the whole contact pass), on a flat grid and in a bowl (saddle terms)."""
    s, ts = _net_case(bowl)
    x0 = ts.x.copy()
    s.forces_at(0, x0)
    nodes, rocks, H = ts.node_stiffness()
    assert len(nodes) and (rocks == 0).all()
    Hn = np.zeros((len(x0), 3, 3))
    np.add.at(Hn, nodes, H)
    eps = 1e-7
    worst, scale = 0.0, 0.0
    for i in np.unique(nodes):
        F = np.zeros((3, 3))
        for a in range(3):
            xp, xm = x0.copy(), x0.copy()
            xp[i, a] += eps
            xm[i, a] -= eps
            F[:, a] = -(s.forces_at(0, xp)[i] - s.forces_at(0, xm)[i]) / (2 * eps)
        worst = max(worst, np.abs(Hn[i] - 0.5 * (F + F.T)).max())
        scale = max(scale, np.abs(F).max())
    assert scale > 1e4                   # a stiff contact (N/m)
    assert worst <= 1e-4 * scale, (worst, scale)
