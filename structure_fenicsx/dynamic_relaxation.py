"""Static equilibrium by dynamic relaxation with kinetic damping (dead-load states).

The explicit scheme runs undamped; whenever the total kinetic energy passes a peak (it drops
from one step to the next), all velocities are set to zero and the scheme restarts from rest.
The state therefore slides down the potential energy towards its minimum. Converged when the
largest residual force on a free dof is below `tol` times the largest applied nodal force
(gravity + loads), or below `atol` [N].

Safeguards:

- a non-finite residual (checked every `check_every` steps) stops the relaxation at once
  (`RelaxationDiverged`), naming the global node, its direction and the components using it;
- the step is kept stable while the tangent stiffness grows. The starting step comes from the
  components' stable steps, bounds at the reference state; a law that stiffens under stretch
  (Green-Lagrange laws: the uniaxial tangent E (3 lam^2 - 1)/2 doubles at lam = 1.29), and the
  overshoot of a suddenly applied dead load, can take omega_max dt past 2. The test is the
  Rayleigh quotient of the current motion, rho = v.K_t v / v.M v (K_t v by a forward
  difference of f_int along v: one extra assembly), the kinetic-energy weighted mean of
  omega^2 of the modes in motion. A stable relaxation moves mostly in low modes
  (rho dt^2 << 4); an unstable mode (omega dt > 2) grows every step until it carries the
  motion, and then rho dt^2 > 4. The test runs at every residual check, and at once when the
  kinetic energy more than doubles in one step more than three steps after a restart from rest
  (from rest under a constant force it grows as 1 : 9 : 25 : 49, ratios 9, 2.8, 1.96, ...).
  Past rho dt^2 > 4 x 0.9^2 the state goes back to the last check that passed (positions and
  component states, at rest) and the step is multiplied by 0.7, at most `max_backoffs` times.
  The new step is not taken from rho: rho is measured in the blown-up state, where the
  stiffness is far above that of the state returned to; a fixed factor with the state restored
  reaches a step stable along the path in a few back-offs. A stable run never meets the
  threshold and the test leaves its state bit for bit, so its results do not change.

Fictitious masses. The equilibrium does not depend on the masses, only the path and the
number of steps do. Relaxing with the true masses, the step count is set by the ratio of the
highest to the lowest frequency: on a hanging net the lowest mode is its swing as a pendulum,
omega^2 = g / L whatever the mass (T092, L = 20.5 m: 0.7 rad/s), the highest its in-plane
stretching (omega dt ~ 1.6), so ~ ln(1/tol) / (omega_min dt) ~ 3e4 steps. Two kinds:

- `mass_scale_to`: the nodes of members stiffer than the membranes (ropes, the sliding
  cable) get their masses scaled so those members' stable step reaches the membranes'
  (`_scale_masses`); the step becomes the membranes' step;
- `tangent_masses` (on top of it): once the residual is below `_SWITCH` x the largest
  applied nodal force (the ropes taut, the net stressed: the tangent then describes the
  loaded structure; at the unstressed start it has no stiffness where slack ropes will carry
  the load), every dof i gets m_i = max(_MARGIN (dt / (2 safety))^2 sum_j |K_ij|,
  _FLOOR m_true,i) from the tangent K at the current state (`tangent.GlobalTangent`). By
  Gershgorin's theorem every eigenvalue of M^-1 K is then below (2 safety / dt)^2 / _MARGIN:
  the step is stable for that tangent with a margin for its change until the next update
  (at a restart from rest at least `_REMASS_EVERY` steps after the last). The dofs across a
  tensioned net are held only by its geometric stiffness (tension / element size) and
  become light: the pendulum swing then has the frequency scale of the net's in-plane
  stiffness. Measured on T092: 5 800 steps instead of 30 150 (barrier.mesh_size 0.5),
  19 600 instead of 63 700 (0.25). The margin was chosen by measurement: 1 blew up within a
  few hundred steps (the tangent stiffens as the state moves); with 3 and 4 kinetic damping
  stalled on some meshes (a restart every 4 steps, a high mode holding the kinetic energy:
  92 400 steps at 0.25 with 4, no convergence in 2e5 steps at 0.5 with 3; with 2 at
  barrier.mesh_size 0.125 it did not converge in 2e5 steps either; at 0.25 it restarts every
  few steps for ~1 000 steps after the switch and then recovers). Guards: the masses from
  before the switch come back when the steps on the tangent's masses exceed `_BUDGET_X` x the
  steps to the switch (measured: 3.0-7.5 x on the meshes that converged) or `_BUDGET_SHARE` x
  max_steps (at 0.125 the switch comes after more than 12 000 steps), or at the
  `_TANGENT_BACKOFFS`-th back-off of the step on them (a member that was slack at the last
  update and is taut now can make a light dof unstable: T092 backs off once, at omega dt ~
  250, 66 steps after the switch), for the rest of the relaxation. The dt of the masses'
  formula is the relaxation's starting step, so a back-off of the step still lowers omega dt.
"""
import numpy as np
from mpi4py import MPI

_UNSTABLE = 4.0 * 0.9 ** 2     # rho dt^2 above this: a mode near or past omega dt = 2 dominates
_BACKOFF = 0.7                 # factor on the step per back-off
# from rest under a constant force the half-step kinetic energies grow as 1 : 9 : 25 : 49 ...
# (ratios 9, 2.8, 1.96, ...): after _RAMP steps a ratio above _JUMP triggers the test at once
_RAMP, _JUMP = 3, 2.0
# tangent masses (module docstring): switch at residual <= _SWITCH x the largest applied nodal
# force; masses _MARGIN x the Gershgorin bound for the step; floor _FLOOR x the true mass;
# recomputed at a restart from rest at least _REMASS_EVERY steps after the last
_SWITCH, _MARGIN, _FLOOR, _REMASS_EVERY = 1e-2, 2.0, 1e-3, 50
# steps on the tangent's masses: at most _BUDGET_X x the steps to the switch and
# _BUDGET_SHARE x the relaxation's max_steps
_BUDGET_X, _BUDGET_SHARE = 12, 0.2
_TANGENT_BACKOFFS = 3          # back-offs of the step on the tangent's masses before giving them up


class RelaxationDiverged(RuntimeError):
    """The relaxation produced a non-finite residual, or stayed unstable after the back-offs."""


def residual(structure):
    """f_grav + f_load + f_ext - f_int on the free dofs, 0 on held ones [N] (owned dofs;
    collective: assembles f_int at the current displacement)."""
    st = structure.state
    structure.internal_force()
    return np.where(structure.free, structure.f_grav + structure.f_load + st.f_ext - st.f_int, 0.0)


def residual_max(structure):
    """max |f_grav + f_load + f_ext - f_int| over free dofs [N] (collective)."""
    r = residual(structure)
    return structure.comm.allreduce(float(np.abs(r).max(initial=0.0)), op=MPI.MAX)


def _nonfinite_message(structure, r, step):
    """Name the first global dof with a non-finite residual (collective)."""
    st = structure.state
    bad = np.nonzero(~np.isfinite(r))[0]
    lo = st.node_range[0]
    first = 3 * lo + int(bad[0]) if len(bad) else np.iinfo(np.int64).max
    first = structure.comm.allreduce(first, op=MPI.MIN)
    node, k = divmod(first, 3)
    users = [c.name for c in structure.components if node in set(np.asarray(c.node_ids()).tolist())]
    return (f"dynamic relaxation: non-finite residual force at step {step}: node {node}, "
            f"{'xyz'[k]} direction (used by {', '.join(users) if users else 'point masses only'}); "
            f"the state is lost (a step above the stable one, or a law evaluated out of its range)")


def _rayleigh_quotient(structure, f_int_u):
    """rho = v.K_t v / v.M v [1/s^2] of the current half-step velocity v, K_t v by a forward
    difference of f_int along v (f_int_u: f_int at the current u); 0 if v = 0 (collective).
    Leaves u unchanged (restored bit for bit) and f_int at the perturbed state."""
    st = structure.state
    v = np.where(structure.free, st.v, 0.0)
    vmax = structure.comm.allreduce(float(np.abs(v).max(initial=0.0)), op=MPI.MAX)
    vmv = st.sum(float(np.dot(st.m * v, v)))
    if not (vmax > 0.0 and vmv > 0.0):
        return 0.0
    umax = structure.comm.allreduce(float(np.abs(st.u).max(initial=0.0)), op=MPI.MAX)
    ext = np.ptp(st.X, axis=0).max() if len(st.X) else 0.0
    ext = structure.comm.allreduce(float(ext), op=MPI.MAX)
    h = 1e-7 * max(umax, ext, 1e-3) / vmax           # largest perturbation: 1e-7 x the size
    u0 = st.u.copy()
    st.u[:] = u0 + h * v
    structure.internal_force()
    vkv = st.sum(float(np.dot(v, st.f_int - f_int_u))) / h
    st.u[:] = u0
    return max(vkv / vmv, 0.0)


class _StepGuard:
    """Snapshots at the checks that pass, the Rayleigh-quotient test, and the back-off."""

    def __init__(self, structure, max_backoffs):
        self.s = structure
        self.max_backoffs = max_backoffs
        self.backoffs = 0
        self.snapshot()

    def snapshot(self):
        s = self.s
        self.u = s.state.u.copy()
        self.comp = [(c, c.get_state()) for c in s.components]

    def unstable(self, dt):
        """rho of the current motion if it signals an unstable step, else None."""
        f = self.s.state.f_int.copy()
        rho = _rayleigh_quotient(self.s, f)
        return rho if rho * dt * dt > _UNSTABLE else None

    def back_off(self, dt, rho, step):
        """Return to the snapshot at rest with a smaller step; the new step [s]."""
        if self.backoffs >= self.max_backoffs:
            raise RelaxationDiverged(
                f"dynamic relaxation: the step stays unstable at step {step} after "
                f"{self.backoffs} back-offs (dt = {dt:.4g} s, measured omega dt = "
                f"{np.sqrt(rho) * dt:.3g} > 2)")
        self.backoffs += 1
        s = self.s
        s.state.u[:] = self.u
        for c, state in self.comp:
            c.set_state(state)
        s.state.v[:] = 0.0
        s._started = False
        return _BACKOFF * dt


class _TangentMasses:
    """The relaxation's masses from the tangent's row sums (module docstring): inactive until
    the residual is below `switch_at` [N], then updated at the restarts from rest; back to
    the masses before if the residual stalls or the step keeps backing off on them. Names the
    masses in `structure.relax_masses`."""

    def __init__(self, structure, m_true, dt, safety, switch_at, max_steps=None):
        from .tangent import GlobalTangent
        self.s, self.m_true, self.switch_at, self.max_steps = structure, m_true, switch_at, max_steps
        self.K = GlobalTangent(structure)       # NotImplementedError: a component without one
        self.scale = _MARGIN * (dt / (2.0 * safety)) ** 2
        self.active = self.given_up = False
        self.last = self.backoffs = 0
        self.before = structure.relax_masses
        structure.relax_masses = "tangent"

    def at_check(self, step, res):
        """At a residual check of `res` [N]: start, or give the masses up when they overrun
        their budget. True if the masses changed (the state is then at rest)."""
        if not (self.active or self.given_up) and res <= self.switch_at:
            self.active = True
            self.m_before = self.s.state.m.copy()
            self.start = step
            self.budget = _BUDGET_X * step
            if self.max_steps is not None:
                self.budget = min(self.budget, _BUDGET_SHARE * self.max_steps)
            self.update(step)
            return True
        if not self.active:
            return False
        if step - self.start <= self.budget:
            return False
        self._give_up(f"over budget at step {step}")
        return True

    def restarted(self, step):
        """A restart from rest (kinetic-energy peak): the masses updated when due."""
        if self.active and step - self.last >= _REMASS_EVERY:
            self.update(step)

    def backed_off(self, step):
        """After a back-off of the step (the state at rest at the last snapshot): the
        `_TANGENT_BACKOFFS`-th on these masses gives them up."""
        if self.active:
            self.backoffs += 1
            if self.backoffs >= _TANGENT_BACKOFFS:
                self._give_up(f"unstable {self.backoffs} times, at step {step}")

    def _give_up(self, why):
        self.active, self.given_up = False, True
        self.s.relax_masses = f"{self.before} (the tangent's {why})"
        self._set(self.m_before)

    def update(self, step):
        """New masses from K at the current state [kg]."""
        self.K.assemble()
        self._set(np.maximum(self.scale * self.K.row_abs_sums(), _FLOOR * self.m_true))
        self.last = step

    def _set(self, m):
        st = self.s.state
        st.m[:] = m
        self.s.update_inverse_mass()
        st.v[:] = 0.0
        self.s._started = False

    def destroy(self):
        self.K.destroy()


def relax(structure, dt, tol=1e-6, atol=0.0, max_steps=200000, check_every=50, mass_scale_to=None,
          safety=0.8, adapt=True, max_backoffs=10, tangent_masses=False, attempt=None):
    """Run kinetic-damping dynamic relaxation; returns (converged, steps, residual [N]).

    attempt: (tol_a, fn): at the first residual check at or below tol_a x the largest
    applied nodal force (or at convergence, if that comes first) fn() is called once
    (collective), e.g. a static solve from there: True ends the relaxation as converged
    (fn has left the structure in equilibrium; the residual returned is the check's), False
    means fn has put the displacement and the components' states back, and the relaxation
    goes on with its velocities, masses and step as they were.

    mass_scale_to [s]: if given, components whose stable step is below it relax with
    fictitious masses (`_scale_masses`) and the step becomes min(mass_scale_to, safety x the
    structure's new stable step) instead of dt; the true masses are restored afterwards.
    tangent_masses: then every dof's mass from the tangent's row sums (module docstring);
    `structure.relax_masses` says which masses ran ("tangent", "members" or "true"; a
    structure with a component that has no tangent keeps the member masses).
    adapt: keep the step stable as the stiffness grows (module docstring); the step actually
    used at the end is `structure.relax_dt` [s], the number of back-offs
    `structure.relax_backoffs`. Raises RelaxationDiverged at the first non-finite residual
    (naming the node) or when the step stays unstable after `max_backoffs` back-offs."""
    with structure.plain_steps():        # its own masses and step: no sub-steps
        return _relax(structure, dt, tol, atol, max_steps, check_every, mass_scale_to, safety, adapt,
                      max_backoffs, tangent_masses, attempt)


def _relax(structure, dt, tol, atol, max_steps, check_every, mass_scale_to, safety, adapt, max_backoffs,
           tangent_masses, attempt):
    st = structure.state
    f_scale = structure.comm.allreduce(
        float(np.abs(np.where(structure.free, structure.f_grav + structure.f_load, 0.0)).max(initial=0.0)), op=MPI.MAX)
    target = max(tol * f_scale, atol)
    attempt_at = max(attempt[0] * f_scale, target) if attempt is not None else None
    damping, structure.damping = structure.damping, 0.0
    m_true = None
    if mass_scale_to is not None and mass_scale_to > dt:
        m_true = _scale_masses(structure, mass_scale_to / safety)
        dt = min(mass_scale_to, safety * structure.stable_dt()[0])
    structure.relax_masses = "true" if m_true is None else "members"
    tm = None
    if tangent_masses:
        m_true = st.m.copy() if m_true is None else m_true
        try:
            tm = _TangentMasses(structure, m_true, dt, safety, _SWITCH * f_scale, max_steps)
        except NotImplementedError:       # a component without a tangent: keep these masses
            tm = None
    st.v[:] = 0.0
    structure._started = False
    ke_old = 0.0
    res = np.inf
    guard = _StepGuard(structure, max_backoffs) if adapt else None
    since = 0                       # steps since the last restart from rest
    try:
        for k in range(1, max_steps + 1):
            structure.step(dt)
            ke = structure.step_kinetic_energy       # plain steps: all dofs in the step's sum
            since += 1
            if guard is not None and since > _RAMP and ke > _JUMP * ke_old:
                # kinetic energy growing faster than a start from rest allows: test now
                rho = guard.unstable(dt)
                if rho is not None:
                    dt = guard.back_off(dt, rho, k)
                    ke_old, since = 0.0, 0
                    if tm is not None:
                        tm.backed_off(k)
                    continue
            if ke < ke_old:
                st.v[:] = 0.0
                structure._started = False
                ke = 0.0
                since = 0
                if tm is not None:
                    tm.restarted(k)
            ke_old = ke
            if k % check_every == 0:
                r = residual(structure)
                finite = structure.comm.allreduce(bool(np.isfinite(r).all()), op=MPI.LAND)
                if not finite:
                    raise RelaxationDiverged(_nonfinite_message(structure, r, k))
                res = structure.comm.allreduce(float(np.abs(r).max(initial=0.0)), op=MPI.MAX)
                if attempt_at is not None and res <= attempt_at:
                    attempt_at = None
                    v, started = st.v.copy(), structure._started
                    if attempt[1]():
                        return True, k, res
                    st.v[:] = v                 # on as if it had not been tried
                    structure._started = started
                    structure.internal_force()  # f_int at u again (the step guard reads it)
                if res <= target:
                    return True, k, res
                if tm is not None and tm.at_check(k, res):
                    ke_old, since = 0.0, 0
                    if guard is not None:
                        guard.snapshot()
                    continue
                if guard is not None:
                    rho = guard.unstable(dt) if ke > 0.0 else None
                    if rho is None:
                        guard.snapshot()
                    else:
                        dt = guard.back_off(dt, rho, k)
                        ke_old, since = 0.0, 0
                        if tm is not None:
                            tm.backed_off(k)
        return False, max_steps, res
    finally:
        structure.relax_dt = dt
        structure.relax_backoffs = guard.backoffs if guard is not None else 0
        structure.damping = damping
        if tm is not None:
            tm.destroy()
        if m_true is not None:
            st.m[:] = m_true
            structure.update_inverse_mass()
        st.v[:] = 0.0
        structure._started = False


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
