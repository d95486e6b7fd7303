"""The structure's outputs of a run: forces.csv with its blow-up check, and the XDMF frames.

forces.csv: t, then the largest axial force [N] of each rope/post/cable component (those with
`axial_force` or `max_axial_force`); the run's peaks and the largest node displacement go to
the summary. Before each row the structure's state is checked: a non-finite displacement or
a node faster than checks.max_speed stops the run (simulation.RunStopped, a blow-up).
"""
import os

import numpy as np

from .output_observer import OutputObserver


def force_columns(structure):
    """The components with an axial force column in forces.csv."""
    if structure is None:
        return []
    return [c.name for c in structure.components if c.reports_axial_force]


class StructureRows(OutputObserver):
    """State: peak {component: largest axial force so far [N]}, max_u (largest node
    displacement so far [m])."""
    name = "structure_rows"
    KEYS = ("peak", "max_u")

    def __init__(self, table, force_cols):
        self.table, self.force_cols = table, force_cols

    def open(self, out, sim, saved=None):
        self.peak = {c: 0.0 for c in self.force_cols}
        self.max_u = 0.0
        super().open(out, sim, saved)

    def at_output(self, t, step):
        s = self.sim.structure
        U = s.displacement()
        check_structure(self.sim, U, s, step, t)
        self.max_u = max(self.max_u, float(np.linalg.norm(U, axis=1).max()))
        peak = self.peak
        row = []
        for c in s.components:
            if c.name in peak:
                f = c.max_axial_force()
                peak[c.name] = max(peak[c.name], f)
                row.append(f)
        if self.force_cols:
            self.table.row([t] + row)

    def state_dict(self):
        return {"peak": self.peak, "max_u": self.max_u}

    def load_state_dict(self, d):
        self.peak, self.max_u = d["peak"], d["max_u"]


def check_structure(sim, U, s, step, t):
    """RunStopped for a non-finite displacement or a node faster than checks.max_speed."""
    from .run_stopped import RunStopped
    if not np.isfinite(U).all():
        node = int(np.nonzero(~np.isfinite(U).all(axis=1))[0][0])
        comp = next((c.name for c in s.components if node in set(c.node_ids().tolist())), "?")
        raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): node {node} of component {comp!r} has a "
                         f"non-finite displacement (is dt = {sim.dt:.3g} s too large?)")
    vmax = sim.scene["checks"]["max_speed"]
    v = np.abs(s.state.v)
    fast = s.comm.allreduce(float(v.max(initial=0.0)))
    if fast > vmax:
        v = v.reshape(-1, 3).max(axis=1)
        node = int(np.argmax(v) + s.state.node_range[0]) if len(v) and v.max() == fast else -1
        raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): a structure node moves at {fast:.3g} m/s "
                         f"> checks.max_speed = {vmax:g} m/s" + (f" (node {node})" if node >= 0 else ""))


class XdmfFrames(OutputObserver):
    """structure.xdmf (+ .h5; structure.restart<n>.xdmf after the n-th restart) every
    output.xdmf_interval, written under a hidden temporary name until closed (also on an
    unexpected error: the file stays readable)."""
    name = "xdmf"

    @staticmethod
    def enabled(sim):
        s = sim.structure
        return s is not None and sim.scene["output"]["xdmf"] and any(c.has_mesh for c in s.components)

    def __init__(self, restarts, every):
        self.restarts, self.every = restarts, every

    def open(self, out, sim, saved=None):
        from structure_fenicsx.output import XdmfWriter
        super().open(out, sim, saved)
        name = "structure.xdmf" if not self.restarts else f"structure.restart{self.restarts}.xdmf"
        self.writer = XdmfWriter(sim.structure, os.path.join(out, name), tmp_stem=sim._xdmf_temp(name))

    def at_output(self, t, step):
        if step % self.every == 0:
            self.writer.write(t)

    def end(self):
        self.writer.close()
