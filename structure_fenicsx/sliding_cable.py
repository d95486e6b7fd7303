"""Sliding cable element with order-independent stick/slip friction at its nodes.

Only numpy and numba are imported, so this module can be tested without dolfinx.  It works
on plain ``(n, 3)`` arrays of the cable's *path* nodes; mapping to and from global nodes
(and MPI) is the caller's business.

See :class:`SlidingCable` for the model.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

__all__ = ["SlidingCable", "benchmark"]

_BISECTOR = 0
_RESULTANT = 1


# --------------------------------------------------------------------------------------
# numba kernels (plain arrays; no allocation except where noted)
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _geometry(x, d, ls):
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
def _chain_lengths(ls, seg_chain, lc):
    for c in range(lc.shape[0]):
        lc[c] = 0.0
    for s in range(ls.shape[0]):
        lc[seg_chain[s]] += ls[s]


@njit(cache=True)
def _chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap):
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
def _energy_one(l, L, A, E, spre, nocomp):
    if L <= 0.0:
        return 0.0
    lam = l / L
    S = spre + 0.5 * E * (lam * lam - 1.0)
    if nocomp and S <= 0.0:
        return 0.0
    return A * L * S * S / (2.0 * E)


@njit(cache=True)
def _internal_force(x, seg_chain, Lc, A, E, spre, nocomp, d, ls, lc, N, kap, out):
    n = x.shape[0]
    _geometry(x, d, ls)
    _chain_lengths(ls, seg_chain, lc)
    _chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap)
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


@njit(cache=True)
def _log_ratio_limit(mode, mu, d, p):
    """beta = ln(r*) with r* the largest tension ratio N_a/N_b the node holds.

    bisector:  N_a - N_b <= mu (N_a + N_b) sin(theta/2)    ->  r* = (1 + mu s)/(1 - mu s)
    resultant: N_a - N_b <= mu |N_a e_a - N_b e_b|          ->  (1-mu^2) r^2 - 2(1-mu^2 c) r
                                                                 + (1-mu^2) = 0
    Both limits are homogeneous of degree one in the tensions, so the friction law is a
    fixed bound on |ln N_a - ln N_b| at fixed geometry.  Returns inf if the node can never
    slip (mu s >= 1, resp. mu >= 1).
    """
    s2 = 0.0
    c = 0.0
    for j in range(3):
        t = d[p - 1, j] - d[p, j]
        s2 += t * t
        c += d[p - 1, j] * d[p, j]
    if mode == 0:
        ms = mu * 0.5 * math.sqrt(s2)
        if ms >= 1.0:
            return math.inf
        return math.log((1.0 + ms) / (1.0 - ms))
    m2 = mu * mu
    if m2 >= 1.0:
        return math.inf
    a = 1.0 - m2
    b = 1.0 - m2 * c
    disc = b * b - a * a
    if disc < 0.0:
        disc = 0.0
    return math.log((b + math.sqrt(disc)) / a)


@njit(cache=True)
def _fric_u_phi(l, L, A, E, spre, g):
    """Friction tension of a chain, P = max(N, 0) + g/L (L > 0), as (ln P, -d ln P/dL, P).

    ``g/L`` is a "ghost" tension of order 1e-13 EA (g = 1e-13 EA L_ref,c): it makes P
    strictly decreasing in L with P -> inf as L -> 0 and P -> 0 as L -> inf, so the
    log-tension u = ln P is finite for slack chains, the convex problem of `_return_map`
    is strictly convex and coercive, and L_c = 0 is a barrier (a chain is never drained to
    zero rope).  It is far below any physical tension and does not enter the forces.
    """
    lam = l / L
    S = spre + 0.5 * E * (lam * lam - 1.0)
    P = g / L
    dP = g / (L * L)
    if S > 0.0:
        P += A * S * lam
        dP += A * (spre + 0.5 * E * (3.0 * lam * lam - 1.0)) * lam / L
    return math.log(P), dP / P, P


@njit(cache=True)
def _fric_inverse(l, u, A, E, spre, g):
    """Inverse of `_fric_u_phi`: the unstretched length L > 0 with ln P(L) = u, and dL/du.

    With y = 1/L: P = max(a1 y + a3 y^3, 0) + g y, a1 = A (S_pre - E/2) l, a3 = A E l^3/2,
    strictly increasing in y; the taut branch is solved by Newton from an upper bound
    (convex increasing: monotone convergence)."""
    T = math.exp(u)
    a3 = 0.5 * A * E * l * l * l
    if a3 <= 0.0:                              # zero-length chain: only the ghost
        L = g / T
        return L, -L
    r = 1.0 - 2.0 * spre / E
    if r > 0.0:
        # slack below y_s = sqrt(r)/l; taut branch in z = y - y_s >= 0 (no cancellation):
        # N = a3 (y_s + z) z (2 y_s + z) = a3 (2 y_s^2 z + 3 y_s z^2 + z^3)
        ys = math.sqrt(r) / l
        if T <= g * ys:
            L = g / T
            return L, -L
        z = (T / a3) ** (1.0 / 3.0)
        z2 = T / (2.0 * a3 * ys * ys)
        if z2 < z:
            z = z2                             # q(z) >= 0: Newton converges from above
        for _ in range(200):
            q = a3 * z * (2.0 * ys * ys + z * (3.0 * ys + z)) + g * (ys + z) - T
            if q <= 0.0:
                break
            dq = a3 * (2.0 * ys * ys + z * (6.0 * ys + 3.0 * z)) + g
            dz = q / dq
            if not (dz > 1e-16 * z):
                break
            z -= dz
        dq = a3 * (2.0 * ys * ys + z * (6.0 * ys + 3.0 * z)) + g
        y = ys + z
    else:
        # never slack (S_pre >= E/2): P = a1 y + a3 y^3 + g y with a1 >= 0
        b1 = A * (spre - 0.5 * E) * l + g
        y = (T / a3) ** (1.0 / 3.0)
        if T / b1 < y:
            y = T / b1
        for _ in range(200):
            q = a3 * y * y * y + b1 * y - T
            if q <= 0.0:
                break
            dq = 3.0 * a3 * y * y + b1
            dy = q / dq
            if not (dy > 1e-16 * y):
                break
            y -= dy
        dq = 3.0 * a3 * y * y + b1
    L = 1.0 / y
    return L, -(L * L) * T / dq


@njit(cache=True)
def _kkt(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh):
    """Largest violation of the friction law (in log-tension units) of the transfers delta
    at the chain lengths Lc, beyond what round-off resolves: a node's violation v counts
    only above (phi_a + phi_b) res + nres (1/P_a + 1/P_b), res = the round-off of an
    unstretched length, nres = that of a tension computed from a strain (ln P cannot be
    resolved better at a nearly slack or a drained chain, where phi = -d ln P/dL or 1/P
    is huge); inf if some L_c is not positive and finite."""
    C = Lc.shape[0]
    for c in range(C):
        if not (Lc[c] > 0.0 and Lc[c] < math.inf):
            return math.inf
        uc, pc, Pc = _fric_u_phi(lc[c], Lc[c], A, E, spre, gch[c])
        u[c] = uc
        phi[c] = pc
        P[c] = Pc
    worst = 0.0
    for k in range(C - 1):
        h = u[k] - u[k + 1]
        hh[k] = h
        bk = beta[k]
        if bk == math.inf:
            if delta[k] != 0.0:
                return math.inf
            continue
        if delta[k] == 0.0:
            v = abs(h) - bk
        elif delta[k] > 0.0:
            v = abs(h - bk)
        else:
            v = abs(h + bk)
        v -= (phi[k] + phi[k + 1]) * res + nres * (1.0 / P[k] + 1.0 / P[k + 1])
        if v > worst:
            worst = v
    return worst


@njit(cache=True)
def _dp_eval(k, u, lc, L0, beta, vstar, A, E, spre, gch):
    """Derivative D_k(u) of the DP message of chain k (and dD/du < 0, length scale)."""
    f = 0.0
    df = 0.0
    sc = 0.0
    j = k
    w = u
    while True:
        L, dL = _fric_inverse(lc[j], w, A, E, spre, gch[j])
        f += L - L0[j]
        df += dL
        sc += L + L0[j]
        if j == 0:
            break
        b = beta[j - 1]
        if b == math.inf:
            break
        if w + b < vstar[j - 1]:
            w = w + b
        elif w - b > vstar[j - 1]:
            w = w - b
        else:
            break
        j -= 1
    return f, df, sc


@njit(cache=True)
def _dp_solve(lc, L0, beta, A, E, spre, gch, vstar, uu, slip, delta, Lam, wgt, warm):
    """Exact dynamic programming on the dual of the return-mapping problem (guaranteed).

    Dual: maximise sum_c g_c(u_c), g_c' = Lam_c(u_c) - L0_c (Lam_c the inverse of the
    friction tension law, strictly decreasing), subject to |u_k - u_{k+1}| <= beta_k.  On a
    path this is solved by a forward pass of 1-D concave messages (the maximiser v*_k of
    message k is the root of a monotone function: bracketing + safeguarded Newton) and a
    backward pass u_k = clip(v*_k, u_{k+1} - beta_k, u_{k+1} + beta_k).  Primal recovery:
    L_c = Lam_c(u_c), stick (delta_k = 0) where the clip is inactive, transfers by
    cumulative sums.  With ``warm`` the search for v*_k starts at the previous step's v*_k
    (held in vstar on entry) with a short first bracket: the maximisers move little per step.
    Returns False only if a root could not be bracketed."""
    C = L0.shape[0]
    m = C - 1
    ok = True
    for k in range(C):
        if warm and -700.0 < vstar[k] < 700.0:
            u0 = vstar[k]
            step = 1e-2
        else:
            u0, _, _ = _fric_u_phi(lc[k], L0[k], A, E, spre, gch[k])
            step = 1.0
        f, df, sc = _dp_eval(k, u0, lc, L0, beta, vstar, A, E, spre, gch)
        if f == 0.0:
            vstar[k] = u0
            continue
        # bracket [lo, hi] with D(lo) > 0 > D(hi) (D decreasing)
        if f > 0.0:
            lo = u0
            hi = u0 + step
            while True:
                if hi > 700.0:
                    hi = 700.0
                fh, dfh, sch = _dp_eval(k, hi, lc, L0, beta, vstar, A, E, spre, gch)
                if fh <= 0.0 or hi >= 700.0:
                    break
                lo = hi
                step *= 2.0
                hi = u0 + step
            if fh > 0.0:
                ok = False
            u, f, df = hi, fh, dfh
        else:
            hi = u0
            lo = u0 - step
            while True:
                if lo < -700.0:
                    lo = -700.0
                fl, dfl, scl = _dp_eval(k, lo, lc, L0, beta, vstar, A, E, spre, gch)
                if fl >= 0.0 or lo <= -700.0:
                    break
                hi = lo
                step *= 2.0
                lo = u0 - step
            if fl < 0.0:
                ok = False
            u, f, df = lo, fl, dfl
        fold = math.inf
        for _ in range(300):
            if f == 0.0 or hi - lo <= 4e-16 * (1.0 + abs(u)):
                break
            un = u - f / df if df < 0.0 else 0.5 * (lo + hi)
            if not (lo < un < hi) or abs(f) > 0.5 * fold:
                un = 0.5 * (lo + hi)
            fold = abs(f)
            u = un
            f, df, sc = _dp_eval(k, u, lc, L0, beta, vstar, A, E, spre, gch)
            if f > 0.0:
                lo = u
            elif f < 0.0:
                hi = u
            if abs(f) <= 1e-16 * sc:
                break
        vstar[k] = u
    uu[C - 1] = vstar[C - 1]
    for k in range(m - 1, -1, -1):
        b = beta[k]
        if uu[k + 1] + b < vstar[k]:
            uu[k] = uu[k + 1] + b
            slip[k] = 1
        elif uu[k + 1] - b > vstar[k]:
            uu[k] = uu[k + 1] - b
            slip[k] = -1
        else:
            uu[k] = vstar[k]
            slip[k] = 0
    # primal recovery; the root residual of each group of chains joined by slipping
    # nodes is spread in proportion to -dL/du (a common shift of its log-tensions)
    for c in range(C):
        L, dL = _fric_inverse(lc[c], uu[c], A, E, spre, gch[c])
        Lam[c] = L
        wgt[c] = -dL
    a = 0
    for c in range(C):
        if c == C - 1 or slip[c] == 0:          # group a..c ends at chain c
            R = 0.0
            W = 0.0
            for j in range(a, c + 1):
                R += Lam[j] - L0[j]
                W += wgt[j]
            if W > 0.0:
                for j in range(a, c + 1):
                    Lam[j] -= R * (wgt[j] / W)
            a = c + 1
    acc = 0.0
    for k in range(m):
        acc += Lam[k] - L0[k]
        if slip[k] != 0 and acc * slip[k] > 0.0:
            delta[k] = acc
        else:
            delta[k] = 0.0
            acc = 0.0
    return ok


@njit(cache=True)
def _group_root(a, b, lc, L0, A, E, spre, gch, off, Lam, wgt, u0):
    """Tension of the group of chains a..b joined by slipping nodes (u_j = u + off[j]).

    Root in u of F(u) = sum_j Lam_j(u + off_j) - L0_j (Lam_j the inverse friction law,
    `_fric_inverse`).  F is convex and decreasing in the tension T = e^u (Lam_j is convex
    in P_j, taut and slack branch alike), so Newton in T converges monotonically from
    below; from above its step lands below the root (or at T <= 0), and is then raised to
    the rigorous lower bound T_lo = sum_j g_j e^(-off_j) / sum_j L0_j (Lam_j(P) >= g_j/P).
    Writes Lam[a..b] (rope-conserving to round-off) and wgt = -dL/du; returns u."""
    G = 0.0
    S0 = 0.0
    for j in range(a, b + 1):
        G += gch[j] * math.exp(-off[j])
        S0 += L0[j]
    lo = math.log(G / S0)           # F(lo) >= 0
    u = u0 if u0 > lo else lo
    fresh = False                   # Lam, wgt hold the values at u
    for _ in range(100):
        F = 0.0
        Fu = 0.0
        sc = 0.0
        for j in range(a, b + 1):
            L, dL = _fric_inverse(lc[j], u + off[j], A, E, spre, gch[j])
            Lam[j] = L
            wgt[j] = -dL
            F += L - L0[j]
            Fu += dL
            sc += L + L0[j]
        fresh = True
        if F == 0.0 or abs(F) <= 1e-16 * sc or not (Fu < 0.0):
            break
        x = -F / Fu                 # u-Newton step; the T-Newton step is log(1 + x)
        if F > 0.0:
            lo = u
            un = u + math.log1p(x)  # monotone from below
            if not (un > u + 4e-16 * (1.0 + abs(u))):
                break               # no more progress (round-off)
        else:
            un = u + math.log1p(x) if x > -1.0 else lo
            if un < lo:
                un = lo
            if not (un < u):
                break
        u = un
        fresh = False
    R = 0.0
    W = 0.0
    for j in range(a, b + 1):
        if not fresh:
            L, dL = _fric_inverse(lc[j], u + off[j], A, E, spre, gch[j])
            Lam[j] = L
            wgt[j] = -dL
        R += Lam[j] - L0[j]
        W += wgt[j]
    if W > 0.0:
        for j in range(a, b + 1):
            Lam[j] -= R * (wgt[j] / W)
    return u


@njit(cache=True)
def _as_solve(lc, L0, beta, A, E, spre, gch, res, nres, state, delta, uu, off, Lam, wgt,
              chg, maxas, nfull):
    """Active-set iteration with exact per-group tensions (start: slip pattern ``state``).

    For a slip pattern the chains joined by slipping nodes form groups whose log-tensions
    differ by the fixed +-beta_k; each group's tension is one monotone 1-D root
    (`_group_root`), the transfers follow by cumulative sums.  The pattern is then
    corrected (primal-dual rule: a stick node with |u_k - u_k+1| > beta_k slips, a slipping
    node whose transfer has the wrong sign sticks, unless that transfer is below the
    round-off ``res`` [m] of a length; after ``nfull`` rounds only the worst violation per
    round).  The tests are exact (no tolerance on |u_k - u_k+1| - beta_k): in the all-slack
    regime the KKT allowance is O(1) in log units and would accept other patterns, which
    move slack rope by up to ~1 mm.  Unlike the Newton in the transfers, no step linearises
    ln P across the slack/taut kink.  The caller still runs the full KKT check.  Returns
    the number of rounds, -1 if no consistent pattern was found within ``maxas`` rounds."""
    C = L0.shape[0]
    m = C - 1
    for k in range(m):
        if beta[k] == math.inf:
            state[k] = 0
        chg[k] = 1
    for c in range(C):
        uu[c] = math.nan
    for it in range(maxas):
        a = 0
        for c in range(C):
            if c == m or state[c] == 0:
                same = it > 0           # pattern of nodes a-1..c unchanged: keep
                for k in range(max(a - 1, 0), min(c + 1, m)):
                    if chg[k] != 0:
                        same = False
                if not same:
                    off[c] = 0.0
                    for j in range(c - 1, a - 1, -1):
                        off[j] = off[j + 1] + state[j] * beta[j]
                    u0 = uu[c]          # last round's value at the group end, if any
                    if not (u0 == u0):
                        # first guess: one Newton step in u from the trial lengths
                        s1 = 0.0
                        s2 = 0.0
                        for j in range(a, c + 1):
                            uj, pj, _p = _fric_u_phi(lc[j], L0[j], A, E, spre, gch[j])
                            s1 += (uj - off[j]) / pj
                            s2 += 1.0 / pj
                        u0 = s1 / s2
                    ur = _group_root(a, c, lc, L0, A, E, spre, gch, off, Lam, wgt, u0)
                    for j in range(a, c + 1):
                        uu[j] = ur + off[j]
                a = c + 1
        acc = 0.0
        best = -1
        bestv = 0.0
        nviol = 0
        for k in range(m):
            chg[k] = 0
            st = state[k]
            acc += Lam[k] - L0[k]
            if st == 0:
                delta[k] = 0.0
                acc = 0.0
                v = abs(uu[k] - uu[k + 1]) - beta[k]
            else:
                delta[k] = acc
                v = -1.0
                if acc * st < 0.0:
                    if abs(acc) <= res:
                        delta[k] = 0.0  # round-off: a stick at the limit
                    else:
                        v = abs(acc) * (1.0 / wgt[k] + 1.0 / wgt[k + 1])
            if v > 0.0:
                nviol += 1
                if v > bestv:
                    bestv = v
                    best = k
                chg[k] = 1              # marks a proposal
        if nviol == 0:
            return it + 1
        if it == maxas - 1:
            break
        # correct the pattern (after nfull rounds only the worst violation)
        for k in range(m):
            if chg[k] != 0:
                chg[k] = 0
                if it < nfull or k == best:
                    if state[k] == 0:
                        state[k] = 1 if uu[k] > uu[k + 1] else -1
                    else:
                        state[k] = 0
                    chg[k] = 1
    return -1


@njit(cache=True)
def _dchain(td, c, m):
    """Change of chain c's unstretched length for node transfers td (L_c = L0_c + td_c -
    td_c-1, m = number of friction nodes)."""
    dv = 0.0
    if c < m:
        dv += td[c]
    if c > 0:
        dv -= td[c - 1]
    return dv


@njit(cache=True)
def _set_L(L0, delta, Lc):
    C = L0.shape[0]
    m = C - 1
    for c in range(C):
        v = L0[c]
        if c < m:
            v += delta[c]
        if c > 0:
            v -= delta[c - 1]
        Lc[c] = v


@njit(cache=True)
def _return_map(x, seg_chain, fnode, fmu, mode, Lc, A, E, spre, nocomp, tol, maxit,
                d, ls, lc, N, kap, L0, delta, beta, u, phi, ta, tb, tc, td, state, warm,
                gch, hh, prop, nfull, P, vstar, slip, dpw, st0, maxas):
    """Simultaneous return mapping of all friction nodes (active-set Newton, DP fallback).

    Unknown delta[k]: unstretched rope moved through friction node k from chain k+1 into
    chain k in this update (k = 0..m-1, m = C-1); L_c = L0_c + delta_c - delta_{c-1}.
    With u_c = ln P_c (P_c = max(N_c, 0) + g_c/L_c, see `_fric_u_phi`) and beta_k from
    _log_ratio_limit, per node:
        stick   delta_k = 0  and  |u_k - u_{k+1}| <= beta_k
        slip    delta_k > 0  and  u_k - u_{k+1} = beta_k   (rope moves into chain k)
                delta_k < 0  and  u_{k+1} - u_k = beta_k.
    These are the optimality conditions of the strictly convex, coercive problem
        min  sum_c Phi_c(L_c) + sum_k beta_k |delta_k|,   Phi_c' = -u_c (increasing),
    (Phi_c' -> -inf as L_c -> 0: a barrier), so the solution is unique, has L_c > 0, and is
    independent of the node numbering.  Its Hessian is a tridiagonal M-matrix; a primal-dual
    active-set (semismooth Newton) method solves it.  The iterate is accepted only if it
    passes the full KKT check (`_kkt`).  If the Newton fails (typically chains slack in the
    trial state, where linearising ln P mispredicts the step by orders of magnitude), the
    active-set iteration with exact group tensions `_as_solve` is tried from the start
    pattern (``maxas`` rounds, 0: skip), then the exact dual dynamic programming
    `_dp_solve`, and if even that is not accepted the previous committed state is kept
    (no transfer).
    Returns (dissipated energy, friction work, iterations, converged); iterations is
    + 10000 + 100 * rounds if `_as_solve` ran, + 1e6 if the DP fallback ran, + 2e6 if the
    previous state was kept.
    Lc is overwritten with the new state; state[k] in {-1, 0, +1}.
    """
    C = Lc.shape[0]
    m = C - 1
    _geometry(x, d, ls)
    _chain_lengths(ls, seg_chain, lc)
    if m == 0:
        return 0.0, 0.0, 0, True
    Ltot = 0.0
    for c in range(C):
        Ltot += abs(Lc[c])
    res = 1e-15 * Ltot          # round-off of an unstretched chain length
    nres = 1e-15 * E * A        # round-off of a tension from a strain
    for k in range(m):
        beta[k] = _log_ratio_limit(mode, fmu[k], d, fnode[k])
        if not warm:
            state[k] = 0
        if state[k] == 0 or beta[k] == math.inf:
            delta[k] = 0.0
        # else: keep the previous step's transfer as the first iterate; slip rates are
        # smooth in time, and starting from no transfer leaves very stiff short chains
        # slack in the trial state, where the log-tension Newton needs many iterations
    for c in range(C):
        L0[c] = Lc[c]
    for k in range(m):
        st0[k] = state[k]
    converged = False
    it = 0
    for it in range(maxit + 1):
        _set_L(L0, delta, Lc)
        kkt = _kkt(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
        if kkt <= tol:
            converged = True
            break
        if it == maxit or not (kkt < math.inf):
            break
        if it >= 4 and kkt > 1.0:
            # still a tension ratio off by a factor e after 4 iterations: the Newton is stuck
            # (typically chains slack in the trial state); `_as_solve` below is cheaper
            break
        # active-set proposal (primal-dual rule); after a few iterations only the most
        # violating change is applied per iteration (prevents cycling)
        best = -1
        bestv = 0.0
        for k in range(m):
            h = hh[k]
            pp = phi[k] + phi[k + 1]
            bk = beta[k]
            st = state[k]
            if bk != math.inf:
                if warm and it == 0:
                    st = state[k]   # warm start: previous step's slip pattern
                else:
                    z = delta[k] + h / pp
                    if z > bk / pp:
                        st = 1
                    elif z < -bk / pp:
                        st = -1
                    else:
                        st = 0
                    if st * state[k] < 0:
                        st = 0      # a reversal passes through stick
            else:
                st = 0
            prop[k] = st
            if st != state[k]:
                if state[k] == 0:
                    v = abs(h) - bk
                else:
                    v = abs(delta[k]) * pp
                if v > bestv or best < 0:
                    bestv = v
                    best = k
        for k in range(m):
            if it < nfull or k == best:
                state[k] = prop[k]
        for k in range(m):
            h = hh[k]
            pp = phi[k] + phi[k + 1]
            bk = beta[k]
            st = state[k]
            if st == 0:
                ta[k] = 0.0
                tb[k] = 1.0
                tc[k] = 0.0
                td[k] = -delta[k]
            else:
                # rho = st*h - beta;  d u_c = phi_c (d delta_{c-1} - d delta_c);
                # row multiplied by st: symmetric M-matrix row of the convex problem
                rho = st * h - bk
                ta[k] = -phi[k]
                tb[k] = pp
                tc[k] = -phi[k + 1]
                td[k] = st * rho
        # Thomas algorithm (M-matrix: no pivoting needed); a degenerate pivot -> fallback
        bad = False
        for k in range(m):
            sc = abs(ta[k]) + abs(tb[k]) + abs(tc[k])
            if k > 0:
                w = ta[k] / tb[k - 1]
                tb[k] -= w * tc[k - 1]
                td[k] -= w * td[k - 1]
            if not (abs(tb[k]) > 1e-300 * sc):
                bad = True
                break
        if bad:
            break
        td[m - 1] /= tb[m - 1]
        for k in range(m - 2, -1, -1):
            td[k] = (td[k] - tc[k] * td[k + 1]) / tb[k]
        # step control: unstretched lengths stay positive, log-tensions change by <= 3
        alpha = 1.0
        for c in range(C):
            dv = _dchain(td, c, m)
            if dv < 0.0 and Lc[c] + alpha * dv <= 0.5 * Lc[c]:
                alpha = 0.5 * Lc[c] / (-dv)
            du = abs(phi[c] * dv)
            if du * alpha > 3.0:
                alpha = 3.0 / du
        # the same bound on the actual log-tensions: the linearisation of a slack chain
        # (phi ~ 1/L) badly under-predicts how fast it becomes taut again
        for _ in range(60):
            ok_step = True
            for c in range(C):
                dv = _dchain(td, c, m)
                if dv != 0.0:
                    ut, _p, _q = _fric_u_phi(lc[c], Lc[c] + alpha * dv, A, E, spre, gch[c])
                    if abs(ut - u[c]) > 3.0:
                        ok_step = False
                        break
            if ok_step:
                break
            alpha *= 0.5
        if not (alpha > 0.0):
            break
        for k in range(m):
            if state[k] == 0 and alpha == 1.0:
                delta[k] = 0.0
            else:
                delta[k] += alpha * td[k]
    if not converged and maxas > 0:
        # second try: active-set iteration with exact group tensions, from the start pattern
        for k in range(m):
            state[k] = st0[k]
        # (full pattern updates cycle in the all-slack cases: one change per round after
        # the first)
        nas = _as_solve(lc, L0, beta, A, E, spre, gch, res, nres, state, delta, u, P, N,
                        kap, prop, maxas, 1)
        it += 10000 + 100 * (nas if nas > 0 else maxas)
        if nas > 0:
            _set_L(L0, delta, Lc)
            kkt = _kkt(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
            if kkt <= tol:
                converged = True
    if not converged:
        # fallback: exact dual dynamic programming (same unique solution)
        _dp_solve(lc, L0, beta, A, E, spre, gch, vstar, u, slip, delta, N, kap, dpw[0] == 1)
        dpw[0] = 1
        it += 1000000
        _set_L(L0, delta, Lc)
        kkt = _kkt(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
        if kkt <= tol:
            converged = True
        elif not (kkt <= 1e-6):
            # not acceptable (cannot happen in exact arithmetic): keep the committed state
            for k in range(m):
                delta[k] = 0.0
            it += 1000000
    for k in range(m):
        state[k] = 1 if delta[k] > 0.0 else (-1 if delta[k] < 0.0 else 0)
    # committed state and energy bookkeeping
    _set_L(L0, delta, Lc)
    _chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap)
    diss = 0.0
    for c in range(C):
        diss += _energy_one(lc[c], L0[c], A, E, spre, nocomp) - \
            _energy_one(lc[c], Lc[c], A, E, spre, nocomp)
    fw = 0.0
    for k in range(m):
        if delta[k] != 0.0 and Lc[k] > 0.0 and Lc[k + 1] > 0.0:
            lam = 0.5 * (lc[k] / Lc[k] + lc[k + 1] / Lc[k + 1])
            fw += abs(N[k] - N[k + 1]) * abs(delta[k]) * lam
    return diss, fw, it, converged


# --------------------------------------------------------------------------------------
class SlidingCable:
    r"""Sliding cable over an ordered path of nodes, with stick/slip friction at its nodes.

    Units SI: lengths m, forces N, stresses Pa, energy J, mass kg.

    **Elastic model** (Sautter et al. 2021, eq. 4-8).  The rope runs through the path nodes
    ``x_0 .. x_{n-1}`` (segments ``s = 0..n-2`` between ``x_s`` and ``x_{s+1}``, unit
    vectors ``e_s``, lengths ``l_s``).  The path is split into *chains* at the interior
    nodes that have friction (``mu > 0``); the rope slides freely through frictionless
    interior nodes, so a chain is a sliding cable of its own.  Chain ``c`` owns an
    unstretched length ``L_c`` (state variable, ``sum_c L_c = L`` always) and has current
    length ``l_c = sum_{s in c} l_s``, stretch ``lam_c = l_c/L_c``, Green-Lagrange strain
    ``eps_c = (l_c^2 - L_c^2)/(2 L_c^2)``, 2nd PK stress ``S_c = S_pre + E eps_c`` and
    axial force (uniform along the chain)

        N_c = A * S_c * l_c / L_c ,       strain energy  W_c = A L_c S_c^2 / (2E).

    With ``no_compression`` (default) a chain with ``S_c <= 0`` carries exactly zero force
    and energy.  With ``mu = 0`` everywhere there is one chain and this is exactly the
    paper's uniform-tension element computed from total lengths.

    **Sign convention.**  ``internal_force`` returns ``f_int = dW/dx`` (at fixed ``L_c``),
    so the equation of motion is ``M a = f_ext - f_int``:

        f_int[i] = N_{c(i-1)} e_{i-1} - N_{c(i)} e_i        (N_{c(-1)} = N_{c(n-1)} = 0),

    e.g. ``f_int[0] = -N e_0``: the restoring force ``-f_int`` pulls the end nodes into the
    rope.  For one chain ``f_int = N T`` with ``T`` of eq. 8.

    **Friction model.**  At friction node ``k`` (path node ``p``, between chain ``a`` ending
    with ``e_a = e_{p-1}`` and chain ``b`` starting with ``e_b = e_p``, turning angle
    ``theta``) the rope sticks (no material passes) while

        |N_a - N_b| <= F = mu * R_n ,      R_n = (N_a + N_b) sin(theta/2),

    ``R_n`` being the component of the rope's resultant ``N_a e_a - N_b e_b`` on the node
    along the angle bisector (the normal force; ``= |resultant|`` when ``N_a = N_b``).
    Above the limit, unstretched rope passes from the low-tension to the high-tension side
    until ``|N_a - N_b| = F`` (return mapping).  This is Coulomb friction of the paper's
    form ``Delta N = mu * F_bar`` with the normal force evaluated consistently, so that a
    wrap of angle ``phi`` over ``M`` nodes holds the ratio ``((1+mu s)/(1-mu s))^M``,
    ``s = sin(phi/2M)``, which tends to the capstan value ``exp(mu phi)``.
    ``friction_normal="resultant"`` uses the paper's literal ``F = mu |N_a e_a - N_b e_b|``
    instead (its capstan limit is ``exp(mu phi / sqrt(1-mu^2))``, 3 % above for mu=0.25).
    All nodes are mapped *simultaneously*: the per-node conditions form one small
    tridiagonal complementarity problem in the transfers, solved by an active-set Newton
    method to machine precision, so the result does not depend on the node order and the
    amount of rope is conserved exactly.  The return mapping is rate independent (``dt``
    is not used); it is backward-Euler in the slip (limit evaluated with the end-of-step
    tensions).

    **Energy.**  ``dissipated_energy`` accumulates the friction work
    ``sum_k |N_a - N_b| * (rope length slipped through node k)`` (end-of-step jump, which
    equals the limit F at slipping nodes; slipped length = unstretched transfer times the
    mean stretch of the two sides).  With it, kinetic + strain + dissipated energy balances
    the external work of a central-difference run (0.2 % in the tests).
    ``elastic_energy_released`` accumulates ``W(x, L_old) - W(x, L_new) >= 0`` of each
    return mapping for comparison; it exceeds the friction work by the elastic
    "overshoot" of the trial state, an O(dt) effect that the leapfrog work does not see.
    The strain energy depends on the friction state, and a state belongs to the positions
    it was mapped at: after ``update(x_{n+1})`` the energy of ``x_n`` is
    ``strain_energy(x_n, previous=True)`` and the friction work up to ``t_n`` is
    ``dissipated_energy - last_friction_work`` (what `Structure.energies` reports).

    **Use in an explicit central-difference step** (``u_n`` known)::

        f = f_ext - cable.internal_force(x_n)        # uses the committed friction state
        v_{n+1/2} = v_{n-1/2} + dt * f / m
        x_{n+1}   = x_n + dt * v_{n+1/2}
        cable.update(x_{n+1}, dt)                     # return mapping at x_{n+1}, commit

    ``internal_force`` is pure (the forces of the committed state: the elastic *trial*
    response if called at positions other than the last ``update``).  After
    ``update(x)``, ``internal_force(x)`` satisfies the friction law exactly.

    Parameters
    ----------
    X : (n, 3) reference coordinates of the ordered path nodes [m], n >= 2.
    E, A, rho : Young's modulus [Pa] > 0, cross-section [m^2] > 0, density [kg/m^3] >= 0.
    prestress : 2nd Piola-Kirchhoff prestress S_pre [Pa].
    mu : friction coefficient [-] >= 0 at every interior node; a scalar or an array of
        length n-2 (interior nodes 1..n-2).  End nodes are the rope's attachments.
    no_compression : a slack chain carries zero force.
    unstretched_length : L [m], default the reference path length.  Initially it is
        distributed over the chains in proportion to their reference lengths (uniform
        stretch, hence uniform tension: a state that satisfies the friction law).
    friction_normal : "bisector" (default) or "resultant" (see above).
    """

    def __init__(self, X, E, A, rho, prestress=0.0, mu=0.0, no_compression=True,
                 unstretched_length=None, name="cable", friction_normal="bisector",
                 tol=1e-10, max_iter=25, max_sweeps=20000):
        self.name = str(name)
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"{self.name}: X must have shape (n, 3), got {X.shape}")
        n = X.shape[0]
        if n < 2:
            raise ValueError(f"{self.name}: a cable needs at least two nodes, got {n}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{self.name}: X contains non-finite coordinates")
        for nm, v in (("E", E), ("A", A), ("rho", rho), ("prestress", prestress)):
            if not np.isscalar(v) or not np.isfinite(v):
                raise ValueError(f"{self.name}: {nm} must be a finite scalar, got {v!r}")
        if E <= 0:
            raise ValueError(f"{self.name}: Young's modulus E must be > 0, got {E}")
        if A <= 0:
            raise ValueError(f"{self.name}: cross-section A must be > 0, got {A}")
        if rho < 0:
            raise ValueError(f"{self.name}: density rho must be >= 0, got {rho}")
        seg = np.linalg.norm(np.diff(X, axis=0), axis=1)
        Lref = float(seg.sum())
        bad = np.nonzero(seg <= 1e-12 * max(Lref, 1e-300))[0]
        if bad.size:
            s = int(bad[0])
            raise ValueError(
                f"{self.name}: zero-length segment {s}: consecutive path nodes {s} and {s + 1} "
                f"are repeated/coincide (length {seg[s]:.3e} m)")
        mu_arr = np.asarray(mu, dtype=float)
        if mu_arr.ndim == 0:
            mu_arr = np.full(max(n - 2, 0), float(mu_arr))
        elif mu_arr.shape != (max(n - 2, 0),):
            raise ValueError(f"{self.name}: mu must be a scalar or have length n-2 = {n - 2} "
                             f"(interior nodes), got shape {mu_arr.shape}")
        if not np.all(np.isfinite(mu_arr)):
            raise ValueError(f"{self.name}: friction coefficient mu must be finite")
        if np.any(mu_arr < 0):
            raise ValueError(f"{self.name}: friction coefficient mu must be >= 0, got "
                             f"min {mu_arr.min()}")
        if unstretched_length is None:
            L = Lref
        else:
            L = float(unstretched_length)
            if not np.isfinite(L) or L <= 0:
                raise ValueError(f"{self.name}: unstretched_length must be > 0, got "
                                 f"{unstretched_length!r}")
        if friction_normal not in ("bisector", "resultant"):
            raise ValueError(f"{self.name}: friction_normal must be 'bisector' or "
                             f"'resultant', got {friction_normal!r}")

        self.n = n
        self.X = X.copy()
        self.E = float(E)
        self.A = float(A)
        self.rho = float(rho)
        self.prestress = float(prestress)
        self.no_compression = bool(no_compression)
        self.L = L
        self.mu = mu_arr
        self.friction_normal = friction_normal
        self._mode = _BISECTOR if friction_normal == "bisector" else _RESULTANT
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.max_sweeps = int(max_sweeps)
        self._warm = False

        # chains: split at interior nodes with mu > 0
        fnode = np.nonzero(mu_arr > 0)[0] + 1          # path node index of friction nodes
        seg_chain = np.zeros(n - 1, dtype=np.int64)
        for p in fnode:
            seg_chain[p:] += 1
        C = len(fnode) + 1
        self.n_chains = C
        self._fnode = fnode.astype(np.int64)
        self._fmu = mu_arr[fnode - 1].copy() if len(fnode) else np.zeros(0)
        self._seg_chain = seg_chain
        self.chain_first_seg = np.concatenate(([0], fnode)).astype(np.int64)
        lc_ref = np.bincount(seg_chain, weights=seg, minlength=C)
        self._Lc = L * lc_ref / Lref
        # scratch (reused every call: no allocation per step)
        self._d = np.zeros((n - 1, 3))
        self._ls = np.zeros(n - 1)
        self._lc = np.zeros(C)
        self._N = np.zeros(C)
        self._kap = np.zeros(C)
        m = C - 1
        self._L0 = np.zeros(C)
        self._delta = np.zeros(m)
        self._beta = np.zeros(m)
        self._u = np.zeros(C)
        self._phi = np.zeros(C)
        self._ta = np.zeros(m)
        self._tb = np.zeros(m)
        self._tc = np.zeros(m)
        self._td = np.zeros(m)
        self._state = np.zeros(m, dtype=np.int64)
        self._prop = np.zeros(m, dtype=np.int64)
        self._hh = np.zeros(m)
        self._P = np.zeros(C)
        self._vstar = np.zeros(C)
        self._slip = np.zeros(max(m, 0), dtype=np.int64)
        self._st0 = np.zeros(max(m, 0), dtype=np.int64)
        self.max_active_set = 30      # rounds of `_as_solve` before the DP fallback
        self._dpw = np.zeros(1, dtype=np.int64)   # 1: _vstar holds the last step's DP maximisers
        # ghost tension g_c / L_c of the friction law (see _fric_u_phi): 1e-13 EA at the
        # reference distribution of the rope over the chains
        self._gch = 1e-13 * self.E * self.A * self._Lc.copy()
        self.n_full_pdas = 8
        self._slip_total = np.zeros(m)
        self.dissipated_energy = 0.0
        # the friction state before the last `update` and that update's friction work [J]:
        # the state valid at the positions the update started from (see `strain_energy`)
        self._Lc_prev = self._Lc.copy()
        self.last_friction_work = 0.0
        self.elastic_energy_released = 0.0
        self.last_iterations = 0
        self.n_not_converged = 0
        self.n_fallback = 0
        self.n_kept_state = 0

    # ---------------------------------------------------------------- state access
    @property
    def chain_unstretched_lengths(self):
        """Unstretched rope length in each chain [m] (copy); sums to L."""
        return self._Lc.copy()

    @property
    def friction_nodes(self):
        """Path indices of the interior nodes with friction (chain boundaries)."""
        return self._fnode.copy()

    @property
    def slip_state(self):
        """Per friction node after the last update: 0 stick, +1/-1 slipped towards the
        lower/higher path index side (material moved into the chain before/after it)."""
        return self._state.copy()

    @property
    def slipped_material(self):
        """Cumulative signed unstretched rope length passed through each friction node [m]
        (positive: towards the lower path index)."""
        return self._slip_total.copy()

    def get_state(self):
        return {"Lc": self._Lc.copy(), "dissipated_energy": self.dissipated_energy,
                "elastic_energy_released": self.elastic_energy_released,
                "state": self._state.copy(),
                "slipped_material": self._slip_total.copy()}

    def set_state(self, state):
        Lc = np.asarray(state["Lc"], dtype=float)
        if Lc.shape != self._Lc.shape or np.any(Lc <= 0):
            raise ValueError(f"{self.name}: bad chain lengths in state")
        self._Lc[:] = Lc
        self._Lc_prev[:] = Lc
        self.last_friction_work = 0.0
        self.dissipated_energy = float(state.get("dissipated_energy", 0.0))
        self.elastic_energy_released = float(state.get("elastic_energy_released", 0.0))
        if "state" in state:
            self._state[:] = state["state"]
        if "slipped_material" in state:
            self._slip_total[:] = state["slipped_material"]

    def _check_x(self, x):
        if x.shape != (self.n, 3):
            raise ValueError(f"{self.name}: x must have shape ({self.n}, 3), got {x.shape}")
        if x.dtype != np.float64 or not x.flags.c_contiguous:
            x = np.ascontiguousarray(x, dtype=np.float64)
        return x

    # ---------------------------------------------------------------- physics
    def internal_force(self, x, out=None):
        """Internal force f_int (n, 3) [N] at positions x for the committed friction state;
        ``M a = f_ext - f_int``.  Pure; writes into ``out`` if given."""
        x = self._check_x(x)
        if out is None:
            out = np.empty((self.n, 3))
        _internal_force(x, self._seg_chain, self._Lc, self.A, self.E, self.prestress,
                        self.no_compression, self._d, self._ls, self._lc, self._N, self._kap,
                        out)
        return out

    def update(self, x, dt=None):
        """Return mapping of the friction state at positions x (all nodes simultaneously)
        and commit it.  Call once per time step after the positions are updated, before
        ``internal_force`` at those positions.  ``dt`` is unused (rate-independent law).
        Returns the friction work of this update [J]."""
        if self.n_chains == 1:
            return 0.0
        x = self._check_x(x)
        self._Lc_prev[:] = self._Lc
        diss, fw, it, conv = _return_map(
            x, self._seg_chain, self._fnode, self._fmu, self._mode, self._Lc, self.A,
            self.E, self.prestress, self.no_compression, self.tol, self.max_iter,
            self._d, self._ls, self._lc, self._N, self._kap, self._L0, self._delta,
            self._beta, self._u, self._phi, self._ta, self._tb, self._tc, self._td,
            self._state, self._warm, self._gch,
            self._hh, self._prop, self.n_full_pdas, self._P, self._vstar, self._slip,
            self._dpw, self._st0, self.max_active_set)
        self._warm = True
        self.last_iterations = it
        if it >= 1000000:
            self.n_fallback += 1
        if it >= 2000000:
            self.n_kept_state += 1
        if not conv:
            self.n_not_converged += 1
        self._slip_total += self._delta
        self.dissipated_energy += fw
        self.elastic_energy_released += diss
        self.last_friction_work = fw
        return fw

    def _chain_state(self, x):
        x = self._check_x(x)
        _geometry(x, self._d, self._ls)
        _chain_lengths(self._ls, self._seg_chain, self._lc)
        _chain_tensions(self._lc, self._Lc, self.A, self.E, self.prestress,
                        self.no_compression, self._N, self._kap)
        return self._ls.copy(), self._lc.copy(), self._N.copy()

    def tension(self, x):
        """Axial force per segment [N], shape (n-1,); uniform within a chain."""
        _, _, N = self._chain_state(x)
        return N[self._seg_chain]

    def strain_energy(self, x, previous=False):
        """Elastic energy sum_c A L_c S_c^2/(2E) [J] (zero for slack chains) at positions x.

        The energy is a function of the positions AND the friction state L_c, and a state
        belongs to the positions it was mapped at.  Default: the committed state (valid at
        the positions of the last `update`).  ``previous=True``: the state before the last
        `update` (valid at the positions the update started from, x_n when the last update
        was at x_n+1).  Pairing x_n with the state of x_n+1 is wrong while the rope slips:
        the rope that passed a node during the step is then missing from (or added to) the
        chains at their old lengths, an error ~ EA (slip per step)^2 / L_c, i.e. O(dt^2)
        and far above the true energy of a lightly loaded, stiff rope."""
        Lc = self._Lc_prev if previous else self._Lc
        _, lc, _ = self._chain_state(x)
        lam = lc / Lc
        S = self.prestress + 0.5 * self.E * (lam * lam - 1.0)
        w = self.A * Lc * S * S / (2.0 * self.E)
        if self.no_compression:
            w = np.where(S > 0.0, w, 0.0)
        return float(w.sum())

    def segment_unstretched_lengths(self, x):
        """Unstretched rope in each segment [m] (uniform stretch inside a chain)."""
        ls, lc, _ = self._chain_state(x)
        c = self._seg_chain
        cnt = np.bincount(c, minlength=self.n_chains).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(lc[c] > 0.0, ls / lc[c], 1.0 / cnt[c])
        return self._Lc[c] * share

    def lumped_mass(self, x):
        """Rope mass rho*A*L along the current path: half of each segment's rope to each end
        node, shape (n,); the sum is rho*A*L (to round-off)."""
        Ls = self.segment_unstretched_lengths(x)
        ms = self.rho * self.A * Ls
        m = np.zeros(self.n)
        m[:-1] += 0.5 * ms
        m[1:] += 0.5 * ms
        return m

    def stable_dt(self, x, m_nodes=None, fixed=None):
        """Critical central-difference step 2/omega_max [s] (no safety factor).

        ``m_nodes``: (n,) global nodal masses at the path nodes (default: own lumped mass);
        ``fixed``: optional boolean mask of supported path nodes (treated as immovable).
        Bound: the friction nodes are taken as stuck (stiffest state), so each chain is a
        rank-one sliding cable with k_c = dN_c/dl_c (never below its value at lam = 1);
        the node masses are shared between the chains (and, for the geometric stiffness
        N/l_s, between the segments) meeting at a node in proportion to their stiffness,
        which makes max over chains of k_c T_c^T M_c^-1 T_c a rigorous upper bound on the
        material eigenvalue; the geometric bound is added (Weyl).  For one chain and no
        geometric part this is exactly omega^2 = k sum_i |T_i|^2 / m_i.
        """
        x = self._check_x(x)
        if m_nodes is None:
            m_nodes = self.lumped_mass(x)
        m_nodes = np.asarray(m_nodes, dtype=float)
        if m_nodes.shape != (self.n,) or np.any(~(m_nodes > 0)):
            raise ValueError(f"{self.name}: m_nodes must be (n,) positive masses")
        invm = 1.0 / m_nodes
        if fixed is not None:
            fixed = np.asarray(fixed, dtype=bool)
            invm = np.where(fixed, 0.0, invm)
        ls, lc, N = self._chain_state(x)
        d = self._d.copy()
        n, C = self.n, self.n_chains
        lam = np.maximum(lc / self._Lc, 1.0)
        Sk = np.maximum(self.prestress + 0.5 * self.E * (3 * lam * lam - 1.0), self.E)
        k = self.A * Sk / self._Lc
        c = self._seg_chain
        # |T_ci|^2 for the chain-local direction vectors
        # node i is interior to chain c(i-1)==c(i), or a boundary of two chains / an end.
        T2_left = np.zeros(n)   # contribution of chain c(i-1) at node i
        T2_right = np.zeros(n)  # contribution of chain c(i) at node i
        T2_right[0] = 1.0
        T2_left[n - 1] = 1.0
        if n > 2:
            same = c[:-1] == c[1:]                       # interior node of a chain
            Tin = d[:-1] - d[1:]
            T2in = np.einsum("ij,ij->i", Tin, Tin)
            T2_left[1:-1] = np.where(same, T2in, 1.0)
            T2_right[1:-1] = np.where(same, 0.0, 1.0)
        cl = np.empty(n, dtype=np.int64)
        cr = np.empty(n, dtype=np.int64)
        cl[1:] = c
        cl[0] = c[0]
        cr[:-1] = c
        cr[-1] = c[-1]
        wl = k[cl] * T2_left
        wr = k[cr] * T2_right
        wl[0] = 0.0
        wr[-1] = 0.0
        Wn = (wl + wr) * invm
        lamc = np.zeros(C)
        np.add.at(lamc, cl, np.where(wl > 0, Wn, 0.0))
        np.add.at(lamc, cr, np.where(wr > 0, Wn, 0.0))
        om2 = lamc.max()
        # geometric stiffness N_s/l_s
        Ns = np.maximum(N[c], 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            g_s = np.where(ls > 0, Ns / ls, 0.0)
        g = np.zeros(n)
        g[:-1] += g_s
        g[1:] += g_s
        g *= invm
        om2 += float(np.max(g[:-1] + g[1:]))
        if om2 <= 0:
            return math.inf
        return 2.0 / math.sqrt(om2)


# --------------------------------------------------------------------------------------
def benchmark(n=200, steps=400, repeats=7, mu=0.25, seed=0, dt=5e-5, speed=15.0,
              noise=1e-7):
    """Median wall time [ms] of one ``update`` + ``internal_force`` for an n-node cable
    (20 m span, friction mu at every interior node).  Prescribed motion: a dent 0.3 m
    deep travelling along the rope at ``speed`` m/s (time step ``dt``), like a rock
    rolling along it, plus random node noise of ``noise`` m; nodes stick and slip."""
    rng = np.random.default_rng(seed)
    span = 20.0
    s = np.linspace(0.0, 1.0, n)
    X = np.zeros((n, 3))
    X[:, 0] = span * s
    X[:, 1] = -0.5 * np.sin(np.pi * s)
    L0 = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    cab = SlidingCable(X, E=1.13e11, A=1.645e-4, rho=7850.0, mu=mu,
                       unstretched_length=0.995 * L0)
    xs = []
    for t in range(steps):
        x = X.copy()
        c = 0.3 + speed * dt * t / span
        x[:, 1] += -0.3 * np.exp(-((s - c) / 0.05) ** 2)
        x[1:-1] += noise * rng.standard_normal((n - 2, 3))
        xs.append(np.ascontiguousarray(x))
    out = np.empty((n, 3))
    cab.update(xs[0], dt)           # JIT warm-up and initial slip
    cab.internal_force(xs[0], out)
    times = []
    for _ in range(repeats):
        st = cab.get_state()
        t0 = time.perf_counter()
        for x in xs:
            cab.update(x, dt)
            cab.internal_force(x, out)
        times.append((time.perf_counter() - t0) / steps * 1e3)
        cab.set_state(st)
    return float(np.median(times))


if __name__ == "__main__":
    for nn in (200,):
        print({"n": nn, "cable_step_ms": benchmark(nn)})


# --------------------------------------------------------------------------------------
class SlidingCableComponent:
    """A `SlidingCable` on the structure's global nodal state (a Structure component).

    `path` lists global node ids in order (net shackles, post heads, anchors, a roller). Every
    rank gathers the positions of all path nodes (the path is short) and evaluates the same
    kernel, so the friction state is identical on all ranks; rank 0 alone adds the forces and
    the rope's mass into the global vectors. The rope's lumped mass is distributed along the
    reference path once, at set-up (it does not follow the sliding; for the paper's rope it is
    ~1.3 kg/m against the net's and foot weights' masses).

    Parameters (SI): E [Pa], A [m2], density [kg/m3], prestress [Pa], friction mu [-] at every
    interior node (scalar or one per interior node), no_compression, unstretched_length [m]
    (default the drawn path length), friction_rule: the kernel's normal force of the friction
    law, "bisector" (default) or "resultant" (`SlidingCable`'s friction_normal).
    """

    dissipation_kind = "rope_friction"       # what `dissipated` books (energy.csv column)

    def __init__(self, path, E, A, density, prestress=0.0, friction=0.0, no_compression=True,
                 unstretched_length=None, name="cable", friction_rule="bisector"):
        path = np.asarray(path)
        if path.ndim != 1 or not np.issubdtype(path.dtype, np.integer):
            raise ValueError(f"{name}: path must be a list of node ids")
        if len(path) < 2:
            raise ValueError(f"{name}: a cable path needs at least two nodes (got {len(path)})")
        rep = np.nonzero(path[1:] == path[:-1])[0]
        if len(rep):
            raise ValueError(f"{name}: path repeats node {int(path[rep[0]])} consecutively")
        self.path = path.astype(np.int64)
        self.name = name
        self._args = dict(E=E, A=A, rho=density, prestress=prestress, mu=friction,
                          no_compression=no_compression, unstretched_length=unstretched_length, name=name)
        if friction_rule != "bisector":
            self._args["friction_normal"] = friction_rule
        self.state = None

    def node_ids(self):
        return np.unique(self.path)

    def attach(self, state):
        from .nodal_state import NodeScatter
        if self.path.min() < 0 or self.path.max() >= state.N:
            bad = int(self.path[(self.path < 0) | (self.path >= state.N)][0])
            raise ValueError(f"{self.name}: path node {bad} does not exist (there are {state.N} nodes)")
        self.state = state
        self.X = state.X[self.path]
        self.cable = SlidingCable(self.X, **self._args)
        n = len(self.path)
        self._u = np.zeros(3 * n)
        self._all = NodeScatter(state, self.path)
        self._u_vec = NodeScatter.wrap(self._u)
        self._root = state.comm.rank == 0
        self._f = np.zeros(3 * n)
        self._add = NodeScatter(state, self.path if self._root else np.zeros(0, np.int64))
        self._f_vec = NodeScatter.wrap(self._f if self._root else np.zeros(0))
        self.x = self.X.copy()

    def pull_displacement(self):
        self._all.gather(self.state.vec("u"), self._u_vec)
        np.add(self.X, self._u.reshape(-1, 3), out=self.x)

    def _add_to(self, values, name):
        if self._root:
            self._f[:] = values.ravel()
        self._add.add(self._f_vec, self.state.vec(name))

    def add_mass(self):
        m = self.cable.lumped_mass(self.X)
        self._add_to(np.repeat(m, 3), "m")

    def add_internal_force(self):
        self.pull_displacement()
        if self._root:
            self.cable.internal_force(self.x, out=self._f.reshape(-1, 3))
        self._add.add(self._f_vec, self.state.vec("f_int"))

    def after_step(self, dt):
        """Commit the friction state at the new positions (stick/slip return mapping)."""
        self.pull_displacement()
        self.cable.update(self.x, dt)

    def strain_energy(self):
        """Elastic energy [J] at the displacement last pulled (same on every rank), with the
        committed friction state (the one of the positions of the last `after_step`)."""
        return self.cable.strain_energy(self.x)

    def strain_energy_at_step_start(self):
        """Elastic energy [J] at the displacement last pulled with the friction state of the
        last step's start: `after_step` has already mapped the state to u_n+1, and
        `Structure.energies` reports t_n (pull u_n first; same on every rank)."""
        return self.cable.strain_energy(self.x, previous=True)

    def dissipated(self):
        """Friction work so far [J] (same on every rank)."""
        return self.cable.dissipated_energy

    def dissipated_at_step_start(self):
        """Friction work up to the last step's start t_n [J]: without the work of the return
        mapping at u_n+1 done by the last `after_step` (pairs with
        `strain_energy_at_step_start`)."""
        return self.cable.dissipated_energy - self.cable.last_friction_work

    def reset_dissipation(self):
        self.cable.dissipated_energy = 0.0
        self.cable.last_friction_work = 0.0

    def get_state(self):
        """The friction state (unstretched chain lengths, stick/slip) for save/restart."""
        return self.cable.get_state()

    def set_state(self, state):
        if state:
            self.cable.set_state(state)

    def tension(self):
        """Axial force per segment [N] at the displacement last pulled."""
        return self.cable.tension(self.x)

    def max_axial_force(self):
        self.pull_displacement()
        return float(np.max(self.tension()))

    def stable_dt(self):
        """The kernel's step with the GLOBAL nodal masses at the path nodes (net, point masses),
        held path nodes treated as immovable."""
        from .nodal_state import NodeScatter
        m = np.zeros(3 * len(self.path))
        fx = np.zeros(3 * len(self.path))
        for arr, name in ((m, "m"), (fx, "fixed")):
            v = NodeScatter.wrap(arr)
            self._all.gather(self.state.vec(name), v)
            v.destroy()
        self.pull_displacement()
        fixed = fx.reshape(-1, 3).min(axis=1) > 0
        return float(self.cable.stable_dt(self.x, m_nodes=m.reshape(-1, 3)[:, 0], fixed=fixed))

    def destroy(self):
        for o in (self._u_vec, self._f_vec):
            o.destroy()
        self._all.destroy()
        self._add.destroy()

