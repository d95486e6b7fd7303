"""Common machinery of the UFL components (membrane, truss).

A component is given cells in GLOBAL node ids. It keeps only the nodes its cells use
(renumbered, as dolfinx 0.5.2 needs), builds a dolfinx mesh of them embedded in 3D, compiles
its forms once, and maps its local dofs (owned and ghost) to global nodes with one
`NodeScatter`. Per step: gather displacement -> assemble the force form into a preallocated
array -> add into the global internal force. The mesh stays the reference configuration
(total Lagrangian); the displacement field `u` carries the motion.
"""
import numpy as np
from dolfinx import fem
from mpi4py import MPI

from . import compat
from .component import Component
from .nodal_state import NodeScatter


class FemComponent(Component):
    """Base class; subclasses set `cell_name`, `nodes_per_cell`, `count_unit` and define the forms.

    Subclass hooks: `_check(X_cells)` validates geometry/parameters (X_cells: (nc, k, 3) reference
    coordinates in input order), `_forms(u, v)` returns (force, energy, mass) UFL forms (and
    may set `_step_force_ufl`, a cheaper form of the same force for the time steps, with its
    run-constant fields in `_static_fields`), and `stable_dt()` returns the component's
    stable step [s]. The force form is also kept as `_force_ufl`: the static tangent is its
    derivative (`tangent_form`). A FemComponent has a mesh (written to XDMF) and a tangent.
    """
    cell_name = None
    nodes_per_cell = None
    count_unit = "cells"
    has_mesh = True

    def __init__(self, cells, name):
        cells = np.asarray(cells)
        if cells.ndim != 2 or cells.shape[1] != self.nodes_per_cell:
            raise ValueError(f"{name}: cells must be an (n, {self.nodes_per_cell}) array of node ids, got shape {cells.shape}")
        if cells.shape[0] == 0:
            raise ValueError(f"{name}: the mesh has no {self.cell_name} cells")
        if not np.issubdtype(cells.dtype, np.integer):
            raise ValueError(f"{name}: cell node ids must be integers")
        for c in range(self.nodes_per_cell):
            for d in range(c + 1, self.nodes_per_cell):
                bad = np.nonzero(cells[:, c] == cells[:, d])[0]
                if len(bad):
                    raise ValueError(f"{name}: {self.cell_name} {bad[0]} repeats node {cells[bad[0], c]}")
        self.name = name
        self.cells = cells.astype(np.int64)
        self.state = None
        self._tangent_form = None
        self._sub = None

    def node_ids(self):
        """Global ids of the nodes this component uses."""
        return np.unique(self.cells)

    # -- set-up -------------------------------------------------------------------------
    def attach(self, state):
        """Build mesh, forms and scatter against the global nodal state (collective)."""
        if self.cells.min() < 0 or self.cells.max() >= state.N:
            bad = int(np.nonzero((self.cells < 0) | (self.cells >= state.N))[0][0])
            raise ValueError(f"{self.name}: {self.cell_name} {bad} references a node that does not exist "
                             f"(there are {state.N} nodes)")
        self.state = state
        self.X_cells = state.X[self.cells]
        self._check(self.X_cells)
        nodes, local_cells = np.unique(self.cells, return_inverse=True)
        local_cells = local_cells.reshape(self.cells.shape)
        if state.comm.rank == 0:
            mesh = compat.create_mesh(state.comm, local_cells, state.X[nodes], self.cell_name)
        else:
            mesh = compat.create_mesh(state.comm, np.zeros((0, self.nodes_per_cell), np.int64),
                                      np.zeros((0, 3)), self.cell_name)
        mesh.name = self.name
        self.mesh = mesh
        V = compat.vector_space(mesh)
        self.V = V
        nc = compat.num_local_cells(mesh)
        k = self.nodes_per_cell
        dofs = compat.dofmap_array(V, nc, k)
        geo = compat.geometry_dofmap_array(mesh, nc, k)
        nloc = V.dofmap.index_map.size_local + V.dofmap.index_map.num_ghosts
        dof_to_geo = np.full(nloc, -1, dtype=np.int64)
        dof_to_geo[dofs.ravel()] = geo.ravel()
        assert (dof_to_geo >= 0).all(), "a dof belongs to no local cell"
        self.dof_gid = nodes[compat.geometry_input_index(mesh)[dof_to_geo]]
        self.n_owned_dofs = V.dofmap.index_map.size_local
        self.u = fem.Function(V, name=f"{self.name}_displacement")
        self._b = np.zeros(3 * nloc)
        self.scatter = NodeScatter(state, self.dof_gid)
        self._u_vec = NodeScatter.wrap(self.u.x.array)
        self._b_vec = NodeScatter.wrap(self._b)
        import ufl
        force, energy, mass = self._forms(self.u, ufl.TestFunction(V))
        # the per-step force: `_step_force_ufl` if the subclass gives a cheaper form of the
        # same values (fields in `_static_fields` fixed for the run), else `force`
        step_force = getattr(self, "_step_force_ufl", None)
        self._force_form = fem.form(force if step_force is None else step_force)
        self._energy_form = fem.form(energy)
        self._mass_form = fem.form(mass)
        self._force = compat.PackedVectorForm(self._force_form, self.u, getattr(self, "_static_fields", ()))

    def add_mass(self):
        """Add the lumped (row-sum) mass [kg] of this component into the global mass."""
        self._b[:] = 0.0
        fem.assemble_vector(self._b, self._mass_form)
        self.scatter.add(self._b_vec, self.state.vec("m"))

    # -- per step -------------------------------------------------------------------------
    def pull_displacement(self):
        """Copy the global displacement into this component's field (owned and ghost dofs)."""
        self.scatter.gather(self.state.vec("u"), self._u_vec)

    def add_internal_force(self):
        """f_int += this component's internal force [N] at the current displacement."""
        self.pull_displacement()
        self._b[:] = 0.0
        self._force.assemble(self._b)
        self.scatter.add(self._b_vec, self.state.vec("f_int"))

    # -- sub-steps (a subclass with sub_steps = True; structure_fenicsx.sub_stepping) -------
    def substep_nodes(self):
        """Global ids of the nodes this component's force acts on (the same on every rank)."""
        return self.node_ids()

    substep_commits = False             # elastic: no internal variables (sub_stepping)

    def substep_force(self, x, out):
        """f_int (n, 3) [N] at positions x (n, 3) [m] of `substep_nodes()`: the force form
        assembled on this rank's cells with u = x - X, the ranks' shares summed (collective;
        the same on every rank). Leaves `u` at x: every other use pulls the displacement."""
        sub = self._set_u_at(x)
        self._b[:] = 0.0
        self._force.assemble(self._b)
        if sub.inverse is not None:              # every node on this rank: a permutation
            np.take(sub.b, sub.inverse, axis=0, out=out)
            return
        out[:] = 0.0
        out[sub.rows] = sub.b                    # dofs are unique on a rank
        self.state.comm.Allreduce(MPI.IN_PLACE, out)

    def substep_commit(self, x, first):
        """No internal variables to commit (an elastic component)."""

    def _set_u_at(self, x):
        """u = x - X on this rank's dofs for positions x (n, 3) of `substep_nodes()`."""
        sub = self._sub
        if sub is None:
            sub = self._sub = _SubStepMap(self)
        np.take(x, sub.rows, axis=0, out=sub.x)
        np.subtract(sub.x, sub.X, out=sub.u)
        return sub

    def strain_energy(self):
        """Stored strain energy [J] at the displacement last pulled (collective)."""
        return self.state.sum(fem.assemble_scalar(self._energy_form))

    def current_cell_coordinates(self):
        """(nc, k, 3) current coordinates of ALL cells in input order, on every rank.

        Needs the global displacement; used outside the hot loop (stable step, outputs)."""
        from .structure import gather_global_displacement
        U = gather_global_displacement(self.state)
        return self.X_cells + U[self.cells]

    def count(self):
        return len(self.cells)

    # -- static solver ------------------------------------------------------------------------
    def tangent_form(self):
        """The compiled tangent form d(force)/du (compiled once, cached)."""
        if self._tangent_form is None:
            import ufl
            du = ufl.TrialFunction(self.V)
            self._tangent_form = fem.form(ufl.derivative(self._force_ufl, self.u, du))
        return self._tangent_form

    def tangent(self, state):
        """K_c = d(force)/du on this mesh, mapped to global dofs (static_solver.UflTangent)."""
        from .tangent import UflTangent
        return UflTangent(self, state)

    def destroy(self):
        for obj in (self._u_vec, self._b_vec):
            obj.destroy()
        self.scatter.destroy()


class _SubStepMap:
    """A FemComponent's local dofs against its `substep_nodes()` rows, and kept arrays."""

    def __init__(self, c):
        self.rows = np.searchsorted(c.node_ids(), c.dof_gid)
        self.X = c.state.X[c.dof_gid]
        self.x = np.empty_like(self.X)
        self.u = c.u.x.array.reshape(-1, 3)
        self.b = c._b.reshape(-1, 3)
        n = len(c.node_ids())
        serial = c.state.comm.size == 1 and len(self.rows) == n
        self.inverse = np.argsort(self.rows) if serial else None
