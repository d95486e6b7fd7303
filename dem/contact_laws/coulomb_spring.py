"""The incremental tangential spring with a Coulomb cap, shared by the contact laws.

The spring vector xi (world frame, kept per contact) is projected onto the current tangent
plane with its length kept (it follows the contact frame), incremented by the tangential
relative velocity times dt, and cut back to |k_t xi| <= mu F_n when it slips.  Units SI.
"""
import math

import numba


@numba.njit(cache=True)
def coulomb_spring(fn, kt, vt0, vt1, vt2, n0, n1, n2, xi, mu, dt):
    """Tangential spring of stiffness kt (N/m, > 0) limited by mu * fn (fn >= 0, N).

    vt*: tangential relative velocity of the body the force acts on (m/s); n*: unit normal
    towards it; xi (4,): xi[:3] the spring vector (m), xi[3] its stored energy (J), updated in
    place.  Returns (Ft0, Ft1, Ft2, dissipated_friction, stored tangential energy) (N, J)."""
    x0 = xi[0]
    x1 = xi[1]
    x2 = xi[2]
    old = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if old > 0.0:
        p = x0 * n0 + x1 * n1 + x2 * n2
        x0 -= p * n0
        x1 -= p * n1
        x2 -= p * n2
        new = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if new > 0.0:
            s = old / new
            x0 *= s
            x1 *= s
            x2 *= s
    x0 += vt0 * dt
    x1 += vt1 * dt
    x2 += vt2 * dt
    f0 = -kt * x0
    f1 = -kt * x1
    f2 = -kt * x2
    ft = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    lim = mu * fn
    if ft > lim:
        # slip: the spring is cut back to the Coulomb limit
        if ft > 0.0:
            s = lim / ft
            f0 *= s
            f1 *= s
            f2 *= s
        ft = lim
        x0 = -f0 / kt
        x1 = -f1 / kt
        x2 = -f2 / kt
    xi[0] = x0
    xi[1] = x1
    xi[2] = x2
    # work put into the spring minus the change of its stored energy is the friction
    # dissipation; this also books the energy an incremental spring gains or loses when k_t
    # changes with the overlap, so the balance closes exactly
    e_t = 0.5 * ft * ft / kt
    d_t = -(f0 * vt0 + f1 * vt1 + f2 * vt2) * dt - (e_t - xi[3])
    xi[3] = e_t
    return f0, f1, f2, d_t, e_t
