"""The global nodal state shared by every structural component.

A node shared by the net, a rope and a post is one global node: its displacement, velocity,
lumped mass and force live once, in distributed PETSc vectors of size 3*N (block size 3, node
after node). Each rank owns a contiguous range of global nodes. Components (dolfinx meshes,
partitioned independently, or the sliding cable) exchange data with these vectors through
PETSc scatters built once (`NodeScatter`), so per-step communication is what crosses ranks.

The reference coordinates X of all nodes are replicated on every rank (N x 3 doubles, small).
"""
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc


class NodalState:
    """Owned part of the global nodal vectors (flat, 3 entries per node, SI units).

    u: displacement [m] at integer steps; v: velocity [m/s] at half steps;
    m: lumped mass [kg] (the same in x, y, z); f_int: internal force [N];
    f_ext: external force [N] (gravity, point loads, contact); fixed: 1.0 where a dof is held.
    """

    def __init__(self, X, comm=MPI.COMM_WORLD):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] == 0:
            raise ValueError(f"node coordinates must be an (N, 3) array with N > 0, got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("node coordinates contain NaN or Inf")
        self.comm = comm
        self.X = X
        self.N = X.shape[0]
        size, rank = comm.size, comm.rank
        counts = [self.N // size + (1 if r < self.N % size else 0) for r in range(size)]
        self.node_range = (sum(counts[:rank]), sum(counts[:rank + 1]))
        n = counts[rank]
        self.n_owned = n
        self._vecs = {}
        for name in ("u", "v", "m", "f_int", "f_ext", "fixed"):
            arr = np.zeros(3 * n)
            setattr(self, name, arr)
            self._vecs[name] = PETSc.Vec().createWithArray(arr, size=(3 * n, 3 * self.N), bsize=3, comm=comm)

    def vec(self, name):
        """The PETSc Vec wrapping the owned array `name`."""
        return self._vecs[name]

    def owned_nodes(self):
        return np.arange(*self.node_range)

    def owned_mask(self, gids):
        """Which of the global node ids `gids` this rank owns, and their local offsets."""
        gids = np.asarray(gids, dtype=np.int64)
        mask = (gids >= self.node_range[0]) & (gids < self.node_range[1])
        return mask, gids[mask] - self.node_range[0]

    def sum(self, value):
        return self.comm.allreduce(value, op=MPI.SUM)

    def destroy(self):
        for v in self._vecs.values():
            v.destroy()
        self._vecs = {}


class NodeScatter:
    """Moves nodal data between the global vectors and a rank-local list of global nodes.

    `gids` (local, may repeat across ranks) lists global node ids; the local side is a sequential
    array of 3*len(gids) values in that order. `gather` copies global -> local (INSERT),
    `add` sums local -> global (ADD): summing every rank's local contributions once each is
    exactly the assembly of element contributions, so no separate ghost update is needed.
    """

    def __init__(self, state, gids):
        gids = np.asarray(gids, dtype=np.int64)
        self.n = len(gids)
        idx = (3 * gids[:, None] + np.arange(3)[None, :]).ravel().astype(PETSc.IntType)
        iset = PETSc.IS().createGeneral(idx, comm=PETSc.COMM_SELF)
        self._template = PETSc.Vec().createSeq(3 * self.n, comm=PETSc.COMM_SELF)
        self._scatter = PETSc.Scatter().create(state.vec("u"), iset, self._template, None)
        iset.destroy()

    @staticmethod
    def wrap(array):
        """A sequential PETSc Vec sharing memory with a flat float64 numpy array."""
        return PETSc.Vec().createWithArray(array, comm=PETSc.COMM_SELF)

    def gather(self, gvec, lvec):
        self._scatter.scatter(gvec, lvec, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)

    def add(self, lvec, gvec):
        self._scatter.scatter(lvec, gvec, PETSc.InsertMode.ADD_VALUES, PETSc.ScatterMode.REVERSE)

    def destroy(self):
        self._scatter.destroy()
        self._template.destroy()
