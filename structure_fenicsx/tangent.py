"""The structure's global tangent stiffness K = sum_c P_c^T K_c P_c [N/m] (owned rows).

Every component gives its own tangent (`Component.tangent(state)`): the UFL components
differentiate their force form on their own mesh (`UflTangent`), the sliding cable gives its
dense path block. The components live on separate meshes tied by global node ids, so each UFL
tangent is mapped by a rectangular 0/1 matrix P_c (component dofs x global dofs, one entry per
row, built once; MatPtAP with the same pattern every assembly). Held dofs: rows and columns
replaced by the identity. Used by the static solver (Newton) and by the dynamic relaxation's
fictitious masses (row sums).
"""
import numpy as np
from petsc4py import PETSc
from dolfinx import fem
import dolfinx.fem.petsc  # noqa: F401  (assemble_matrix, create_matrix)

from .component import Component


def _map_matrix(component, state):
    """P_c: (component dofs) x (global dofs) with P[3 i_c + k, 3 gid(i_c) + k] = 1 (owned rows)."""
    imap = component.V.dofmap.index_map
    nl, ng = imap.size_local, imap.size_global
    r0 = imap.local_range[0]
    P = PETSc.Mat().createAIJ(((3 * nl, 3 * ng), (3 * state.n_owned, 3 * state.N)), nnz=(1, 1),
                              comm=state.comm)
    P.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
    gid = component.dof_gid[:nl]
    for k in range(3):
        rows = (3 * (r0 + np.arange(nl)) + k).astype(PETSc.IntType)
        cols = (3 * gid + k).astype(PETSc.IntType)
        for r, c in zip(rows, cols):
            P.setValue(r, c, 1.0)
    P.assemble()
    return P


class UflTangent:
    """K_c = d(force form)/du on a FemComponent's mesh, mapped to global dofs by P^T K_c P
    (`FemComponent.tangent`)."""

    def __init__(self, component, state):
        self.c = component
        self.form = component.tangent_form()
        self.Kc = fem.petsc.create_matrix(self.form)
        self.P = _map_matrix(component, state)
        self.mat = None

    def assemble(self):
        self.c.pull_displacement()
        K = self.Kc
        K.zeroEntries()
        fem.petsc.assemble_matrix(K, self.form)
        K.assemble()
        if self.mat is None:
            self.mat = K.PtAP(self.P)
        else:
            K.PtAP(self.P, result=self.mat)
        return self.mat

    def destroy(self):
        for o in (self.Kc, self.P, self.mat):
            if o is not None:
                o.destroy()



class GlobalTangent:
    """K at the structure's current displacement as one PETSc matrix `J` in the global dof
    numbering (held dofs: identity rows and columns), optionally plus `shift` x m on the free
    dofs' diagonal (a regularisation [1/s^2] with masses m [kg]). Raises NotImplementedError
    naming the components that give no tangent."""

    def __init__(self, structure):
        st = structure.state
        self.tangents, self.J, self._diag = [], None, None
        bad = []
        for c in structure.components:
            t = c.tangent(st) if isinstance(c, Component) else None
            if t is None:
                bad.append(c.name)
            else:
                self.tangents.append(t)
        if bad:
            self.destroy()
            raise NotImplementedError(f"component(s) {bad} provide no tangent")
        self.comm = st.comm
        self.fixed_local = ~structure.free
        lo = st.node_range[0]
        self.fixed_rows = (3 * lo + np.nonzero(self.fixed_local)[0]).astype(PETSc.IntType)
        self._diag = st.vec("u").duplicate()
        self.assemble()                    # builds J with its final pattern

    def assemble(self, shift=0.0, m=None):
        """Assemble J = K (+ shift m on the free diagonal) at the current displacement."""
        mats = [t.assemble() for t in self.tangents]
        if self.J is None:
            J = mats[0].duplicate(copy=True)
            J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            J.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            for Kg in mats[1:]:
                J.axpy(1.0, Kg, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            self._diag.set(0.0)
            J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)   # axpy rebuilt J
            J.setDiagonal(self._diag, addv=PETSc.InsertMode.ADD_VALUES)   # a diagonal entry
            J.assemble()                                                   # in every row
            self.J = J
        else:
            self.J.zeroEntries()
            for Kg in mats:
                self.J.axpy(1.0, Kg, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        if shift > 0.0:
            self._diag.getArray()[:] = np.where(self.fixed_local, 0.0, shift * m)
            self.J.setDiagonal(self._diag, addv=PETSc.InsertMode.ADD_VALUES)
        self.J.zeroRowsColumns(self.fixed_rows, diag=1.0)
        self.J.assemble()
        return self.J

    def row_abs_sums(self):
        """sum_j |K_ij| over each owned row [N/m] of the last assembly (0 on held dofs)."""
        indptr, _, a = self.J.getValuesCSR()
        sums = np.zeros(len(indptr) - 1)
        nz = np.diff(indptr) > 0
        if len(a):
            sums[nz] = np.add.reduceat(np.abs(a), indptr[:-1][nz])
        sums[self.fixed_local] = 0.0
        return sums

    def destroy(self):
        for t in self.tangents:
            t.destroy()
        for o in (self.J, self._diag):
            if o is not None:
                o.destroy()
