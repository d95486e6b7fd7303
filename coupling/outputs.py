"""Run outputs in --out DIR (contract: shared DESIGN.md section 3).

rocks.csv   t, rock, x, y, z, vx, vy, vz, wx, wy, wz   (centre of mass; angular velocity, world frame)
energy.csv  t, kinetic_rocks, kinetic_structure, strain, gravity_potential, dissipated,
            external_work, balance_error, then the parts of strain and dissipated
            (coupling.simulation.Simulation.energy_part_names)
forces.csv  t, then one column per rope/post/cable component: its largest axial force [N]
summary.json, PNG plots (plots.py), structure.xdmf (structure_fenicsx.output).

Rows are flushed as they are written, so a run that stops keeps what it produced.
Only rank 0 writes.
"""
import csv
import json
import os

ENERGY_COLUMNS = ["t", "kinetic_rocks", "kinetic_structure", "strain", "gravity_potential",
                  "dissipated", "external_work", "balance_error"]
ROCK_COLUMNS = ["t", "rock", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"]


class CsvTable:
    def __init__(self, path, columns, enabled=True):
        self.enabled = enabled
        self.columns = columns
        if enabled:
            self.f = open(path, "w", newline="")
            self.w = csv.writer(self.f)
            self.w.writerow(columns)
            self.f.flush()

    def row(self, values):
        if self.enabled:
            self.w.writerow([v if isinstance(v, str) else f"{v:.10g}" for v in values])
            self.f.flush()

    def close(self):
        if self.enabled:
            self.f.close()


class RunOutputs:
    """Opens the CSV files in `out` (rank 0 only) and writes rows."""

    def __init__(self, out, force_columns, rank=0, energy_columns=()):
        self.out = out
        self.rank = rank
        on = rank == 0
        if on:
            os.makedirs(out, exist_ok=True)
        self.rocks = CsvTable(os.path.join(out, "rocks.csv"), ROCK_COLUMNS, on)
        self.energy = CsvTable(os.path.join(out, "energy.csv"), ENERGY_COLUMNS + list(energy_columns), on)
        self.forces = CsvTable(os.path.join(out, "forces.csv"), ["t"] + list(force_columns), on)

    def write_summary(self, summary):
        if self.rank == 0:
            with open(os.path.join(self.out, "summary.json"), "w") as f:
                json.dump(summary, f, indent=2, default=float)

    def close(self):
        for t in (self.rocks, self.energy, self.forces):
            t.close()


def read_csv(path):
    """{column: list of values} (floats where they parse)."""
    with open(path) as f:
        r = csv.reader(f)
        head = next(r)
        cols = {h: [] for h in head}
        for row in r:
            for h, v in zip(head, row):
                try:
                    cols[h].append(float(v))
                except ValueError:
                    cols[h].append(v)
    return cols
