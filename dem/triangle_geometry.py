"""Closest point of a triangle to a point, with the feature (face, edge, vertex) it lies on.

Features are named by global node ids so that two triangles sharing an edge or a vertex report
the SAME feature with a bitwise identical closest point: edges are always evaluated from the
lower to the higher node id, and points within a relative tolerance SNAP of an edge or vertex
are snapped onto it.  This is what lets dem.triangle_contact count a contact on a shared edge or
vertex once, independent of the triangulation.
"""
import numba

FACE = 0
EDGE = 1
VERTEX = 2
SNAP = 1e-9   # relative barycentric tolerance for snapping onto an edge / a vertex


@numba.njit(cache=True)
def _edge(px, py, pz, X, i, j):
    """Closest point on segment between nodes i, j (canonical order lo -> hi).
    Returns (kind, a, b, t) with kind EDGE (a<b, weight t on b) or VERTEX (a)."""
    if j < i:
        i, j = j, i
    ex = X[j, 0] - X[i, 0]
    ey = X[j, 1] - X[i, 1]
    ez = X[j, 2] - X[i, 2]
    ee = ex * ex + ey * ey + ez * ez
    t = ((px - X[i, 0]) * ex + (py - X[i, 1]) * ey + (pz - X[i, 2]) * ez) / ee
    if t <= SNAP:
        return VERTEX, i, -1, 0.0
    if t >= 1.0 - SNAP:
        return VERTEX, j, -1, 0.0
    return EDGE, i, j, t


@numba.njit(cache=True)
def closest_feature(px, py, pz, X, n0, n1, n2):
    """Closest point on triangle (n0, n1, n2) (node ids into X (n,3)) to point p.

    Returns (kind, a, b, w0, w1, w2): kind FACE/EDGE/VERTEX; a, b the feature's node ids (edge:
    a < b; vertex: a, b = -1; face: a = b = -1); w0, w1, w2 the barycentric weights of the
    closest point on nodes n0, n1, n2 (sum 1).  Voronoi-region classification of the point
    against the triangle's vertices and edges (the standard test on the dot products d1..d6,
    e.g. Ericson, Real-Time Collision Detection, 2005, sec. 5.1.5), then the canonical edge /
    vertex evaluation."""
    ax = X[n0, 0]; ay = X[n0, 1]; az = X[n0, 2]
    abx = X[n1, 0] - ax; aby = X[n1, 1] - ay; abz = X[n1, 2] - az
    acx = X[n2, 0] - ax; acy = X[n2, 1] - ay; acz = X[n2, 2] - az
    apx = px - ax; apy = py - ay; apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    # bp = ap - ab, cp = ap - ac
    d3 = d1 - (abx * abx + aby * aby + abz * abz)
    d4 = d2 - (acx * abx + acy * aby + acz * abz)
    d5 = d1 - (abx * acx + aby * acy + abz * acz)
    d6 = d2 - (acx * acx + acy * acy + acz * acz)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    # Voronoi regions of the vertices and edges (in the order that makes each test valid)
    if d1 <= 0.0 and d2 <= 0.0:
        return _vertex(n0, n0, n1, n2)
    if d3 >= 0.0 and d4 <= d3:
        return _vertex(n1, n0, n1, n2)
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return _edge_w(px, py, pz, X, n0, n1, n0, n1, n2)
    if d6 >= 0.0 and d5 <= d6:
        return _vertex(n2, n0, n1, n2)
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return _edge_w(px, py, pz, X, n0, n2, n0, n1, n2)
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        return _edge_w(px, py, pz, X, n1, n2, n0, n1, n2)
    inv = 1.0 / (va + vb + vc)
    w1 = vb * inv
    w2 = vc * inv
    w0 = 1.0 - w1 - w2
    # snap points within SNAP of the boundary onto the edge (evaluated canonically) so that the
    # neighbour across the edge reports the same feature
    if w0 <= SNAP and w0 <= w1 and w0 <= w2:
        return _edge_w(px, py, pz, X, n1, n2, n0, n1, n2)
    if w1 <= SNAP and w1 <= w2:
        return _edge_w(px, py, pz, X, n0, n2, n0, n1, n2)
    if w2 <= SNAP:
        return _edge_w(px, py, pz, X, n0, n1, n0, n1, n2)
    return FACE, -1, -1, w0, w1, w2


@numba.njit(cache=True)
def _vertex(a, n0, n1, n2):
    return VERTEX, a, -1, 1.0 if a == n0 else 0.0, 1.0 if a == n1 else 0.0, \
        1.0 if a == n2 else 0.0


@numba.njit(cache=True)
def _edge_w(px, py, pz, X, i, j, n0, n1, n2):
    """Canonical closest point on edge (i, j) as (kind, a, b, w0, w1, w2)."""
    k, a, b, t = _edge(px, py, pz, X, i, j)
    if k == VERTEX:
        return _vertex(a, n0, n1, n2)
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    if a == n0:
        w0 = 1.0 - t
    elif a == n1:
        w1 = 1.0 - t
    else:
        w2 = 1.0 - t
    if b == n0:
        w0 = t
    elif b == n1:
        w1 = t
    else:
        w2 = t
    return EDGE, a, b, w0, w1, w2


@numba.njit(cache=True)
def point_triangle_distance2(px, py, pz, X, n0, n1, n2):
    """Squared distance (m^2) from point p to triangle (n0, n1, n2)."""
    kind, a, b, w0, w1, w2 = closest_feature(px, py, pz, X, n0, n1, n2)
    qx = w0 * X[n0, 0] + w1 * X[n1, 0] + w2 * X[n2, 0]
    qy = w0 * X[n0, 1] + w1 * X[n1, 1] + w2 * X[n2, 1]
    qz = w0 * X[n0, 2] + w1 * X[n1, 2] + w2 * X[n2, 2]
    return (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
