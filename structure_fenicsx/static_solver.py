"""Implicit static equilibrium of the structure: Newton with line search (PETSc SNES).

Solves R(u) = f_int(u) - f_grav - f_load - f_ext = 0 on the free dofs for dead-load states and
quasi-static studies, with the held dofs kept at their current displacement (Dirichlet rows).

Tangent: every UFL component (membrane, truss) differentiates its own force form,
K_c = ufl.derivative(force, u, du), assembled by dolfinx on its own mesh (a blocked MPIAIJ
matrix in the component's dof numbering). The components live on separate meshes tied by global
node ids (`dof_gid`), so each gets a rectangular 0/1 map P_c (component dofs x global dofs,
one entry per row, built once) and the global tangent is K = sum_c P_c^T K_c P_c (MatPtAP, the
same pattern every iteration). Held dofs: rows and columns replaced by the identity
(MatZeroRowsColumns), with the residual row u_i - u_i,held. Linear solves: LU (MUMPS when
PETSc has it, which also runs on several ranks).

A component without a UFL force form (e.g. the sliding cable) has no tangent here: `solve`
refuses it with a message naming the component (use `dynamic_relaxation.relax`).

Line search: "auto" (default) tries the L2 line search (measured 3x fewer iterations on a
pinned prestressed net sagging under gravity: 9-13 against 35-42 with backtracking) and, if it
fails, restarts from the initial state with backtracking ("bt", which converged on a net held
at its corners by slack tension-only ropes where "l2" and "cp" failed). Iterations are summed.

Convergence: ||R||_2 over all dofs <= tol * ||f_grav + f_load + f_ext||_2 (free dofs) or
<= atol [N]. Returns (converged, iterations, residual) with residual = max |R_i| over free
dofs [N], the measure `relax` reports. The solution is left in `structure.state.u`
(velocities are zeroed).
"""
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from dolfinx import fem
import dolfinx.fem.petsc  # noqa: F401  (assemble_matrix, create_matrix)

from .dynamic_relaxation import residual_max


def has_tangent(component):
    return hasattr(component, "_force_ufl") and hasattr(component, "V")


def tangent_form(component):
    """The compiled tangent form dF/du of a UFL component (compiled once, cached)."""
    if not hasattr(component, "_tangent_form"):
        du = ufl.TrialFunction(component.V)
        component._tangent_form = fem.form(ufl.derivative(component._force_ufl, component.u, du))
    return component._tangent_form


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


class StaticSolver:
    """Newton solver bound to one finalized structure; `solve()` may be called repeatedly
    (e.g. in load steps of a quasi-static study: change loads, solve again)."""

    def __init__(self, structure, linesearch="auto", options=None):
        if not structure.finalized:
            raise ValueError("static solve: call structure.finalize() first")
        bad = [c.name for c in structure.components if not has_tangent(c)]
        if bad:
            raise NotImplementedError(f"static solve: component(s) {bad} provide no UFL tangent; "
                                      "use dynamic_relaxation.relax for this structure")
        self.s = structure
        st = structure.state
        self.comm = st.comm
        self.comps = list(structure.components)
        self.forms = [tangent_form(c) for c in self.comps]
        self.Kc = [fem.petsc.create_matrix(a) for a in self.forms]
        self.P = [_map_matrix(c, st) for c in self.comps]
        self.Kg = [None] * len(self.comps)
        self.J = None
        lo = st.node_range[0]
        self.fixed_rows = (3 * lo + np.nonzero(~structure.free)[0]).astype(PETSc.IntType)
        self.fixed_local = ~structure.free
        self.x = st.vec("u").duplicate()
        self.F = st.vec("u").duplicate()
        self._assemble_tangent()          # builds J with its final pattern
        snes = PETSc.SNES().create(self.comm)
        prefix = f"rockfall_static_{id(self)}_"
        snes.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        if linesearch not in ("auto", "bt", "l2", "cp", "basic", "nleqerr"):
            raise ValueError(f"static solve: unknown line search {linesearch!r}")
        self.linesearch = linesearch
        first = "l2" if linesearch == "auto" else linesearch
        defaults = {"snes_type": "newtonls", "snes_linesearch_type": first, "ksp_type": "preonly",
                    "pc_type": "lu"}
        if "mumps" in _solver_packages():
            defaults["pc_factor_mat_solver_type"] = "mumps"
        defaults.update(options or {})
        for k, v in defaults.items():
            opts[prefix + k] = v
        snes.setFunction(self._residual, self.F)
        snes.setJacobian(self._jacobian, self.J, self.J)
        snes.setFromOptions()
        self._prefix, self._keys = prefix, list(defaults)
        self.snes = snes

    # -- callbacks --------------------------------------------------------------------------
    def _set_u(self, x):
        self.s.state.u[:] = x.getArray(readonly=True)

    def _residual(self, snes, x, F):
        s, st = self.s, self.s.state
        self._set_u(x)
        s.internal_force()
        r = st.f_int - s.f_grav - s.f_load - st.f_ext
        r[self.fixed_local] = st.u[self.fixed_local] - self.u_held
        F.getArray()[:] = r

    def _assemble_tangent(self):
        for i, (c, a, K) in enumerate(zip(self.comps, self.forms, self.Kc)):
            c.pull_displacement()
            K.zeroEntries()
            fem.petsc.assemble_matrix(K, a)
            K.assemble()
            if self.Kg[i] is None:
                self.Kg[i] = K.PtAP(self.P[i])
            else:
                K.PtAP(self.P[i], result=self.Kg[i])
        if self.J is None:
            J = self.Kg[0].duplicate(copy=True)
            J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            J.setOption(PETSc.Mat.Option.KEEP_NONZERO_PATTERN, True)
            for Kg in self.Kg[1:]:
                J.axpy(1.0, Kg, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            J.shift(0.0)                   # a diagonal entry in every row (held-dof rows)
            self.J = J
        else:
            self.J.zeroEntries()
            for Kg in self.Kg:
                self.J.axpy(1.0, Kg, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        self.J.zeroRowsColumns(self.fixed_rows, diag=1.0)
        self.J.assemble()

    def _jacobian(self, snes, x, J, B):
        self._set_u(x)
        self._assemble_tangent()

    # -- solve ------------------------------------------------------------------------------
    def solve(self, tol=1e-10, max_it=50, atol=0.0):
        """Newton from the current displacement; returns (converged, iterations, residual [N])."""
        s, st = self.s, self.s.state
        if not (tol >= 0 and atol >= 0 and max_it >= 1):
            raise ValueError("static solve: tol, atol must be >= 0 and max_it >= 1")
        f_app = np.where(s.free, s.f_grav + s.f_load + st.f_ext, 0.0)
        f_scale = np.sqrt(self.comm.allreduce(float(f_app @ f_app), op=MPI.SUM))
        self.u_held = st.u[self.fixed_local].copy()
        self.snes.setTolerances(rtol=0.0, atol=max(tol * f_scale, atol), stol=0.0, max_it=int(max_it))
        u0 = st.u.copy()
        tries = ["l2", "bt"] if self.linesearch == "auto" else [self.linesearch]
        its = 0
        for ls in tries:
            PETSc.Options()[self._prefix + "snes_linesearch_type"] = ls   # petsc4py 3.18: no getLineSearch
            self.snes.setFromOptions()
            self.x.getArray()[:] = u0
            self.snes.solve(None, self.x)
            its += self.snes.getIterationNumber()
            self.converged_reason = self.snes.getConvergedReason()
            if self.converged_reason > 0:
                break
        self._set_u(self.x)
        st.v[:] = 0.0
        s._started = False
        return bool(self.converged_reason > 0), int(its), residual_max(s)

    def destroy(self):
        opts = PETSc.Options()
        for k in self._keys:
            opts.delValue(self._prefix + k)
        for obj in [self.snes, self.J, self.x, self.F] + self.Kc + self.P + self.Kg:
            if obj is not None:
                obj.destroy()


def _solver_packages():
    try:
        from petsc4py import PETSc as P
        A = P.Mat().createAIJ([1, 1], comm=P.COMM_SELF)
        A.setUp(); A.setValue(0, 0, 1.0); A.assemble()
        pc = P.PC().create(P.COMM_SELF)
        pc.setOperators(A); pc.setType("lu"); pc.setFactorSolverType("mumps"); pc.setUp()
        pc.destroy(); A.destroy()
        return ("mumps",)
    except Exception:
        return ()


def solve(structure, tol=1e-10, max_it=50, atol=0.0, linesearch="auto", options=None):
    """One static solve of a finalized structure from its current displacement.

    Returns (converged, iterations, residual [N]); the equilibrium is left in
    `structure.state.u`. tol: relative to the 2-norm of the applied loads; atol [N];
    linesearch: "auto" (l2, then bt on failure) or a PETSc SNES line search ("bt", "l2",
    "cp", "basic", "nleqerr"); options: extra PETSc options
    (without prefix), e.g. {"snes_monitor": ""}. Collective."""
    solver = StaticSolver(structure, linesearch=linesearch, options=options)
    try:
        return solver.solve(tol=tol, max_it=max_it, atol=atol)
    finally:
        solver.destroy()
