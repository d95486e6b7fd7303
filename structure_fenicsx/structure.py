"""The structure: components on one global nodal state, advanced by explicit central difference.

Central difference with lumped mass (Belytschko et al. 2000, box 6.1), velocities at half steps:

    a_n       = M^-1 (f_grav + f_load + f_ext_n - f_int(u_n)) - alpha v_n
    v_{n+1/2} = ((1 - alpha dt/2) v_{n-1/2} + dt M^-1 f_n) / (1 + alpha dt/2)
    u_{n+1}   = u_n + dt v_{n+1/2}

with mass-proportional damping alpha [1/s] (damping force -alpha m v, v_n the mean of the
neighbouring half-step velocities). The first step starts from v_0 with a half step. Held dofs
keep zero velocity. Energy terms are evaluated at integer steps: kinetic with v_n, strain and
gravity with u_n; the work of applied loads and of the damping forces accumulates by the
trapezoid rule in displacement increments, so the balance closes to O(dt^2).
"""
from contextlib import contextmanager

import numpy as np
from mpi4py import MPI

from .central_difference import cd_predict, cd_update
from .component import check as check_component
from .nodal_state import NodalState


def gather_global_displacement(state):
    """(N, 3) global displacement on every rank, a new array (collective; for outputs, not
    the hot loop). One rank: a copy, without the pickling allgather (~20 us per call)."""
    if state.comm.size == 1:
        return state.u.reshape(-1, 3).copy()
    parts = state.comm.allgather(state.u)
    return np.concatenate(parts).reshape(-1, 3)


class ReactionGroups:
    """Node sets of `Structure.group_reactions` resolved on one rank: `parts` holds, per set,
    its listed direction columns and the (columns, owned nodes) table of its flat local dofs
    (a set's reaction is summed along its nodes, each column contiguous)."""

    def __init__(self, state, groups):
        self.parts = []
        for nodes, dofs in groups:
            _own, loc = state.owned_mask(np.asarray(nodes, dtype=np.int64))
            cols = ["xyz".index(ch) for ch in dofs]
            self.parts.append((cols, 3 * loc[None, :] + np.asarray(cols, dtype=np.int64)[:, None]))

    def __len__(self):
        return len(self.parts)


class StableStepError(ValueError):
    """A requested time step above the stable limit."""


class Structure:
    """Holds the nodal state, the components and the loads; `step(dt)` advances it.

    Build: `s = Structure(X)`, `s.add(component)`, `s.add_point_mass`, `s.fix`, `s.gravity = g`,
    `s.damping = alpha`, `s.add_point_load`, then `s.finalize()` (collective). A component is
    a `component.Component` (its docstring is the contract).
    """
    # what a step changes (the checkpoint's tree, `state_dict`): scalars, 2-vectors the same on
    # every rank, owned per-node arrays on the Structure and on its NodalState
    STATE_SCALARS = ("_started", "time", "steps", "dissipated", "external_work", "interface_work",
                     "_dt_last", "_dissip_tail", "_dissip_inc")
    STATE_SMALL = ("_work_tail", "_work_inc")
    STATE_NODE = ("_v_prev_half", "_vn")
    STATE_NODAL = ("u", "v", "f_ext")

    def __init__(self, X, comm=MPI.COMM_WORLD):
        self.state = NodalState(X, comm)
        self.comm = comm
        self.components = []
        self.gravity = np.zeros(3)
        self.damping = 0.0
        self._point_masses = []
        self._point_loads = []
        self._fixed = []
        self.finalized = False
        self.time = 0.0
        self.steps = 0
        # completed steps since construction, never reset (a state token: it moves by exactly
        # one per `step`; coupling.interface uses it to know the state changed only by a step)
        self.advances = 0

    # -- building -------------------------------------------------------------------------
    def add(self, component):
        """Add a component (a `component.Component`); returns it."""
        check_component(component)
        names = {c.name for c in self.components}
        if component.name in names:
            raise ValueError(f"two components are named {component.name!r}")
        self.components.append(component)
        return component

    def _check_nodes(self, nodes, what):
        nodes = np.atleast_1d(np.asarray(nodes, dtype=np.int64))
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= self.state.N):
            raise ValueError(f"{what}: node {int(nodes[(nodes < 0) | (nodes >= self.state.N)][0])} "
                             f"does not exist (there are {self.state.N} nodes)")
        return nodes

    def add_point_mass(self, nodes, masses):
        """Point masses [kg] at global nodes (e.g. the foot weights)."""
        nodes = self._check_nodes(nodes, "point mass")
        masses = np.broadcast_to(np.asarray(masses, dtype=float), nodes.shape)
        if np.any(~np.isfinite(masses)) or np.any(masses < 0):
            raise ValueError("point mass: masses must be >= 0 [kg]")
        self._point_masses.append((nodes, masses.copy()))

    def add_point_load(self, nodes, force):
        """Constant force [N] (3-vector or (n, 3)) on global nodes."""
        nodes = self._check_nodes(nodes, "point load")
        force = np.broadcast_to(np.asarray(force, dtype=float), (len(nodes), 3))
        self._point_loads.append((nodes, force.copy()))

    def fix(self, nodes, dofs="xyz"):
        """Hold the listed directions ('x', 'y', 'z' letters) of global nodes at zero displacement."""
        nodes = self._check_nodes(nodes, "support")
        comps = ["xyz".index(ch) for ch in dofs]
        self._fixed.append((nodes, comps))

    def finalize(self):
        """Build meshes, forms and scatters; assemble masses and gravity (collective)."""
        st = self.state
        for c in self.components:
            c.attach(st)
        st.m[:] = 0.0
        for c in self.components:
            c.add_mass()
        m3 = st.m.reshape(-1, 3)
        for nodes, masses in self._point_masses:
            own, loc = st.owned_mask(nodes)
            np.add.at(m3, (loc, slice(None)), masses[own][:, None])
        fixed3 = st.fixed.reshape(-1, 3)
        for nodes, comps in self._fixed:
            own, loc = st.owned_mask(nodes)
            for k in comps:
                fixed3[loc, k] = 1.0
        # nodes no component uses (e.g. a rigid wall's nodes in a shared mesh file) are inert:
        # hold them. A used free node always has mass (densities are > 0).
        used = np.zeros(st.N, bool)
        for c in self.components:
            used[c.node_ids()] = True
        for nodes, masses in self._point_masses:
            used[nodes[masses > 0]] = True
        fixed3[~used[st.node_range[0]:st.node_range[1]]] = 1.0
        self.free = st.fixed == 0.0
        self.update_inverse_mass()
        self.f_grav = (m3 * self.gravity[None, :]).ravel()
        self.f_load = np.zeros_like(st.u)
        f3 = self.f_load.reshape(-1, 3)
        for nodes, force in self._point_loads:
            own, loc = st.owned_mask(nodes)
            np.add.at(f3, loc, force[own])
        self._started = False
        self._v_prev_half = np.zeros_like(st.u)
        self.dissipated = 0.0
        self.external_work = 0.0       # work of the constant point loads [J]
        self.interface_work = 0.0      # work of the per-step external forces f_ext (contact) [J]
        self._vn = np.zeros_like(st.u)
        self._red = np.zeros(8)        # per-step work sums, the largest node step, sum m v^2
        self._red_mpi = np.zeros(7 + st.comm.size)
        self.step_kinetic_energy = None   # [J] 1/2 m v_n+1/2^2 of the last plain step
        self.max_node_step = np.inf    # largest node displacement of the last step [m]
        self._all_hooks = [c.after_step for c in self.components if c.has_after_step]
        self.sub_stepping = None
        self._plain = False
        self._free_cd = self.free
        self.finalized = True

    # -- sub-steps of stiff components ------------------------------------------------------
    def sub_step(self, components, n):
        """From the next step on, advance `components` (each a `sub_steps` component of this
        structure) in n sub-steps of every step (structure_fenicsx.sub_stepping); no
        components or n = 1: plain steps. Their `after_step` is then not called."""
        from .sub_stepping import SubStepping
        components = list(components)
        for c in components:
            if c not in self.components or not c.sub_steps:
                raise ValueError(f"component {c.name!r} cannot be sub-stepped")
        on = bool(components) and n > 1
        self.sub_stepping = SubStepping(self, components, n) if on else None
        skip = {id(c) for c in components} if on else set()
        self._hooks_between_sub_steps = [c.after_step for c in self.components
                                         if c.has_after_step and id(c) not in skip]
        self._free_cd = self.free.copy()
        if on:
            self._free_cd[self.sub_stepping.dofs] = False

    @contextmanager
    def plain_steps(self):
        """Steps of all nodes together inside the block (a dead-load relaxation with its own
        fictitious masses and step); the sub-steps resume after it."""
        self._plain = True
        try:
            yield
        finally:
            self._plain = False

    # -- time step ------------------------------------------------------------------------
    def stable_dt(self):
        """(dt, per-component dict) [s]: min of the components' steps, reduced for damping."""
        per = {c.name: self.comm.allreduce(c.stable_dt(), op=MPI.MIN) for c in self.components}
        return self.damped_step(min(per.values()) if per else np.inf), per

    def damped_step(self, dt):
        """The undamped stable step dt [s] reduced for the mass-proportional damping."""
        if self.damping > 0 and np.isfinite(dt):
            omega = 2.0 / dt
            xi = self.damping / (2.0 * omega)
            dt = dt * (np.sqrt(1.0 + xi * xi) - xi)
        return dt

    def check_dt(self, dt, force=False):
        """Refuse dt above the stable step (StableStepError) unless `force`."""
        limit, per = self.stable_dt()
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"time step dt = {dt} must be a positive number [s]")
        if dt > limit and not force:
            worst = min(per, key=per.get)
            raise StableStepError(f"time step dt = {dt:.4g} s is above the stable step {limit:.4g} s "
                                  f"(set by component {worst!r}); lower dt or force it")
        return limit

    def internal_force(self):
        """Recompute f_int at the current displacement (collective)."""
        st = self.state
        st.f_int[:] = 0.0
        for c in self.components:
            c.add_internal_force()
        return st.f_int

    def step(self, dt):
        """Advance one step of dt [s] (collective). Returns nothing; see `energies`."""
        self.internal_force()
        self._advance(dt)

    def predict(self, dt, dofs):
        """After `internal_force()`, at the owned flat dofs `dofs` (int64): an array (3, len)
        of v_prev, v0, g [m/s, m/s, m/(N s)] with which this step gives v_n+1/2 = v0 + g * df
        for a force df added to f_ext there (the map of `begin_step`, at those dofs only);
        v_prev the half-step velocity before the step as the work sums take it (0 on the
        first step)."""
        st = self.state
        out = np.empty((3, len(dofs)))
        cd_predict(dofs, self.f_grav, self.f_load, st.f_ext, st.f_int, self.inv_m, self.free, st.v,
                   dt, self.damping, self._started, out)
        return out

    @property
    def started(self):
        """False before the first step of a run (a half step from v_0, see the module)."""
        return self._started

    def advance(self, dt):
        """The step after `internal_force()` (and any change of f_ext): `step` = both."""
        self._advance(dt)

    def _advance(self, dt):
        """The step after f_int(u_n) is known: velocities, work bookkeeping, displacement.

        One fused kernel pass (`central_difference.cd_update`) and ONE allreduce per step for
        all work terms."""
        st = self.state
        al = self.damping
        red = self._red
        sub = None if self._plain else self.sub_stepping
        if sub is not None:
            sub.gather()
        # one fused pass: velocities, displacement and the work sums. Work of a force f over
        # [t_k, t_k+1] by the trapezoid rule in displacement, (u_k+1 - u_k) . (f_k + f_k+1)/2
        # (Belytschko et al. 2000, sec. 6.2.3): exact for a constant load. Summed, step n
        # contributes f_n . (du_n-1 + du_n)/2; the value at t_n takes back f_n . du_n / 2
        # (see `energies`). On the first step the increment before t_0 is zero.
        cd_update(self.f_grav, self.f_load, st.f_ext, st.f_int, self.inv_m, st.m,
                  self.free if sub is None else self._free_cd,
                  st.u, st.v, self._v_prev_half, self._vn, dt, al, self._started, red)
        if sub is not None:
            sub.advance(dt, self._started, al, red)
        self._started = True
        if st.comm.size > 1:
            # one allreduce: the seven sums, and each rank's largest step in its own slot
            buf = self._red_mpi
            buf[:6] = red[:6]
            buf[6] = red[7]
            buf[7:] = 0.0
            buf[7 + st.comm.rank] = red[6]
            tot = st.comm.allreduce(buf)
            inc = tot[:6] if al > 0 else tot[:4]
            step2 = float(tot[7:].max())
            mv2 = tot[6]
        else:
            inc = red[:6] if al > 0 else red[:4]
            step2 = red[6]
            mv2 = red[7]
        # the sub-stepped dofs are not in cd_update's sum
        self.step_kinetic_energy = 0.5 * float(mv2) if sub is None else None
        self.max_node_step = float(np.sqrt(step2))
        self._work_inc = inc[:2].copy()
        self._work_tail = inc[2:4] * 0.5 * dt
        self.external_work += inc[0]
        self.interface_work += inc[1]
        if al > 0:
            self._dissip_inc = float(inc[4])
            self._dissip_tail = float(inc[5]) * 0.5 * dt
            self.dissipated += self._dissip_inc
        else:
            self._dissip_tail = 0.0
        self._dt_last = dt
        for hook in self._all_hooks if sub is None else self._hooks_between_sub_steps:
            hook(dt)
        self.time += dt
        self.steps += 1
        self.advances += 1

    def reset_clock(self):
        """Make the current state the start of a run: time and step count zero, velocities
        zero, energy accumulators cleared (after a dead-load relaxation)."""
        self.time = 0.0
        self.steps = 0
        self.state.v[:] = 0.0
        self._started = False
        self.dissipated = self.external_work = self.interface_work = 0.0
        for c in self.components:
            c.reset_dissipation()

    def save_state(self, path):
        """Write the displacement and the components' internal states (cable friction) to an
        .npz file: `path` a file name or a binary file object (rank 0 writes; collective, the
        other ranks may pass None). Plain arrays only: load_state reads it without pickle."""
        U = self.displacement()
        extra = {}
        for c in self.components:
            for k, v in c.get_state().items():
                extra[f"{c.name}::{k}"] = np.asarray(v)
        if self.comm.rank == 0:
            np.savez(path, u=U, **extra)

    def load_state(self, path):
        """Set the displacement (and cable states) from `save_state`'s file; velocities zero.
        A file that is not a plain .npz (pickled objects, damaged): ValueError."""
        import zipfile
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: not a saved state ({type(e).__name__})") from None
        if not hasattr(d, "files"):
            raise ValueError(f"{path}: not a saved state (one array, not an .npz archive)")
        with d:
            U = d["u"]
            if U.shape != (self.state.N, 3):
                raise ValueError(f"{path}: state has {U.shape[0]} nodes, the structure has {self.state.N}")
            self.set_displacement(U)
            for c in self.components:
                pre = f"{c.name}::"
                c.set_state({k[len(pre):]: d[k] for k in d.files if k.startswith(pre)})
        self.advances += 2             # not one step: views of the state (the interface) refresh
        self.reset_clock()

    def state_dict(self):
        """Everything a step changes, for a checkpoint taken between steps (collective):

            {"N": nodes, "node": {name: (3 N,) array in global node order} (rank 0 only),
             "scalars": {...}, "small": {...}, "components": {name: component.state_dict()}}

        The per-node arrays (STATE_NODE on the Structure, "state." + STATE_NODAL on the nodal
        state) are gathered to rank 0, so the state loads on any number of ranks; the scalars
        and 2-vectors present (some exist only after a first step, or with damping) are the
        same on every rank; components with no state are left out."""
        comm = self.comm
        d = {k: getattr(self, k) for k in self.STATE_NODE}
        d.update(("state." + k, getattr(self.state, k)) for k in self.STATE_NODAL)
        parts = comm.gather({k: np.array(v, copy=True) for k, v in d.items()}, root=0)
        out = {"N": self.state.N}
        if comm.rank == 0:
            out["node"] = {k: np.concatenate([p[k] for p in parts]) for k in d}
        own = self.__dict__
        out["scalars"] = {k: own[k] for k in self.STATE_SCALARS if k in own}
        out["small"] = {k: np.array(own[k]) for k in self.STATE_SMALL if k in own}
        comps = {}
        for c in self.components:
            cs = c.state_dict()
            if cs:
                comps[c.name] = cs
        out["components"] = comps
        if self.sub_stepping is not None:
            out["sub_stepping"] = self.sub_stepping.state_dict()
        return out

    def load_state_dict(self, d):
        """Restore `state_dict`'s tree (given on every rank, "node" included): each rank takes
        its owned nodes. A tree of another node count: ValueError."""
        st = self.state
        if d["N"] != st.N:
            raise ValueError(f"checkpoint has {d['N']} structure nodes, the scene has {st.N}")
        lo, hi = st.node_range
        for k, g in d["node"].items():
            part = g[3 * lo:3 * hi]
            if k.startswith("state."):
                getattr(st, k[6:])[:] = part
            else:
                getattr(self, k)[:] = part
        for k, v in d["scalars"].items():
            setattr(self, k, v)
        for k, v in d["small"].items():
            setattr(self, k, np.array(v, copy=True))
        for c in self.components:
            cs = d["components"].get(c.name)
            if cs:
                c.load_state_dict(cs)
        if self.sub_stepping is not None and "sub_stepping" in d:
            self.sub_stepping.load_state_dict(d["sub_stepping"])

    # == strong coupling: a step predicted without committing ==============================
    # `step(dt)` == `begin_step(dt)` + `finish_step(dt)` (bit for bit, tested). Between the two
    # the caller may change `state.f_ext` (the interface force F) any number of times; the
    # step is affine in it, so the caller predicts u_n+1(F) and v_n+1/2(F) from the map that
    # begin_step returns without assembling again (coupling.strong_coupling).
    def begin_step(self, dt):
        """Assemble f_int(u_n) once and return (v0, g), owned flat arrays (reused, do not
        keep): with f_ext changed by dF from its value now, the step gives

            v_n+1/2 = v0 + g * dF,    u_n+1 = u_n + dt * v_n+1/2

        (g = dt M^-1 / (1 + alpha dt/2), dt/2 M^-1 on the first step, 0 on held dofs; exact
        up to round-off). Commit with `finish_step(dt)` (collective)."""
        st = self.state
        if self.sub_stepping is not None:
            raise RuntimeError("begin_step: a structure with sub-stepped components has no affine step map")
        self.internal_force()
        if not hasattr(self, "_pred_v0"):
            self._pred_v0 = np.zeros_like(st.u)
            self._pred_g = np.zeros_like(st.u)
            self._pred_fint = np.zeros_like(st.u)
        np.copyto(self._pred_fint, st.f_int)
        f = self.f_grav + self.f_load + st.f_ext - st.f_int
        a = f * self.inv_m
        al = self.damping
        v0, g = self._pred_v0, self._pred_g
        if not self._started:
            v0[:] = st.v + 0.5 * dt * (a - al * st.v)
            np.multiply(self.inv_m, 0.5 * dt, out=g)
        else:
            v0[:] = ((1.0 - 0.5 * al * dt) * st.v + dt * a) / (1.0 + 0.5 * al * dt)
            np.multiply(self.inv_m, dt / (1.0 + 0.5 * al * dt), out=g)
        v0[~self.free] = 0.0
        g[~self.free] = 0.0
        self._pending = (dt, self.steps)
        return v0, g

    def finish_step(self, dt):
        """Commit the step begun by `begin_step(dt)` with the current `state.f_ext`: the same
        update and energy bookkeeping as `step` (interface_work included), f_int(u_n) not
        assembled again (collective)."""
        if getattr(self, "_pending", None) != (dt, self.steps):
            raise RuntimeError("finish_step: call begin_step(dt) with the same dt first")
        self._pending = None
        st = self.state
        np.copyto(st.f_int, self._pred_fint)
        # from here on the same update as `step` after `self.internal_force()`
        self._advance(dt)
    # == end of strong coupling block =======================================================

    # -- energy and reactions -------------------------------------------------------------
    def energies(self):
        """Energy terms [J] at the time of the last completed step's start (t_n).

        Call right after `step`: kinetic uses v_n, strain/gravity use u_n, and the accumulated
        dissipation/work are counted up to t_n. A component whose internal state the step has
        already advanced to t_n+1 in its `after_step` (the sliding cable's friction state)
        reports its strain energy and dissipation of t_n through `strain_energy_at_step_start`
        / `dissipated_at_step_start`: u_n with the state of u_n+1 is not a state of the run.
        Returns a dict with `balance` = initial total minus current total (zero for a perfect
        scheme)."""
        st = self.state
        dt = self._dt_last
        u_n = st.u - dt * st.v
        kinetic = 0.5 * st.sum(float(np.dot(st.m * self._vn, self._vn)))
        u_save = st.u.copy()
        st.u[:] = u_n
        strain = 0.0
        strain_by = {}
        for c in self.components:
            c.pull_displacement()
            strain_by[c.name] = c.strain_energy_at_step_start()
            strain += strain_by[c.name]
        st.u[:] = u_save
        grav = -st.sum(float(np.dot(self.f_grav, u_n)))
        # the parts of `dissipated`: mass-proportional damping, then per component (sliding
        # cable friction, brake plastic work)
        dissipated_by = {"damping": self.dissipated - self._dissip_tail}
        dissipated_by.update((c.name, c.dissipated_at_step_start())
                             for c in self.components if c.dissipation_kind is not None)
        dissip = dissipated_by["damping"] + sum(v for k, v in dissipated_by.items() if k != "damping")
        work = self.external_work - self._work_tail[0]
        follower = [c.load_work() for c in self.components if c.is_load]
        if follower:       # loads assembled each step (follower pressure): their work
            work = work + sum(follower)
        iwork = self.interface_work - self._work_tail[1]
        return dict(time=self.time - dt, kinetic=kinetic, strain=strain,
                    gravity_potential=grav, dissipated=dissip, external_work=work + iwork,
                    load_work=work, interface_work=iwork,
                    total=kinetic + strain + grav + dissip - work - iwork,
                    strain_by=strain_by, dissipated_by=dissipated_by)

    def kinetic_energy_half(self):
        st = self.state
        return 0.5 * st.sum(float(np.dot(st.m * st.v, st.v)))

    def nodal_reactions(self, recompute=True):
        """(owned nodes, 3) support reactions [N]: f_int - f_grav - f_load - f_ext on the held
        dofs (the force the supports exert ON the structure), 0 on free ones. recompute:
        assemble f_int at the current displacement (collective); False: the last step's f_int."""
        st = self.state
        if recompute:
            self.internal_force()
        return np.where(self.free, 0.0, st.f_int - self.f_grav - self.f_load - st.f_ext).reshape(-1, 3)

    def reactions(self):
        """Total support reaction force [N] (3,) at the current displacement (collective)."""
        return self.comm.allreduce(self.nodal_reactions().sum(axis=0), op=MPI.SUM)

    def group_reactions(self, groups, recompute=True):
        """Support reaction forces [N] per node set: (len(groups), 3), the same on every rank
        (collective; one allreduce for all sets).

        groups: a list of (nodes, dofs) with nodes global ids and dofs a string of 'xyz'
        letters, or that list's `reaction_groups` (resolved once for many calls): set k
        sums, over its nodes, the components of r = f_int - f_grav - f_load - f_ext (the
        force the supports exert ON the structure) on its listed directions that are held.
        A held direction listed by two sets counts in both. recompute: assemble f_int at the
        current displacement (as `reactions`); False: use the f_int of the last step, i.e.
        the reactions at that step's start t_n with the interface force of t_n (what a run's
        output row at t_n reports; no assembly, the state is left untouched)."""
        r = self.nodal_reactions(recompute).reshape(-1)
        out = np.zeros((len(groups), 3))
        sel = groups if isinstance(groups, ReactionGroups) else self.reaction_groups(groups)
        for k, (cols, flat) in enumerate(sel.parts):
            out[k, cols] = r[flat].sum(axis=1)
        if self.comm.size > 1:
            out = self.comm.allreduce(out, op=MPI.SUM)
        return out

    def reaction_groups(self, groups):
        """`groups` (as for `group_reactions`) with this rank's node offsets and columns
        looked up once: pass the result to `group_reactions` at every output row."""
        return ReactionGroups(self.state, groups)

    def total_mass(self):
        """Total lumped mass [kg] of all components and point masses (collective)."""
        return self.state.sum(float(self.state.m.sum()) / 3.0)

    def displacement(self):
        """(N, 3) global displacement on every rank (collective)."""
        return gather_global_displacement(self.state)

    def update_inverse_mass(self):
        """inv_m [1/kg] from the current lumped masses (0 on held dofs): call after changing
        `state.m` (the relaxation's fictitious masses)."""
        m = self.state.m
        self.inv_m = np.where(self.free, 1.0 / np.where(m > 0, m, 1.0), 0.0)

    def set_displacement(self, U):
        """Set the displacement from a global (N, 3) array [m] given on every rank (each
        rank takes its owned nodes)."""
        U = np.asarray(U, dtype=float)
        if U.shape != (self.state.N, 3):
            raise ValueError(f"displacement has shape {U.shape}, the structure has ({self.state.N}, 3)")
        lo, hi = self.state.node_range
        self.state.u[:] = U[lo:hi].ravel()

    def destroy(self):
        for c in self.components:
            c.destroy()
        self.state.destroy()

