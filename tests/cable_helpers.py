"""Tiny explicit central-difference integrator with lumped masses for cable tests."""
import numpy as np


def integrate(cable, x0, m, f_ext, fixed, dt, nsteps, alpha=0.0, v0=None, load=None,
              record=None):
    """Central differences with mass-proportional damping ``alpha`` [1/s].

    m: (n,) nodal masses (kept constant); f_ext: (n,3) external force, scaled by
    ``load(t)`` if given; fixed: (n,) bool mask of supported nodes.  Step order:
    forces at x_n -> v_{n+1/2} -> x_{n+1} -> cable.update(x_{n+1}).  ``record(k, x, v_n,
    f_ext_n)`` is called at every full step with the full-step velocity.
    Returns (x, v_half).
    """
    x = np.array(x0, dtype=float)
    n = x.shape[0]
    free = (~np.asarray(fixed, bool)).astype(float)[:, None]
    invm = (1.0 / np.asarray(m, float))[:, None] * free
    v = np.zeros_like(x) if v0 is None else np.array(v0, dtype=float)
    fint = np.empty_like(x)
    cable.update(x, dt)
    t = 0.0
    vh = None
    c1 = (1.0 - 0.5 * alpha * dt) / (1.0 + 0.5 * alpha * dt)
    c2 = dt / (1.0 + 0.5 * alpha * dt)
    for k in range(nsteps):
        fe = f_ext * (load(t) if load is not None else 1.0)
        cable.internal_force(x, fint)
        a = (fe - fint) * invm
        if vh is None:
            vh = v + 0.5 * dt * a
            vn = v
        else:
            vn_new = c1 * vh + c2 * a
            vn = 0.5 * (vh + vn_new)
            vh = vn_new
        if record is not None:
            record(k, x, vn, fe)
        x = x + dt * vh
        cable.update(x, dt)
        t += dt
    return x, vh
