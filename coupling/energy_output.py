"""energy.csv and the energy-balance check of a run.

Row: t, kinetic_rocks, kinetic_structure, strain (structure + rock contact springs),
gravity_potential, dissipated, external_work [J], balance_error, then the parts of strain and
dissipated (`energy_part_names`). The balance error is (total - total_0) / scale with total =
kinetic + strain + potential + dissipated - external work and scale the largest energy in
motion so far (kinetic + strain + dissipated + load work): relative, never divided by ~0.
The contact work between rocks and net is internal to the coupled system: the DEM's
work_on_triangles is not counted, the net's gain shows in its kinetic/strain energy.
"""
import sys

import numpy as np

from .output_observer import OutputObserver

ENERGY_NAMES = ("kinetic_rocks", "kinetic_structure", "strain", "gravity_potential", "dissipated", "external_work")


def energy_row(e_struct, dem_energy):
    """([the six energy columns], total) from the structure's and the DEM's energies [J]."""
    k_r = dem_energy["kinetic"] if dem_energy else 0.0
    k_s = e_struct["kinetic"] if e_struct else 0.0
    strain = (e_struct["strain"] if e_struct else 0.0) + (dem_energy["elastic"] if dem_energy else 0.0)
    grav = (e_struct["gravity_potential"] if e_struct else 0.0) + (dem_energy["potential"] if dem_energy else 0.0)
    diss = (e_struct["dissipated"] if e_struct else 0.0) + (dem_energy["dissipated"] if dem_energy else 0.0)
    work = e_struct["load_work"] if e_struct else 0.0
    total = k_r + k_s + strain + grav + diss - work
    return [k_r, k_s, strain, grav, diss, work], total


def part_components(structure):
    """(the components with strain energy, those with their own dissipation)."""
    comps = structure.components if structure is not None else []
    return ([c for c in comps if not c.is_load],
            [c for c in comps if c.dissipation_kind is not None])


def energy_part_names(structure, dem):
    """See Simulation.energy_part_names."""
    strain, diss = part_components(structure)
    names = [f"strain:{c.name}" for c in strain]
    if dem is not None:
        names.append("strain_contacts")
    if structure is not None:
        names.append("dissipated_damping")
    names += [f"{c.dissipation_kind}:{c.name}" for c in diss]
    if dem is not None:
        names += ["dissipated_contact_normal", "dissipated_contact_friction"]
    return names


def energy_parts(structure, dem, e_struct, dem_energy):
    """The values of `energy_part_names` at this output row [J]."""
    strain, diss = part_components(structure)
    vals = [e_struct["strain_by"][c.name] for c in strain] if e_struct else []
    if dem is not None:
        vals.append(dem_energy["elastic"] if dem_energy else 0.0)
    if structure is not None:
        vals.append(e_struct["dissipated_by"]["damping"])
        vals += [e_struct["dissipated_by"][c.name] for c in diss]
    if dem is not None:
        vals += [dem_energy["dissipated_normal"], dem_energy["dissipated_friction"]] if dem_energy else [0.0, 0.0]
    return vals


class EnergyRows(OutputObserver):
    """energy.csv rows (through sim._energy_row / sim._energy_parts). State: e0 (the first
    row's total), scale, max_err, dem_e (the DEM's energies at the last output time: taken
    after the rocks' half of the step before an output row), prev_cols (the previous row's
    columns) and warned (the step of the balance warning, once)."""
    name = "energy"
    KEYS = ("max_err", "e0", "scale", "dem_e", "prev_cols", "warned")

    def __init__(self, table, every):
        self.table, self.every = table, every

    def open(self, out, sim, saved=None):
        self._dem = sim.dem
        self.max_err, self.e0, self.scale = 0.0, None, 0.0
        self.dem_e = sim.dem.energy_balance() if sim.dem is not None else None
        self.prev_cols, self.warned = None, []
        self.err = self.cols = None
        super().open(out, sim, saved)

    def at_output(self, t, step):
        sim = self.sim
        e_s = sim.structure.energies() if sim.structure is not None else None
        dem_e = self.dem_e
        if sim.net_dashpot is not None:
            dem_e = sim.net_dashpot.energies_at_step_start(dem_e)
        cols, total = sim._energy_row(e_s, dem_e)
        if self.e0 is None:
            self.e0 = total
        # relative to the energy in motion: kinetic + strain + dissipated + load work
        self.scale = max(self.scale, cols[0] + cols[1] + abs(cols[2]) + abs(cols[4]) + abs(cols[5]))
        err = (total - self.e0) / max(self.scale, 1e-30)
        self.max_err = max(self.max_err, abs(err))
        self.table.row([t] + cols + [err] + sim._energy_parts(e_s, dem_e))
        self.err, self.cols = err, cols

    def after_step(self, step, t):
        if self._dem is not None and (step + 1) % self.every == 0:
            self.dem_e = self._dem.energy_balance()

    def state_dict(self):
        return {k: getattr(self, k) for k in self.KEYS}

    def load_state_dict(self, d):
        for k in self.KEYS:
            setattr(self, k, d[k])


class BalanceCheck(OutputObserver):
    """After the other outputs of a row: warn once past checks.balance_warn, stop (after the
    step, with a checkpoint) past checks.balance_stop, naming the step and the energy term
    that moved most since the previous row. Its state is the EnergyRows'."""
    name = "balance_check"

    def __init__(self, energy):
        self.energy = energy

    def at_output(self, t, step):
        from .run_stopped import RunStopped
        e = self.energy
        stop = None
        try:
            check_balance(self.sim, e.err, e.cols, e.prev_cols, step, t, e.warned)
        except RunStopped as ex:
            stop = str(ex)     # finish the step: the state stays consistent
        e.prev_cols = e.cols
        return stop


def check_balance(sim, err, cols, prev, step, t, warned):
    """Warn once past checks.balance_warn (rank 0, stderr), RunStopped past balance_stop."""
    from .run_stopped import RunStopped
    ch = sim.scene["checks"]
    if abs(err) < ch["balance_warn"] or prev is None:
        return
    k = int(np.argmax(np.abs(np.subtract(cols, prev))))
    what = f"{ENERGY_NAMES[k]} changed most ({prev[k]:.4g} -> {cols[k]:.4g} J)"
    if abs(err) >= ch["balance_stop"]:
        hint = ""
        if sim.net_dashpot is not None:
            hint = ("; on fine nets the implicit net dashpot can be unstable (docs/limits.md): set "
                    "coupling.net_dashpot = \"explicit\" or lower time.dt")
        raise RunStopped(f"energy balance error {err:+.3g} at step {step} (t = {t:.6g} s) exceeds "
                         f"checks.balance_stop = {ch['balance_stop']:g}; {what}{hint}")
    if not warned and sim.rank == 0:
        warned.append(step)
        print(f"rockfall: warning: energy balance error {err:+.3g} at step {step} (t = {t:.6g} s) "
              f"exceeds checks.balance_warn = {ch['balance_warn']:g}; {what}", file=sys.stderr)
