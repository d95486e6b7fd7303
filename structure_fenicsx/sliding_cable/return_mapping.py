"""Return mapping of a sliding cable's friction state: all friction nodes at once.

`return_map` solves the nodes' stick/slip conditions (one strictly convex problem in the rope
transfers) by an active-set Newton method, falling back to the active-set iteration with
exact group tensions (`active_set`) and then to the exact dual dynamic programming
(`dual_dp`). Every result is accepted only if it passes the full KKT check
(`kkt_violation`). Which path gave the committed state is a `ReturnMapStatus`.
"""
import math
from enum import IntEnum

from numba import njit

from .active_set import solve_active_set
from .chain import chain_energy, chain_lengths, chain_tensions, segment_geometry
from .dual_dp import solve_dual_dp
from .friction import log_ratio_limit, log_tension


class ReturnMapStatus(IntEnum):
    """Which solver gave the committed state of a return mapping (the value `return_map`
    returns).  Ordered: each status is reached only after the ones before it failed."""

    NEWTON = 0            #: the active-set Newton in the transfers passed the KKT check
    ACTIVE_SET = 1        #: the active-set iteration with exact group tensions passed it
    DUAL_DP = 2           #: the exact dual dynamic programming passed it
    DUAL_DP_INEXACT = 3   #: the DP's state kept with a KKT violation in (tol, 1e-6]
    KEPT_STATE = 4        #: no solver acceptable: no transfer, the previous state kept

    @property
    def converged(self):
        """True if the committed state passed the KKT check to the tolerance."""
        return self <= ReturnMapStatus.DUAL_DP


@njit(cache=True)
def kkt_violation(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh):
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
        uc, pc, Pc = log_tension(lc[c], Lc[c], A, E, spre, gch[c])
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
def chain_change(td, c, m):
    """Change of chain c's unstretched length for node transfers td (L_c = L0_c + td_c -
    td_c-1, m = number of friction nodes)."""
    dv = 0.0
    if c < m:
        dv += td[c]
    if c > 0:
        dv -= td[c - 1]
    return dv


@njit(cache=True)
def set_chain_lengths(L0, delta, Lc):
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
def return_map(x, seg_chain, fnode, fmu, mode, Lc, A, E, spre, nocomp, tol, maxit,
               d, ls, lc, N, kap, L0, delta, beta, u, phi, ta, tb, tc, td, state, warm,
               gch, hh, prop, nfull, P, vstar, slip, dpw, st0, maxas):
    """Simultaneous return mapping of all friction nodes (active-set Newton, DP fallback).

    Unknown delta[k]: unstretched rope moved through friction node k from chain k+1 into
    chain k in this update (k = 0..m-1, m = C-1); L_c = L0_c + delta_c - delta_{c-1}.
    With u_c = ln P_c (P_c = max(N_c, 0) + g_c/L_c, see `log_tension`) and beta_k from
    log_ratio_limit, per node:
        stick   delta_k = 0  and  |u_k - u_{k+1}| <= beta_k
        slip    delta_k > 0  and  u_k - u_{k+1} = beta_k   (rope moves into chain k)
                delta_k < 0  and  u_{k+1} - u_k = beta_k.
    These are the optimality conditions of the strictly convex, coercive problem
        min  sum_c Phi_c(L_c) + sum_k beta_k |delta_k|,   Phi_c' = -u_c (increasing),
    (Phi_c' -> -inf as L_c -> 0: a barrier), so the solution is unique, has L_c > 0, and is
    independent of the node numbering.  Its Hessian is a tridiagonal M-matrix; a primal-dual
    active-set (semismooth Newton) method solves it.  The iterate is accepted only if it
    passes the full KKT check (`kkt_violation`).  If the Newton fails (typically chains slack
    in the trial state, where linearising ln P mispredicts the step by orders of magnitude), the
    active-set iteration with exact group tensions `solve_active_set` is tried from the start
    pattern (``maxas`` rounds, 0: skip), then the exact dual dynamic programming
    `solve_dual_dp`, and if even that is not accepted the previous committed state is kept
    (no transfer).
    Returns (dissipated energy, friction work, Newton iterations, active-set rounds (0 if
    `solve_active_set` did not run), status): status is the value of a `ReturnMapStatus`.
    Lc is overwritten with the new state; state[k] in {-1, 0, +1}.
    """
    C = Lc.shape[0]
    m = C - 1
    segment_geometry(x, d, ls)
    chain_lengths(ls, seg_chain, lc)
    if m == 0:
        return 0.0, 0.0, 0, 0, ReturnMapStatus.NEWTON.value
    Ltot = 0.0
    for c in range(C):
        Ltot += abs(Lc[c])
    res = 1e-15 * Ltot          # round-off of an unstretched chain length
    nres = 1e-15 * E * A        # round-off of a tension from a strain
    for k in range(m):
        beta[k] = log_ratio_limit(mode, fmu[k], d, fnode[k])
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
    status = ReturnMapStatus.NEWTON
    rounds = 0
    it = 0
    for it in range(maxit + 1):
        set_chain_lengths(L0, delta, Lc)
        kkt = kkt_violation(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
        if kkt <= tol:
            converged = True
            break
        if it == maxit or not (kkt < math.inf):
            break
        if it >= 4 and kkt > 1.0:
            # still a tension ratio off by a factor e after 4 iterations: the Newton is stuck
            # (typically chains slack in the trial state); `solve_active_set` below is cheaper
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
            dv = chain_change(td, c, m)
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
                dv = chain_change(td, c, m)
                if dv != 0.0:
                    ut, _p, _q = log_tension(lc[c], Lc[c] + alpha * dv, A, E, spre, gch[c])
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
        nas = solve_active_set(lc, L0, beta, A, E, spre, gch, res, nres, state, delta, u, P,
                               N, kap, prop, maxas, 1)
        rounds = nas if nas > 0 else maxas
        if nas > 0:
            set_chain_lengths(L0, delta, Lc)
            kkt = kkt_violation(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
            if kkt <= tol:
                converged = True
                status = ReturnMapStatus.ACTIVE_SET
    if not converged:
        # fallback: exact dual dynamic programming (same unique solution)
        solve_dual_dp(lc, L0, beta, A, E, spre, gch, vstar, u, slip, delta, N, kap, dpw[0] == 1)
        dpw[0] = 1
        set_chain_lengths(L0, delta, Lc)
        kkt = kkt_violation(Lc, lc, delta, beta, A, E, spre, gch, res, nres, u, phi, P, hh)
        if kkt <= tol:
            status = ReturnMapStatus.DUAL_DP
        elif kkt <= 1e-6:
            status = ReturnMapStatus.DUAL_DP_INEXACT
        else:
            # not acceptable (cannot happen in exact arithmetic): keep the committed state
            for k in range(m):
                delta[k] = 0.0
            status = ReturnMapStatus.KEPT_STATE
    for k in range(m):
        state[k] = 1 if delta[k] > 0.0 else (-1 if delta[k] < 0.0 else 0)
    # committed state and energy bookkeeping
    set_chain_lengths(L0, delta, Lc)
    chain_tensions(lc, Lc, A, E, spre, nocomp, N, kap)
    diss = 0.0
    for c in range(C):
        diss += chain_energy(lc[c], L0[c], A, E, spre, nocomp) - \
            chain_energy(lc[c], Lc[c], A, E, spre, nocomp)
    fw = 0.0
    for k in range(m):
        if delta[k] != 0.0 and Lc[k] > 0.0 and Lc[k + 1] > 0.0:
            lam = 0.5 * (lc[k] / Lc[k] + lc[k + 1] / Lc[k + 1])
            fw += abs(N[k] - N[k + 1]) * abs(delta[k]) * lam
    return diss, fw, it, rounds, status.value
