"""contacts.csv (opt-in: [output].contacts = true): the contact force [N] on each rock by each
partner at each output row, and the partner's cumulative impulse on it [N s]:

    t, rock, partner, Fx, Fy, Fz, impulse, Jx, Jy, Jz      (impulse = |J|)

partner: a triangle set (the net: "net"; a triangle wall by its name), a plane wall by its
name, another rock by its name (see DemSystem.partner_forces for how shares are found and
when two partners are reported together). F is the force of the last DEM step (the force of
t_n that rocks.csv's row at t_n continues with); J = sum over every DEM step (sub-steps
included) of F_k h, the impulse that velocity Verlet gives the rock: with no other force,
m (v_after - v_before) = J to round-off when the contact begins and ends within the run. A
row is written for every pair that has touched since the start (its J stays after the
contact ends).

The DEM step itself is untouched: the observer wraps the DemSystem instance's `step` to add
up the impulses after each step, only when the option is on. The strong coupling scheme
repeats DEM steps within a structure step, so it is refused there.
"""
import os

import numpy as np

from .output_observer import OutputObserver, csv_mark, csv_table
from .scene import SceneError

COLUMNS = ["t", "rock", "partner", "Fx", "Fy", "Fz", "impulse", "Jx", "Jy", "Jz"]


class ContactsOutput(OutputObserver):
    name = "contacts"

    @staticmethod
    def enabled(sim):
        return sim.dem is not None and sim.scene["output"]["contacts"]

    def open(self, out, sim, saved=None):
        super().open(out, sim, saved)
        if sim.strong is not None:
            raise SceneError(f"{sim.scene['_file']}: [output].contacts: not available with coupling.scheme = \"strong\"")
        saved = saved or {}
        self.impulse = {k: np.array(v) for k, v in saved.get("impulse", {}).items()}
        self.force = {}
        self.csv = csv_table(os.path.join(out, "contacts.csv"), COLUMNS, sim.rank == 0, saved)
        dem = sim.dem
        step = dem.step

        def step_and_add(dt):
            step(dt)
            self._add(dt)

        dem.step = step_and_add                 # an instance attribute: removed in close
        if dem.n_steps:
            self._collect()                     # the forces of the restart state

    def _collect(self):
        dem = self.sim.dem
        self.force = {}
        for i, partner, F in dem.partner_forces():
            self.force[(dem.rocks[i][2], partner)] = F

    def _add(self, dt):
        self._collect()
        for key, F in self.force.items():
            J = self.impulse.get(key)
            if J is None:
                J = self.impulse[key] = np.zeros(3)
            J += F * dt

    def at_output(self, t, step):
        for (rock, partner), J in self.impulse.items():
            F = self.force.get((rock, partner), np.zeros(3))
            self.csv.row([t, rock, partner] + F.tolist() + [float(np.linalg.norm(J))] + J.tolist())

    def state_dict(self):
        return {**csv_mark(self.csv), "impulse": {k: v.copy() for k, v in self.impulse.items()}}

    def close(self, summary):
        self.csv.close()
        self.sim.dem.__dict__.pop("step", None)
        summary["contact_impulses"] = {f"{r}|{p}": J.tolist() for (r, p), J in self.impulse.items()}
