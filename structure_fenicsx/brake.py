"""Brake element: an elastic-plastic rope segment with a force plateau (an energy absorber).

One-dimensional plasticity in the axial force of each element (Simo & Hughes 1998, Computational
Inelasticity, sec. 1.2-1.4), with the engineering strain of the rest length L_r (L_r = s L, s and
the initial strain e0 as in `truss`):

    e = l / L_r - 1 + e0,     N = E A (e - e_p),     yield  f = |N - X| - (N_p + H alpha) <= 0

N_p the plateau force [N], H [N] the hardening (force per unit plastic strain); isotropic
hardening grows the plateau with the accumulated plastic strain alpha, kinematic hardening
moves its centre X = H e_p (the back force). Return mapping (backward Euler, exact for this
linear law): with the trial force N* = E A (e - e_p,old) and f* > 0,

    d_gamma = f* / (E A + H),   e_p += d_gamma sign(N* - X),   alpha += d_gamma | X += H ...

so N lands on the (hardened) plateau; unloading is elastic with slope E A / L_r. With
`no_compression` a slack brake (N* <= 0) carries nothing and does not flow.

Energy: the strain energy is the elastic part, E A L_r (e - e_p)^2 / 2 (zero when slack), and
the plastic work sum N d_e_p L_r is booked as dissipated (`dissipated`): together they are the
work done on the element, so the balance closes. (With kinematic hardening part of the
plastic work, H e_p^2 / 2 per unit length, is stored in the back force and comes back on
reversed flow; it is booked with the plastic work.)

The plastic strain, the hardening variable and the back force are element state: `after_step`
updates them at the new positions (the forces of the next step use them, as the sliding
cable's friction state), `get_state` / `set_state` give them as named numpy arrays in input
element order (checkpoints, restarts on any number of ranks).
"""
import numpy as np
import ufl
from dolfinx import fem

from . import compat
from .truss import Truss, stretched_tangent


def return_map(e, ep, alpha, back, EA, Np, H, kinematic, no_compression):
    """Return mapping of every element (arrays updated in place) at engineering strains e;
    returns (N (n,) [N], d_ep (n,) signed plastic strain increments [-])."""
    N_tr = EA * (e - ep)
    xi = N_tr - back
    radius = Np if kinematic else Np + H * alpha
    f = np.abs(xi) - radius
    flow = f > 0.0
    if no_compression:
        flow &= N_tr > 0.0
    dg = np.where(flow, f / (EA + H), 0.0)
    d_ep = dg * np.sign(xi)
    ep += d_ep
    if kinematic:
        back += H * d_ep
    else:
        alpha += dg
    N = EA * (e - ep)
    if no_compression:
        N = np.maximum(N, 0.0)
    return N, d_ep


class Brake(Truss):
    """A truss group with the "brake" law (`material_laws`): law_params E [Pa], plateau_force [N],
    hardening [N], hardening_type. The other parameters as `Truss` (prestress must be 0: give
    initial_strain)."""
    accepts_plastic_law = True
    substep_commits = True  # sub-stepped: the return mapping after every sub-step
    dissipation_kind = "plastic_work"        # what `dissipated` books (energy.csv column)

    def __init__(self, cells, A=None, density=None, no_compression=False, name="brake", law="brake",
                 law_params=None, unstretched_length=None, initial_strain=0.0, prestress=0.0, E=None):
        if prestress != 0.0:
            raise ValueError(f"{name}: a brake takes no prestress (give initial_strain)")
        if E is not None:
            raise ValueError(f"{name}: E belongs in law_params of the brake law")
        super().__init__(cells, A=A, density=density, no_compression=no_compression, name=name,
                         law=law, law_params=law_params, unstretched_length=unstretched_length,
                         initial_strain=initial_strain)
        if not self.law.plastic:
            raise ValueError(f"{name}: Brake needs an elastic-plastic law, got {self.law.name!r}")
        p = self.law_params
        self.EA = self.E * self.A
        self.plateau_force = float(p["plateau_force"])
        self.hardening = float(p["hardening"])
        self.kinematic = p["hardening_type"] == "kinematic"
        self.plastic_work = 0.0

    def _forms(self, u, v):
        mesh = self.V.mesh
        rs, dx = self._rest_forms()
        Ft = stretched_tangent(u, mesh)
        lam = ufl.sqrt(ufl.dot(Ft, Ft)) if rs is None else ufl.sqrt(ufl.dot(Ft, Ft)) / rs
        self._lam_expr = lam
        V0 = compat.cellwise_scalar_space(mesh)
        self.ep = fem.Function(V0, name=f"{self.name}_plastic_strain")
        nc = compat.num_local_cells(mesh)
        self._nc_owned = mesh.topology.index_map(1).size_local
        self._cell_dof = np.asarray([compat.cell_dof(V0, c) for c in range(nc)], dtype=np.int64)
        self._alpha = np.zeros(nc)
        self._back = np.zeros(nc)
        self._ep = np.zeros(nc)
        self._input = compat.original_cell_index(mesh)[:nc]
        self._e0 = fem.Constant(mesh, self.initial_strain)
        E = fem.Constant(mesh, self.E)
        e_el = lam - 1.0 + self._e0 - self.ep
        N_A = E * e_el                                   # N / A
        psi = 0.5 * E * e_el ** 2
        if self.no_compression:
            N_A = ufl.conditional(ufl.gt(e_el, 0.0), N_A, 0.0)
            psi = ufl.conditional(ufl.gt(e_el, 0.0), psi, 0.0)
        A = self.A if rs is None else self.A * rs
        # virtual work N de L_r: de = d lam, and d lam = deps / lam with eps = (lam^2 - 1)/2
        eps = 0.5 * (lam ** 2 - 1.0)
        force = A * (N_A / lam) * ufl.derivative(eps, u, v) * dx
        energy = A * psi * dx
        mass = self.density * A * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self.has_energy = True
        self._stress_expr = N_A / lam                    # 2nd PK stress [Pa]: N = S A lam
        self._force_ufl = force
        return force, energy, mass

    def _stretch_per_local_cell(self):
        """Stretch of every local element at the field `u` as it is (not pulled)."""
        if not hasattr(self, "_lam_eval"):   # built once: it runs after every (sub-)step
            self._lam_eval = fem.Expression(self._lam_expr, np.array([[0.5]]))
            self._local_cells = np.arange(len(self._ep), dtype=np.int32)
        return self._lam_eval.eval(self._local_cells).reshape(len(self._ep))

    def after_step(self, dt):
        """Return mapping at the new positions; books the plastic work of the owned elements."""
        self.pull_displacement()
        self._return_map()

    def substep_commit(self, x, first):
        """The return mapping at the sub-step's positions x (`substep_nodes()` order); the
        plastic work of every sub-step is booked (the step's is their sum)."""
        self._set_u_at(x)
        self._return_map()

    def _return_map(self):
        lam = self._stretch_per_local_cell()
        e = lam - 1.0 + self.initial_strain
        N, d_ep = return_map(e, self._ep, self._alpha, self._back, self.EA, self.plateau_force,
                             self.hardening, self.kinematic, self.no_compression)
        Lr = self.L_rest[self._input]
        own = slice(0, self._nc_owned)
        self.plastic_work += float(np.sum(N[own] * d_ep[own] * Lr[own]))
        self._sync_field()

    def _sync_field(self):
        self.ep.x.array[self._cell_dof] = self._ep

    def dissipated(self):
        """Plastic work so far [J] (collective)."""
        return self.state.sum(self.plastic_work)

    def reset_dissipation(self):
        self.plastic_work = 0.0

    def plastic_elongation(self):
        """Plastic elongation e_p L_r of every element [m] (input order, all ranks; collective)."""
        return self._gather(self._ep) * self.L_rest

    def _gather(self, local):
        comm = self.state.comm
        own = slice(0, self._nc_owned)
        out = np.zeros(len(self.cells))
        for i, v in zip(comm.allgather(self._input[own]), comm.allgather(local[own])):
            out[i] = v
        return out

    def get_state(self):
        """{plastic_strain, hardening_variable, back_force (n,) in input element order,
        plastic_work (the total, a 0-d array)} (collective)."""
        work = self.dissipated()                         # collective: every rank calls it
        return {"plastic_strain": self._gather(self._ep), "hardening_variable": self._gather(self._alpha),
                "back_force": self._gather(self._back), "plastic_work": np.asarray(work)}

    def set_state(self, state):
        if not state:
            return
        n = len(self.cells)
        for key, arr in (("plastic_strain", self._ep), ("hardening_variable", self._alpha),
                         ("back_force", self._back)):
            g = np.asarray(state[key], dtype=float)
            if g.shape != (n,):
                raise ValueError(f"{self.name}: state {key!r} has shape {g.shape}, the brake has {n} elements")
            arr[:] = g[self._input]
        self.plastic_work = float(state["plastic_work"]) if self.state.comm.rank == 0 else 0.0
        self._sync_field()

    def axial_force(self):
        """Axial force N [N] of every element (input order, all ranks; collective)."""
        x = self.current_cell_coordinates()
        l = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        e = l / self.L_rest - 1.0 + self.initial_strain
        N = self.EA * (e - self._gather(self._ep))
        return np.maximum(N, 0.0) if self.no_compression else N

    def stable_dt(self):
        """Element step L_r / c, c = sqrt(E / rho): the axial stiffness E A / L_r of this law
        does not grow with the stretch, the geometric one N / l is below it, and plastic
        flow only softens."""
        c = np.sqrt(self.E / self.density)
        return float(np.min(self.L_rest) / c)
