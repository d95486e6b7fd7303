"""Broad phase: uniform cell grids and Verlet (skin) pair lists.

Sphere-triangle: a pair list of all (sphere, triangle) pairs closer than r + skin is built by
binning the SPHERES in a uniform grid (cell >= 2 (r_max + skin)) and querying the bounding box
of each triangle that has a node near the spheres (node -> triangle adjacency, see
build_sphere_triangle_pairs).  The list stays valid while (largest sphere displacement) + (largest node
displacement) since the build is below the skin, because the distance between a sphere centre
and any point of a triangle changes by at most that sum; the per-step check costs one pass over
the nodes and the spheres (streaming, no gathers) and the narrow phase only touches the listed
pairs.  So a step costs O(spheres + nodes) for the check and O(pairs) for contacts, and a
rebuild O(spheres + nodes + triangles near the spheres).

Sphere-sphere (different rocks): a fresh cell list every step over all spheres, searched over
the 27 neighbouring cells (cell >= the largest sphere diameter).
"""
import math

import numba
import numpy as np

from .triangle_geometry import point_triangle_distance2

# the Verlet margin of a sphere with no triangle within r + FAR skin at a build, in skins (the
# others have one skin): see build_sphere_triangle_pairs and pair_list_valid; larger values
# make 'far' rarer and saved nothing (measured: 2, 3, 4)
FAR = 2.0


@numba.njit(cache=True)
def _grid(sph_x, sph_r, pad):
    """Bin spheres in a uniform grid. Returns (lo (3,), h, n (3,), cell_start, cell_items)."""
    ns = sph_x.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = 1e300
        hi[a] = -1e300
    rmax = 0.0
    for s in range(ns):
        rmax = max(rmax, sph_r[s])
        for a in range(3):
            lo[a] = min(lo[a], sph_x[s, a])
            hi[a] = max(hi[a], sph_x[s, a])
    h = 2.0 * (rmax + pad)
    ext = max(hi[0] - lo[0], max(hi[1] - lo[1], hi[2] - lo[2]))
    # cap the cell count so a widely spread set of rocks does not allocate a huge grid
    h = max(h, ext / 64.0)
    n = np.empty(3, dtype=np.int64)
    for a in range(3):
        n[a] = int((hi[a] - lo[a]) / h) + 1
    ncell = n[0] * n[1] * n[2]
    cell_of = np.empty(ns, dtype=np.int64)
    cell_start = np.zeros(ncell + 1, dtype=np.int64)
    for s in range(ns):
        i = min(int((sph_x[s, 0] - lo[0]) / h), n[0] - 1)
        j = min(int((sph_x[s, 1] - lo[1]) / h), n[1] - 1)
        k = min(int((sph_x[s, 2] - lo[2]) / h), n[2] - 1)
        c = (i * n[1] + j) * n[2] + k
        cell_of[s] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    items = np.empty(ns, dtype=np.int64)
    for s in range(ns):
        c = cell_of[s]
        items[fill[c]] = s
        fill[c] += 1
    return lo, h, n, cell_start, items, rmax


@numba.njit(cache=True)
def build_sphere_triangle_pairs(sph_x, sph_r, X, tris, skin, X0, edge0, nt_off, nt_tri, stamp,
                                stamp_value):
    """All (sphere, triangle) pairs with distance < r + skin (m), and which spheres are far:
    no triangle within r + FAR skin.

    Only triangles touching a node near the spheres are examined, found through the node ->
    triangle adjacency nt_off/nt_tri, so the cost is one streaming pass over the nodes plus the
    nearby triangles, not a pass over all triangles.  Exactness: a triangle that reaches the
    spheres' box (grown by r_max + FAR skin) has all its nodes within its diameter of that
    box, and its diameter is at most edge0 + 2 max|X - X0| (edge0: longest edge in the
    reference configuration X0); so it has a node in the box grown by that bound.
    stamp (n_tri,) int64 scratch with values < stamp_value (marks visited triangles).
    A far sphere may move FAR skin before the list misses a contact of it (see
    pair_list_valid): with the rock's spin the fastest spheres are usually far from the
    surface, so this defers the next build.  'Far' is decided on bounding boxes (a lower bound
    of the distance), so a sphere is never taken for farther than it is.

    Returns (pair_off (n_s+1,), pair_tri (n_pairs,), far (n_s,) 0/1): the triangles of sphere
    s are pair_tri[pair_off[s]:pair_off[s+1]], in increasing triangle order."""
    ns = sph_x.shape[0]
    lo, h, n, cell_start, items, rmax = _grid(sph_x, sph_r, skin)
    extra = (FAR - 1.0) * skin
    reach = rmax + skin + extra
    d0 = max_displacement2(X, X0)
    grow = reach + edge0 + 2.0 * math.sqrt(d0)
    glo = np.empty(3)
    ghi = np.empty(3)
    for a in range(3):
        glo[a] = lo[a] - grow
        ghi[a] = lo[a] + n[a] * h + grow
    cap = 1024
    ps = np.empty(cap, dtype=np.int64)
    pt = np.empty(cap, dtype=np.int64)
    m = 0
    # the spheres' centres and reach r + skin in cell order: the query below reads them
    # contiguously
    cs = np.empty((ns, 4))
    for q in range(ns):
        s = items[q]
        cs[q, 0] = sph_x[s, 0]
        cs[q, 1] = sph_x[s, 1]
        cs[q, 2] = sph_x[s, 2]
        cs[q, 3] = sph_r[s] + skin
    far = np.ones(ns, dtype=np.int64)          # in cell order until the end
    gx0 = lo[0] - reach
    gy0 = lo[1] - reach
    gz0 = lo[2] - reach
    gx1 = lo[0] + n[0] * h + reach
    gy1 = lo[1] + n[1] * h + reach
    gz1 = lo[2] + n[2] * h + reach
    for node in range(X.shape[0]):
        if X[node, 0] < glo[0] or X[node, 0] > ghi[0] or X[node, 1] < glo[1] or \
                X[node, 1] > ghi[1] or X[node, 2] < glo[2] or X[node, 2] > ghi[2]:
            continue
        for q0 in range(nt_off[node], nt_off[node + 1]):
            t = nt_tri[q0]
            if stamp[t] == stamp_value:
                continue
            stamp[t] = stamp_value
            n0 = tris[t, 0]
            n1 = tris[t, 1]
            n2 = tris[t, 2]
            x0 = min(X[n0, 0], min(X[n1, 0], X[n2, 0]))
            y0 = min(X[n0, 1], min(X[n1, 1], X[n2, 1]))
            z0 = min(X[n0, 2], min(X[n1, 2], X[n2, 2]))
            x1 = max(X[n0, 0], max(X[n1, 0], X[n2, 0]))
            y1 = max(X[n0, 1], max(X[n1, 1], X[n2, 1]))
            z1 = max(X[n0, 2], max(X[n1, 2], X[n2, 2]))
            if x0 > gx1 or y0 > gy1 or z0 > gz1 or x1 < gx0 or y1 < gy0 or z1 < gz0:
                continue
            # bounding sphere (centroid, radius rho): a centre farther than r + skin + rho
            # from the centroid is farther than r + skin from the triangle (the margin
            # 1e-9 keeps round-off from ever rejecting a pair the exact test takes)
            cx = (X[n0, 0] + X[n1, 0] + X[n2, 0]) / 3.0
            cy = (X[n0, 1] + X[n1, 1] + X[n2, 1]) / 3.0
            cz = (X[n0, 2] + X[n1, 2] + X[n2, 2]) / 3.0
            rho2 = 0.0
            for nd in (n0, n1, n2):
                rho2 = max(rho2, (X[nd, 0] - cx) ** 2 + (X[nd, 1] - cy) ** 2 +
                           (X[nd, 2] - cz) ** 2)
            rho = math.sqrt(rho2)
            i0 = max(int((x0 - reach - lo[0]) / h), 0)
            i1 = min(int((x1 + reach - lo[0]) / h), n[0] - 1)
            j0 = max(int((y0 - reach - lo[1]) / h), 0)
            j1 = min(int((y1 + reach - lo[1]) / h), n[1] - 1)
            k0 = max(int((z0 - reach - lo[2]) / h), 0)
            k1 = min(int((z1 + reach - lo[2]) / h), n[2] - 1)
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    for k in range(k0, k1 + 1):
                        c = (i * n[1] + j) * n[2] + k
                        for q in range(cell_start[c], cell_start[c + 1]):
                            px = cs[q, 0]
                            py = cs[q, 1]
                            pz = cs[q, 2]
                            lim = cs[q, 3]
                            lx = lim + extra
                            if px < x0 - lx or px > x1 + lx or py < y0 - lx or \
                                    py > y1 + lx or pz < z0 - lx or pz > z1 + lx:
                                continue
                            far[q] = 0
                            if px < x0 - lim or px > x1 + lim or py < y0 - lim or \
                                    py > y1 + lim or pz < z0 - lim or pz > z1 + lim:
                                continue
                            bs = (lim + rho) * (1.0 + 1e-9)
                            if (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2 > bs * bs:
                                continue
                            if point_triangle_distance2(px, py, pz, X, n0, n1, n2) < lim * lim:
                                ps, pt, m = _push_pair(ps, pt, m, items[q], t)
    off, tri = _csr_by_first(ps, pt, m, ns)
    far_s = np.empty(ns, dtype=np.int64)
    for q in range(ns):
        far_s[items[q]] = far[q]
    return off, tri, far_s


@numba.njit(cache=True)
def _push_pair(a, b, m, i, j):
    """Append the pair (i, j) to the buffers a, b holding m pairs (doubled when full)."""
    if m == a.shape[0]:
        a2 = np.empty(2 * m, dtype=np.int64)
        b2 = np.empty(2 * m, dtype=np.int64)
        a2[:m] = a[:m]
        b2[:m] = b[:m]
        a, b = a2, b2
    a[m] = i
    b[m] = j
    return a, b, m + 1


@numba.njit(cache=True)
def _csr_by_first(a, b, m, n):
    """The m pairs (a, b) as offsets (n+1,) and partners: the b of a = i are
    out[off[i]:off[i+1]], in increasing order (deterministic for the history lookups)."""
    off = np.zeros(n + 1, dtype=np.int64)
    for p in range(m):
        off[a[p] + 1] += 1
    for i in range(n):
        off[i + 1] += off[i]
    fill = off[:-1].copy()
    out = np.empty(m, dtype=np.int64)
    for p in range(m):
        out[fill[a[p]]] = b[p]
        fill[a[p]] += 1
    _sort_slices(off, out)
    return off, out


@numba.njit(cache=True)
def _sort_slices(off, vals):
    """Sort vals[off[s]:off[s+1]] in place for every s (insertion sort: short slices)."""
    for s in range(off.shape[0] - 1):
        for a in range(off[s] + 1, off[s + 1]):
            v = vals[a]
            b = a - 1
            while b >= off[s] and vals[b] > v:
                vals[b + 1] = vals[b]
                b -= 1
            vals[b + 1] = v


def node_triangle_adjacency(tris, n_nodes):
    """CSR node -> triangles: (off (n_nodes+1,), tri ids) (NumPy, built once)."""
    flat = tris.reshape(-1)
    order = np.argsort(flat, kind="stable")
    off = np.zeros(n_nodes + 1, dtype=np.int64)
    np.add.at(off, flat + 1, 1)
    return np.cumsum(off), (order // 3).astype(np.int64)


@numba.njit(cache=True, fastmath=True)
def any_moved(X, Xref, lim2):
    """True if any row of X is at squared distance >= lim2 (m^2) from Xref.
    Branch-free count so the loop vectorises (one streaming pass over the nodes)."""
    x = X.reshape(-1)
    y = Xref.reshape(-1)
    cnt = 0
    for i in range(X.shape[0]):
        d = (x[3 * i] - y[3 * i]) ** 2 + (x[3 * i + 1] - y[3 * i + 1]) ** 2 + \
            (x[3 * i + 2] - y[3 * i + 2]) ** 2
        cnt += d >= lim2
    return cnt > 0


@numba.njit(cache=True)
def pair_list_valid(sph_x, sph_ref, far, X, Xref, skin, bound, check_nodes):
    """The Verlet test of a sphere-triangle pair list (build_sphere_triangle_pairs) in one
    call: True while, for every sphere, its displacement since the build + the nodes'
    displacement < its margin (m): skin, or FAR skin for a far sphere.  The nodes'
    displacement is bound (m, a bound the caller knows) plus, if check_nodes, the largest
    node displacement from Xref."""
    near2 = 0.0
    far2 = 0.0
    for s in range(sph_x.shape[0]):
        d = (sph_x[s, 0] - sph_ref[s, 0]) ** 2 + (sph_x[s, 1] - sph_ref[s, 1]) ** 2 + \
            (sph_x[s, 2] - sph_ref[s, 2]) ** 2
        if far[s] != 0:
            far2 = d if d > far2 else far2
        else:
            near2 = d if d > near2 else near2
    rest = min(skin - math.sqrt(near2), FAR * skin - math.sqrt(far2)) - bound
    if not (rest > 0.0):
        return False
    if check_nodes and any_moved(X, Xref, rest * rest):
        return False
    return True


@numba.njit(cache=True)
def max_displacement2(X, Xref):
    """Largest squared displacement (m^2) of the rows of X (n,3) from Xref (C-contiguous).
    Four running maxima, so the passes overlap (1.6x faster on 10k nodes than one); a NaN
    row is skipped, as a comparison with it is false."""
    x = X.reshape(-1)
    y = Xref.reshape(-1)
    n = X.shape[0]
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    m3 = 0.0
    i = 0
    while i + 4 <= n:
        b = 3 * i
        e0 = (x[b] - y[b]) ** 2 + (x[b + 1] - y[b + 1]) ** 2 + (x[b + 2] - y[b + 2]) ** 2
        e1 = (x[b + 3] - y[b + 3]) ** 2 + (x[b + 4] - y[b + 4]) ** 2 + (x[b + 5] - y[b + 5]) ** 2
        e2 = (x[b + 6] - y[b + 6]) ** 2 + (x[b + 7] - y[b + 7]) ** 2 + (x[b + 8] - y[b + 8]) ** 2
        e3 = (x[b + 9] - y[b + 9]) ** 2 + (x[b + 10] - y[b + 10]) ** 2 + \
            (x[b + 11] - y[b + 11]) ** 2
        m0 = e0 if e0 > m0 else m0
        m1 = e1 if e1 > m1 else m1
        m2 = e2 if e2 > m2 else m2
        m3 = e3 if e3 > m3 else m3
        i += 4
    while i < n:
        b = 3 * i
        e0 = (x[b] - y[b]) ** 2 + (x[b + 1] - y[b + 1]) ** 2 + (x[b + 2] - y[b + 2]) ** 2
        m0 = e0 if e0 > m0 else m0
        i += 1
    return max(max(m0, m1), max(m2, m3))


@numba.njit(cache=True)
def find_sphere_pairs(sph_x, sph_r, sph_rock):
    """Touching sphere pairs (i < j) of different rocks, from a fresh cell list.

    Returns (off (n_s+1,), partner (n_pairs,)): the partners j > i of sphere i are
    partner[off[i]:off[i+1]], in increasing order."""
    ns = sph_x.shape[0]
    lo, h, n, cell_start, items, rmax = _grid(sph_x, sph_r, 0.0)
    cap = 256
    pj = np.empty(cap, dtype=np.int64)
    pi = np.empty(cap, dtype=np.int64)
    m = 0
    for s in range(ns):
        ci = min(int((sph_x[s, 0] - lo[0]) / h), n[0] - 1)
        cj = min(int((sph_x[s, 1] - lo[1]) / h), n[1] - 1)
        ck = min(int((sph_x[s, 2] - lo[2]) / h), n[2] - 1)
        for i in range(max(ci - 1, 0), min(ci + 2, n[0])):
            for j in range(max(cj - 1, 0), min(cj + 2, n[1])):
                for k in range(max(ck - 1, 0), min(ck + 2, n[2])):
                    c = (i * n[1] + j) * n[2] + k
                    for q in range(cell_start[c], cell_start[c + 1]):
                        t = items[q]
                        if t <= s or sph_rock[t] == sph_rock[s]:
                            continue
                        rr = sph_r[s] + sph_r[t]
                        d2 = (sph_x[s, 0] - sph_x[t, 0]) ** 2 + \
                            (sph_x[s, 1] - sph_x[t, 1]) ** 2 + (sph_x[s, 2] - sph_x[t, 2]) ** 2
                        if d2 < rr * rr:
                            pi, pj, m = _push_pair(pi, pj, m, s, t)
    return _csr_by_first(pi, pj, m, ns)
