"""Truss / rope elements on an interval mesh in 3D (posts, bracing ropes).

Green-Lagrange axial strain eps = (|F t|^2 - 1)/2 with t the unit reference tangent and
F t = t + grad(u) t; 2nd PK stress S = S_pre + E eps (the default law; any law of
`material_laws` gives S = S_pre + dpsi/deps). With `no_compression` a rope that would be
in compression (S <= 0) carries no force and adds no stiffness (its stress is zero: the
element drops out, as in the paper's section 4.1.3). The axial force in the current
configuration is N = S A l / L.

Rest state other than the drawn one (docs/loads-and-brakes.md):
- `unstretched_length` L_u [m] of the whole group: every element's rest length is its drawn
  length times s = L_u / sum(L), exactly: the strain is measured from the rest length,
  eps = (|F t|^2 / s^2 - 1)/2, energy, force and mass are integrals over the rest length
  (the factor s on the drawn element's measure), and N = S A l / (s L). A rope drawn straight
  between its anchors with L_u above the span hangs slack and sags under its weight.
- `initial_strain` eps0 [-]: a strain offset in the law, S = S_pre + S_law(eps + eps0). At the
  drawn geometry the axial force is A S_law(eps0), = E A eps0 for the linear law (for which
  it is the prestress E eps0). Psi(eps + eps0) keeps force and energy consistent.
"""
import numpy as np
import ufl
from dolfinx import fem

from .fem_component import FemComponent
from . import material_laws


def axial_strain(u, mesh, rest_scale=None):
    """Green-Lagrange axial strain; with rest_scale s (rest length / drawn length) measured
    from the rest length: (|F t|^2 / s^2 - 1)/2."""
    Ft = stretched_tangent(u, mesh)
    if rest_scale is None:
        return 0.5 * (ufl.dot(Ft, Ft) - 1.0)
    return 0.5 * (ufl.dot(Ft, Ft) / rest_scale ** 2 - 1.0)


def stretched_tangent(u, mesh):
    """F t: the unit reference tangent t carried by the motion (|F t| = l / L)."""
    J = ufl.Jacobian(mesh)
    t = ufl.as_vector([J[i, 0] for i in range(3)])
    t = t / ufl.sqrt(ufl.dot(t, t))
    return t + ufl.grad(u) * t


def line_load_forces(X_cells, q):
    """Nodal forces (nc, 2, 3) [N] of a dead line load q (3,) [N/m] per drawn length on
    two-node elements X_cells (nc, 2, 3): half of q L to each end node (exact for P1)."""
    L = np.linalg.norm(X_cells[:, 1] - X_cells[:, 0], axis=1)
    f = 0.5 * L[:, None] * np.asarray(q, dtype=float)[None, :]
    return np.stack([f, f], axis=1)


class Truss(FemComponent):
    """Parameters (SI): cells (ne, 2) global node ids; E [Pa]; A [m2]; density rho [kg/m3];
    prestress S_pre [Pa]; no_compression: a slack element carries nothing; unstretched_length
    L_u [m] of the whole group (default: as drawn) or initial_strain eps0 [-] (module doc).

    Law: by default the linear (St. Venant-Kirchhoff) bar of modulus E. Or `law="name"` (a
    registered truss law of `material_laws`, or a `MaterialLaw`) with `law_params={...}`, then
    E must not be given: S = S_pre + dpsi/deps (`ufl.diff`), force A S deps (`ufl.derivative`).
    """
    cell_name = "interval"
    nodes_per_cell = 2
    count_unit = "elements"
    reports_axial_force = True
    accepts_plastic_law = False         # Brake: an elastic-plastic law with its return mapping
    sub_steps = True                    # a rope of short elements: steps of its own (sub_stepping)
    # the step over its own up to which its sub-steps are stable (x time.safety, like every
    # limit): ropes along a net's edge (every rope node a net node, tests/test_extreme.py) were
    # stable at 2.25x (energy balance 1e-3), unstable at 3.0x whatever the sub-step count
    # (the impulse split's resonance, sub_stepping)
    substep_max_ratio = 2.5

    def __init__(self, cells, E=None, A=None, density=None, prestress=0.0, no_compression=False,
                 name="truss", law=None, law_params=None, unstretched_length=None, initial_strain=0.0):
        super().__init__(cells, name)
        if unstretched_length is not None and (not np.isfinite(unstretched_length) or unstretched_length <= 0):
            raise ValueError(f"{name}: unstretched_length = {unstretched_length} must be > 0 [m]")
        if not np.isfinite(initial_strain) or initial_strain <= -0.5:
            raise ValueError(f"{name}: initial_strain = {initial_strain} must be finite and > -0.5")
        if unstretched_length is not None and initial_strain != 0.0:
            raise ValueError(f"{name}: give unstretched_length or initial_strain, not both")
        self.unstretched_length = None if unstretched_length is None else float(unstretched_length)
        self.initial_strain = float(initial_strain)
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
        if self.law.plastic and not self.accepts_plastic_law:
            raise ValueError(f"{name}: truss law {self.law.name!r} is elastic-plastic: build it as "
                             "structure_fenicsx.brake.Brake")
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
        # rest-length scale s = L_u / sum(L) (1: as drawn) and the rest lengths [m]
        self.rest_scale = 1.0 if self.unstretched_length is None else self.unstretched_length / float(L.sum())
        self.L_rest = L * self.rest_scale

    def _rest_forms(self):
        """(s, dx): the UFL rest scale (None when as drawn, so the forms of a drawn truss stay
        exactly as they were) and the one-point measure."""
        mesh = self.V.mesh
        s = None if self.unstretched_length is None else fem.Constant(mesh, self.rest_scale)
        return s, ufl.dx(metadata={"quadrature_degree": 1})

    def _forms(self, u, v):
        mesh = self.V.mesh
        self._Spre = fem.Constant(mesh, self.prestress)
        self.law_constants = {k: fem.Constant(mesh, np.asarray(val, dtype=float))
                              for k, val in self.law.constants(self.law_params).items()}
        rs, dx = self._rest_forms()
        eps = axial_strain(u, mesh, rs)
        epsv = ufl.variable(eps)
        law_strain = epsv
        if self.initial_strain != 0.0:
            # S_law(eps + eps0), psi_law(eps + eps0): d/deps of the shifted energy is the stress
            self._eps0 = fem.Constant(mesh, self.initial_strain)
            law_strain = epsv + self._eps0
        if law_strain is epsv:
            S_law, psi_law = self.law.stress_ufl(epsv, self.law_constants)
        else:
            S_law, psi_law = _shifted_law(self.law, epsv, law_strain, self.law_constants)
        S = self._Spre + S_law
        psi = None if psi_law is None else self._Spre * epsv + psi_law
        if self.no_compression:
            S_taut = S
            S = ufl.conditional(ufl.gt(S_taut, 0.0), S_taut, 0.0)
            if psi is not None:
                # energy = integral of S d(eps) from 0: constant once slack (S_pre + S_law <= 0)
                self._psi_slack = fem.Constant(mesh, self._slack_energy())
                psi = ufl.conditional(ufl.gt(S_taut, 0.0), psi, self._psi_slack)
        # rest-length measure: A s dx (A dx as drawn)
        A = self.A if rs is None else self.A * rs
        force = A * S * ufl.derivative(eps, u, v) * dx
        self.has_energy = psi is not None
        if psi is not None:
            energy = A * psi * dx
        else:   # no energy: a zero form (strain_energy reports NaN)
            energy = fem.Constant(mesh, 0.0) * ufl.dx(domain=mesh)
        mass = self.density * A * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self._stress_expr = S
        self._force_ufl = force
        return force, energy, mass

    def _slack_energy(self):
        """psi at the slack strain e_s (S_pre + S_law(e_s + eps_i) = 0) [Pa], eps_i the
        initial strain."""
        Sp = self.prestress
        ei = self.initial_strain
        if self._linear:
            eps0 = -Sp / self.E - ei
            return Sp * eps0 + 0.5 * self.E * (eps0 + ei) ** 2
        law, p = self.law, self.law_params
        stress = lambda e: Sp + law.evaluate(p, e + ei)         # noqa: E731
        lo, hi = -0.5, 0.0                                      # Green-Lagrange strain >= -1/2
        if stress(hi) <= 0.0:                                   # slack already at rest: psi(0) = 0
            return 0.0
        if stress(lo) > 0.0:
            return -np.inf
        for _ in range(80):                                     # bisection to round-off
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stress(mid) <= 0.0 else (lo, mid)
        from .compat import evaluate_literal
        c = law.literal_constants(p)
        psi = law.psi(ufl.as_ufl(hi + ei), c)
        return Sp * hi + float(evaluate_literal(psi))

    def strain_energy(self):
        """Stored strain energy [J] (NaN for a law given by a stress function only)."""
        e = super().strain_energy()
        return e if self.has_energy else float("nan")

    def stable_dt(self):
        """Element step L/c, c = sqrt((E + max(S_pre, 0))/rho): exact for the lumped 2-node bar.

        With a rest state other than the drawn one: the rest length s L over the wave speed of
        the tangent at the drawn state, E_t = E max(1, (3 lam^2 - 1)/2) (the linear bar's
        dN/dlam / A at the rest stretch lam = 1/s, resp. 1 + eps0) plus the stress there."""
        if self.unstretched_length is None and self.initial_strain == 0.0:
            c = np.sqrt((self.E + max(self.prestress, 0.0)) / self.density)
            return float(np.min(self.L0) / c)
        lam = 1.0 / self.rest_scale if self.initial_strain == 0.0 else np.sqrt(1.0 + 2.0 * max(self.initial_strain, 0.0))
        Et = self.E * max(1.0, 0.5 * (3.0 * lam * lam - 1.0))
        S0 = self.prestress + self.E * (0.5 * (lam * lam - 1.0) + max(self.initial_strain, 0.0))
        c = np.sqrt((Et + max(S0, 0.0)) / self.density)
        return float(np.min(self.L_rest) / c)

    def axial_force(self):
        """Axial force N = S A l / L [N] of every element (input order), all ranks (collective)."""
        x = self.current_cell_coordinates()
        l = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        if self._linear:
            Lr = self.L_rest
            eps = 0.5 * (l ** 2 - Lr ** 2) / Lr ** 2
            S = self.prestress + self.E * (eps + self.initial_strain)
            if self.no_compression:
                S = np.maximum(S, 0.0)
        else:
            S = self._stress_per_cell()
        return S * self.A * l / self.L_rest

    def max_axial_force(self):
        """The largest axial force [N] (the forces.csv column; collective)."""
        return float(np.max(self.axial_force()))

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


def _shifted_law(law, epsv, shifted, c):
    """(S, psi) of `law` at the strain `shifted` (= epsv + eps0), differentiated in epsv."""
    if law.psi is not None:
        psi = law.psi(shifted, c)
        return ufl.diff(psi, epsv), psi
    return law.stress(shifted, c), None
