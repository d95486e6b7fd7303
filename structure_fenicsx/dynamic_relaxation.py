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


def _scale_masses(structure, dt_target):
    """Fictitious masses for the relaxation: the nodes of every component whose stable step
    is below dt_target [s] get their mass times (dt_target / dt_component)^2 (the largest
    factor where components share a node), so that component's step reaches dt_target.
    The static equilibrium does not depend on the masses. Returns the true masses to restore."""
    st = structure.state
    factor = np.ones(st.N)
    for c in structure.components:
        dtc = structure.comm.allreduce(c.stable_dt(), op=MPI.MIN)
        if 0.0 < dtc < dt_target:
            ids = np.asarray(c.node_ids(), dtype=np.int64)
            factor[ids] = np.maximum(factor[ids], (dt_target / dtc) ** 2)
    m_true = st.m.copy()
    lo, hi = st.node_range
    st.m[:] = m_true * np.repeat(factor[lo:hi], 3)
    structure.update_inverse_mass()
    return m_true


def relax(structure, dt, tol=1e-6, atol=0.0, max_steps=200000, check_every=50, mass_scale_to=None,
          safety=0.8):
    """Run kinetic-damping dynamic relaxation; returns (converged, steps, residual [N]).

    mass_scale_to [s]: if given, components whose stable step is below it relax with
    fictitious masses (`_scale_masses`) and the step becomes min(mass_scale_to, safety x the
    structure's new stable step) instead of dt; the true masses are restored afterwards."""
    st = structure.state
    f_scale = structure.comm.allreduce(
        float(np.abs(np.where(structure.free, structure.f_grav + structure.f_load, 0.0)).max(initial=0.0)), op=MPI.MAX)
    target = max(tol * f_scale, atol)
    damping, structure.damping = structure.damping, 0.0
    m_true = None
    if mass_scale_to is not None and mass_scale_to > dt:
        m_true = _scale_masses(structure, mass_scale_to / safety)
        dt = min(mass_scale_to, safety * structure.stable_dt()[0])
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
        if m_true is not None:
            st.m[:] = m_true
            structure.update_inverse_mass()
        st.v[:] = 0.0
        structure._started = False
