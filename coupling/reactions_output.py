"""reactions.csv: the support reactions [N] of every [[support]] entry (and of each anchor) at
each output row, their peak resultants in summary.json (`peak_reactions`).

A reaction is the force the support exerts ON the structure, summed over the entry's nodes on
its held directions (Structure.group_reactions): f_int - f_grav - f_load - f_ext at t_n, the
interface (contact) force of t_n included. A hanging structure at rest has reactions summing to
minus its weight (+W against gravity); the load on an anchor is minus its reaction.

Columns: t, then `NAME.Fx, NAME.Fy, NAME.Fz` per [[support]] entry in scene order, NAME its
group (or `support<i>` for explicit nodes; `<group>#<i>` if a group is used twice); with
[output].reactions = "anchors" also `NAME.<node>.Fx ...` for each node of an entry whose
group is a point group of the mesh, for its nodes no membrane uses: the anchors of ropes and
posts (the barrier's "anchors", "post_feet"), not the pinned edge of a net.
"""
import numpy as np

from .output_observer import OutputObserver, csv_mark, csv_table


def reaction_sets(sim, per_node):
    """[(column name, nodes, dofs)] of the scene's supports (see the module doc)."""
    from .build_structure import select_nodes
    sc, groups = sim.scene, sim.groups
    n = len(sim.X) if sim.X is not None else 0
    sets, seen = [], set()
    on_membrane = np.zeros(n, bool)
    for m in sc["membrane"]:
        k, cells = groups.get(m["group"], (None, np.zeros((0, 3), np.int64)))
        on_membrane[np.asarray(cells, np.int64).ravel()] = True
    for i, sup in enumerate(sc["support"]):
        name = sup["group"] if sup["group"] is not None else f"support{i}"
        if name in seen:
            name = f"{name}#{i}"
        seen.add(name)
        nodes = np.unique(select_nodes(sc, groups, n, sup, f"[[support]] {i}"))
        sets.append((name, nodes, sup["dofs"]))
        kind = groups.get(sup["group"], ("?",))[0] if sup["group"] is not None else None
        anchors = nodes[~on_membrane[nodes]] if (per_node and kind == "node") else []
        if len(anchors) > 1 or (len(anchors) == 1 and len(nodes) > 1):
            sets += [(f"{name}.{int(k)}", np.array([k]), sup["dofs"]) for k in anchors]
    return sets


class ReactionsOutput(OutputObserver):
    name = "reactions"

    @staticmethod
    def enabled(sim):
        return sim.structure is not None and bool(sim.scene["support"]) and \
            sim.scene["output"]["reactions"] != "none"

    def open(self, out, sim, saved=None):
        import os
        super().open(out, sim, saved)
        sets = reaction_sets(sim, sim.scene["output"]["reactions"] == "anchors")
        self.names = [n for n, _, _ in sets]
        self.groups = sim.structure.reaction_groups([(nodes, dofs) for _, nodes, dofs in sets])
        cols = ["t"] + [f"{n}.F{a}" for n in self.names for a in "xyz"]
        saved = saved or {}
        self.peak = dict(saved.get("peak", {n: 0.0 for n in self.names}))
        self.csv = csv_table(os.path.join(out, "reactions.csv"), cols, sim.rank == 0, saved)

    def at_output(self, t, step):
        R = self.sim.structure.group_reactions(self.groups, recompute=False)
        mag = np.linalg.norm(R, axis=1)
        for n, m in zip(self.names, mag):
            self.peak[n] = max(self.peak[n], float(m))
        self.csv.row([t] + R.ravel().tolist())

    def state_dict(self):
        return {**csv_mark(self.csv), "peak": dict(self.peak)}

    def close(self, summary):
        self.csv.close()
        summary["peak_reactions"] = dict(self.peak)
