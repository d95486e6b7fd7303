"""The friction law of a sliding-cable node, in log-tension form.

A friction node k between chains a and b sticks while |ln N_a - ln N_b| <= beta_k, a bound
fixed by the geometry (`log_ratio_limit`). The solvers work with the friction tension
P_c = max(N_c, 0) + g_c/L_c (a tiny "ghost" tension keeps ln P finite for slack chains) and
its log u_c = ln P_c (`log_tension`), and invert it for the unstretched length
(`unstretched_length_at`).
"""
import math

from numba import njit

# the normal force of the friction law (`element.SlidingCable`'s friction_normal)
BISECTOR = 0
RESULTANT = 1


@njit(cache=True)
def log_ratio_limit(mode, mu, d, p):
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
    if mode == BISECTOR:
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
def log_tension(l, L, A, E, spre, g):
    """Friction tension of a chain, P = max(N, 0) + g/L (L > 0), as (ln P, -d ln P/dL, P).

    ``g/L`` is a "ghost" tension of order 1e-13 EA (g = 1e-13 EA L_ref,c): it makes P
    strictly decreasing in L with P -> inf as L -> 0 and P -> 0 as L -> inf, so the
    log-tension u = ln P is finite for slack chains, the convex problem of `return_map`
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
def unstretched_length_at(l, u, A, E, spre, g):
    """Inverse of `log_tension`: the unstretched length L > 0 with ln P(L) = u, and dL/du.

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
