"""Active-set iteration with exact group tensions for the return mapping of a sliding
cable's friction nodes (the second solver of `return_mapping.return_map`).

For a slip pattern the chains joined by slipping nodes form groups with one tension each
(`group_root`, a monotone 1-D root); the pattern is corrected until it is consistent
(`solve_active_set`).
"""
import math

from numba import njit

from .friction import log_tension, unstretched_length_at


@njit(cache=True)
def group_root(a, b, lc, L0, A, E, spre, gch, off, Lam, wgt, u0):
    """Tension of the group of chains a..b joined by slipping nodes (u_j = u + off[j]).

    Root in u of F(u) = sum_j Lam_j(u + off_j) - L0_j (Lam_j the inverse friction law,
    `unstretched_length_at`).  F is convex and decreasing in the tension T = e^u (Lam_j is convex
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
            L, dL = unstretched_length_at(lc[j], u + off[j], A, E, spre, gch[j])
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
            L, dL = unstretched_length_at(lc[j], u + off[j], A, E, spre, gch[j])
            Lam[j] = L
            wgt[j] = -dL
        R += Lam[j] - L0[j]
        W += wgt[j]
    if W > 0.0:
        for j in range(a, b + 1):
            Lam[j] -= R * (wgt[j] / W)
    return u


@njit(cache=True)
def solve_active_set(lc, L0, beta, A, E, spre, gch, res, nres, state, delta, uu, off, Lam,
                     wgt, chg, maxas, nfull):
    """Active-set iteration with exact per-group tensions (start: slip pattern ``state``).

    For a slip pattern the chains joined by slipping nodes form groups whose log-tensions
    differ by the fixed +-beta_k; each group's tension is one monotone 1-D root
    (`group_root`), the transfers follow by cumulative sums.  The pattern is then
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
                            uj, pj, _p = log_tension(lc[j], L0[j], A, E, spre, gch[j])
                            s1 += (uj - off[j]) / pj
                            s2 += 1.0 / pj
                        u0 = s1 / s2
                    ur = group_root(a, c, lc, L0, A, E, spre, gch, off, Lam, wgt, u0)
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
