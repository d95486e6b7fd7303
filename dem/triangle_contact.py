"""Narrow phase and forces between spheres and a (moving) triangle set.

Contact potential (why, and what it gives)
------------------------------------------
A sphere (centre c, radius r) and the triangulated surface M = union of closed triangles.
Every CELL sigma of the mesh (face, edge, vertex) has its distance d_sigma(c, X) to the sphere
centre (X: node positions) and the Hertz potential phi(r - d_sigma), phi(delta) = 8/15 E*
sqrt(r) delta^2.5 (0 for delta <= 0).  The contact potential of one sphere is

    U = sum_faces phi(r - d_f) + sum_edges c_e phi(r - d_e) + sum_vertices c_v phi(r - d_v)

with integer coefficients fixed by the connectivity: c_e = 1 - j_e (j_e = triangles on the
edge: -1 interior, 0 on the boundary), c_v = 1 - k_v + sum_{edges e at v} (j_e - 1) (k_v =
triangles at v: +1 interior, 0 on the boundary).  This is inclusion-exclusion (the nerve of the
convex sets T_i ∩ B_rho): sum_sigma c_sigma [d_sigma < rho] = chi(M ∩ B_rho(c)), the Euler
characteristic of the part of the surface inside the ball of radius rho, so

    U = integral_0^r phi'(r - rho) chi(M ∩ B_rho(c)) d rho.

Consequences:
- U is a continuous (C1: every d_sigma is the distance to a closed convex set, phi' (0) = 0)
  function of the sphere position AND of the node positions, so the force field is exactly
  minus its gradient and a contact can never appear or vanish with delta > 0: energy is
  conserved on deforming meshes (the defect of the earlier feature-ownership rules, whose
  discrete dominance / coplanar-face switches made phi(delta) appear or vanish at finite
  overlap: +80 J of 800 J in the sphere-on-net test, not shrinking with dt).
- Flat or convex surface, any triangulation: the part of the surface in the ball is one disc,
  chi = 1, U = phi(r - d_min): exactly one Hertz contact at the closest point.  Computed as
  a sum of terms grouped by their closest FEATURE (dem.triangle_geometry names features by
  global node ids with a bitwise canonical closest point), the integer coefficients of every
  feature except the closest one cancel exactly, so the result is the single-triangle
  force to round-off (tested: shared edges, vertices of 4 and 8 triangles).
- Concave shapes: every local minimum of the distance on the surface is a contact, and each
  saddle where two patches of M ∩ B_rho join carries coefficient -1 (a correction
  -phi(delta_saddle) at the saddle point, e.g. the closest point of a concave fold edge).  A sharp V: two full contacts minus the tiny
  saddle term; a shallow fold (a few degrees) or a smooth pocket: one contact plus a small
  'persistence' term phi(delta_2) - phi(delta_saddle) that vanishes continuously as the fold
  flattens or the second minimum moves onto the fold (where the old rules switched).
Gradient of one term: d(d_sigma)/dc = n, d(d_sigma)/dX_i = -w_i n (envelope theorem; w_i the
barycentric weights of the closest point on the cell), i.e. exactly the usual face / edge /
vertex contact force F = c_sigma F_hertz n on the rock at P, -w_i F on node i.

Dissipative parts (not from U): the normal dashpot (clipped: it never pulls) and the Mindlin
friction spring with its Coulomb limit.
- No saddle term (flat, convex surfaces, separate contacts such as a sharp V): every term is
  a full Hertz-Mindlin contact with its own dashpot and its own spring, its force,
  dissipation and stored energy multiplied by its coefficient; dissipative term by term.
- With saddle terms (a concave pocket, e.g. the funnel a sphere presses into a net vertex):
  the dashpot and the spring of ONE Hertz contact per sphere and surface, the one that
  carries the resultant elastic force F_el (its overlap from the law's elastic_force
  inverted).  The spring acts along F_el at the average of the terms' contact points and
  surface velocities weighted by |c| x elastic force (positive node weights, so a node never
  takes more than the whole contact), Coulomb limit mu (F_el + F_d), F_d that dashpot at the
  patch's mean approach rate.  The dashpot is shared by the positive terms, c fe / (sum of
  the positive terms' c fe) each, each share along its term's own normal at its own point
  and clipped at that share of F_el.  Why: subtracted per-term dashpots and springs are
  negative dampers and stiffnesses on light nodes.  Under a 100 kg sphere landing with
  e = 0.3 on a 0.42 kg net vertex the dashpots summed to ~2.5x one contact's on that node
  (c dt/m = 1.25), drove it at the Nyquist frequency and put +46 % energy into the coupled
  system; on a 128 x 128 net the saddles' friction springs fed 192 J of 800 J in by
  t = 0.065 s and stopped the run at any step.  And the shares, not one dashpot at the
  average point: one dashpot ties all of a pocket's nodes to one heavily overdamped rate
  (c dt / m ~ 200 on 3 g nodes), and with a stiff contact (E_DE = 1e8, e = 0.3, 128 x 128)
  it pumped 470 J into the nodes' relative motion by t = 0.11 s (measured; the shares: energy
  balance 3e-5).  Each share's dissipation, F_d * rate * dt, is >= 0; the spring's is that of
  one point contact.
With e = 1, mu = 0 none of this acts.  The tangential
history is keyed by feature; a term that has no history of its own continues (one-to-one) the
unclaimed old term of this sphere on a neighbouring feature with the most similar normal, so a
contact sliding across edges keeps its spring and its stored energy is counted once.  A
patch's spring (key kind PATCH) continues the sphere's old patch spring, else its old spring
of the most stored energy; when the patch ends, a term continues it as a neighbour.

Force exchange: the contact point P = sum_i w_i x_i over the feature's nodes.  The rock
receives F at P; node i receives -w_i F.  Because sum w_i = 1 and sum w_i x_i = P, forces and
moments about any point balance to round-off.  Contact velocity of the surface: sum_i w_i v_i.
The law: the pieces of the contact law's functions (elastic_force, damped_normal, ...; the
default law's, dem.contact_laws.kernels binds another) with R* = r (flat wall), m* = rock mass
and the pair parameters of each rock with the set's material.  (Hertz: phi above is the
potential of elastic_force; a law's own potential takes its place.)  Cost: per touching triangle one closest-feature evaluation plus the
interior edges (about 1.5) and vertices (about 0.5) it owns whose neighbours touch too, each
merged into the feature list in O(1) (per-node slots).  An edge needs no evaluation when the
closest point of one of its two faces lies on it (then that point is the edge's closest point
as well): on flat and convex parts that is every edge (measured: all 288 edge terms per step of
benchmarks/dem_step.py's impact); only edges such as a concave fold's saddle are evaluated.
"""
import math

import numba
import numpy as np

from .contact_laws.hertz_mindlin import (damped_normal, elastic_energy, elastic_force,
                                         has_dashpot, patch_dashpot, tangential_force)
from .contact_hessian import add_node_block, distance_hessian
from .rigid_body import add_force_at, point_velocity
from .triangle_geometry import EDGE, FACE, VERTEX, _edge, closest_feature

MAXC = 2048  # distinct touching features per sphere kept (a larger count sets the overflow flag)
PATCH = 3    # history key kind of a concave patch's one friction spring (after FACE, EDGE, VERTEX)


def new_scratch(n_nodes, n_tri):
    """Work arrays of triangle_contacts, allocated once per triangle set and reused, as two
    blocks (see scratch_views): iw int64 = [iscr (MAXC, 12) | nscr (n_nodes, 2) filled with -1
    (the kernel leaves it at -1 again) | tstamp (n_tri + 1,) stamps (the last entry: the
    counter; stamps only grow, so they never need clearing) | fentry (n_tri,) the entry of
    each touching face's term (valid where stamped)], fw float64 (MAXC, 21)."""
    iw = np.zeros(MAXC * 12 + 2 * n_nodes + 2 * n_tri + 1, np.int64)
    iw[MAXC * 12:MAXC * 12 + 2 * n_nodes] = -1
    return iw, np.zeros((MAXC, 21))


@numba.njit(cache=True)
def scratch_views(iw, n_nodes, n_tri):
    """(iscr (MAXC, 12), nscr (n_nodes, 2), tstamp (n_tri + 1,), fentry (n_tri,)) views of
    the block iw."""
    a = MAXC * 12
    b = a + 2 * n_nodes
    c = b + n_tri + 1
    return iw[:a].reshape((MAXC, 12)), iw[a:b].reshape((n_nodes, 2)), iw[b:c], iw[c:]


def cell_coefficients(tris, n_nodes):
    """Inclusion-exclusion coefficients of the edges and vertices of a triangle mesh.

    Returns coef (n_tri, 9) int64.  Columns 0-2: coef[t, k] is the coefficient 1 - j_e of edge
    k = (tris[t,k], tris[t,(k+1)%3]) if t is the HIGHEST-numbered triangle on that edge (so each
    edge is counted once), else 0.  Columns 3-5: the coefficient 1 - k_v + sum_{e at v}
    (j_e - 1) of vertex tris[t,k] if t is the highest-numbered triangle at it, else 0.
    (j_e: triangles on edge e; k_v: triangles at vertex v.)  Columns 6-8: the other triangle on
    edge k (-1: boundary edge, -2: edge of more than two triangles).  As the pair list gives a
    sphere's triangles in increasing order, the owner of an edge / vertex comes last, and a
    neighbour that did not touch proves the edge / vertex out of reach (the distance to a
    cell is at least that to every triangle holding it)."""
    tris = np.asarray(tris, np.int64)
    nt = tris.shape[0]
    a = np.concatenate([tris[:, 0], tris[:, 1], tris[:, 2]])
    b = np.concatenate([tris[:, 1], tris[:, 2], tris[:, 0]])
    key = np.minimum(a, b) * n_nodes + np.maximum(a, b)
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    tri_of = np.tile(np.arange(nt), 3)
    last = np.full(uk.shape[0], -1, np.int64)
    np.maximum.at(last, inv, tri_of)
    first = np.full(uk.shape[0], nt, np.int64)
    np.minimum.at(first, inv, tri_of)
    coef = np.zeros((nt, 9), np.int64)
    coef[:, 0:3] = np.where(last[inv] == tri_of, (1 - cnt)[inv], 0).reshape(3, nt).T
    other = np.where(first[inv] == tri_of, last[inv], first[inv])
    other = np.where(cnt[inv] == 1, -1, np.where(cnt[inv] > 2, -2, other))
    coef[:, 6:9] = other.reshape(3, nt).T
    kv = np.bincount(tris.ravel(), minlength=n_nodes)
    s = np.zeros(n_nodes, np.int64)
    np.add.at(s, uk // n_nodes, cnt - 1)
    np.add.at(s, uk % n_nodes, cnt - 1)
    cv = 1 - kv + s
    vlast = np.full(n_nodes, -1, np.int64)
    for k in range(3):
        np.maximum.at(vlast, tris[:, k], np.arange(nt))
    for k in range(3):
        coef[:, 3 + k] = np.where(vlast[tris[:, k]] == np.arange(nt), cv[tris[:, k]], 0)
    return coef


@numba.njit(cache=True)
def _at_feature(cnd, cw, x, A):
    """sum_k w_k A[node_k] over the nodes of feature x (its closest point for A = positions,
    the surface velocity there for A = velocities)."""
    ax = 0.0
    ay = 0.0
    az = 0.0
    for k in range(3):
        node = cnd[x, k]
        if node < 0:
            continue
        w = cw[x, k]
        ax += w * A[node, 0]
        ay += w * A[node, 1]
        az += w * A[node, 2]
    return ax, ay, az


@numba.njit(cache=True)
def _gap(p, a, b, c):
    """Distance from coordinate p to the interval [min(a, b, c), max(a, b, c)] (0 inside)."""
    return max(max(min(a, min(b, c)) - p, p - max(a, max(b, c))), 0.0)


@numba.njit(cache=True)
def _on_edge(ck, x, i, j):
    """x if the feature of entry x is the segment (i, j) or one of its ends, else -1."""
    kind = ck[x, 0]
    if kind == EDGE:
        a = ck[x, 1]
        b = ck[x, 2]
        if (a == i and b == j) or (a == j and b == i):
            return x
    elif kind == VERTEX:
        if ck[x, 1] == i or ck[x, 1] == j:
            return x
    return -1


@numba.njit(cache=True)
def _share_node(tris, t, u):
    for i in range(3):
        for j in range(3):
            if tris[t, i] == tris[u, j]:
                return True
    return False


@numba.njit(cache=True)
def _add(m, ck, cnd, cw, cc, enext, vslot, ehead, kind, a, b, t, i0, i1, i2, w0, w1, w2, coef):
    """Add coefficient coef to feature (kind, a, b) (faces: tri t), merging an equal edge /
    vertex key already listed (found in O(1): vslot[a] is the entry of vertex a, ehead[a] the
    chain of edge entries (a, .)).  Returns (the new entry count (-1: MAXC reached), the
    entry the coefficient went to)."""
    if kind == VERTEX:
        y = vslot[a]
        if y >= 0:
            cc[y] += coef
            return m, y
    elif kind == EDGE:
        y = ehead[a]
        while y >= 0:
            if ck[y, 2] == b:
                cc[y] += coef
                return m, y
            y = enext[y]
    if m == MAXC:
        return -1, -1
    if kind == VERTEX:
        vslot[a] = m
    elif kind == EDGE:
        enext[m] = ehead[a]
        ehead[a] = m
    ck[m, 0] = kind
    ck[m, 1] = a
    ck[m, 2] = b
    ck[m, 3] = t
    cnd[m, 0] = i0
    cnd[m, 1] = i1
    cnd[m, 2] = i2
    cw[m, 0] = w0
    cw[m, 1] = w1
    cw[m, 2] = w2
    cc[m] = coef
    return m + 1, m


@numba.njit(cache=True)
def triangle_contacts(dt, X, V, tc, pair_off, pair_tri, sph_x, sph_r,
                      sph_rock, pos, vel, omega, mass, par, force, torque, node_force,
                      touched, n_touched, h_off, h_key, h_n, h_xi,
                      nh_off, nh_key, nh_n, nh_xi, touched_new, acc, iscr, fscr, nscr, tstamp,
                      fentry, dexp, dsf, dsi):
    """Contact forces of all spheres on one triangle set for one step.

    X, V (n_nodes,3): node positions (m) and velocities (m/s); tc (n_tri,12): the triangles'
    node ids, then their edge / vertex coefficients and edge neighbours (cell_coefficients);
    pair_off/pair_tri: Verlet pair list; sph_*: sphere centres (m), radii (m), rock ids;
    pos, vel, omega, mass: rock centres of mass, velocities, world angular velocities, masses;
    par (n_rocks, n_params): the law's parameters of each rock against this set.
    Adds to force/torque (rocks) and writes node_force (N) after clearing the touched[:n_touched]
    rows of the previous step.  Old history h_* (per sphere offsets h_off, keys (kind, a, b,
    tri), normals, spring vectors) is read; the new one nh_* written (every term with a
    non-zero coefficient); keys (kind, a, b, tri, coefficient).
    acc (4,): += normal-dashpot dissipation, += friction dissipation (J), = elastic energy (J),
    += work done on the nodes by the contact forces, sum f_i . v_i dt (J).
    iscr, fscr, nscr, tstamp, fentry: the work arrays of new_scratch (reused between calls).
    dexp: export the normal dashpots instead of applying them (the coupling solves them
    implicitly in the net's node velocities, coupling.net_dashpot): every dashpot is written
    to dsf / dsi (dashpot_views) and gives no force here and books no dissipation; its
    explicit estimate still sets the Coulomb limits. With dexp every term's node stiffness
    blocks (dem.contact_hessian) are written too (stiffness_views), for the coupling's
    added inertia.
    Returns (n_terms, n_touched_new, max approach speed of new positive contacts (m/s),
    overflow, n_saddles, n_net, n_dashpots, n_blocks): n_terms counts all non-zero terms,
    n_saddles the negative ones, n_net the sum of the coefficients (the number of separate
    contact patches: one per sphere on a flat, convex or gently folded surface), n_dashpots
    and n_blocks the exported dashpots and node stiffness blocks (0 without dexp).
    """
    for q in range(n_touched):
        i = touched[q]
        node_force[i, 0] = 0.0
        node_force[i, 1] = 0.0
        node_force[i, 2] = 0.0
    ns = sph_x.shape[0]
    ck = iscr[:, 0:4]       # kind, a, b, tri (a triangle holding the feature)
    cnd = iscr[:, 4:7]      # the feature's nodes (-1: none)
    cc = iscr[:, 7]         # summed coefficient
    gx = iscr[:, 8]         # entry (row of ck) of each non-zero term
    hist = iscr[:, 9]       # old history row a term continues (-1: new)
    used = iscr[:, 10]      # old history rows already continued (0/1)
    enext = iscr[:, 11]     # chain of edge entries with the same first node
    cw = fscr[:, 0:3]       # the feature nodes' weights
    gP = fscr[:, 3:6]       # contact point of each non-zero term
    gn = fscr[:, 6:9]       # unit normal towards the sphere centre
    gd = fscr[:, 9]         # distance centre - contact point, then c x elastic normal force
    vslot = nscr[:, 0]      # node -> entry of its vertex feature (-1: none)
    ehead = nscr[:, 1]      # node -> first entry of the edges starting at it (-1: none)
    cap_h = nh_key.shape[0]
    cap_t = touched_new.shape[0]
    nc = 0              # history rows written
    nterms = 0
    nneg = 0
    net = 0
    nt = 0
    max_rate = 0.0
    overflow = False
    e_el = 0.0
    nh_off[0] = 0
    ntri = tc.shape[0]
    dP, dW, dI, dN = dashpot_views(dsf, dsi)
    nd = 0              # exported dashpots
    ne = 0              # their node entries
    ks, ki = stiffness_views(dsf, dsi)
    nks = 0             # exported node stiffness blocks (-1: the buffer ran out)
    Dh = np.empty((3, 3))
    Hh = np.empty((3, 3))
    for s in range(ns):
        r = sph_r[s]
        r2 = r * r
        r2_box = r2 * (1.0 + 1e-9)
        px = sph_x[s, 0]
        py = sph_x[s, 1]
        pz = sph_x[s, 2]
        if pair_off[s + 1] == pair_off[s]:
            nh_off[s + 1] = nc
            continue
        m = 0
        stamp = tstamp[ntri] + 1         # marks the triangles this sphere touches
        tstamp[ntri] = stamp
        for q in range(pair_off[s], pair_off[s + 1]):
            t = pair_tri[q]
            n0 = tc[t, 0]
            n1 = tc[t, 1]
            n2 = tc[t, 2]
            # cheap rejection: the centre is at least r from the triangle's bounding box (a
            # lower bound of the distance to the triangle; the relative margin 1e-9 keeps
            # round-off of the exact test below from ever mattering)
            # (branch-free: the gap per axis is max(lo - p, p - hi, 0))
            dx = _gap(px, X[n0, 0], X[n1, 0], X[n2, 0])
            dy = _gap(py, X[n0, 1], X[n1, 1], X[n2, 1])
            dz = _gap(pz, X[n0, 2], X[n1, 2], X[n2, 2])
            if dx * dx + dy * dy + dz * dz > r2_box:
                continue
            kind, a, b, w0, w1, w2 = closest_feature(px, py, pz, X, n0, n1, n2)
            qx = w0 * X[n0, 0] + w1 * X[n1, 0] + w2 * X[n2, 0]
            qy = w0 * X[n0, 1] + w1 * X[n1, 1] + w2 * X[n2, 1]
            qz = w0 * X[n0, 2] + w1 * X[n1, 2] + w2 * X[n2, 2]
            if (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2 >= r2:
                continue        # the face misses: so do its edges and vertices
            tstamp[t] = stamp
            # the face term, filed under the feature its closest point lies on
            if kind == FACE:
                m, fx = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, FACE, -1, -1, t,
                         n0, n1, n2, w0, w1, w2, 1)
            elif kind == EDGE:
                wa = w0 if a == n0 else (w1 if a == n1 else w2)
                wb = w0 if b == n0 else (w1 if b == n1 else w2)
                m, fx = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, EDGE, a, b, t,
                             a, b, -1, wa, wb, 0.0, 1)
            else:
                m, fx = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, VERTEX, a, -1, t,
                             a, -1, -1, 1.0, 0.0, 0.0, 1)
            if m < 0:
                break
            fentry[t] = fx
            # the edges and vertices this triangle owns (interior ones: coefficient != 0)
            for k in range(3):
                ce = tc[t, 3 + k]
                u = tc[t, 9 + k]
                if ce != 0 and (u < 0 or tstamp[u] == stamp):
                    i = tc[t, k]
                    j = tc[t, (k + 1) % 3]
                    # if the closest point of this face or of the neighbour across the edge
                    # lies on the edge (or an end of it), it is the edge's closest point too:
                    # the same feature, its entry known, nothing to evaluate (the usual case:
                    # a face turned away from the centre has its closest point on this edge)
                    y = _on_edge(ck, fx, i, j)
                    if y < 0 and u >= 0:
                        y = _on_edge(ck, fentry[u], i, j)
                    if y >= 0:
                        cc[y] += ce
                    else:
                        ke, ea, eb, te = _edge(px, py, pz, X, i, j)
                        if ke == EDGE:
                            qx = (1.0 - te) * X[ea, 0] + te * X[eb, 0]
                            qy = (1.0 - te) * X[ea, 1] + te * X[eb, 1]
                            qz = (1.0 - te) * X[ea, 2] + te * X[eb, 2]
                        else:
                            qx = X[ea, 0]
                            qy = X[ea, 1]
                            qz = X[ea, 2]
                        if (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2 < r2:
                            if ke == EDGE:
                                m, _ = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, EDGE, ea,
                                            eb, t, ea, eb, -1, 1.0 - te, te, 0.0, ce)
                            else:
                                m, _ = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, VERTEX,
                                            ea, -1, t, ea, -1, -1, 1.0, 0.0, 0.0, ce)
                            if m < 0:
                                break
                cv = tc[t, 6 + k]
                u = tc[t, 9 + k]
                u2 = tc[t, 9 + (k + 2) % 3]
                if cv != 0 and (u < 0 or tstamp[u] == stamp) and \
                        (u2 < 0 or tstamp[u2] == stamp):
                    v = tc[t, k]
                    if (px - X[v, 0]) ** 2 + (py - X[v, 1]) ** 2 + (pz - X[v, 2]) ** 2 < r2:
                        m, _ = _add(m, ck, cnd, cw, cc, enext, vslot, ehead, VERTEX, v, -1,
                                    t, v, -1, -1, 1.0, 0.0, 0.0, cv)
                        if m < 0:
                            break
            if m < 0:
                break
        if m < 0:
            overflow = True
            m = MAXC
        # ---- geometry of the features with a non-zero net coefficient (compacted); the
        # same pass clears the per-node slots for the next sphere
        nk = 0
        nsad = 0
        for x in range(m):
            kx = ck[x, 0]
            if kx == VERTEX:
                vslot[ck[x, 1]] = -1
            elif kx == EDGE:
                ehead[ck[x, 1]] = -1
            if cc[x] == 0:
                continue
            if cc[x] < 0:
                nsad += 1
            Px, Py, Pz = _at_feature(cnd, cw, x, X)
            dx = px - Px
            dy = py - Py
            dz = pz - Pz
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d > 1e-12 * r:
                gn[nk, 0] = dx / d
                gn[nk, 1] = dy / d
                gn[nk, 2] = dz / d
            else:
                # centre on the surface: fall back to the normal of a triangle holding it
                t = ck[x, 3]
                n0 = tc[t, 0]
                n1 = tc[t, 1]
                n2 = tc[t, 2]
                ux = X[n1, 0] - X[n0, 0]; uy = X[n1, 1] - X[n0, 1]; uz = X[n1, 2] - X[n0, 2]
                vx = X[n2, 0] - X[n0, 0]; vy = X[n2, 1] - X[n0, 1]; vz = X[n2, 2] - X[n0, 2]
                fx = uy * vz - uz * vy
                fy = uz * vx - ux * vz
                fz = ux * vy - uy * vx
                fnn = math.sqrt(fx * fx + fy * fy + fz * fz)
                gn[nk, 0] = fx / fnn
                gn[nk, 1] = fy / fnn
                gn[nk, 2] = fz / fnn
            gP[nk, 0] = Px
            gP[nk, 1] = Py
            gP[nk, 2] = Pz
            gd[nk] = d
            gx[nk] = x
            nk += 1
        # without saddle terms every term is a separate contact with its own dashpot and
        # friction spring; with saddles (a concave patch), whose subtracted dashpots and
        # springs are negative dampers and stiffnesses on light net nodes, the sphere gets one
        # friction spring for the whole surface and one dashpot shared by its positive terms
        # (module docstring)
        patch = nsad > 0
        # ---- tangential history, one old contact to at most one new one: the same feature
        # first, then a neighbouring feature of this sphere (a contact that moved across an
        # edge or vertex) with the most similar normal; a patch's spring continues the old
        # patch spring, else the old spring that stored the most energy
        h0 = h_off[s]
        nold = h_off[s + 1] - h0
        if nold > MAXC:
            nold = MAXC
        for o in range(nold):
            used[o] = 0
        phist = -1
        if patch:
            nk_hist = 0
            phist = _patch_history(h_key, h_xi, h0, nold)
            if phist >= 0:
                used[phist - h0] = 1
        else:
            nk_hist = nk
        for y in range(nk_hist):
            x = gx[y]
            hist[y] = -1
            for o in range(nold):
                oo = h0 + o
                if used[o] == 0 and h_key[oo, 0] == ck[x, 0] and \
                        h_key[oo, 1] == ck[x, 1] and h_key[oo, 2] == ck[x, 2] and \
                        (ck[x, 0] != FACE or h_key[oo, 3] == ck[x, 3]):
                    hist[y] = oo
                    used[o] = 1
                    break
        for y in range(nk_hist):
            if hist[y] >= 0:
                continue
            x = gx[y]
            best = -1
            score = 0.5
            for o in range(nold):
                oo = h0 + o
                if used[o] != 0 or not _share_node(tc, h_key[oo, 3], ck[x, 3]):
                    continue
                dot = h_n[oo, 0] * gn[y, 0] + h_n[oo, 1] * gn[y, 1] + h_n[oo, 2] * gn[y, 2]
                if dot > score:
                    score = dot
                    best = o
            if best >= 0:
                used[best] = 1
                hist[y] = h0 + best
        # an old spring no new term continues is gone with its stored energy: book it as
        # friction dissipation (the balance then closes; a saddle's spring counts negative)
        for o in range(nold):
            if used[o] == 0:
                acc[1] += h_key[h0 + o, 4] * h_xi[h0 + o, 3]
        # ---- forces. Elastic: every term's elastic force times its coefficient (the gradient
        # of U). Normal dashpot: ONE per sphere and surface, along the resultant elastic force,
        # at the force-weighted contact point (see the module docstring).
        ir = sph_rock[s]
        pr = par[ir]
        ms = mass[ir]
        fsum = 0.0          # sum of |c| x elastic normal force (N)
        spos = 0.0          # sum of c x elastic normal force over the positive terms (N)
        Ex = 0.0            # resultant elastic force on the rock (N)
        Ey = 0.0
        Ez = 0.0
        Bx = 0.0            # sum |c| fe P and sum |c| fe V: the patch spring's point and
        # surface velocity are averages with positive weights (saddle terms would make them
        # extrapolations, ill-conditioned where the coefficients nearly cancel)
        By = 0.0
        Bz = 0.0
        Ux = 0.0
        Uy = 0.0
        Uz = 0.0
        fdom = 0.0          # the largest positive term's elastic force, triangle, overlap
        tdom = -1
        ddom = 0.0
        for y in range(nk):
            x = gx[y]
            c = cc[x]
            Vx, Vy, Vz = _at_feature(cnd, cw, x, V)
            fscr[y, 17] = Vx
            fscr[y, 18] = Vy
            fscr[y, 19] = Vz
            fe = elastic_force(r - gd[y], r, pr)
            fscr[y, 20] = fe
            if dexp and nks >= 0:
                # the law's normal stiffness dF_e/d delta by a central difference (here, not
                # in a helper: a law's kernel copy rebinds elastic_force in this code only)
                dl = r - gd[y]
                kn = (elastic_force(dl * (1.0 + 1e-4), r, pr)
                      - elastic_force(dl * (1.0 - 1e-4), r, pr)) / (2e-4 * dl)
                nks = _stiffness_blocks(ks, ki, nks, X, cnd, cw, x, ck[x, 0], c, gn[y], gd[y], fe,
                                        kn, ir, Dh, Hh)
            if c > 0:
                spos += c * fe
                if fe > fdom:
                    fdom = fe
                    tdom = ck[x, 3]
                    ddom = r - gd[y]
            cf = c * fe
            Ex += cf * gn[y, 0]
            Ey += cf * gn[y, 1]
            Ez += cf * gn[y, 2]
            cf = abs(cf)
            fsum += cf
            Bx += cf * gP[y, 0]
            By += cf * gP[y, 1]
            Bz += cf * gP[y, 2]
            Ux += cf * Vx
            Uy += cf * Vy
            Uz += cf * Vz
        Fel = math.sqrt(Ex * Ex + Ey * Ey + Ez * Ez)
        Fd = 0.0            # the patch's dashpot estimate along nb (N): its Coulomb limit
        tfac = 0.0          # 1 / fsum: term y carries |c| fe_y tfac of the patch's friction
        nbx = 0.0
        nby = 0.0
        nbz = 0.0
        t0 = 0.0            # the patch's friction force on the rock (N)
        t1 = 0.0
        t2 = 0.0
        pdash = False       # the patch's dashpot acts (shared by its positive terms)
        if patch and Fel > 0.0 and spos > 0.0:
            nbx = Ex / Fel
            nby = Ey / Fel
            nbz = Ez / Fel
            inv = 1.0 / fsum
            Px = Bx * inv
            Py = By * inv
            Pz = Bz * inv
            rx = Px - pos[ir, 0]
            ry = Py - pos[ir, 1]
            rz = Pz - pos[ir, 2]
            vx, vy, vz = point_velocity(vel, omega, ir, rx, ry, rz)
            vx -= Ux * inv
            vy -= Uy * inv
            vz -= Uz * inv
            rate = -(vx * nbx + vy * nby + vz * nbz)
            pdash = has_dashpot(pr)
            if pdash:
                # the dashpot of the contact that carries the resultant elastic force, at the
                # patch's mean rate: the Coulomb limit's estimate (the dashpot itself acts
                # term by term, below)
                Fd = patch_dashpot(Fel, rate, r, ms, pr)
                if Fd < -Fel:
                    Fd = -Fel                  # a dashpot never pulls
            if nc == cap_h:
                overflow = True
            else:
                # the friction spring of that contact, at the same point, limit mu (Fel + Fd)
                if phist >= 0:
                    _continue_spring(nh_xi, nc, h_key, h_xi, phist, 1, acc)
                else:
                    nh_xi[nc, :] = 0.0
                    if -rate > max_rate:
                        max_rate = -rate
                # the overlap that carries Fel: the law's elastic_force inverted by bisection
                # (inline, as kn above: a law's kernel copy rebinds elastic_force here only)
                lo = 0.0
                dlb = ddom
                for _ in range(60):
                    if elastic_force(dlb, r, pr) >= Fel:
                        break
                    lo = dlb
                    dlb *= 2.0
                for _ in range(40):
                    mid = 0.5 * (lo + dlb)
                    if elastic_force(mid, r, pr) < Fel:
                        lo = mid
                    else:
                        dlb = mid
                t0, t1, t2, d_t, e_t = tangential_force(
                    Fel + Fd, dlb, r, vx + rate * nbx, vy + rate * nby, vz + rate * nbz,
                    nbx, nby, nbz, nh_xi[nc], pr, dt)
                acc[1] += d_t
                e_el += e_t
                tfac = inv
                _history_row(nh_key, nh_n, nc, PATCH, -1, -1, tdom, 1, nbx, nby, nbz)
                nc += 1
        for y in range(nk):
            x = gx[y]
            c = cc[x]
            if nc == cap_h and not patch:
                overflow = True
                nk = y          # the terms not evaluated get no force
                break
            nx = gn[y, 0]
            ny = gn[y, 1]
            nz = gn[y, 2]
            # rock material point velocity at P minus the surface's velocity at P
            rx = gP[y, 0] - pos[ir, 0]
            ry = gP[y, 1] - pos[ir, 1]
            rz = gP[y, 2] - pos[ir, 2]
            vx, vy, vz = point_velocity(vel, omega, ir, rx, ry, rz)
            vx -= fscr[y, 17]
            vy -= fscr[y, 18]
            vz -= fscr[y, 19]
            vn = vx * nx + vy * ny + vz * nz
            dl = r - gd[y]
            fe = fscr[y, 20]
            fa = fe             # the normal force applied here (elastic if exported)
            if patch:
                # friction: the patch's, shared by |c| fe; the patch's dashpot: a positive
                # term's share c fe / spos of it, along its own normal at its own point
                e_el += c * elastic_energy(fe, dl, r, pr)
                tt = abs(c * fe) * tfac
                g0 = tt * t0
                g1 = tt * t1
                g2 = tt * t2
                if pdash and c > 0:
                    share = c * fe / spos
                    if dexp:
                        if nd == dP.shape[0] or ne + 3 > dN.shape[0]:
                            overflow = True
                        else:
                            _dashpot_row(dP, dI, nd, ir, gP[y, 0], gP[y, 1], gP[y, 2], nx,
                                         ny, nz, share * patch_dashpot(Fel, 1.0, r, ms, pr),
                                         share * Fel)
                            ne = _dashpot_nodes(dW, dN, ne, cnd, cw, x, 1.0)
                            dI[nd, 2] = ne
                            nd += 1
                    else:
                        fd = share * patch_dashpot(Fel, -vn, r, ms, pr)
                        if fd < -share * Fel:
                            fd = -share * Fel      # a dashpot never pulls
                        fa = fe + fd / c
                        acc[0] += fd * (-vn) * dt  # >= 0
            else:
                o = hist[y]
                if o >= 0:
                    _continue_spring(nh_xi, nc, h_key, h_xi, o, c, acc)
                else:
                    nh_xi[nc, :] = 0.0
                    if c > 0 and -vn > max_rate:
                        max_rate = -vn
                fn = damped_normal(fe, dl, -vn, r, ms, pr)
                if dexp and has_dashpot(pr):
                    if nd == dP.shape[0] or ne + 3 > dN.shape[0]:
                        overflow = True
                    else:
                        _dashpot_row(dP, dI, nd, ir, gP[y, 0], gP[y, 1], gP[y, 2], nx, ny,
                                     nz, c * patch_dashpot(fe, 1.0, r, ms, pr), c * fe)
                        ne = _dashpot_nodes(dW, dN, ne, cnd, cw, x, 1.0)
                        dI[nd, 2] = ne
                        nd += 1
                else:
                    fa = fn
                    acc[0] += c * (fn - fe) * (-vn) * dt
                f0, f1, f2, d_t, e_t = tangential_force(
                    fn, dl, r, vx - vn * nx, vy - vn * ny, vz - vn * nz,
                    nx, ny, nz, nh_xi[nc], pr, dt)
                acc[1] += c * d_t
                e_el += c * (elastic_energy(fe, dl, r, pr) + e_t)
                g0 = c * f0
                g1 = c * f1
                g2 = c * f2
                _history_row(nh_key, nh_n, nc, ck[x, 0], ck[x, 1], ck[x, 2], ck[x, 3], c,
                             nx, ny, nz)
                nc += 1
            if c < 0:
                nneg += 1
            net += c
            nterms += 1
            cf = c * fa
            Fx = cf * nx + g0
            Fy = cf * ny + g1
            Fz = cf * nz + g2
            add_force_at(force, torque, ir, rx, ry, rz, Fx, Fy, Fz)
            for k in range(3):
                node = cnd[x, k]
                w = cw[x, k]
                if node < 0 or w == 0.0:
                    continue
                node_force[node, 0] -= w * Fx
                node_force[node, 1] -= w * Fy
                node_force[node, 2] -= w * Fz
                acc[3] -= w * (Fx * V[node, 0] + Fy * V[node, 1] + Fz * V[node, 2]) * dt
                if nt < cap_t:
                    touched_new[nt] = node
                    nt += 1
                else:
                    overflow = True
        nh_off[s + 1] = nc
    acc[2] = e_el
    if nks < 0:
        overflow = True
        nks = 0
    return nterms, nt, max_rate, overflow, nneg, net, nd, nks


@numba.njit(cache=True)
def _patch_history(h_key, h_xi, h0, nold):
    """The old history row a patch's friction spring continues: the sphere's old patch
    spring, else its positive spring of the most stored energy (-1: none)."""
    best = -1
    e_best = -1.0
    for o in range(h0, h0 + nold):
        if h_key[o, 0] == PATCH:
            return o
        if h_key[o, 4] > 0 and h_key[o, 4] * h_xi[o, 3] > e_best:
            e_best = h_key[o, 4] * h_xi[o, 3]
            best = o
    return best


@numba.njit(cache=True)
def _continue_spring(nh_xi, k, h_key, h_xi, o, c, acc):
    """New history row k continues old row o with coefficient c: its stored energy counted
    c / c_old times, the difference booked as friction dissipation (acc[1])."""
    if h_key[o, 4] != c:
        acc[1] += (h_key[o, 4] - c) * h_xi[o, 3]
    nh_xi[k, 0] = h_xi[o, 0]
    nh_xi[k, 1] = h_xi[o, 1]
    nh_xi[k, 2] = h_xi[o, 2]
    nh_xi[k, 3] = h_xi[o, 3]


@numba.njit(cache=True)
def _history_row(nh_key, nh_n, k, kind, a, b, tri, c, nx, ny, nz):
    """New history row k: key (kind, a, b, tri, coefficient c), normal n."""
    nh_key[k, 0] = kind
    nh_key[k, 1] = a
    nh_key[k, 2] = b
    nh_key[k, 3] = tri
    nh_key[k, 4] = c
    nh_n[k, 0] = nx
    nh_n[k, 1] = ny
    nh_n[k, 2] = nz


# the exported dashpots (triangle_contacts with dexp): float rows dsf = [P (3), n (3), c, F_e]
# per dashpot then one weight per node entry; int rows dsi = [rock, first entry, end entry]
# per dashpot then one node id per entry. Capacity: cap dashpots and 3 cap entries. Then the
# exported node stiffness blocks, one per (term, node): floats [Hxx, Hyy, Hzz, Hxy, Hxz, Hyz]
# (N/m), ints [node, rock]; 3 cap of them.
DASH_F = 8
DASH_I = 3
STIFF_F = 6
STIFF_I = 2


def new_dashpot_buffers(cap):
    """(dsf, dsi) for at most cap dashpots and 3 cap node stiffness blocks."""
    return (np.zeros(cap * (DASH_F + 3 + 3 * STIFF_F)),
            np.zeros(cap * (DASH_I + 3 + 3 * STIFF_I), np.int64))


@numba.njit(cache=True)
def buffer_cap(dsi):
    """The dashpot capacity cap of an export buffer pair."""
    return dsi.shape[0] // (DASH_I + 3 + 3 * STIFF_I)


@numba.njit(cache=True)
def dashpot_views(dsf, dsi):
    """(P_n_c_F (cap, 8), weights (3 cap,), rock_first_end (cap, 3), nodes (3 cap,))."""
    cap = buffer_cap(dsi)
    a = cap * DASH_F
    b = cap * DASH_I
    return (dsf[:a].reshape((cap, DASH_F)), dsf[a:a + 3 * cap], dsi[:b].reshape((cap, DASH_I)),
            dsi[b:b + 3 * cap])


@numba.njit(cache=True)
def stiffness_views(dsf, dsi):
    """(blocks (3 cap, 6) N/m, node_rock (3 cap, 2)) of the exported node stiffness."""
    cap = buffer_cap(dsi)
    a = cap * (DASH_F + 3)
    b = cap * (DASH_I + 3)
    return (dsf[a:a + 3 * cap * STIFF_F].reshape((3 * cap, STIFF_F)),
            dsi[b:b + 3 * cap * STIFF_I].reshape((3 * cap, STIFF_I)))


@numba.njit(cache=True)
def _stiffness_blocks(ks, ki, nks, X, cnd, cw, x, kind, coef, n, d, fe, kn, ir, D, H):
    """Append coef (kn w^2 n n^T - fe d2d/dx_j2) for each node j of feature x
    (dem.contact_hessian; D, H (3, 3) scratch); returns the new count, or -1 when ks is
    full."""
    k = 3 if kind == FACE else (2 if kind == EDGE else 1)
    for j in range(k):
        node = cnd[x, j]
        w = cw[x, j]
        if node < 0 or w == 0.0:
            continue
        if nks == ks.shape[0]:
            return -1
        distance_hessian(X, cnd[x], k, j, n, d, w, D)
        H[:, :] = 0.0
        add_node_block(H, coef, kn, fe, w, n, D)
        ks[nks, 0] = H[0, 0]
        ks[nks, 1] = H[1, 1]
        ks[nks, 2] = H[2, 2]
        ks[nks, 3] = H[0, 1]
        ks[nks, 4] = H[0, 2]
        ks[nks, 5] = H[1, 2]
        ki[nks, 0] = node
        ki[nks, 1] = ir
        nks += 1
    return nks


@numba.njit(cache=True)
def _dashpot_row(dP, dI, k, rock, Px, Py, Pz, nx, ny, nz, c, fe):
    """Dashpot k: on rock at P along the unit normal n (towards the rock), coefficient c
    (N s/m), elastic normal force fe (N, >= 0: the dashpot may pull back at most that)."""
    dP[k, 0] = Px
    dP[k, 1] = Py
    dP[k, 2] = Pz
    dP[k, 3] = nx
    dP[k, 4] = ny
    dP[k, 5] = nz
    dP[k, 6] = c
    dP[k, 7] = fe
    dI[k, 0] = rock
    dI[k, 1] = dI[k - 1, 2] if k > 0 else 0


@numba.njit(cache=True)
def _dashpot_nodes(dW, dN, ne, cnd, cw, x, scale):
    """Append the nodes of feature x with weights scale x w_k; returns the new entry count."""
    for k in range(3):
        node = cnd[x, k]
        w = cw[x, k]
        if node < 0 or w == 0.0:
            continue
        dN[ne] = node
        dW[ne] = scale * w
        ne += 1
    return ne
