"""Chain kinematics of the sliding cable: segment geometry, chain lengths, tensions, energy and
the nodal internal force, on plain arrays of the path nodes.

The path x_0 .. x_{n-1} has segments s = 0..n-2; ``seg_chain[s]`` is the chain of segment s
(chains are split at the friction nodes, see `element.SlidingCable`). Chain c holds the
unstretched length L_c and has the current length l_c = sum_{s in c} l_s, stretch
lam_c = l_c/L_c, 2nd PK stress S_c = S_pre + E (lam_c^2 - 1)/2 and axial force
N_c = A S_c lam_c [N]. The kernels write into caller-owned scratch arrays (no allocation).
"""
import math

from numba import njit


@njit(cache=True)
def segment_geometry(x, d, ls):
    """Segment unit vectors d[s] = (x[s+1]-x[s])/l_s and lengths ls[s]."""
    n = x.shape[0]
    for s in range(n - 1):
        dx = x[s + 1, 0] - x[s, 0]
        dy = x[s + 1, 1] - x[s, 1]
        dz = x[s + 1, 2] - x[s, 2]
        l = math.sqrt(dx * dx + dy * dy + dz * dz)
        ls[s] = l
        if l > 0.0:
            inv = 1.0 / l
            d[s, 0] = dx * inv
            d[s, 1] = dy * inv
            d[s, 2] = dz * inv
        else:  # coincident nodes: no direction, no force contribution
            d[s, 0] = 0.0
            d[s, 1] = 0.0
            d[s, 2] = 0.0


@njit(cache=True)
def chain_lengths(ls, seg_chain, lc):
    for c in range(lc.shape[0]):
        lc[c] = 0.0
    for s in range(ls.shape[0]):
        lc[seg_chain[s]] += ls[s]


@njit(cache=True)
def chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap):
    """Tension N_c = A (S_pre + E eps) lam and kap_c = -dN_c/dL_c (>= 0 when taut)."""
    for c in range(Lc.shape[0]):
        if Lc[c] <= 0.0:      # degenerate (no rope left in the chain): no force
            N[c] = 0.0
            kap[c] = 0.0
            continue
        lam = lc[c] / Lc[c]
        S = spre + 0.5 * E * (lam * lam - 1.0)
        if nocomp and S <= 0.0:
            N[c] = 0.0
            kap[c] = 0.0
        else:
            N[c] = A * S * lam
            kap[c] = A * (spre + 0.5 * E * (3.0 * lam * lam - 1.0)) * lam / Lc[c]


@njit(cache=True)
def chain_energy(l, L, A, E, spre, nocomp):
    if L <= 0.0:
        return 0.0
    lam = l / L
    S = spre + 0.5 * E * (lam * lam - 1.0)
    if nocomp and S <= 0.0:
        return 0.0
    return A * L * S * S / (2.0 * E)


@njit(cache=True)
def nodal_internal_force(x, seg_chain, Lc, A, E, spre, nocomp, d, ls, lc, N, kap, out):
    n = x.shape[0]
    segment_geometry(x, d, ls)
    chain_lengths(ls, seg_chain, lc)
    chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap)
    for k in range(3):
        out[0, k] = -N[seg_chain[0]] * d[0, k]
    for i in range(1, n - 1):
        na = N[seg_chain[i - 1]]
        nb = N[seg_chain[i]]
        for k in range(3):
            out[i, k] = na * d[i - 1, k] - nb * d[i, k]
    nl = N[seg_chain[n - 2]]
    for k in range(3):
        out[n - 1, k] = nl * d[n - 2, k]
