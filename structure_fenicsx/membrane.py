"""Anisotropic plane-stress membrane in 3D (the net): paper section 2.2.2, eq. 9-14.

Total Lagrangian on a linear triangle mesh embedded in 3D. The surface deformation gradient
is F = P + grad(u), with P = J J^+ the projector on the reference tangent plane (on a manifold
`ufl.grad` is the tangential gradient). The Green-Lagrange membrane strain
E = (F^T F - P)/2 equals eq. 10's eps_ij G^i (x) G^j, and its components in a local
orthonormal basis {e1, e2} of the reference element are eq. 14's transformed strains.

The material frame comes from a user-given direction d projected on each element,
e1 = P d / |P d|, e2 = n x e1 (n the reference cell normal): it never depends on node order
(a reversed orientation flips e2, which flips E12 and S12 together, so forces are unchanged).
Stress: S = S_pre + C {E11, E22, 2E12} (Münsch-Reinhardt, eq. 11); internal virtual work
t * S : dE over the reference area. The strain is constant per element: one quadrature point
is exact.
"""
import numpy as np
import ufl
from dolfinx import fem

from .fem_component import FemComponent
from . import munsch_reinhardt


def local_frame(mesh, direction):
    """Orthonormal material basis (e1, e2) on each reference element and the projector P."""
    J = ufl.Jacobian(mesh)
    P = J * ufl.inv(J.T * J) * J.T
    a = P * direction
    e1 = a / ufl.sqrt(ufl.dot(a, a))
    e2 = ufl.cross(ufl.CellNormal(mesh), e1)
    return e1, e2, P


def green_lagrange_voigt(u, e1, e2, P):
    """{E11, E22, 2 E12} of the membrane Green-Lagrange strain in the basis (e1, e2)."""
    F = P + ufl.grad(u)
    E = 0.5 * (F.T * F - P)
    return ufl.as_vector([ufl.dot(e1, E * e1), ufl.dot(e2, E * e2), 2.0 * ufl.dot(e1, E * e2)])


def element_frames(X_cells, direction):
    """Numpy version of the frame for (nc, 3, 3) reference coordinates: (e1, e2, n, area)."""
    a = X_cells[:, 1] - X_cells[:, 0]
    b = X_cells[:, 2] - X_cells[:, 0]
    cr = np.cross(a, b)
    area2 = np.linalg.norm(cr, axis=1)
    n = cr / np.where(area2 > 0, area2, 1.0)[:, None]
    d = np.asarray(direction, dtype=float)
    p = d[None, :] - (n @ d)[:, None] * n
    e1 = p / np.linalg.norm(p, axis=1)[:, None]
    e2 = np.cross(n, e1)
    return e1, e2, n, 0.5 * area2


class Membrane(FemComponent):
    """Orthotropic membrane (net) on triangles.

    Parameters (SI): cells (nc, 3) global node ids; thickness t [m]; density rho [kg/m3];
    Ex, Ey, G [Pa]; nu_xy [-] (and optionally nu_yx, then eq. 12 is checked);
    poisson_convention "paper" or "reference" (see `munsch_reinhardt`); direction (3,): the
    material x axis, projected on each element; prestress (S11, S22, S12) [Pa] in the material
    frame (2nd Piola-Kirchhoff).
    """
    cell_name = "triangle"
    nodes_per_cell = 3

    def __init__(self, cells, thickness, density, Ex, Ey, G, nu_xy, nu_yx=None,
                 poisson_convention="paper", direction=(1.0, 0.0, 0.0), prestress=(0.0, 0.0, 0.0),
                 name="membrane"):
        super().__init__(cells, name)
        for key, val in (("thickness", thickness), ("density", density)):
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name}: {key} = {val} must be > 0")
        self.thickness = float(thickness)
        self.density = float(density)
        self.C = munsch_reinhardt.stiffness_matrix(Ex, Ey, G, nu_xy, nu_yx, poisson_convention)
        self.direction = np.asarray(direction, dtype=float)
        if self.direction.shape != (3,) or np.linalg.norm(self.direction) == 0:
            raise ValueError(f"{name}: direction must be a non-zero 3-vector, got {direction}")
        self.prestress = np.asarray(prestress, dtype=float)
        if self.prestress.shape != (3,):
            raise ValueError(f"{name}: prestress must be (S11, S22, S12) [Pa]")

    def _check(self, X_cells):
        a = X_cells[:, 1] - X_cells[:, 0]
        b = X_cells[:, 2] - X_cells[:, 0]
        c = X_cells[:, 2] - X_cells[:, 1]
        area2 = np.linalg.norm(np.cross(a, b), axis=1)
        lmax = np.max([np.linalg.norm(e, axis=1) for e in (a, b, c)], axis=0)
        bad = np.nonzero(area2 <= 1e-10 * lmax ** 2)[0]
        if len(bad):
            raise ValueError(f"{self.name}: triangle {bad[0]} (nodes {self.cells[bad[0]].tolist()}) is degenerate (zero area)")
        n = np.cross(a, b) / area2[:, None]
        d = self.direction / np.linalg.norm(self.direction)
        tang = np.linalg.norm(d[None, :] - (n @ d)[:, None] * n, axis=1)
        bad = np.nonzero(tang < 1e-6)[0]
        if len(bad):
            raise ValueError(f"{self.name}: material direction {self.direction.tolist()} is normal to triangle {bad[0]}")

    def _forms(self, u, v):
        mesh = self.V.mesh
        self._dir = fem.Constant(mesh, self.direction)
        self._Cc = fem.Constant(mesh, self.C)
        self._Spre = fem.Constant(mesh, self.prestress)
        self._t = fem.Constant(mesh, self.thickness)
        e1, e2, P = local_frame(mesh, self._dir)
        eps = green_lagrange_voigt(u, e1, e2, P)
        S = self._Spre + self._Cc * eps
        psi = ufl.dot(self._Spre, eps) + 0.5 * ufl.dot(eps, self._Cc * eps)
        dx = ufl.dx(metadata={"quadrature_degree": 1})
        deps = ufl.derivative(eps, u, v)
        force = self._t * ufl.dot(S, deps) * dx
        energy = self._t * psi * dx
        mass = self.density * self._t * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self._stress_expr = S
        return force, energy, mass

    def stable_dt(self):
        """2/omega_max of the element eigenproblems (lumped mass), reference state [s].

        The element eigenvalue bounds the assembled one (Irons' theorem), so the step is safe;
        the geometric stiffness of the prestress is added (Weyl's inequality)."""
        X = self.X_cells
        e1, e2, n, area = element_frames(X, self.direction)
        x = np.einsum("cki,ci->ck", X - X[:, :1], e1)
        y = np.einsum("cki,ci->ck", X - X[:, :1], e2)
        b = np.stack([y[:, 1] - y[:, 2], y[:, 2] - y[:, 0], y[:, 0] - y[:, 1]], axis=1) / (2 * area)[:, None]
        c = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], axis=1) / (2 * area)[:, None]
        nc = len(area)
        B = np.zeros((nc, 3, 6))
        B[:, 0, 0::2] = b
        B[:, 1, 1::2] = c
        B[:, 2, 0::2] = c
        B[:, 2, 1::2] = b
        t = self.thickness
        K = t * area[:, None, None] * np.einsum("cai,ab,cbj->cij", B, self.C, B)
        m = self.density * t * area / 3.0
        lam = np.linalg.eigvalsh(K)[:, -1] / m
        s = self.prestress
        S2 = np.array([[s[0], s[2]], [s[2], s[1]]])
        Gm = np.stack([b, c], axis=1)  # (nc, 2, 3)
        Kg = t * area[:, None, None] * np.einsum("cai,ab,cbj->cij", Gm, S2, Gm)
        lam_g = np.maximum(np.linalg.eigvalsh(Kg)[:, -1], 0.0) / m
        return float(2.0 / np.sqrt(np.max(lam + lam_g)))

    def stress_tensor(self):
        """2nd PK stress of the UFL form as a 3x3 tensor per local cell [Pa], and the cells'
        input indices: S = S11 e1e1 + S22 e2e2 + S12 (e1e2 + e2e1). Evaluated by dolfinx at
        the centroid from the displacement last pulled (call `pull_displacement` first)."""
        if not hasattr(self, "_stress_eval"):
            e1, e2, _ = local_frame(self.V.mesh, self._dir)
            S = self._stress_expr
            T = S[0] * ufl.outer(e1, e1) + S[1] * ufl.outer(e2, e2) + S[2] * (ufl.outer(e1, e2) + ufl.outer(e2, e1))
            self._stress_eval = fem.Expression(T, np.array([[1.0 / 3.0, 1.0 / 3.0]]))
        from . import compat
        nc = self.V.mesh.topology.index_map(2).size_local
        cells = np.arange(nc, dtype=np.int32)
        vals = self._stress_eval.eval(cells).reshape(nc, 3, 3)
        return vals, compat.original_cell_index(self.V.mesh)[:nc]


def membrane_stress_numpy(X_cells, x_cells, direction, C, prestress):
    """Reference implementation of eq. 9-14 in numpy (used by tests and outputs).

    X_cells, x_cells: (nc, 3, 3) reference / current coordinates. Returns (nc, 3) Voigt stress.
    Covariant bases G_i, g_i from the element edges (eq. 9), metric difference (eq. 10),
    transformation to the orthonormal material basis (eq. 14)."""
    e1, e2, n, area = element_frames(X_cells, direction)
    G1 = X_cells[:, 1] - X_cells[:, 0]
    G2 = X_cells[:, 2] - X_cells[:, 0]
    g1 = x_cells[:, 1] - x_cells[:, 0]
    g2 = x_cells[:, 2] - x_cells[:, 0]
    Gm = np.stack([np.stack([np.einsum("ci,ci->c", Gi, Gj) for Gj in (G1, G2)], -1) for Gi in (G1, G2)], -2)
    gm = np.stack([np.stack([np.einsum("ci,ci->c", gi, gj) for gj in (g1, g2)], -1) for gi in (g1, g2)], -2)
    eps_cov = 0.5 * (gm - Gm)
    Ginv = np.linalg.inv(Gm)
    Gco = np.stack([G1, G2], axis=1)                   # (nc, 2, 3) covariant
    Gcontra = np.einsum("cij,cjk->cik", Ginv, Gco)     # contravariant G^i
    A = np.stack([e1, e2], axis=1)                     # (nc, 2, 3)
    T = np.einsum("cki,cli->ckl", A, Gcontra)          # A_k . G^l
    eps_loc = np.einsum("cki,cij,cmj->ckm", T, eps_cov, T)
    ev = np.stack([eps_loc[:, 0, 0], eps_loc[:, 1, 1], 2 * eps_loc[:, 0, 1]], axis=1)
    return prestress[None, :] + ev @ C.T
