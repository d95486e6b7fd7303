"""Exact dual dynamic programming for the return mapping of a sliding cable's friction nodes.

The guaranteed solver (the last resort of `return_mapping.return_map`): the dual of the
convex return-mapping problem on a path is solved exactly by 1-D monotone root finding, one
chain after the other, then a backward pass.
"""
import math

from numba import njit

from .friction import log_tension, unstretched_length_at


@njit(cache=True)
def dp_message_slope(k, u, lc, L0, beta, vstar, A, E, spre, gch):
    """Derivative D_k(u) of the DP message of chain k (and dD/du < 0, length scale)."""
    f = 0.0
    df = 0.0
    sc = 0.0
    j = k
    w = u
    while True:
        L, dL = unstretched_length_at(lc[j], w, A, E, spre, gch[j])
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
def solve_dual_dp(lc, L0, beta, A, E, spre, gch, vstar, uu, slip, delta, Lam, wgt, warm):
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
            u0, _, _ = log_tension(lc[k], L0[k], A, E, spre, gch[k])
            step = 1.0
        f, df, sc = dp_message_slope(k, u0, lc, L0, beta, vstar, A, E, spre, gch)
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
                fh, dfh, sch = dp_message_slope(k, hi, lc, L0, beta, vstar, A, E, spre, gch)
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
                fl, dfl, scl = dp_message_slope(k, lo, lc, L0, beta, vstar, A, E, spre, gch)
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
            f, df, sc = dp_message_slope(k, u, lc, L0, beta, vstar, A, E, spre, gch)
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
        L, dL = unstretched_length_at(lc[c], uu[c], A, E, spre, gch[c])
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
