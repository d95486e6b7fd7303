"""probes.csv: the displacement [m] and velocity [m/s] of chosen structure nodes at each output
row, one row per (time, probe node): t, probe, node, ux, uy, uz, vx, vy, vz.

A [[probe]] names its nodes by `nodes` (ids), `group` (all nodes of a mesh group) or `point`
(the node nearest to that point of the reference mesh). Values are at t_n, as energy.csv:
u_n = u_n+1 - dt v_n+1/2 and v_n the mean of the neighbouring half-step velocities (what the
structure's kinetic energy uses); a held direction reads 0.
"""
import numpy as np

from .output_observer import OutputObserver, csv_mark, csv_table
from .scene import SceneError

COLUMNS = ["t", "probe", "node", "ux", "uy", "uz", "vx", "vy", "vz"]


def probe_nodes(sim):
    """[(probe name, node ids)] of the scene's [[probe]] entries (SceneError on a bad one)."""
    from .build_structure import select_nodes
    sc = sim.scene
    fname = sc["_file"]
    out = []
    n = len(sim.X) if sim.X is not None else 0
    for i, p in enumerate(sc["probe"]):
        where = f"[[probe]] {i}"
        given = [k for k in ("nodes", "group", "point") if p.get(k) is not None]
        if len(given) != 1:
            raise SceneError(f"{fname}: {where}: give exactly one of 'nodes', 'group' and 'point'")
        if sim.structure is None:
            raise SceneError(f"{fname}: {where}: probes read structure nodes; the scene has no structure")
        if p["point"] is not None:
            d = np.linalg.norm(sim.X - np.asarray(p["point"])[None, :], axis=1)
            nodes = np.array([int(np.argmin(d))])
        else:
            nodes = select_nodes(sc, sim.groups, n, p, where)
            if p["group"] is not None:
                nodes = np.unique(nodes)
        out.append((p["name"] or f"probe{i}", np.asarray(nodes, np.int64)))
    return out


def node_states(structure, nodes, dt):
    """(len(nodes), 6): u_n and v_n of global nodes after a step of dt (collective)."""
    from mpi4py import MPI
    st = structure.state
    own, loc = st.owned_mask(nodes)
    u = (st.u - dt * st.v).reshape(-1, 3)
    v = structure._vn.reshape(-1, 3)
    res = np.zeros((len(nodes), 6))
    res[own, :3] = u[loc]
    res[own, 3:] = v[loc]
    if structure.comm.size > 1:
        res = structure.comm.allreduce(res, op=MPI.SUM)
    return res


class ProbesOutput(OutputObserver):
    name = "probes"

    @staticmethod
    def enabled(sim):
        return bool(sim.scene["probe"])

    def open(self, out, sim, saved=None):
        import os
        super().open(out, sim, saved)
        self.probes = probe_nodes(sim)
        self.nodes = np.concatenate([n for _, n in self.probes])
        self.labels = [name for name, n in self.probes for _ in n]
        saved = saved or {}
        self.csv = csv_table(os.path.join(out, "probes.csv"), COLUMNS, sim.rank == 0, saved)

    def at_output(self, t, step):
        vals = node_states(self.sim.structure, self.nodes, self.sim.dt)
        for name, node, row in zip(self.labels, self.nodes, vals):
            self.csv.row([t, name, str(int(node))] + row.tolist())

    def state_dict(self):
        return csv_mark(self.csv)

    def close(self, summary):
        self.csv.close()
