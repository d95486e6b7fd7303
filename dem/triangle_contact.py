"""Narrow phase and forces between spheres and a (moving) triangle set.

For each sphere the listed candidate triangles (dem.contact_search pair list) give their
closest points and features (dem.triangle_geometry).  Every physical contact is then counted
once by a feature-ownership rule applied to the sphere's touching candidates:

1. An edge or vertex candidate X is dropped if another candidate Y lies on a triangle that
   CONTAINS X's feature and Y is strictly closer (or equally close on a higher-dimensional
   feature).  Such a Y exists whenever X is just the rim of a surface the sphere already
   touches elsewhere (a flat or convex patch seen through its neighbours' edges/vertices).
2. A face candidate is dropped if another face candidate of the same sphere with a nearly
   parallel contact normal (cos > coplanar_cos, default 10 degrees) is closer: a smooth,
   slightly folded or curved surface pressed by one sphere is one contact, not several (this
   matters when the triangles are smaller than the contact patch).
3. Identical features (a shared edge or vertex reported by every triangle around it, with the
   same canonical closest point) are kept once.

On a flat surface this makes the force independent of the triangulation: a sphere over a
shared edge or vertex feels exactly the single-triangle force (tested).

Force exchange: the contact point P = sum_i w_i x_i (barycentric weights w_i of the closest
point on the owning triangle).  The rock receives F at P; node i receives -w_i F.  Because
sum w_i = 1 and sum w_i x_i = P, forces and moments about any point balance to round-off.
Contact velocity of the triangle: sum_i w_i v_i.  The law is dem.hertz_mindlin with R* = r
(flat wall), m* = rock mass, E*, G*, gamma, mu per rock from the set's material.
"""
import math

import numba
import numpy as np

from .hertz_mindlin import hm_force
from .triangle_geometry import FACE, VERTEX, closest_feature

MAXC = 1024  # touching candidates per sphere kept (a larger count sets the overflow flag)


@numba.njit(cache=True)
def _contains(tris, t, a):
    return tris[t, 0] == a or tris[t, 1] == a or tris[t, 2] == a


@numba.njit(cache=True)
def _share_node(tris, t, u):
    for i in range(3):
        for j in range(3):
            if tris[t, i] == tris[u, j]:
                return True
    return False


@numba.njit(cache=True)
def triangle_contacts(dt, X, V, tris, pair_off, pair_tri, sph_x, sph_r, sph_rock,
                      pos, vel, omega, mass, par, force, torque, node_force,
                      touched, n_touched, h_off, h_key, h_n, h_xi,
                      nh_off, nh_key, nh_n, nh_xi, touched_new, acc, coplanar_cos):
    """Contact forces of all spheres on one triangle set for one step.

    X, V (n_nodes,3): node positions (m) and velocities (m/s); tris (n_tri,3) node ids;
    pair_off/pair_tri: Verlet pair list; sph_*: sphere centres (m), radii (m), rock ids;
    pos, vel, omega, mass: rock centres of mass, velocities, world angular velocities, masses;
    par (n_rocks,4): E*, G*, gamma, mu of each rock against this set.
    Adds to force/torque (rocks) and writes node_force (N) after clearing the touched[:n_touched]
    rows of the previous step.  Old history h_* (per sphere offsets h_off, keys (kind, a, b,
    tri), normals, spring vectors) is read; the new one nh_* written.
    acc (4,): += normal-dashpot dissipation, += friction dissipation (J), = elastic energy (J),
    += work done on the nodes by the contact forces, sum f_i . v_i dt (J).
    Returns (n_contacts, n_touched_new, max approach speed of new contacts (m/s), overflow).
    """
    for q in range(n_touched):
        i = touched[q]
        node_force[i, 0] = 0.0
        node_force[i, 1] = 0.0
        node_force[i, 2] = 0.0
    ns = sph_x.shape[0]
    ck = np.empty((MAXC, 4), dtype=np.int64)     # kind, a, b, tri
    cw = np.empty((MAXC, 3))                      # weights on tri nodes
    cd = np.empty(MAXC)                           # distance centre - closest point
    cn = np.empty((MAXC, 3))                      # unit normal towards the sphere centre
    keep = np.empty(MAXC, dtype=np.bool_)
    nc = 0
    nt = 0
    max_rate = 0.0
    overflow = False
    e_el = 0.0
    nh_off[0] = 0
    for s in range(ns):
        r = sph_r[s]
        px = sph_x[s, 0]
        py = sph_x[s, 1]
        pz = sph_x[s, 2]
        m = 0
        for q in range(pair_off[s], pair_off[s + 1]):
            t = pair_tri[q]
            n0 = tris[t, 0]
            n1 = tris[t, 1]
            n2 = tris[t, 2]
            # cheap rejection: the sphere's box misses the triangle's box
            if px + r < min(X[n0, 0], min(X[n1, 0], X[n2, 0])) or \
                    px - r > max(X[n0, 0], max(X[n1, 0], X[n2, 0])) or \
                    py + r < min(X[n0, 1], min(X[n1, 1], X[n2, 1])) or \
                    py - r > max(X[n0, 1], max(X[n1, 1], X[n2, 1])) or \
                    pz + r < min(X[n0, 2], min(X[n1, 2], X[n2, 2])) or \
                    pz - r > max(X[n0, 2], max(X[n1, 2], X[n2, 2])):
                continue
            kind, a, b, w0, w1, w2 = closest_feature(px, py, pz, X, n0, n1, n2)
            qx = w0 * X[n0, 0] + w1 * X[n1, 0] + w2 * X[n2, 0]
            qy = w0 * X[n0, 1] + w1 * X[n1, 1] + w2 * X[n2, 1]
            qz = w0 * X[n0, 2] + w1 * X[n1, 2] + w2 * X[n2, 2]
            dx = px - qx
            dy = py - qy
            dz = pz - qz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= r * r:
                continue
            d = math.sqrt(d2)
            if m == MAXC:
                overflow = True
                break
            if d > 1e-12 * r:
                cn[m, 0] = dx / d
                cn[m, 1] = dy / d
                cn[m, 2] = dz / d
            else:
                # centre on the surface: fall back to the face normal
                ux = X[n1, 0] - X[n0, 0]; uy = X[n1, 1] - X[n0, 1]; uz = X[n1, 2] - X[n0, 2]
                vx = X[n2, 0] - X[n0, 0]; vy = X[n2, 1] - X[n0, 1]; vz = X[n2, 2] - X[n0, 2]
                fx = uy * vz - uz * vy
                fy = uz * vx - ux * vz
                fz = ux * vy - uy * vx
                fn = math.sqrt(fx * fx + fy * fy + fz * fz)
                cn[m, 0] = fx / fn
                cn[m, 1] = fy / fn
                cn[m, 2] = fz / fn
            ck[m, 0] = kind
            ck[m, 1] = a
            ck[m, 2] = b
            ck[m, 3] = t
            cw[m, 0] = w0
            cw[m, 1] = w1
            cw[m, 2] = w2
            cd[m] = d
            m += 1
        if m == 0:
            nh_off[s + 1] = nc
            continue
        # ---- feature ownership: count each physical contact once
        tol = 1e-12 * r
        for x in range(m):
            keep[x] = True
        for x in range(m):
            kx = ck[x, 0]
            for y in range(m):
                # only a closer (or equally close) candidate can dominate or duplicate x
                if y == x or cd[y] > cd[x] + tol:
                    continue
                ky = ck[y, 0]
                if kx == FACE:
                    if ky == FACE:
                        dot = cn[x, 0] * cn[y, 0] + cn[x, 1] * cn[y, 1] + cn[x, 2] * cn[y, 2]
                        if dot > coplanar_cos and (cd[y] < cd[x] - tol or
                                                   (abs(cd[y] - cd[x]) <= tol and
                                                    ck[y, 3] < ck[x, 3])):
                            keep[x] = False
                            break
                    continue
                same = ky == kx and ck[y, 1] == ck[x, 1] and ck[y, 2] == ck[x, 2]
                if same:
                    if y < x:
                        keep[x] = False  # duplicate of an earlier identical feature
                        break
                    continue
                ty = ck[y, 3]
                inside = _contains(tris, ty, ck[x, 1]) and \
                    (kx == VERTEX or _contains(tris, ty, ck[x, 2]))
                if inside:
                    # higher dimension = lower kind code (FACE 0 < EDGE 1 < VERTEX 2)
                    if cd[y] < cd[x] - tol or (abs(cd[y] - cd[x]) <= tol and ky < kx):
                        keep[x] = False
                        break
        # ---- forces of the kept contacts
        ir = sph_rock[s]
        Es = par[ir, 0]
        Gs = par[ir, 1]
        gam = par[ir, 2]
        mu = par[ir, 3]
        ms = mass[ir]
        for x in range(m):
            if not keep[x]:
                continue
            t = ck[x, 3]
            n0 = tris[t, 0]
            n1 = tris[t, 1]
            n2 = tris[t, 2]
            w0 = cw[x, 0]
            w1 = cw[x, 1]
            w2 = cw[x, 2]
            Px = w0 * X[n0, 0] + w1 * X[n1, 0] + w2 * X[n2, 0]
            Py = w0 * X[n0, 1] + w1 * X[n1, 1] + w2 * X[n2, 1]
            Pz = w0 * X[n0, 2] + w1 * X[n1, 2] + w2 * X[n2, 2]
            nx = cn[x, 0]
            ny = cn[x, 1]
            nz = cn[x, 2]
            # rock material point velocity at P minus the triangle's velocity at P
            rx = Px - pos[ir, 0]
            ry = Py - pos[ir, 1]
            rz = Pz - pos[ir, 2]
            vx = vel[ir, 0] + omega[ir, 1] * rz - omega[ir, 2] * ry \
                - (w0 * V[n0, 0] + w1 * V[n1, 0] + w2 * V[n2, 0])
            vy = vel[ir, 1] + omega[ir, 2] * rx - omega[ir, 0] * rz \
                - (w0 * V[n0, 1] + w1 * V[n1, 1] + w2 * V[n2, 1])
            vz = vel[ir, 2] + omega[ir, 0] * ry - omega[ir, 1] * rx \
                - (w0 * V[n0, 2] + w1 * V[n1, 2] + w2 * V[n2, 2])
            vn = vx * nx + vy * ny + vz * nz
            rate = -vn
            # history: same feature, else inherit from a neighbouring contact of this sphere
            best = -1
            score = 0.5
            for o in range(h_off[s], h_off[s + 1]):
                if h_key[o, 0] == ck[x, 0] and h_key[o, 1] == ck[x, 1] and \
                        h_key[o, 2] == ck[x, 2] and (ck[x, 0] != FACE or h_key[o, 3] == t):
                    best = o
                    break
                if _share_node(tris, h_key[o, 3], t):
                    dot = h_n[o, 0] * nx + h_n[o, 1] * ny + h_n[o, 2] * nz
                    if dot > score:
                        score = dot
                        best = o
            if best >= 0:
                nh_xi[nc, 0] = h_xi[best, 0]
                nh_xi[nc, 1] = h_xi[best, 1]
                nh_xi[nc, 2] = h_xi[best, 2]
                nh_xi[nc, 3] = h_xi[best, 3]
            else:
                nh_xi[nc, 0] = 0.0
                nh_xi[nc, 1] = 0.0
                nh_xi[nc, 2] = 0.0
                nh_xi[nc, 3] = 0.0
                if rate > max_rate:
                    max_rate = rate
            fn, f0, f1, f2, d_n, d_t, el = hm_force(
                r - cd[x], rate, vx - vn * nx, vy - vn * ny, vz - vn * nz, nx, ny, nz,
                nh_xi[nc], r, Es, Gs, ms, gam, mu, dt)
            acc[0] += d_n
            acc[1] += d_t
            e_el += el
            Fx = fn * nx + f0
            Fy = fn * ny + f1
            Fz = fn * nz + f2
            force[ir, 0] += Fx
            force[ir, 1] += Fy
            force[ir, 2] += Fz
            torque[ir, 0] += ry * Fz - rz * Fy
            torque[ir, 1] += rz * Fx - rx * Fz
            torque[ir, 2] += rx * Fy - ry * Fx
            for k in range(3):
                node = tris[t, k]
                w = cw[x, k]
                if w == 0.0:
                    continue
                node_force[node, 0] -= w * Fx
                node_force[node, 1] -= w * Fy
                node_force[node, 2] -= w * Fz
                acc[3] -= w * (Fx * V[node, 0] + Fy * V[node, 1] + Fz * V[node, 2]) * dt
                touched_new[nt] = node
                nt += 1
            nh_key[nc, 0] = ck[x, 0]
            nh_key[nc, 1] = ck[x, 1]
            nh_key[nc, 2] = ck[x, 2]
            nh_key[nc, 3] = t
            nh_n[nc, 0] = nx
            nh_n[nc, 1] = ny
            nh_n[nc, 2] = nz
            nc += 1
        nh_off[s + 1] = nc
    acc[2] = e_el
    return nc, nt, max_rate, overflow
