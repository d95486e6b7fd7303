"""Central-difference update of the nodal state in one pass (Numba; plain arrays).

The explicit step after the internal force f_int(u_n) is known, with lumped mass and
mass-proportional damping alpha (Belytschko et al. 2000, sec. 6.2):

    a         = (f_grav + f_load + f_ext - f_int) / m
    v_n+1/2   = ((1 - alpha dt/2) v_n-1/2 + dt a) / (1 + alpha dt/2)
    u_n+1     = u_n + dt v_n+1/2

(the first step starts from v_0 with a half step). The same pass accumulates the work terms
of the trapezoid rule in displacement that `Structure` needs for its energy balance. Fusing
the ~20 array operations of the NumPy form into one loop over the dofs keeps the per-step
cost beyond the force assembly small. Units SI: m, m/s, N, kg, s.
"""
from numba import njit


@njit(cache=True)
def cd_update(f_grav, f_load, f_ext, f_int, inv_m, m, free, u, v, v_prev, v_mid, dt, alpha,
              started, red):
    """One central-difference update of the owned dofs, in place.

    In: forces f_grav, f_load, f_ext, f_int [N], inv_m [1/kg] (0 on held dofs), m [kg],
    free (bool), dt [s], alpha [1/s], started (False on the first step: v holds v_0).
    In/out: u [m], v [m/s] (v_n-1/2 -> v_n+1/2). Out: v_prev (the previous v, 0 on the first
    step), v_mid (v_n = the mean of the two half-step velocities; v_0 on the first step),
    red[0:6] = f_load.du/2, f_ext.du/2, f_load.v, f_ext.v, f_damp.du/2, f_damp.v with
    du/2 = dt (v_prev + v)/2 and f_damp = alpha m v_n (the caller reduces them over ranks);
    red[6] = the largest squared node displacement of this step, |dt v_node|^2 [m^2] (dofs are
    node-major, three per node: the coupling uses it as a bound for the DEM's pair list);
    red[7] = sum m v_n+1/2^2 [J] (twice the half-step kinetic energy of these dofs).
    """
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    r4 = 0.0
    r5 = 0.0
    r6 = 0.0
    r7 = 0.0
    c1 = 1.0 - 0.5 * alpha * dt
    ic2 = 1.0 / (1.0 + 0.5 * alpha * dt)
    damped = alpha > 0.0
    for node in range(u.shape[0] // 3):
        s2 = 0.0
        for k in range(3):
            i = 3 * node + k
            a = (((f_grav[i] + f_load[i]) + f_ext[i]) - f_int[i]) * inv_m[i]
            vi = v[i]
            if not started:
                vm = vi
                vp = 0.0
                vi = vi + 0.5 * dt * (a - alpha * vi)
            else:
                vp = vi
                vi = (vi * c1 + a * dt) * ic2
                vm = 0.5 * (vp + vi)
            if not free[i]:
                vi = 0.0
                vm = 0.0
            v[i] = vi
            v_prev[i] = vp
            v_mid[i] = vm
            hd = 0.5 * dt * (vp + vi)
            r0 += f_load[i] * hd
            r1 += f_ext[i] * hd
            r2 += f_load[i] * vi
            r3 += f_ext[i] * vi
            if damped:
                fd = m[i] * alpha * vm
                r4 += fd * hd
                r5 += fd * vi
            r7 += m[i] * vi * vi
            du = dt * vi
            u[i] += du
            s2 += du * du
        if s2 > r6:
            r6 = s2
    red[0] = r0
    red[1] = r1
    red[2] = r2
    red[3] = r3
    red[4] = r4
    red[5] = r5
    red[6] = r6
    red[7] = r7


@njit(cache=True)
def cd_predict(dofs, f_grav, f_load, f_ext, f_int, inv_m, free, v, dt, alpha, started, out):
    """At the owned flat dofs `dofs`, the step's map v_n+1/2 = v0 + g df for a force df added
    to f_ext there (the same formulas as cd_update): out[0] = the half-step velocity before
    the step as the work sums take it (0 on the first step), out[1] = v0, out[2] = g [m/(N s)];
    v0 = g = 0 on held dofs."""
    c1 = 1.0 - 0.5 * alpha * dt
    ic2 = 1.0 / (1.0 + 0.5 * alpha * dt)
    for j in range(dofs.shape[0]):
        i = dofs[j]
        a = (((f_grav[i] + f_load[i]) + f_ext[i]) - f_int[i]) * inv_m[i]
        vi = v[i]
        if not started:
            out[0, j] = 0.0
            out[1, j] = vi + 0.5 * dt * (a - alpha * vi)
            out[2, j] = 0.5 * dt * inv_m[i]
        else:
            out[0, j] = vi
            out[1, j] = (vi * c1 + a * dt) * ic2
            out[2, j] = dt * inv_m[i] * ic2
        if not free[i]:
            out[1, j] = 0.0
            out[2, j] = 0.0
