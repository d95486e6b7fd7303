"""Advancing the coupled system one step of dt: the weak (staggered) scheme's halves, the
strong scheme's iterated step, and the one DEM-advance path both use.

A stepper has two halves, called by the run loop around the output rows of t_n:
    structure_half(step, t)   the structure t_n -> t_n+1 (strong: structure and rocks)
    rocks_half()              the rocks t_n -> t_n+1 (weak; None where there is nothing to do)
and state_dict()/load_state_dict(d) for the checkpoint's loop record ({x_old, v_old}: the
interface nodes the DEM last saw, None without an interface).
"""
import math

import numpy as np


class DemAdvance:
    """The DEM from t_n to t_n+1 in nsub sub-steps with the net's nodes moving linearly in
    time from x_old to x_new (velocities v_new throughout); the sub-steps' node forces are
    averaged (the impulse is kept). One kept array holds the sub-steps' nodes: the DEM keeps
    its compiled-call arguments while it is handed the same array objects."""

    def __init__(self, dem, net_set, n_nodes):
        self.dem, self.net_set = dem, net_set
        self._xk = np.empty((n_nodes, 3))
        self.impulses = None      # a callable giving the rocks' (rock, P, J) for this advance, or None

    def forces(self, x_old, x_new, v_new, dt, nsub, f_avg, hint=None):
        """Advance; returns the node forces of t_n+1: the DEM's reused array for nsub = 1
        (x_old and f_avg unused), else f_avg (n, 3) filled with the sub-steps' mean. hint: a
        bound [m] on how far the nodes moved since the DEM last saw them (None: unknown)."""
        dem, net = self.dem, self.net_set
        imp = self.impulses() if self.impulses is not None else None
        if self.impulses is not None:
            self._note_dashpot_force(imp, dt)
        if nsub == 1:
            if imp is not None:
                dem.apply_impulses(*imp)
            dem.set_triangle_nodes(x_new, v_new, net, hint)
            dem.step(dt)
            return dem.triangle_node_forces(net)
        h = dt / nsub
        xk = self._xk
        if imp is not None:
            imp = (imp[0], imp[1], imp[2] / nsub)      # spread evenly over the sub-steps
        for k in range(1, nsub + 1):
            a = k / nsub
            if k == nsub:
                np.copyto(xk, x_new)
            else:
                np.multiply(x_old, 1 - a, out=xk)
                xk += a * x_new
            if imp is not None:
                dem.apply_impulses(*imp)
            dem.set_triangle_nodes(xk, v_new, net, None if hint is None else hint / nsub)
            dem.step(h)
            if k == 1:
                np.copyto(f_avg, dem.triangle_node_forces(net))
            else:
                f_avg += dem.triangle_node_forces(net)
        f_avg /= nsub
        return f_avg

    def _note_dashpot_force(self, imp, dt):
        """The net set's rock_dashpot_force for this advance: each rock's impulses / dt [N]."""
        ts = self.dem.triangle_sets[self.net_set]
        if imp is None:
            if ts.rock_dashpot_force.any():
                ts.rock_dashpot_force = np.zeros_like(ts.rock_dashpot_force)
            return
        fd = np.zeros((len(self.dem.rocks), 3))
        np.add.at(fd, imp[0], imp[2] / dt)
        ts.rock_dashpot_force = fd


class _NodeMemory:
    """x_old, v_old: the interface nodes of t_n as the DEM saw them (copies made at the start
    of a run, after the dead load), kept for the sub-steps' interpolation."""

    def __init__(self, sim):
        self.sim = sim
        self.x_old = self.v_old = None

    def start(self):
        itf = self.sim.interface
        if itf is not None:
            x_old, v_old = itf.pull()
            self.x_old, self.v_old = x_old.copy(), v_old.copy()

    def state_dict(self):
        itf = self.sim.interface
        if itf is not None:
            # the node positions / velocities the DEM last saw (with one DEM step per
            # structure step the DEM advance does not keep its own copy)
            np.copyto(self.x_old, itf.x)
            np.copyto(self.v_old, itf.v)
        return {"x_old": self.x_old, "v_old": self.v_old}

    def load_state_dict(self, d):
        self.x_old, self.v_old = d["x_old"], d["v_old"]


class WeakStepper(_NodeMemory):
    """One pass per step: the structure with the interface force of t_n, then the rocks
    with the nodes of t_n+1 (Simulation._dem_advance), whose forces go to the structure for
    the next step."""

    def __init__(self, sim):
        super().__init__(sim)
        s, itf = sim.structure, sim.interface
        self.structure_half = None if s is None else \
            (lambda step, t, _step=sim.structure_step, _dt=sim.dt: _step(_dt))
        self.rocks_half = None if sim.dem is None else self._rocks
        self._f_avg = np.zeros((len(itf.nodes), 3)) if (itf is not None and sim.subcycles > 1) else None
        self._advance = sim._dem_advance
        self._dt, self._nsub = sim.dt, sim.subcycles

    def _rocks(self):
        self._advance(self.x_old, self.v_old, self._f_avg, self._dt, self._nsub)

    @staticmethod
    def advance(sim, x_old, v_old, f_avg, dt, nsub):
        """The weak scheme's DEM half (see Simulation._dem_advance)."""
        dem, itf = sim.dem, sim.interface
        if itf is None:
            for _ in range(nsub):
                dem.step(dt / nsub)
            return
        x_new, v_new = itf.pull()
        # after a near-only gather the DEM's nodes moved by at most the structure's largest
        # node step (far nodes keep their values): a bound that spares the DEM a node pass
        hint = None if itf.last_pull_full else sim.structure.max_node_step * (1.0 + 1e-9) + 1e-12
        f = sim._dem_path.forces(x_old, x_new, v_new, dt, nsub, f_avg, hint)
        if nsub == 1:
            # one DEM step: its node forces are zero outside the nodes it touched (it clears
            # last step's), so only those rows and last step's change
            itf.push_rows(f, sim.dem.triangle_touched_nodes(sim.net_set))
            return
        itf.push(f)
        x_old[:] = x_new
        v_old[:] = v_new


class StrongStepper(_NodeMemory):
    """The strong scheme (coupling.strong_coupling): structure and rocks in one iterated
    step; a step whose iterations end above coupling.max_residual stops the run."""

    def __init__(self, sim):
        super().__init__(sim)
        self.structure_half = self._step
        self.rocks_half = None
        self._max_residual = sim.scene["coupling"]["max_residual"]

    def _step(self, step, t_n):
        sim = self.sim
        it, rel = sim.strong.step(sim.dt)
        if not (rel <= self._max_residual):
            from .run_stopped import RunStopped
            raise RunStopped(f"strong coupling diverged at step {step} (t = {t_n:.6g} s): relative interface "
                             f"force residual {rel:.3g} after {it} iterations > coupling.max_residual = "
                             f"{self._max_residual:g}; lower time.dt (the contact on the "
                             f"lightest net nodes limits it to ~{sim.limits.get('contact-net node', math.nan):.3g} s)")


def make_stepper(sim):
    """The stepper of sim's coupling scheme (coupling.scheme)."""
    return StrongStepper(sim) if sim.strong is not None else WeakStepper(sim)
