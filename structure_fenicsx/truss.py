"""Truss / rope elements on an interval mesh in 3D (posts, bracing ropes).

Green-Lagrange axial strain eps = (|F t|^2 - 1)/2 with t the unit reference tangent and
F t = t + grad(u) t; 2nd PK stress S = S_pre + E eps (the default law; any law of
`material_laws` gives S = S_pre + dpsi/deps). With `no_compression` a rope that would be
in compression (S <= 0) carries no force and adds no stiffness (its stress is zero: the
element drops out, as in the paper's section 4.1.3). The axial force in the current
configuration is N = S A l / L.
"""
import numpy as np
import ufl
from dolfinx import fem

from .fem_component import FemComponent
from . import material_laws


def axial_strain(u, mesh):
    J = ufl.Jacobian(mesh)
    t = ufl.as_vector([J[i, 0] for i in range(3)])
    t = t / ufl.sqrt(ufl.dot(t, t))
    Ft = t + ufl.grad(u) * t
    return 0.5 * (ufl.dot(Ft, Ft) - 1.0)


class Truss(FemComponent):
    """Parameters (SI): cells (ne, 2) global node ids; E [Pa]; A [m2]; density rho [kg/m3];
    prestress S_pre [Pa]; no_compression: a slack element carries nothing.

    Law: by default the linear (St. Venant-Kirchhoff) bar of modulus E. Or `law="name"` (a
    registered truss law of `material_laws`, or a `MaterialLaw`) with `law_params={...}`, then
    E must not be given: S = S_pre + dpsi/deps (`ufl.diff`), force A S deps (`ufl.derivative`).
    """
    cell_name = "interval"
    nodes_per_cell = 2

    def __init__(self, cells, E=None, A=None, density=None, prestress=0.0, no_compression=False,
                 name="truss", law=None, law_params=None):
        super().__init__(cells, name)
        if law is None:
            if law_params is not None:
                raise ValueError(f"{name}: law_params given without a law name")
            if E is None:
                raise ValueError(f"{name}: E [Pa] is required (or give law=... and law_params=...)")
            if not np.isfinite(E) or E <= 0:
                raise ValueError(f"{name}: E = {E} must be > 0")
            law, law_params = "linear", {"E": E}
        elif E is not None:
            raise ValueError(f"{name}: E belongs in law_params when a law is given")
        for key, val in (("A", A), ("density", density)):
            if val is None or not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name}: {key} = {val} must be > 0")
        if not np.isfinite(prestress):
            raise ValueError(f"{name}: prestress must be finite")
        self.law = material_laws.get(law, "truss")
        self.law_params = self.law.resolve(law_params)
        self._linear = self.law.name == "linear"
        # small-strain modulus [Pa]: the wave speed of the stable step
        self.E = float(self.law.tangent0(self.law_params))
        self.A, self.density = float(A), float(density)
        self.prestress = float(prestress)
        self.no_compression = bool(no_compression)

    def _check(self, X_cells):
        L = np.linalg.norm(X_cells[:, 1] - X_cells[:, 0], axis=1)
        bad = np.nonzero(L <= 1e-12 * max(L.max(), 1.0))[0]
        if len(bad):
            raise ValueError(f"{self.name}: element {bad[0]} (nodes {self.cells[bad[0]].tolist()}) has zero length")
        self.L0 = L

    def _forms(self, u, v):
        mesh = self.V.mesh
        self._Spre = fem.Constant(mesh, self.prestress)
        self.law_constants = {k: fem.Constant(mesh, np.asarray(val, dtype=float))
                              for k, val in self.law.constants(self.law_params).items()}
        eps = axial_strain(u, mesh)
        epsv = ufl.variable(eps)
        S_law, psi_law = self.law.stress_ufl(epsv, self.law_constants)
        S = self._Spre + S_law
        psi = None if psi_law is None else self._Spre * epsv + psi_law
        if self.no_compression:
            S_taut = S
            S = ufl.conditional(ufl.gt(S_taut, 0.0), S_taut, 0.0)
            if psi is not None:
                # energy = integral of S d(eps) from 0: constant once slack (S_pre + S_law <= 0)
                self._psi_slack = fem.Constant(mesh, self._slack_energy())
                psi = ufl.conditional(ufl.gt(S_taut, 0.0), psi, self._psi_slack)
        dx = ufl.dx(metadata={"quadrature_degree": 1})
        force = self.A * S * ufl.derivative(eps, u, v) * dx
        self.has_energy = psi is not None
        if psi is not None:
            energy = self.A * psi * dx
        else:   # no energy: a zero form (strain_energy reports NaN)
            energy = fem.Constant(mesh, 0.0) * ufl.dx(domain=mesh)
        mass = self.density * self.A * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self._stress_expr = S
        self._force_ufl = force
        return force, energy, mass

    def _slack_energy(self):
        """psi(eps0) at the slack strain eps0 (S_pre + S_law(eps0) = 0, eps0 <= 0) [Pa]."""
        Sp = self.prestress
        if self._linear:
            eps0 = -Sp / self.E
            return Sp * eps0 + 0.5 * self.E * eps0 ** 2
        law, p = self.law, self.law_params
        stress = lambda e: Sp + law.evaluate(p, e)              # noqa: E731
        lo, hi = -0.5, 0.0                                      # Green-Lagrange strain >= -1/2
        if stress(hi) <= 0.0:                                   # slack already at rest: psi(0) = 0
            return 0.0
        if stress(lo) > 0.0:
            return -np.inf
        for _ in range(80):                                     # bisection to round-off
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stress(mid) <= 0.0 else (lo, mid)
        from ufl.algorithms.apply_algebra_lowering import apply_algebra_lowering
        from ufl.algorithms.apply_derivatives import apply_derivatives
        c = law.literal_constants(p)
        psi = law.psi(ufl.as_ufl(hi), c)
        return Sp * hi + float(apply_derivatives(apply_algebra_lowering(psi)))

    def strain_energy(self):
        """Stored strain energy [J] (NaN for a law given by a stress function only)."""
        e = super().strain_energy()
        return e if self.has_energy else float("nan")

    def stable_dt(self):
        """Element step L/c, c = sqrt((E + max(S_pre, 0))/rho): exact for the lumped 2-node bar."""
        c = np.sqrt((self.E + max(self.prestress, 0.0)) / self.density)
        return float(np.min(self.L0) / c)

    def axial_force(self):
        """Axial force N = S A l / L [N] of every element (input order), all ranks (collective)."""
        x = self.current_cell_coordinates()
        l = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        if self._linear:
            eps = 0.5 * (l ** 2 - self.L0 ** 2) / self.L0 ** 2
            S = self.prestress + self.E * eps
            if self.no_compression:
                S = np.maximum(S, 0.0)
        else:
            S = self._stress_per_cell()
        return S * self.A * l / self.L0

    def _stress_per_cell(self):
        """2nd PK stress [Pa] of every element from the UFL law (input order, all ranks)."""
        from . import compat
        if not hasattr(self, "_stress_eval"):
            self._stress_eval = fem.Expression(self._stress_expr, np.array([[0.5]]))
        self.pull_displacement()
        nc = self.V.mesh.topology.index_map(1).size_local
        vals = self._stress_eval.eval(np.arange(nc, dtype=np.int32)).reshape(nc)
        idx = compat.original_cell_index(self.V.mesh)[:nc]
        comm = self.state.comm
        S = np.zeros(len(self.cells))
        for i, v in zip(comm.allgather(idx), comm.allgather(vals)):
            S[i] = v
        return S
