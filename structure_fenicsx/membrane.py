"""Anisotropic plane-stress membrane in 3D (the net): paper section 2.2.2, eq. 9-14.

Total Lagrangian on a linear triangle mesh embedded in 3D. The surface deformation gradient
is F = P + grad(u), with P = J J^+ the projector on the reference tangent plane (on a manifold
`ufl.grad` is the tangential gradient). The Green-Lagrange membrane strain
E = (F^T F - P)/2 equals eq. 10's eps_ij G^i (x) G^j, and its components in a local
orthonormal basis {e1, e2} of the reference element are eq. 14's transformed strains.

The material frame comes from a user-given direction d projected on each element,
e1 = P d / |P d|, e2 = n x e1 (n the reference cell normal): it never depends on node order
(a reversed orientation flips e2, which flips E12 and S12 together, so forces are unchanged).
Stress: S = S_pre + dpsi/dE for the law's strain-energy density psi (`material_laws`; the
default is Münsch-Reinhardt, eq. 11: psi = 1/2 {E}.C.{E}, so S = S_pre + C {E11, E22, 2E12});
internal virtual work t * S : dE over the reference area; optionally the tension-field
modification of `wrinkling`. The strain is constant per element: one quadrature point is exact
for P1.

Per-step force (`reference_force_kinematics`): the same strain and its variation written with
the reference gradient dU/dxi and per-cell frame data computed once (e1, e2 and their
reference components g_a, J g_a = e_a, so grad(u) e_a = dU/dxi g_a). The compiled kernel then
needs no pseudo-inverse of J, no normal and no normalisation per step: the net's assembly in
T092 takes 0.18 instead of 0.29 ms, the values agree to round-off (tested). The energy, the
stress output and the static tangent (`ufl.derivative`) keep the spatial form above.
"""
import numpy as np
import ufl
from dolfinx import fem

from .fem_component import FemComponent
from . import compat, material_laws, wrinkling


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


def green_lagrange_voigt_tangent(u, e1, e2):
    """The same strain written along the tangent frame: since P e_a = e_a, with
    a_a = grad(u) e_a (the displacement's derivative along e_a), exactly
    E_ab = (e_a . a_b + e_b . a_a + a_a . a_b) / 2. The compiled kernel is ~15 % cheaper
    than the 3x3 product; values agree to round-off (3.5e-16 relative measured on a
    10 000-triangle net). Not used with `wrinkling`: its slack/taut switch tests signs of
    principal strains that are exactly zero in some states (uniaxial stretch), so there the
    original expression is kept bit for bit."""
    return _voigt_along(e1, e2, ufl.grad(u) * e1, ufl.grad(u) * e2)


def _voigt_along(e1, e2, a1, a2):
    """{E11, E22, 2E12} from the tangent frame e_a and the displacement derivatives a_a
    along it (green_lagrange_voigt_tangent)."""
    return ufl.as_vector([ufl.dot(e1, a1) + 0.5 * ufl.dot(a1, a1),
                          ufl.dot(e2, a2) + 0.5 * ufl.dot(a2, a2),
                          ufl.dot(e1, a2) + ufl.dot(e2, a1) + ufl.dot(a1, a2)])


def reference_force_kinematics(u, v, frame):
    """(eps, deps): the Voigt strain {E11, E22, 2E12} of `green_lagrange_voigt_tangent` and its
    variation in the test function v, from the reference gradients and the DG0 per-cell
    frame data [e1 (3), e2 (3), g1 (2), g2 (2)] (`reference_frame_data`). With
    a_a = dU/dxi g_a = grad(u) e_a and F_a = e_a + a_a: deps = {F1.dv1, F2.dv2, F1.dv2 + F2.dv1},
    dv_a = dV/dxi g_a, which is ufl.derivative(eps, u, v) written out."""
    e1 = ufl.as_vector([frame[i] for i in range(3)])
    e2 = ufl.as_vector([frame[i] for i in range(3, 6)])
    g1 = ufl.as_vector([frame[6], frame[7]])
    g2 = ufl.as_vector([frame[8], frame[9]])
    Gu, Gv = compat.reference_grad(u), compat.reference_grad(v)
    a1, a2 = Gu * g1, Gu * g2
    eps = _voigt_along(e1, e2, a1, a2)
    F1, F2 = e1 + a1, e2 + a2
    d1, d2 = Gv * g1, Gv * g2
    deps = ufl.as_vector([ufl.dot(F1, d1), ufl.dot(F2, d2), ufl.dot(F1, d2) + ufl.dot(F2, d1)])
    return eps, deps


def reference_frame_data(X_cells, direction):
    """(nc, 10) rows [e1, e2, g1, g2] for (nc, 3, 3) cell coordinates in dolfinx's node order:
    the material frame of `element_frames` and g_a = (J^T J)^-1 J^T e_a, J = [x1-x0, x2-x0]
    (the P1 reference map), so J g_a = e_a (e_a is tangent)."""
    e1, e2, _, _ = element_frames(X_cells, direction)
    J = np.stack([X_cells[:, 1] - X_cells[:, 0], X_cells[:, 2] - X_cells[:, 0]], axis=2)
    JtJ = np.einsum("cia,cib->cab", J, J)
    g = [np.linalg.solve(JtJ, np.einsum("cia,ci->ca", J, e)[..., None])[..., 0] for e in (e1, e2)]
    return np.concatenate([e1, e2, g[0], g[1]], axis=1)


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
    """Plane-stress membrane (net) on triangles with a material law from `material_laws`.

    Parameters (SI): cells (nc, 3) global node ids; thickness t [m]; density rho [kg/m3];
    direction (3,): the material x axis (e1), projected on each element; prestress
    (S11, S22, S12) [Pa] in the material frame (2nd Piola-Kirchhoff, added to the law's stress).

    Law: by default the Muensch-Reinhardt orthotropic law from Ex, Ey, G [Pa], nu_xy [-] (and
    optionally nu_yx, then eq. 12 is checked) and poisson_convention "paper" or "reference"
    (see `munsch_reinhardt`), exactly as before. Or `law="name"` (a registered membrane law, or
    a `MaterialLaw`) with `law_params={...}` (then Ex ... poisson_convention must not be given).
    Every law goes through its strain energy psi(E) (or stress S(E)) written in UFL: the
    stress is dpsi/dE (`ufl.diff`), the force the virtual work t S : dE (`ufl.derivative`).

    wrinkling: False, or True for the tension-field modification of `wrinkling` (the minor
    principal stress is never negative: a wire net carries no compression).
    """
    cell_name = "triangle"
    nodes_per_cell = 3
    count_unit = "triangles"

    def __init__(self, cells, thickness, density, Ex=None, Ey=None, G=None, nu_xy=None, nu_yx=None,
                 poisson_convention=None, direction=(1.0, 0.0, 0.0), prestress=(0.0, 0.0, 0.0),
                 name="membrane", law=None, law_params=None, wrinkling=False):
        super().__init__(cells, name)
        for key, val in (("thickness", thickness), ("density", density)):
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"{name}: {key} = {val} must be > 0")
        self.thickness = float(thickness)
        self.density = float(density)
        mr = dict(Ex=Ex, Ey=Ey, G=G, nu_xy=nu_xy, nu_yx=nu_yx, poisson_convention=poisson_convention)
        if law is None:
            law = "munsch_reinhardt"
            if law_params is not None:
                raise ValueError(f"{name}: law_params given without a law name")
            missing = [k for k in ("Ex", "Ey", "G", "nu_xy") if mr[k] is None]
            if missing:
                raise ValueError(f"{name}: the default (Muensch-Reinhardt) law needs {missing} "
                                 "(or give law=... and law_params=...)")
            law_params = {k: v for k, v in mr.items() if v is not None}
        else:
            given = [k for k, v in mr.items() if v is not None]
            if given:
                raise ValueError(f"{name}: {given} belong in law_params when a law is given")
        self.law = material_laws.get(law, "membrane")
        self.law_params = self.law.resolve(law_params)
        if wrinkling not in (False, True):
            raise ValueError(f"{name}: wrinkling must be True or False, got {wrinkling!r}")
        self.wrinkling = bool(wrinkling)
        # small-strain Voigt stiffness [Pa]: the stable step's material part
        self.C = np.asarray(self.law.tangent0(self.law_params), dtype=float)
        self.direction = np.asarray(direction, dtype=float)
        if self.direction.shape != (3,) or np.linalg.norm(self.direction) == 0:
            raise ValueError(f"{name}: direction must be a non-zero 3-vector, got {direction}")
        self.prestress = np.asarray(prestress, dtype=float)
        if self.prestress.shape != (3,) or not np.all(np.isfinite(self.prestress)):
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
        self._Spre = fem.Constant(mesh, self.prestress)
        self._t = fem.Constant(mesh, self.thickness)
        self.law_constants = {k: fem.Constant(mesh, np.asarray(val, dtype=float))
                              for k, val in self.law.constants(self.law_params).items()}
        e1, e2, P = local_frame(mesh, self._dir)
        if self.wrinkling:
            eps = green_lagrange_voigt(u, e1, e2, P)
        else:
            eps = green_lagrange_voigt_tangent(u, e1, e2)
        epsv = ufl.variable(eps)
        S_law, psi_law = self.law.stress_ufl(epsv, self.law_constants)
        S = self._Spre + S_law
        psi = None if psi_law is None else ufl.dot(self._Spre, epsv) + psi_law
        if self.wrinkling:
            tiny = 1e-14 * float(np.abs(self.C).max())
            S, psi = wrinkling.tension_field(S, ufl.diff(S_law, epsv), psi, epsv, tiny)
        dx = ufl.dx(metadata={"quadrature_degree": 1})
        deps = ufl.derivative(eps, u, v)
        force = self._t * ufl.dot(S, deps) * dx
        if not self.wrinkling:
            # the per-step force: the same values from the reference gradient (module doc)
            frame = compat.cellwise_field(mesh, reference_frame_data(compat.cell_coordinates(mesh, 3),
                                                                     self.direction))
            eps_r, deps_r = reference_force_kinematics(u, v, frame)
            epsv_r = ufl.variable(eps_r)
            S_r = self._Spre + self.law.stress_ufl(epsv_r, self.law_constants)[0]
            self._step_force_ufl = self._t * ufl.dot(S_r, deps_r) * dx
            self._static_fields = (frame,)
        self.has_energy = psi is not None
        if psi is not None:
            energy = self._t * psi * dx
        else:   # no energy: a zero form (strain_energy reports NaN)
            energy = fem.Constant(mesh, 0.0) * ufl.dx(domain=mesh)
        mass = self.density * self._t * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self._stress_expr = S
        self._force_ufl = force
        return force, energy, mass

    def strain_energy(self):
        """Stored strain energy [J] (NaN for a law given by a stress function only)."""
        e = super().strain_energy()
        return e if self.has_energy else float("nan")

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
