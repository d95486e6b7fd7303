"""Truss / rope elements on an interval mesh in 3D (posts, bracing ropes).

Green-Lagrange axial strain eps = (|F t|^2 - 1)/2 with t the unit reference tangent and
F t = t + grad(u) t; 2nd PK stress S = S_pre + E eps. With `no_compression` a rope that would be
in compression (S <= 0) carries no force and adds no stiffness (its stress is zero: the
element drops out, as in the paper's section 4.1.3). The axial force in the current
configuration is N = S A l / L.
"""
import numpy as np
import ufl
from dolfinx import fem

from .fem_component import FemComponent


def axial_strain(u, mesh):
    J = ufl.Jacobian(mesh)
    t = ufl.as_vector([J[i, 0] for i in range(3)])
    t = t / ufl.sqrt(ufl.dot(t, t))
    Ft = t + ufl.grad(u) * t
    return 0.5 * (ufl.dot(Ft, Ft) - 1.0)


class Truss(FemComponent):
    """Parameters (SI): cells (ne, 2) global node ids; E [Pa]; A [m2]; density rho [kg/m3];
    prestress S_pre [Pa]; no_compression: a slack element carries nothing."""
    cell_name = "interval"
    nodes_per_cell = 2

    def __init__(self, cells, E, A, density, prestress=0.0, no_compression=False, name="truss"):
        super().__init__(cells, name)
        for key, val in (("E", E), ("A", A), ("density", density)):
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name}: {key} = {val} must be > 0")
        if not np.isfinite(prestress):
            raise ValueError(f"{name}: prestress must be finite")
        self.E, self.A, self.density = float(E), float(A), float(density)
        self.prestress = float(prestress)
        self.no_compression = bool(no_compression)

    def _check(self, X_cells):
        L = np.linalg.norm(X_cells[:, 1] - X_cells[:, 0], axis=1)
        bad = np.nonzero(L <= 1e-12 * max(L.max(), 1.0))[0]
        if len(bad):
            raise ValueError(f"{self.name}: element {bad[0]} (nodes {self.cells[bad[0]].tolist()}) has zero length")
        self.L0 = L

    def _stress(self, eps):
        S = self._Spre + self._E * eps
        if self.no_compression:
            S = ufl.conditional(ufl.gt(S, 0.0), S, 0.0)
        return S

    def _forms(self, u, v):
        mesh = self.V.mesh
        self._E = fem.Constant(mesh, self.E)
        self._Spre = fem.Constant(mesh, self.prestress)
        eps = axial_strain(u, mesh)
        S = self._stress(eps)
        psi = self._Spre * eps + 0.5 * self._E * eps ** 2
        if self.no_compression:
            # energy = integral of S d(eps) from 0; constant once slack (S_pre + E eps <= 0)
            eps0 = -self._Spre / self._E
            psi_slack = self._Spre * eps0 + 0.5 * self._E * eps0 ** 2
            psi = ufl.conditional(ufl.gt(self._Spre + self._E * eps, 0.0), psi, psi_slack)
        dx = ufl.dx(metadata={"quadrature_degree": 1})
        force = self.A * S * ufl.derivative(eps, u, v) * dx
        energy = self.A * psi * dx
        mass = self.density * self.A * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        return force, energy, mass

    def stable_dt(self):
        """Element step L/c, c = sqrt((E + max(S_pre, 0))/rho): exact for the lumped 2-node bar."""
        c = np.sqrt((self.E + max(self.prestress, 0.0)) / self.density)
        return float(np.min(self.L0) / c)

    def axial_force(self):
        """Axial force N = S A l / L [N] of every element (input order), all ranks."""
        x = self.current_cell_coordinates()
        l = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        eps = 0.5 * (l ** 2 - self.L0 ** 2) / self.L0 ** 2
        S = self.prestress + self.E * eps
        if self.no_compression:
            S = np.maximum(S, 0.0)
        return S * self.A * l / self.L0
