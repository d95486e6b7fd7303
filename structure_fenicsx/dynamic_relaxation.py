"""Static equilibrium by dynamic relaxation with kinetic damping (dead-load states).

The explicit scheme runs undamped; whenever the total kinetic energy passes a peak (it drops
from one step to the next), all velocities are set to zero and the scheme restarts from rest.
The state therefore slides down the potential energy towards its minimum. Converged when the
largest residual force on a free dof is below `tol` times the largest applied nodal force
(gravity + loads), or below `atol` [N].
"""
import numpy as np
from mpi4py import MPI


def residual_max(structure):
    """max |f_grav + f_load + f_ext - f_int| over free dofs [N] (collective)."""
    st = structure.state
    structure.internal_force()
    r = np.where(structure.free, structure.f_grav + structure.f_load + st.f_ext - st.f_int, 0.0)
    return structure.comm.allreduce(float(np.abs(r).max(initial=0.0)), op=MPI.MAX)


def relax(structure, dt, tol=1e-6, atol=0.0, max_steps=200000, check_every=50):
    """Run kinetic-damping dynamic relaxation; returns (converged, steps, residual [N])."""
    st = structure.state
    f_scale = structure.comm.allreduce(
        float(np.abs(np.where(structure.free, structure.f_grav + structure.f_load, 0.0)).max(initial=0.0)), op=MPI.MAX)
    target = max(tol * f_scale, atol)
    damping, structure.damping = structure.damping, 0.0
    st.v[:] = 0.0
    structure._started = False
    ke_old = 0.0
    res = np.inf
    try:
        for k in range(1, max_steps + 1):
            structure.step(dt)
            ke = structure.kinetic_energy_half()
            if ke < ke_old:
                st.v[:] = 0.0
                structure._started = False
                ke = 0.0
            ke_old = ke
            if k % check_every == 0:
                res = residual_max(structure)
                if res <= target:
                    return True, k, res
        return False, max_steps, res
    finally:
        structure.damping = damping
        st.v[:] = 0.0
        structure._started = False
