"""Consistent tangent of the sliding cable's internal force (for the static Newton solver).

The cable (`element.SlidingCable`, Sautter et al. 2021 eq. 4-8) is split into chains at
its friction nodes; chain c holds the unstretched length L_c (the friction state, constant
during one Newton solve) and has the current length l_c = sum_{s in c} l_s. Its axial force
N_c = A S_c l_c / L_c with S_c = S_pre + E (lam_c^2 - 1)/2, lam_c = l_c / L_c, and

    f_int = sum_c N_c g_c ,        g_c = d l_c / d x   (g_c[s] -= e_s, g_c[s+1] += e_s).

Differentiating at fixed L_c:

    K = sum_c [ (dN_c/dl_c) g_c g_c^T + N_c sum_{s in c} H_s ],
    dN_c/dl_c = A (S_c + E lam_c^2) / L_c ,
    H_s = (I - e_s e_s^T) / l_s  on the blocks (s,s), (s+1,s+1); -H_s on (s,s+1), (s+1,s).

The first term couples every node of a chain with every other (the force is uniform along the
chain: pulling one node tightens the whole chain), so the chain's block is dense. A slack chain
(no compression, S_c <= 0) contributes nothing. The stick/slip law is not differentiated: the
static solver keeps the friction state fixed during a Newton solve and updates it (the cable's
return mapping) between solves (see static_solver and docs/static.md).
"""
import numpy as np
from numba import njit

from .chain import chain_lengths, segment_geometry


@njit(cache=True)
def _dense_tangent(x, seg_chain, Lc, A, E, spre, nocomp, d, ls, lc, K):
    """K (3n, 3n) [N/m] of the path nodes x (n, 3) at chain lengths Lc (overwritten)."""
    n = x.shape[0]
    segment_geometry(x, d, ls)
    chain_lengths(ls, seg_chain, lc)
    K[:, :] = 0.0
    C = Lc.shape[0]
    g = np.zeros(3 * n)
    for c in range(C):
        if Lc[c] <= 0.0:
            continue
        lam = lc[c] / Lc[c]
        S = spre + 0.5 * E * (lam * lam - 1.0)
        if nocomp and S <= 0.0:
            continue
        N = A * S * lam
        dN = A * (S + E * lam * lam) / Lc[c]
        g[:] = 0.0
        lo = n
        hi = -1
        for s in range(n - 1):
            if seg_chain[s] != c:
                continue
            lo = min(lo, s)
            hi = max(hi, s + 1)
            for k in range(3):
                g[3 * s + k] -= d[s, k]
                g[3 * (s + 1) + k] += d[s, k]
            if ls[s] > 0.0:
                inv = N / ls[s]
                for a in range(3):
                    for b in range(3):
                        h = ((1.0 if a == b else 0.0) - d[s, a] * d[s, b]) * inv
                        K[3 * s + a, 3 * s + b] += h
                        K[3 * (s + 1) + a, 3 * (s + 1) + b] += h
                        K[3 * s + a, 3 * (s + 1) + b] -= h
                        K[3 * (s + 1) + a, 3 * s + b] -= h
        for i in range(3 * lo, 3 * hi + 3):
            gi = dN * g[i]
            if gi == 0.0:
                continue
            for j in range(3 * lo, 3 * hi + 3):
                K[i, j] += gi * g[j]


def dense_tangent(cable, x):
    """Tangent dF_int/dx (3n, 3n) [N/m] of a `SlidingCable` at path positions x (n, 3), for its
    committed friction state (chain lengths)."""
    x = cable._check_x(np.asarray(x, dtype=float))
    K = np.empty((3 * cable.n, 3 * cable.n))
    _dense_tangent(x, cable._seg_chain, cable._Lc, cable.A, cable.E, cable.prestress,
                   cable.no_compression, cable._d, cable._ls, cable._lc, K)
    return K


def finite_difference_tangent(cable, x, h=None):
    """Central differences of `cable.internal_force` (3n, 3n), step h [m] (default 1e-6 of the
    path length): the reference the consistent tangent is checked against."""
    x = np.array(x, dtype=float)
    h = 1e-6 * cable.L if h is None else h
    n = cable.n
    K = np.empty((3 * n, 3 * n))
    for j in range(3 * n):
        xp, xm = x.copy(), x.copy()
        xp.flat[j] += h
        xm.flat[j] -= h
        K[:, j] = (cable.internal_force(xp).ravel() - cable.internal_force(xm).ravel()) / (2 * h)
    return K


class CableTangentMatrix:
    """The tangent of a `SlidingCableComponent` as a PETSc matrix in GLOBAL dofs (3 gid + k),
    the layout of the structure's nodal state; re-assembled by `assemble()` at the current
    displacement. Rank 0 evaluates the (small, dense) path block and adds it; the pattern is
    the path dofs x path dofs, preallocated once (same pattern every iteration)."""

    def __init__(self, component, state):
        from petsc4py import PETSc
        self.c = component
        self.state = state
        path = component.path
        self.dofs = (3 * np.repeat(path, 3) + np.tile(np.arange(3), len(path))).astype(PETSc.IntType)
        udofs = np.unique(self.dofs)
        lo, hi = 3 * state.node_range[0], 3 * state.node_range[1]
        nloc = hi - lo
        d_nnz = np.zeros(nloc, dtype=PETSc.IntType)
        o_nnz = np.zeros(nloc, dtype=PETSc.IntType)
        own = udofs[(udofs >= lo) & (udofs < hi)]
        n_in = int(((udofs >= lo) & (udofs < hi)).sum())
        d_nnz[own - lo] = n_in
        o_nnz[own - lo] = len(udofs) - n_in
        M = PETSc.Mat().createAIJ(((nloc, 3 * state.N), (nloc, 3 * state.N)),
                                  nnz=(d_nnz, o_nnz), comm=state.comm)
        M.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        self.mat = M
        self._K = np.empty((len(self.dofs), len(self.dofs)))
        self._root = state.comm.rank == 0
        self.assemble()   # explicit zeros are inserted too: the full pattern from the start

    def assemble(self):
        from petsc4py import PETSc
        c = self.c
        c.pull_displacement()
        M = self.mat
        M.zeroEntries()
        if self._root:
            cab = c.cable
            _dense_tangent(c.x, cab._seg_chain, cab._Lc, cab.A, cab.E, cab.prestress,
                           cab.no_compression, cab._d, cab._ls, cab._lc, self._K)
            M.setValues(self.dofs, self.dofs, self._K, addv=PETSc.InsertMode.ADD_VALUES)
        M.assemble()
        return M

    def destroy(self):
        self.mat.destroy()


__all__ = ["dense_tangent", "finite_difference_tangent", "CableTangentMatrix"]
