"""The coupling interface: the nets' triangles seen by the DEM, tied to the structure's nodes.

Every rank runs the same (small) DEM, so every rank needs the positions and velocities of the
interface nodes: PETSc scatters, built once, gather them from the distributed global vectors
(only entries owned by other ranks travel). The DEM then gives every rank the same nodal
contact forces; each rank writes those of the nodes it owns into the structure's per-step
external force, so no force needs to travel at all.

Near-rock restriction (`track(dem)`): by default `pull` gathers ALL interface nodes. Once
`track` is called, a pull right after one structure step gathers only the nodes of the
triangles whose bounding boxes come within `margin` of a rock's bounding sphere (the near
set); the other nodes keep, in `x` and `v`, the values of the last full gather. The near set
is rebuilt (with one full gather) when a rock's centre plus the largest structure node
displacement since the rebuild exceed margin/2, and after anything but exactly one step
(relaxation, a loaded state, a restored checkpoint). So a far triangle is always more than
margin/2 from every rock, in reality and in the DEM's copy: it can touch nothing, and the
contact forces, hence the results, are those of the full gather (tested bit for bit).
The node part of that test is a bound: the exact largest displacement since the rebuild,
taken at the last exact pass, plus the structure's largest node step of every step since
(`Structure.max_node_step`); the exact pass over the owned nodes (and its scalar allreduce
under MPI) runs only when the bound alone would call for a rebuild. So a step costs no pass
over the nodes and does not move every interface node to every rank.

Forces: `push` writes every interface node; `push_rows` writes only the rows that changed
(those with a force now or at the previous `push_rows`), for the DEM's sparse node forces.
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
        # flat (dof) indices: fancy indexing of flat arrays is several times faster than of
        # (n, 3) rows, and push runs every step
        k3 = np.arange(3)
        self._loc_flat = (3 * self._loc[:, None] + k3).ravel()
        self._own_flat = None if len(self._own) == n else (3 * self._own[:, None] + k3).ravel()
        # local flat offsets of each interface node's 3 dofs on this rank, -1 if not owned
        self._loc_of = np.full((n, 3), -1, np.int64)
        self._loc_of[self._own] = self._loc_flat.reshape(-1, 3)
        self._pushed = None        # rows written by the last push_rows (None: after a full push)
        # near-rock restriction (off until `track`)
        self._dem = None
        self._near_scatter = None
        self._last_advance = None
        self.n_full_gathers = 0
        self.n_near_gathers = 0
        self.last_pull_full = True       # the last pull gathered every node

    # -- near-rock restriction ------------------------------------------------------------
    def track(self, dem, margin=None):
        """Gather, after each structure step, only the nodes near the rocks of `dem` (a
        DemSystem, replicated on every rank). margin [m]: default the largest rock's
        bounding radius. Results are unchanged (see the module docstring)."""
        if not dem.rocks:
            return
        self._dem = dem
        R = [cl.bounding_radius for cl, _, _ in dem.rocks]
        self.margin = float(margin) if margin is not None else float(max(R))
        if not self.margin > 0:
            raise ValueError(f"interface margin must be > 0 m, got {margin}")
        self._rock_R = np.array(R)
        self._last_advance = None          # the next pull gathers everything

    def untrack(self):
        """Gather every interface node after every step again (the reference behaviour)."""
        self._dem = None

    def invalidate(self):
        """The structure's state changed outside `Structure.step`: next pull gathers all."""
        self._last_advance = None

    def _stale(self):
        """True if the near set must be rebuilt (collective: one scalar allreduce under MPI)."""
        from dem.contact_search import max_displacement2
        st = self.structure.state
        adv = getattr(self.structure, "advances", None)
        if self._near_scatter is None or adv is None or self._last_advance is None \
                or adv != self._last_advance + 1:
            return True
        pos = self._dem.pos
        d_rock = float(np.sqrt(max_displacement2(pos, self._pos_ref))) if pos.shape == self._pos_ref.shape else np.inf
        # nodes: the bound first (the exact value of the last pass + the steps since)
        self._d_steps += self.structure.max_node_step
        if d_rock + self._d_exact + self._d_steps <= 0.5 * self.margin:
            return False
        d_node = float(np.sqrt(max_displacement2(st.u.reshape(-1, 3), self._u_ref))) if st.n_owned else 0.0
        if st.comm.size > 1:
            from mpi4py import MPI
            d_node = st.comm.allreduce(d_node, op=MPI.MAX)
        self._d_exact, self._d_steps = d_node, 0.0
        return d_rock + d_node > 0.5 * self.margin

    def _build_near(self):
        """Near set from the current (fully gathered) node positions and rock centres."""
        from structure_fenicsx.nodal_state import NodeScatter
        st = self.structure.state
        tx = self.x[self.triangles]                       # (m, 3, 3)
        lo, hi = tx.min(axis=1), tx.max(axis=1)
        near = np.zeros(len(self.triangles), bool)
        for p, R in zip(self._dem.pos, self._rock_R):
            gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
            near |= np.einsum("ij,ij->i", gap, gap) < (R + self.margin) ** 2
        self._near = np.unique(self.triangles[near])
        if self._near_scatter is not None:
            for obj in (self._near_scatter, self._nu_vec, self._nv_vec):
                obj.destroy()
        k = len(self._near)
        self._nu = np.zeros(3 * k)
        self._nv = np.zeros(3 * k)
        self._near_scatter = NodeScatter(st, self.nodes[self._near])
        self._nu_vec = NodeScatter.wrap(self._nu)
        self._nv_vec = NodeScatter.wrap(self._nv)
        self._X_near = self.X[self._near].ravel()
        self._nx = np.zeros(3 * k)
        self._near_flat = (3 * self._near[:, None] + np.arange(3)).ravel()
        self._pos_ref = self._dem.pos.copy()
        self._u_ref = st.u.reshape(-1, 3).copy()
        self._d_exact = 0.0          # node displacement since the rebuild: exact part [m]
        self._d_steps = 0.0          # ... and the bound of the steps since that pass [m]

    # -- per step -------------------------------------------------------------------------
    def pull(self):
        """Current node positions x = X + u [m] and half-step velocities [m/s] (collective)."""
        st = self.structure.state
        if self._dem is not None and not self._stale():
            self._near_scatter.gather(st.vec("u"), self._nu_vec)
            self._near_scatter.gather(st.vec("v"), self._nv_vec)
            nf = self._near_flat
            np.add(self._X_near, self._nu, out=self._nx)
            self.x.reshape(-1)[nf] = self._nx
            self.v.reshape(-1)[nf] = self._nv
            self.n_near_gathers += 1
            self.last_pull_full = False
        else:
            self._scatter.gather(st.vec("u"), self._u_vec)
            self._scatter.gather(st.vec("v"), self._v_vec)
            np.add(self.X, self._u.reshape(-1, 3), out=self.x)
            self.v[:] = self._v.reshape(-1, 3)
            self.n_full_gathers += 1
            self.last_pull_full = True
            if self._dem is not None:
                self._build_near()
        self._last_advance = getattr(self.structure, "advances", None)
        return self.x, self.v

    def push(self, forces):
        """Set the contact forces ON the nodes [N] (n, 3) as the structure's external force."""
        f = np.ascontiguousarray(forces).reshape(-1)
        self.structure.state.f_ext[self._loc_flat] = f if self._own_flat is None else f[self._own_flat]
        self._pushed = None

    def push_rows(self, forces, rows):
        """The same as `push(forces)` for a force array (n, 3) that is zero outside the
        interface rows `rows` (may repeat): writes only those rows and the rows of the
        previous push_rows call (now zero or changed). After a `push` (or first) it pushes all."""
        rows = np.asarray(rows, dtype=np.int64)
        if self._pushed is None:
            self.push(forces)
        else:
            both = np.concatenate((self._pushed, rows))
            loc = self._loc_of[both].reshape(-1)
            own = loc >= 0
            self.structure.state.f_ext[loc[own]] = forces[both].reshape(-1)[own]
        self._pushed = rows.copy()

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
        if self._near_scatter is not None:
            for obj in (self._near_scatter, self._nu_vec, self._nv_vec):
                obj.destroy()
            self._near_scatter = None
