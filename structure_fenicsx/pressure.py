"""Pressure on membrane triangles: dead (fixed direction or reference normal) and follower.

Dead loads do not depend on the motion: `dead_pressure_forces` gives their nodal forces once,
p A_e / 3 along the load direction to each node of a triangle of reference area A_e (exact
for P1), which the structure books as constant point loads (their work is `external_work`).

Follower pressure acts along the CURRENT normal with magnitude p per CURRENT area:

    f . v = - int p n . v da = - int p (g1 x g2) . v / |G1 x G2| dA

with G_a the reference covariant basis (the columns of ufl.Jacobian), g_a = G_a + grad(u) G_a
the current one (grad(u) is the tangential gradient: grad(u) G_a = du/dxi_a), dA the reference
area measure. The integrand is the constant vector p (g1 x g2) times the P1 test function, so
one quadrature point is exact. `FollowerPressure` is a component whose force is assembled each
step like the membrane's (a UFL form on its own mesh of the loaded triangles) and enters f_int
with the sign of a load (f_int -= f_p). Its tangent (the load stiffness, non-symmetric) is
`ufl.derivative` of that form, which the static solver uses.

Normal orientation: the right-hand rule of each triangle's node order, or, with
`towards` (3,), the side of each reference normal that has a positive component along it.

Load work (follower): accumulated by the trapezoid rule in the displacement increments between
force evaluations, f_p(u_k-1) and f_p(u_k) over u_k - u_k-1, as the structure books its
loads, so after step n it is the work up to t_n (`load_work`, added to external_work).

Stable step: the load stiffness of a triangle is bounded by p l_max / 2 (the derivative of
p (g1 x g2) / 6 per node is p/6 times the cross-product matrix of an edge), so its own
frequency bound is omega_p^2 = p l_max / (2 m_node). `stable_dt` reports 2 / omega_p; with
realistic pressures this is orders of magnitude above the membrane's step (docs:
omega_p^2 / omega_m^2 ~ p l / (E t) x O(1)), so taking the minimum of the components' steps
is enough.
"""
import numpy as np
import ufl
from dolfinx import fem

from . import compat
from .fem_component import FemComponent
from .nodal_state import NodeScatter


def reference_normals(X_cells, towards=None):
    """(unit normals (nc, 3), areas (nc,)) of triangles (nc, 3, 3): right-hand rule of the node
    order, or flipped to the side of `towards` (ValueError if a triangle is edge-on to it)."""
    cr = np.cross(X_cells[:, 1] - X_cells[:, 0], X_cells[:, 2] - X_cells[:, 0])
    a2 = np.linalg.norm(cr, axis=1)
    if np.any(a2 <= 0):
        raise ValueError(f"pressure: triangle {int(np.argmin(a2))} has zero area")
    n = cr / a2[:, None]
    if towards is not None:
        t = np.asarray(towards, dtype=float)
        d = n @ (t / np.linalg.norm(t))
        bad = np.nonzero(np.abs(d) < 1e-9)[0]
        if len(bad):
            raise ValueError(f"pressure: triangle {int(bad[0])} is edge-on to the side vector {t.tolist()}")
        n = n * np.sign(d)[:, None]
    return n, 0.5 * a2


def dead_pressure_forces(X_cells, pressure, direction=None, towards=None):
    """Nodal forces (nc, 3, 3) [N] of a dead pressure p [Pa] per reference area: along the unit
    `direction` if given, else along the (oriented) reference normal."""
    n, area = reference_normals(X_cells, towards)
    if direction is not None:
        d = np.asarray(direction, dtype=float)
        n = np.broadcast_to(d / np.linalg.norm(d), n.shape)
    f = (pressure * area / 3.0)[:, None] * n if np.ndim(pressure) else pressure * area[:, None] / 3.0 * n
    return np.repeat(f[:, None, :], 3, axis=1)


class FollowerPressure(FemComponent):
    """Follower pressure p [Pa] on triangles (nc, 3) of global node ids (a load, no mass).

    towards: optional (3,) side vector for the normals (module doc)."""
    cell_name = "triangle"
    nodes_per_cell = 3
    count_unit = "triangles"
    is_load = True

    def __init__(self, cells, pressure, towards=None, name="pressure"):
        super().__init__(cells, name)
        if not np.isfinite(pressure):
            raise ValueError(f"{name}: pressure = {pressure} must be finite [Pa]")
        self.pressure = float(pressure)
        self.towards = None if towards is None else np.asarray(towards, dtype=float)
        if self.towards is not None and (self.towards.shape != (3,) or not np.linalg.norm(self.towards) > 0):
            raise ValueError(f"{name}: towards must be a non-zero 3-vector")
        self._work = 0.0
        self._dt = None
        self._restart_dt = None

    def _check(self, X_cells):
        try:
            self._n_input, _ = reference_normals(X_cells, self.towards)
        except ValueError as e:
            raise ValueError(f"{self.name}: {e}") from None

    def _forms(self, u, v):
        mesh = self.V.mesh
        # orientation per local cell: +-1 so that the dolfinx cell's G1 x G2 points along the
        # wanted normal of the same input triangle
        Xl = compat.cell_coordinates(mesh, 3)
        nl = np.cross(Xl[:, 1] - Xl[:, 0], Xl[:, 2] - Xl[:, 0])
        idx = compat.original_cell_index(mesh)[:len(Xl)]
        sign = np.sign(np.einsum("ci,ci->c", nl, self._n_input[idx]))
        self._sign = compat.cellwise_field(mesh, sign[:, None])
        self._p = fem.Constant(mesh, self.pressure)
        J = ufl.Jacobian(mesh)
        G1 = ufl.as_vector([J[i, 0] for i in range(3)])
        G2 = ufl.as_vector([J[i, 1] for i in range(3)])
        g1 = G1 + ufl.grad(u) * G1
        g2 = G2 + ufl.grad(u) * G2
        dA = ufl.sqrt(ufl.dot(ufl.cross(G1, G2), ufl.cross(G1, G2)))
        dx = ufl.dx(metadata={"quadrature_degree": 1})
        # f_int contribution = - load
        force = -self._p * self._sign[0] * ufl.dot(ufl.cross(g1, g2), v) / dA * dx
        energy = fem.Constant(mesh, 0.0) * ufl.dx(domain=mesh)
        mass = fem.Constant(mesh, 0.0) * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * dx
        self._force_ufl = force
        self._static_fields = (self._sign,)
        self._step_force_ufl = force
        self._prev = None
        return force, energy, mass

    def add_internal_force(self):
        """f_int -= the pressure load at the current displacement; books the load work of the
        displacement increment since the previous evaluation (trapezoid rule)."""
        if self._prev is None and self._restart_dt is not None:
            self._rebuild_previous()
        self.pull_displacement()
        self._b[:] = 0.0
        self._force.assemble(self._b)
        u = self.u.x.array
        if self._prev is None:
            self._prev = (u.copy(), self._b.copy())
        else:
            u0, b0 = self._prev
            # load = -b: work = -(b0 + b)/2 . (u - u0), over this rank's cells' contributions
            self._work -= 0.5 * float(np.dot(b0 + self._b, u - u0))
            u0[:] = u
            b0[:] = self._b
        self.scatter.add(self._b_vec, self.state.vec("f_int"))

    def load_work(self):
        """Work of the follower load so far [J] (collective)."""
        return self.state.sum(self._work)

    def reset_dissipation(self):
        self._work = 0.0

    def after_step(self, dt):
        self._dt = dt

    def _rebuild_previous(self):
        """After a restart: the previous evaluation point u_n-1 = u_n - dt v_n-1/2 (to
        round-off) and the force there, so the work sum continues."""
        v = np.zeros_like(self._b)
        vv = NodeScatter.wrap(v)
        self.scatter.gather(self.state.vec("v"), vv)
        vv.destroy()
        self.pull_displacement()
        u0 = self.u.x.array - self._restart_dt * v
        self.u.x.array[:] = u0
        b0 = np.zeros_like(self._b)
        self._force.assemble(b0)
        self._prev = (u0.copy(), b0)
        self._restart_dt = None

    def get_state(self):
        """{work: the load work so far [J], dt: the last step [s]} as 0-d arrays (collective)."""
        return {"work": np.asarray(self.load_work()),
                "dt": np.asarray(np.nan if self._dt is None else self._dt)}

    def set_state(self, state):
        if not state:
            return
        self._work = float(state["work"]) if self.state.comm.rank == 0 else 0.0
        dt = float(state.get("dt", np.nan))
        self._prev = None
        self._restart_dt = dt if np.isfinite(dt) else None

    def strain_energy(self):
        return 0.0

    def stable_dt(self):
        """2 / omega_p of the load stiffness alone (module doc), with the global nodal masses."""
        if self.pressure == 0.0:
            return np.inf
        m = np.zeros_like(self._b)
        mv = NodeScatter.wrap(m)
        self.scatter.gather(self.state.vec("m"), mv)
        mv.destroy()
        nc = compat.num_local_cells(self.V.mesh)
        dofs = compat.dofmap_array(self.V, nc, 3)
        m_node = m.reshape(-1, 3)[:, 0][dofs].min(axis=1)
        X = compat.cell_coordinates(self.V.mesh, 3)
        l_max = np.max([np.linalg.norm(X[:, i] - X[:, j], axis=1) for i, j in ((0, 1), (1, 2), (2, 0))], axis=0)
        with np.errstate(divide="ignore"):
            lam = abs(self.pressure) * l_max / (2.0 * np.where(m_node > 0, m_node, np.inf))
        lmax = float(lam.max(initial=0.0))
        return 2.0 / np.sqrt(lmax) if lmax > 0 else np.inf
