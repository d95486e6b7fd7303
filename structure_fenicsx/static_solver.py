"""Implicit static equilibrium of the structure: Newton with line search (PETSc SNES).

Solves R(u) = f_int(u) - f_grav - f_load - f_ext = 0 on the free dofs for dead-load states and
quasi-static studies, with the held dofs kept at their current displacement (Dirichlet rows).

Tangent: the global K = sum_c P_c^T K_c P_c of `tangent.GlobalTangent` (every component's
own: the UFL components differentiate their force forms, the sliding cable gives its dense
path block), held dofs with identity rows and the residual row u_i - u_i,held. A component
that gives no tangent is refused with a message naming it (use `dynamic_relaxation.relax`).
Linear solves: LU (one rank: PETSc's own, AMD ordering; several: MUMPS, `_lu_options`).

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
from mpi4py import MPI
from petsc4py import PETSc

from . import compat
from .dynamic_relaxation import residual_max
from .tangent import GlobalTangent


_LAGGED = 8       # modified Newton steps after a friction update before a full Newton


class StaticSolveError(RuntimeError):
    """The static solve found no equilibrium (message says what was tried)."""


# SNES converged reasons used by the convergence test (PETSc's SNESConvergedReason values)
_CONVERGED_FNORM_ABS = 2
_CONVERGED_SNORM = 4
_DIVERGED_FNORM_NAN = -4
_DIVERGED_MAX_IT = -5


class StaticSolver:
    """Newton solver bound to one finalized structure; `solve()` may be called repeatedly
    (e.g. in load steps of a quasi-static study: change loads, solve again)."""

    def __init__(self, structure, linesearch="auto", options=None):
        if not structure.finalized:
            raise ValueError("static solve: call structure.finalize() first")
        st = structure.state
        try:
            self.K = GlobalTangent(structure)
        except NotImplementedError as e:
            raise NotImplementedError(f"static solve: {e}; use dynamic_relaxation.relax for "
                                      "this structure") from None
        self.s = structure
        self.comm = st.comm
        self.comps = list(structure.components)
        self.J = self.K.J
        self.fixed_local = self.K.fixed_local
        self.x = st.vec("u").duplicate()
        self.F = st.vec("u").duplicate()
        self.load_factor = 1.0
        self.shift = 0.0                   # regularisation: J + shift * m on free dofs
        snes = PETSc.SNES().create(self.comm)
        prefix = f"rockfall_static_{id(self)}_"
        snes.setOptionsPrefix(prefix)
        opts = PETSc.Options()
        if linesearch not in ("auto", "bt", "l2", "cp", "basic", "nleqerr"):
            raise ValueError(f"static solve: unknown line search {linesearch!r}")
        self.linesearch = linesearch
        first = "l2" if linesearch == "auto" else linesearch
        defaults = {"snes_type": "newtonls", "snes_linesearch_type": first, "ksp_type": "preonly",
                    "pc_type": "lu", **_lu_options(self.comm)}
        defaults.update(options or {})
        for k, v in defaults.items():
            opts[prefix + k] = v
        snes.setFunction(self._residual, self.F)
        snes.setJacobian(self._jacobian, self.J, self.J)
        snes.setFromOptions()
        snes.setConvergenceTest(self._converged)
        self._prefix, self._keys = prefix, list(defaults)
        self.snes = snes
        self.ksp = None
        self.history = []
        self.calls = []
        self._regularised_first = False
        self._budget, self._spent = None, 0
        self._J0 = self._ksp0 = None
        self.lagged_steps = 0

    # -- callbacks --------------------------------------------------------------------------
    def _set_u(self, x):
        self.s.state.u[:] = x.getArray(readonly=True)

    def _residual_array(self):
        s, st = self.s, self.s.state
        s.internal_force()
        r = st.f_int - self.load_factor * (s.f_grav + s.f_load + st.f_ext)
        r[self.fixed_local] = st.u[self.fixed_local] - self.u_held
        return r

    def _residual(self, snes, x, F):
        self._set_u(x)
        F.getArray()[:] = self._residual_array()

    def _assemble_tangent(self):
        self.K.assemble(self.shift, getattr(self, "_m_reg", None))

    def _jacobian(self, snes, x, J, B):
        self._set_u(x)
        self._assemble_tangent()

    def _converged(self, snes, it, norms):
        """||R||_2 <= target [N]; or, at round-off: a Newton update below 64 eps of the
        position scale with ||R|| already below sqrt(eps) of the force scale (the residual
        cannot drop further in floating point: stiff members turn position round-off into
        forces above any load-relative target)."""
        xnorm, ynorm, fnorm = norms
        if not np.isfinite(fnorm):
            return _DIVERGED_FNORM_NAN
        if fnorm <= self._target:
            return _CONVERGED_FNORM_ABS
        if it > 0 and ynorm <= self._step_floor and fnorm <= self._roundoff_cap:
            return _CONVERGED_SNORM
        if it >= self._max_it:
            return _DIVERGED_MAX_IT
        return 0

    # -- scales -----------------------------------------------------------------------------
    def _scales(self, tol, atol):
        s, st = self.s, self.s.state
        f_app = np.where(s.free, self.load_factor * (s.f_grav + s.f_load + st.f_ext), 0.0)
        f_scale = np.sqrt(self.comm.allreduce(float(f_app @ f_app), op=MPI.SUM))
        s.internal_force()
        fi = float(st.f_int @ st.f_int)
        fint_scale = np.sqrt(self.comm.allreduce(fi, op=MPI.SUM))
        lo, hi = st.node_range
        x = st.X[lo:hi].ravel() + st.u
        x_scale = np.sqrt(self.comm.allreduce(float(x @ x), op=MPI.SUM))
        self._target = max(tol * f_scale, atol)
        self._f_scale = f_scale
        self._step_floor = 64.0 * np.finfo(float).eps * max(x_scale, 1e-300)
        self._roundoff_cap = np.sqrt(np.finfo(float).eps) * max(f_scale, fint_scale, atol)
        return f_scale

    # -- solve ------------------------------------------------------------------------------
    def newton(self, tol=1e-10, max_it=50, atol=0.0, total=None):
        """Newton (SNES) from the current displacement at the current friction state and load
        factor; PETSc errors (a singular tangent) count as a failure. max_it per line search
        tried, `total` (None: no bound) for them together. Returns (converged, iterations)."""
        st = self.s.state
        self._scales(tol, atol)
        self.u_held = st.u[self.fixed_local].copy()
        u0 = st.u.copy()
        tries = ["l2", "bt"] if self.linesearch == "auto" else [self.linesearch]
        its = 0
        self.converged_reason = 0
        for ls in tries:
            n = int(max_it) if total is None else min(int(max_it), int(total) - its)
            if n < 1:
                break
            self._max_it = n
            self.snes.setTolerances(rtol=0.0, atol=self._target, stol=0.0, max_it=n)
            compat.set_snes_linesearch_type(self.snes, self._prefix, ls)
            self.snes.setFromOptions()
            self.snes.setConvergenceTest(self._converged)
            self.x.getArray()[:] = u0
            try:
                self.snes.solve(None, self.x)
                self.converged_reason = self.snes.getConvergedReason()
            except PETSc.Error:
                self.converged_reason = -100      # e.g. MUMPS: singular tangent (slack members)
            its += self.snes.getIterationNumber()
            if self.converged_reason > 0:
                break
        if self.converged_reason > 0:
            self._set_u(self.x)
        else:
            st.u[:] = u0
        return self.converged_reason > 0, its

    def regularised(self, tol=1e-10, max_it=400, atol=0.0, scale="mass"):
        """Pseudo-transient continuation from the current displacement: Newton steps on
        (K + a M) du = -R, M the lumped masses, a [1/s^2] starting at the tangent's largest
        diagonal over the largest mass (a step that starts like a stiff explicit one) and
        divided by 2 after a step that lowered ||R|| (it tends to a pure Newton step,
        quadratic convergence), times 4 after a rejected step (non-finite or ||R|| up more
        than 100x above the lowest so far). A slack or unstressed start (zero tangent) is no
        problem: the term a M keeps the system regular. The equilibrium R = 0 is not changed
        by a. scale = "diagonal": M = |diag K| at the start (floored at 1e-6 of its largest
        entry) instead of the masses, i.e. a Levenberg-Marquardt damping in the tangent's own
        scale: from T092's barrier relaxed to 1e-3, 10 iterations against 20 with the masses
        (no use at an unstressed start, whose tangent is zero where slack members will carry
        load). Returns (converged, iterations)."""
        s, st = self.s, self.s.state
        self._max_it = int(max_it)
        self._scales(tol, atol)
        self.u_held = st.u[self.fixed_local].copy()
        self.shift = 0.0
        self._assemble_tangent()
        diag = np.abs(self.J.getDiagonal().getArray())
        if scale == "diagonal":
            m = np.where(self.fixed_local, 0.0, diag)
        else:
            m = np.where(st.m > 0, st.m, 0.0)
        mmax = self.comm.allreduce(float(m.max(initial=0.0)), op=MPI.MAX)
        self._m_reg = np.maximum(m, 1e-6 * mmax) if mmax > 0 else np.ones_like(m)
        if self.ksp is None:
            self.ksp = _lu_solver(self.comm)
        dmax = self.comm.allreduce(float(diag[~self.fixed_local].max(initial=0.0)), op=MPI.MAX)
        r = self._residual_array()
        rn = self._norm(r)
        # near an equilibrium (a restart: after a friction update) start near a Newton step
        closeness = min(1.0, max(rn / max(self._f_scale, 1e-300), 1e-8))
        a = max(dmax, 1.0) / max(mmax, 1e-300) * closeness
        rn_min = rn
        du = self.x.duplicate()
        rhs = self.x.duplicate()
        try:
            for k in range(1, max_it + 1):
                self.shift = a
                self._assemble_tangent()
                self.ksp.setOperators(self.J)
                rhs.getArray()[:] = -r
                try:
                    self.ksp.solve(rhs, du)
                    ok = self.ksp.getConvergedReason() >= 0
                except PETSc.Error:
                    ok = False
                step = du.getArray(readonly=True).copy() if ok else None
                if ok and np.all(np.isfinite(step)):
                    u_old = st.u.copy()
                    st.u += step
                    r_new = self._residual_array()
                    rn_new = self._norm(r_new)
                    if np.isfinite(rn_new) and rn_new <= 100.0 * rn_min:
                        snorm = self._norm(step)
                        r, rn_prev, rn = r_new, rn, rn_new
                        rn_min = min(rn_min, rn)
                        self.history.append((a, rn))
                        if rn <= self._target or (snorm <= self._step_floor and rn <= self._roundoff_cap):
                            return True, k
                        a = a * (0.1 if rn < 0.5 * rn_prev else 0.5) if rn < rn_prev else a
                        if a < 1e-14 * max(dmax, 1.0) / max(mmax, 1e-300):
                            a = 0.0 if rn < 1e-3 * max(self._roundoff_cap, self._target) else a
                        continue
                    st.u[:] = u_old
                a = 4.0 * a if a > 0 else max(dmax, 1.0) / max(mmax, 1e-300) * 1e-12
                if a > 1e30:
                    break
            return False, max_it
        finally:
            self.shift = 0.0
            du.destroy()
            rhs.destroy()

    def _norm(self, r):
        return float(np.sqrt(self.comm.allreduce(float(r @ r), op=MPI.SUM)))

    def _left(self):
        """Iterations left in this solve's budget (None: unbounded)."""
        return None if self._budget is None else self._budget - self._spent

    def _cap(self, n):
        left = self._left()
        return n if left is None else min(n, left)

    def _equilibrium(self, tol, max_it, atol):
        ok, its, how = self._equilibrium_once(tol, max_it, atol)
        self._spent += its
        return ok, its, how

    def _equilibrium_once(self, tol, max_it, atol):
        if self._cap(1) < 1:
            self.calls.append(("over budget", self._budget))
            return False, 0, "over budget"
        if self._regularised_first:
            self._regularised_first = False
            ok, its = self.regularised(tol=tol, max_it=self._cap(self._first_max_it or 8 * max_it), atol=atol,
                                       scale="diagonal")
            self.calls.append(("regularised", 0, its, ok))
            return ok, its, "regularised"
        ok, its = self.newton(tol=tol, max_it=max_it, atol=atol, total=self._left())
        if ok:
            self.calls.append(("newton", its))
            return True, its, "newton"
        left = self._left()
        if left is not None and left - its < 1:
            self.calls.append(("newton", its, "over budget"))
            return False, its, "newton"
        n = 8 * max_it if left is None else min(8 * max_it, left - its)
        ok, its2 = self.regularised(tol=tol, max_it=n, atol=atol)
        self.calls.append(("regularised", its, its2, ok))
        return ok, its + its2, "regularised"

    def _factor_at_solution(self):
        """Keep a copy of the tangent at the current (converged) state for `_near_equilibrium`
        (factorised at its first use)."""
        self._assemble_tangent()
        if self._J0 is None:
            self._J0 = self.J.copy()
            self._ksp0 = _lu_solver(self.comm)
        else:
            self.J.copy(self._J0, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
        self._ksp0.setOperators(self._J0)

    def _near_equilibrium(self, tol, max_it, atol):
        """The equilibrium after a friction update (the chain lengths changed a little, the
        tangent hardly): `_lagged` first, else `_equilibrium`, whose solution gives the next
        factorisation. Returns (converged, full iterations, method)."""
        if self._J0 is not None and self._lagged(tol, atol):
            return True, 0, "lagged"
        ok, n, how = self._equilibrium(tol, max_it, atol)
        if ok:
            self._factor_at_solution()
        return ok, n, how

    def _lagged(self, tol, atol):
        """Modified Newton with the tangent factorised at the last equilibrium: up to _LAGGED
        steps while each at least halves ||R|| (a step costs a residual and a
        back-substitution). True if converged (u left there), else u put back."""
        st = self.s.state
        self._scales(tol, atol)
        self.u_held = st.u[self.fixed_local].copy()
        u0 = st.u.copy()
        r = self._residual_array()
        rn = self._norm(r)
        du, rhs = self._J0.createVecRight(), self._J0.createVecLeft()
        try:
            for k in range(_LAGGED + 1):
                if rn <= self._target:
                    self.lagged_steps += k
                    return True
                if k == _LAGGED:
                    break
                rhs.getArray()[:] = -r
                try:
                    self._ksp0.solve(rhs, du)
                except PETSc.Error:              # e.g. a zero pivot: a full solve instead
                    break
                st.u += du.getArray(readonly=True)
                r = self._residual_array()
                rn_new = self._norm(r)
                if not (rn_new <= 0.5 * rn):
                    break
                rn = rn_new
        finally:
            du.destroy()
            rhs.destroy()
        st.u[:] = u0
        return False

    def _friction_cables(self):
        """The components with static history variables (Component.static_history)."""
        return [c for c in self.comps if c.static_history() is not None]

    def _get_L(self, cables):
        return np.concatenate([c.static_history()[0] for c in cables])

    def _set_L(self, cables, L):
        i = 0
        for c in cables:
            n = len(c.static_history()[0])
            c.set_static_history(L[i:i + n])
            i += n

    def _return_map(self, cables):
        for c in cables:
            c.after_step(0.0)
        return self._get_L(cables)

    def _friction_equilibrium(self, tol, max_it, atol, friction_tol, max_iterations, depth=5):
        """Equilibrium together with the cables' stick/slip state: the fixed point L = G(L) of
        G = (equilibrium at chain lengths L, then the cables' return mapping at those
        positions), accelerated by Anderson mixing over the last `depth` iterates (the map is
        smooth and contracting but slowly: each return mapping only removes the tension jump
        the last equilibrium left, and the next equilibrium rebuilds part of it). Mixing
        conserves each cable's rope (the weights sum to one). Returns (converged, iterations,
        friction iterations, methods)."""
        cables = self._friction_cables()
        its, methods = 0, []
        ok, n, how = self._equilibrium(tol, max_it, atol)
        its += n
        methods.append(how)
        if not ok or not cables:
            return ok, its, 0, methods
        Lscale = max(c.static_history()[1] for c in cables)
        L = self._get_L(cables)
        Gs, Fs = [], []
        self._factor_at_solution()
        for k in range(1, max_iterations + 1):
            G = self._return_map(cables)
            f = G - L
            if np.abs(f).max() <= friction_tol * Lscale:
                ok, n, how = self._near_equilibrium(tol, max_it, atol)    # at the committed state
                return ok, its + n, k - 1, methods + [how]
            Gs.append(G.copy())
            Fs.append(f.copy())
            Gs, Fs = Gs[-(depth + 1):], Fs[-(depth + 1):]
            L_new = G
            if len(Fs) > 1:
                dF = np.array([Fs[i + 1] - Fs[i] for i in range(len(Fs) - 1)]).T
                dG = np.array([Gs[i + 1] - Gs[i] for i in range(len(Gs) - 1)]).T
                gamma = np.linalg.lstsq(dF, f, rcond=None)[0]
                cand = G - dG @ gamma
                if np.all(cand > 0.0) and np.all(np.isfinite(cand)):
                    L_new = cand
            self._set_L(cables, L_new)
            L = L_new
            ok, n, how = self._near_equilibrium(tol, max_it, atol)
            its += n
            methods.append(how)
            if not ok:
                return False, its, k, methods
        return False, its, max_iterations, methods

    def solve(self, tol=1e-10, max_it=50, atol=0.0, load_steps=1, friction_tol=1e-13,
              max_friction_iterations=200, first="newton", first_max_it=None, budget=None):
        """Equilibrium from the current displacement; returns (converged, iterations,
        residual [N]).

        first = "regularised": the first equilibrium of the solve by `regularised` with the
        tangent's diagonal as scale (at most first_max_it iterations; default 8 max_it)
        instead of Newton: from a relaxed state near an equilibrium whose tangent is nearly
        singular (T092's barrier relaxed to 1e-3: 10 iterations against Newton's 57).
        budget: at most this many iterations in all (a failure beyond), None: no bound.

        Loads (gravity, point loads, f_ext) are applied in `load_steps` equal increments of
        the load factor; at each, Newton (SNES) at the committed friction state, falling back
        to `regularised` (pseudo-transient continuation) when Newton fails (e.g. a singular
        tangent of an unstressed start); with sliding cables with friction, the friction
        state is then brought to the fixed point of the return mapping
        (`_friction_equilibrium`: no chain length changes by more than friction_tol x the
        cable length). `self.info` records methods and counts."""
        s, st = self.s, self.s.state
        if not (tol >= 0 and atol >= 0 and max_it >= 1 and load_steps >= 1):
            raise ValueError("static solve: tol, atol must be >= 0, max_it, load_steps >= 1")
        if first not in ("newton", "regularised"):
            raise ValueError(f"static solve: first must be 'newton' or 'regularised', not {first!r}")
        self._regularised_first = first == "regularised"
        self._first_max_it = first_max_it
        self._budget, self._spent = budget, 0
        its = fric_its = 0
        methods = []
        ok = True
        done = 0
        for k in range(1, int(load_steps) + 1):
            self.load_factor = k / float(load_steps)
            ok, n, nf, how = self._friction_equilibrium(tol, max_it, atol, friction_tol,
                                                        max_friction_iterations)
            its += n
            fric_its += nf
            methods += how
            if not ok:
                break
            done = k
        self.load_factor = 1.0
        st.v[:] = 0.0
        s._started = False
        self.info = {"load_steps": int(load_steps), "iterations": int(its),
                     "friction_iterations": int(fric_its), "lagged_steps": int(self.lagged_steps),
                     "regularised": "regularised" in methods,
                     "reached_load_factor": done / float(load_steps)}
        self.converged_reason = 1 if ok else -1
        return bool(ok), int(its), residual_max(s)

    def destroy(self):
        opts = PETSc.Options()
        for k in self._keys:
            opts.delValue(self._prefix + k)
        for obj in [self.snes, self.x, self.F, self.ksp, self._ksp0, self._J0]:
            if obj is not None:
                obj.destroy()
        self.K.destroy()


def _lu_options(comm):
    """The LU factorisation's PETSc options: on one rank PETSc's own with the approximate
    minimum degree ordering (T092's tangent, 5 472 dofs: 6.8 ms per numeric factorisation
    against MUMPS's 16 ms and nested dissection's 12.5 ms), on several ranks MUMPS (PETSc's
    own LU is sequential; without MUMPS PETSc's default, which then refuses)."""
    if comm.size == 1:
        return {"pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": "amd"}
    return {"pc_factor_mat_solver_type": "mumps"} if "mumps" in _solver_packages() else {}


def _lu_solver(comm):
    """A KSP that applies the LU factorisation of its operator (`_lu_options`)."""
    ksp = PETSc.KSP().create(comm)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    lu = _lu_options(comm)
    if "pc_factor_mat_solver_type" in lu:
        pc.setFactorSolverType(lu["pc_factor_mat_solver_type"])
    if "pc_factor_mat_ordering_type" in lu:
        pc.setFactorOrdering(lu["pc_factor_mat_ordering_type"])
    return ksp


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


def solve(structure, tol=1e-10, max_it=50, atol=0.0, linesearch="auto", options=None,
          load_steps=1):
    """One static solve of a finalized structure from its current displacement.

    Returns (converged, iterations, residual [N]); the equilibrium is left in
    `structure.state.u`. tol: relative to the 2-norm of the applied loads; atol [N];
    linesearch: "auto" (l2, then bt on failure) or a PETSc SNES line search ("bt", "l2",
    "cp", "basic", "nleqerr"); options: extra PETSc options
    (without prefix), e.g. {"snes_monitor": ""}. Collective."""
    solver = StaticSolver(structure, linesearch=linesearch, options=options)
    try:
        return solver.solve(tol=tol, max_it=max_it, atol=atol, load_steps=load_steps)
    finally:
        solver.destroy()
