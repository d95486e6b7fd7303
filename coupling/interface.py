"""The coupling interface: the nets' triangles seen by the DEM, tied to the structure's nodes.

Every rank runs the same (small) DEM, so every rank needs the positions and velocities of the
interface nodes: one PETSc scatter, built once, gathers them from the distributed global
vectors (only entries owned by other ranks travel). The DEM then gives every rank the same
nodal contact forces; each rank writes those of the nodes it owns into the structure's
per-step external force, so no force needs to travel at all.
"""
import numpy as np


class NetInterface:
    """cells: (m, 3) global node ids of the contact triangles (all membranes)."""

    def __init__(self, structure, cells):
        from structure_fenicsx.nodal_state import NodeScatter
        st = structure.state
        self.structure = structure
        self.nodes, local = np.unique(np.asarray(cells, np.int64), return_inverse=True)
        self.triangles = local.reshape(-1, 3)
        n = len(self.nodes)
        self.X = st.X[self.nodes]
        self._u = np.zeros(3 * n)
        self._v = np.zeros(3 * n)
        self._scatter = NodeScatter(st, self.nodes)
        self._u_vec = NodeScatter.wrap(self._u)
        self._v_vec = NodeScatter.wrap(self._v)
        self.x = self.X.copy()
        self.v = np.zeros((n, 3))
        own, self._loc = st.owned_mask(self.nodes)
        self._own = np.nonzero(own)[0]
        self.force = np.zeros((n, 3))

    def pull(self):
        """Current node positions x = X + u [m] and half-step velocities [m/s] (collective)."""
        st = self.structure.state
        self._scatter.gather(st.vec("u"), self._u_vec)
        self._scatter.gather(st.vec("v"), self._v_vec)
        np.add(self.X, self._u.reshape(-1, 3), out=self.x)
        self.v[:] = self._v.reshape(-1, 3)
        return self.x, self.v

    def push(self, forces):
        """Set the contact forces ON the nodes [N] (n, 3) as the structure's external force."""
        f3 = self.structure.state.f_ext.reshape(-1, 3)
        f3[self._loc] = forces[self._own]

    def min_free_node_mass(self):
        """Smallest lumped mass [kg] of a free interface node (collective), inf if none."""
        st = self.structure.state
        m = st.m.reshape(-1, 3)[self._loc, 0]
        free = self.structure.free.reshape(-1, 3)[self._loc].any(axis=1)
        local = float(m[free].min()) if free.any() else np.inf
        from mpi4py import MPI
        return st.comm.allreduce(local, op=MPI.MIN)

    def destroy(self):
        self._u_vec.destroy()
        self._v_vec.destroy()
        self._scatter.destroy()
