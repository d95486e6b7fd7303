"""The sliding cable as a component of the structure: a `SlidingCable` on the global nodal
state (see `SlidingCableComponent`)."""
import numpy as np

from ..component import Component
from .element import SlidingCable


def kernel_state(obj):
    """numpy arrays and scalars of an object's __dict__ (the kernel's warm-start state)."""
    out = {}
    for k, v in obj.__dict__.items():
        if isinstance(v, np.ndarray) or isinstance(v, (bool, int, float, np.generic)):
            out[k] = v.copy() if isinstance(v, np.ndarray) else v
    return out


def load_kernel_state(obj, d):
    """Restore `kernel_state` arrays in place (other objects may reference them), the rest by
    assignment."""
    for k, v in d.items():
        cur = obj.__dict__.get(k)
        if isinstance(cur, np.ndarray) and isinstance(v, np.ndarray) and cur.shape == v.shape:
            cur[...] = v
        else:
            setattr(obj, k, v.copy() if isinstance(v, np.ndarray) else v)


class SlidingCableComponent(Component):
    """A `SlidingCable` on the structure's global nodal state (a Structure component).

    `path` lists global node ids in order (net shackles, post heads, anchors, a roller). Every
    rank gathers the positions of all path nodes (the path is short) and evaluates the same
    kernel, so the friction state is identical on all ranks; rank 0 alone adds the forces and
    the rope's mass into the global vectors. The rope's lumped mass is distributed along the
    reference path once, at set-up (it does not follow the sliding; for the paper's rope it is
    ~1.3 kg/m against the net's and foot weights' masses).

    Parameters (SI): E [Pa], A [m2], density [kg/m3], prestress [Pa], friction mu [-] at every
    interior node (scalar or one per interior node), no_compression, unstretched_length [m]
    (default the drawn path length), friction_rule: the kernel's normal force of the friction
    law, "bisector" (default) or "resultant" (`SlidingCable`'s friction_normal).
    """

    dissipation_kind = "rope_friction"       # what `dissipated` books (energy.csv column)
    reports_axial_force = True
    count_unit = "path nodes"

    def __init__(self, path, E, A, density, prestress=0.0, friction=0.0, no_compression=True,
                 unstretched_length=None, name="cable", friction_rule="bisector"):
        path = np.asarray(path)
        if path.ndim != 1 or not np.issubdtype(path.dtype, np.integer):
            raise ValueError(f"{name}: path must be a list of node ids")
        if len(path) < 2:
            raise ValueError(f"{name}: a cable path needs at least two nodes (got {len(path)})")
        rep = np.nonzero(path[1:] == path[:-1])[0]
        if len(rep):
            raise ValueError(f"{name}: path repeats node {int(path[rep[0]])} consecutively")
        self.path = path.astype(np.int64)
        self.name = name
        self._args = dict(E=E, A=A, rho=density, prestress=prestress, mu=friction,
                          no_compression=no_compression, unstretched_length=unstretched_length, name=name)
        if friction_rule != "bisector":
            self._args["friction_normal"] = friction_rule
        self.state = None

    def node_ids(self):
        return np.unique(self.path)

    def attach(self, state):
        from ..nodal_state import NodeScatter
        if self.path.min() < 0 or self.path.max() >= state.N:
            bad = int(self.path[(self.path < 0) | (self.path >= state.N)][0])
            raise ValueError(f"{self.name}: path node {bad} does not exist (there are {state.N} nodes)")
        self.state = state
        self.X = state.X[self.path]
        self.cable = SlidingCable(self.X, **self._args)
        n = len(self.path)
        self._u = np.zeros(3 * n)
        self._all = NodeScatter(state, self.path)
        self._u_vec = NodeScatter.wrap(self._u)
        self._root = state.comm.rank == 0
        self._f = np.zeros(3 * n)
        self._add = NodeScatter(state, self.path if self._root else np.zeros(0, np.int64))
        self._f_vec = NodeScatter.wrap(self._f if self._root else np.zeros(0))
        self.x = self.X.copy()

    def pull_displacement(self):
        self._all.gather(self.state.vec("u"), self._u_vec)
        np.add(self.X, self._u.reshape(-1, 3), out=self.x)

    def _add_to(self, values, name):
        if self._root:
            self._f[:] = values.ravel()
        self._add.add(self._f_vec, self.state.vec(name))

    def add_mass(self):
        m = self.cable.lumped_mass(self.X)
        self._add_to(np.repeat(m, 3), "m")

    def add_internal_force(self):
        self.pull_displacement()
        if self._root:
            self.cable.internal_force(self.x, out=self._f.reshape(-1, 3))
        self._add.add(self._f_vec, self.state.vec("f_int"))

    def after_step(self, dt):
        """Commit the friction state at the new positions (stick/slip return mapping)."""
        self.pull_displacement()
        self.cable.update(self.x, dt)

    # -- sub-steps (Structure.sub_step): the rope's nodes advanced in steps of their own --
    sub_steps = True

    def substep_nodes(self):
        return self.path

    def substep_force(self, x, out):
        """f_int (n, 3) [N] at path positions x with the committed friction state."""
        self.cable.internal_force(x, out=out)

    def substep_commit(self, x, first):
        """The return mapping at x; over a structure's sub-steps the state "at the step's
        start" and the step's friction work stay those of the whole step (the energy row of
        t_n, `strain_energy_at_step_start`)."""
        self.cable.update(x, accumulate=not first)

    def strain_energy(self):
        """Elastic energy [J] at the displacement last pulled (same on every rank), with the
        committed friction state (the one of the positions of the last `after_step`)."""
        return self.cable.strain_energy(self.x)

    def strain_energy_at_step_start(self):
        """Elastic energy [J] at the displacement last pulled with the friction state of the
        last step's start: `after_step` has already mapped the state to u_n+1, and
        `Structure.energies` reports t_n (pull u_n first; same on every rank)."""
        return self.cable.strain_energy(self.x, previous=True)

    def dissipated(self):
        """Friction work so far [J] (same on every rank)."""
        return self.cable.dissipated_energy

    def dissipated_at_step_start(self):
        """Friction work up to the last step's start t_n [J]: without the work of the return
        mapping at u_n+1 done by the last `after_step` (pairs with
        `strain_energy_at_step_start`)."""
        return self.cable.dissipated_energy - self.cable.last_friction_work

    def reset_dissipation(self):
        self.cable.dissipated_energy = 0.0
        self.cable.last_friction_work = 0.0

    def get_state(self):
        """The friction state (unstretched chain lengths, stick/slip) for save/restart."""
        return self.cable.get_state()

    def set_state(self, state):
        if state:
            self.cable.set_state(state)

    def tension(self):
        """Axial force per segment [N] at the displacement last pulled."""
        return self.cable.tension(self.x)

    def max_axial_force(self):
        self.pull_displacement()
        return float(np.max(self.tension()))

    def stable_dt(self):
        """The kernel's step with the GLOBAL nodal masses at the path nodes (net, point masses),
        held path nodes treated as immovable."""
        from ..nodal_state import NodeScatter
        m = np.zeros(3 * len(self.path))
        fx = np.zeros(3 * len(self.path))
        for arr, name in ((m, "m"), (fx, "fixed")):
            v = NodeScatter.wrap(arr)
            self._all.gather(self.state.vec(name), v)
            v.destroy()
        self.pull_displacement()
        fixed = fx.reshape(-1, 3).min(axis=1) > 0
        return float(self.cable.stable_dt(self.x, m_nodes=m.reshape(-1, 3)[:, 0], fixed=fixed))

    def destroy(self):
        for o in (self._u_vec, self._f_vec):
            o.destroy()
        self._all.destroy()
        self._add.destroy()

    # -- capabilities of the Component interface ------------------------------------------
    def count(self):
        return len(self.path)

    def axial_force(self):
        """Axial force per segment [N] at the current displacement (same on every rank)."""
        self.pull_displacement()
        return self.tension()

    def tangent(self, state):
        from .tangent import CableTangentMatrix
        return CableTangentMatrix(self, state)

    def static_history(self):
        """(chain unstretched lengths [m], rope length [m]) with friction between chains, else None."""
        if self.cable.n_chains <= 1:
            return None
        return self.cable.chain_unstretched_lengths, self.cable.L

    def set_static_history(self, values):
        state = self.cable.get_state()
        state["Lc"] = values
        self.cable.set_state(state)

    def state_dict(self):
        """{"state": the friction state, "kernel": the kernel's warm-start arrays (so a restart
        repeats the return mapping bit for bit)}."""
        d = super().state_dict()
        d["kernel"] = kernel_state(self.cable)
        return d

    def load_state_dict(self, d):
        super().load_state_dict(d)
        if "kernel" in d:
            load_kernel_state(self.cable, d["kernel"])
