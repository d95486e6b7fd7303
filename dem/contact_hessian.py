"""The node side of a sphere-feature contact's stiffness: second derivatives of the distance.

A contact term of dem.triangle_contact is U = c phi(r - d), d the distance from the sphere
centre C to the closest point P of a feature (vertex, edge or face) with P in the feature's
interior, n = (C - P) / d. Its gradient with respect to node j of the feature is
dU/dx_j = phi'(delta) w_j n (w_j the barycentric weight of P), and its diagonal Hessian block

    H_j = c (phi''(delta) w_j^2 n n^T - phi'(delta) D_j),    D_j = d^2 d / dx_j^2,

with, for the three kinds of feature (C held):
- vertex:  D = (I - n n^T) / d;
- edge of length L, u_j the unit vector from node j to the other node, b = u_j x n:
  D_j = -(d / L^2) n n^T - (w_j / L) (u_j n^T + n u_j^T) + (w_j^2 / d) b b^T
  (moving node j along n turns the line about the other node);
- face, h_j the distance of node j from the opposite edge's line, m_j the in-plane unit
  vector from that edge towards node j:
  D_j = -(d / h_j^2) n n^T + (w_j / h_j) (m_j n^T + n m_j^T)
  (moving node j along n turns the plane about the opposite edge; in the plane, d does not
  change).
The phi' D_j part is the term's geometric stiffness, ~ phi' d / h^2 along n: on a fine net
under a deep contact it is much larger than the Hertz part (T092-like sphere_on_net, 128 x 128,
E_DE = 1e6: ~8e6 N/m per node against 1.5e5 N/m for the whole contact), which is why it, not
the node mass alone, sets the stable step there (benchmarks/contact_stiffness.py).
All SI: m, N/m.
"""
import math

import numba
import numpy as np


@numba.njit(cache=True)
def _outer_add(D, a, b, s):
    """D += s (a b^T + b a^T) / 2 (s a a^T when b is a)."""
    for p in range(3):
        for q in range(3):
            D[p, q] += s * 0.5 * (a[p] * b[q] + b[p] * a[q])


@numba.njit(cache=True)
def distance_hessian(X, nodes, k, j, n, d, w, D):
    """D (3, 3) := d^2 d / dx_j^2 for node nodes[j] of a feature of k nodes (1 vertex, 2 edge,
    3 face) whose closest point to the sphere centre is interior, at distance d along the
    unit normal n (from the feature towards the centre), w the weight of node j."""
    D[:, :] = 0.0
    if k == 1:
        for p in range(3):
            D[p, p] = 1.0 / d
        _outer_add(D, n, n, -1.0 / d)
        return
    xj = X[nodes[j]]
    if k == 2:
        o = X[nodes[1 - j]]
        u = o - xj
        L = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        u /= L
        b = np.cross(u, n)
        _outer_add(D, n, n, -d / (L * L))
        _outer_add(D, u, n, -2.0 * w / L)
        _outer_add(D, b, b, w * w / d)
        return
    a = X[nodes[(j + 1) % 3]]
    c = X[nodes[(j + 2) % 3]]
    e = c - a
    e /= math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    r = xj - a
    m = r - (r[0] * e[0] + r[1] * e[1] + r[2] * e[2]) * e
    m -= (m[0] * n[0] + m[1] * n[1] + m[2] * n[2]) * n       # in the plane
    h = math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    m /= h
    _outer_add(D, n, n, -d / (h * h))
    _outer_add(D, m, n, 2.0 * w / h)


@numba.njit(cache=True)
def add_node_block(H, coef, kn, fe, w, n, D):
    """H (3, 3) += coef (kn w^2 n n^T - fe D): the diagonal stiffness block [N/m] of a term
    with elastic force fe = phi' [N] and normal stiffness kn = phi'' [N/m]."""
    for p in range(3):
        for q in range(3):
            H[p, q] += coef * (kn * w * w * n[p] * n[q] - fe * D[p, q])
