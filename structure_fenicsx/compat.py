"""The dolfinx, UFL and PETSc calls that differ between versions live here (Debian 12 ships
dolfinx 0.5.2, UFL 2022.2, petsc4py 3.18).

Everything else in the package uses the stable public API (``fem.form``, ``fem.Function``,
``fem.assemble_vector(array, form)``, ``fem.assemble_scalar``); the per-step force assembly
goes through `PackedVectorForm` (dolfinx's C++ assembler, `dolfinx.cpp`, with pre-packed
data). Nothing is patched on import: the one UFL patch, `enable_reference_value_pullback`,
is applied by `reference_grad`, the only maker of the expressions that need it.
"""
import logging

import numpy as np
import ufl
import dolfinx
import dolfinx.cpp as _cpp
from dolfinx import fem
from dolfinx import mesh as dmesh
from numba import njit


def _version(text):
    return tuple(int(p) for p in text.split(".")[:2])


DOLFINX_VERSION = _version(dolfinx.__version__)
UFL_VERSION = _version(ufl.__version__)

# FFCx 0.5 calls logging.basicConfig() and compiles with cffi verbose=True, whose distutils
# log raises the root logger to INFO at every JIT compile ("running build_ext" ...). Drop those
# INFO lines at the root handlers; warnings and errors still pass.
def _quiet_jit(record):
    return record.levelno > logging.INFO or record.name != "root"


for _h in logging.getLogger().handlers:
    if _quiet_jit not in _h.filters:
        _h.addFilter(_quiet_jit)


def create_mesh(comm, cells, x, cell_name):
    """Distribute a mesh given on rank 0 (other ranks pass empty arrays).

    cells: (nc, k) int64 local node numbers, every node used by some cell (unused nodes can
    corrupt memory in 0.5.2); x: (nn, 3) coordinates [m]; cell_name: "triangle" or "interval".
    The geometry is embedded in 3D (gdim 3).

    The coordinate element is made equispaced here because FFCx 0.5 sets that variant on the
    mesh's element in place when it compiles a form: the mesh's UFL hash then changes, and the
    signature of every later form on that mesh differs from the one a process that found its
    forms in the cache computes, so each run compiled a few forms anew. Degree 1: the same
    geometry either way.
    """
    cell = ufl.Cell(cell_name, geometric_dimension=3)
    element = ufl.VectorElement(ufl.FiniteElement("Lagrange", cell, 1, variant="equispaced"))
    return dmesh.create_mesh(comm, np.asarray(cells, dtype=np.int64), np.asarray(x, dtype=np.float64),
                             ufl.Mesh(element))


def vector_space(mesh):
    """P1 vector space with 3 components on a manifold mesh."""
    return fem.VectorFunctionSpace(mesh, ("Lagrange", 1), dim=3)


def original_cell_index(mesh):
    """Input index of each local cell (owned first)."""
    return np.asarray(mesh.topology.original_cell_index, dtype=np.int64)


def geometry_input_index(mesh):
    """Input index of each local geometry node (owned and ghost)."""
    return np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)


def dofmap_array(V, ncells, nper):
    """(ncells, nper) block dofs of the local cells."""
    return np.asarray(V.dofmap.list.array, dtype=np.int64).reshape(-1, nper)[:ncells]


def geometry_dofmap_array(mesh, ncells, nper):
    return np.asarray(mesh.geometry.dofmap.array, dtype=np.int64).reshape(-1, nper)[:ncells]


def num_local_cells(mesh):
    tdim = mesh.topology.dim
    imap = mesh.topology.index_map(tdim)
    return imap.size_local + imap.num_ghosts


def enable_reference_value_pullback():
    """Let forms hold an explicit ReferenceValue (idempotent; called by `reference_grad`).

    UFL's pullback pass (the MultiFunction `FunctionPullbackApplier` of UFL 2022.2) maps every
    form argument f to ReferenceValue(f), also inside a ReferenceValue the form already holds,
    which then fails ("Can only take reference value of form arguments"). A handler that
    leaves a ReferenceValue as it is fixes that; forms without ReferenceValue are unaffected.
    The gate is the version's own: applied only where the applier has no such handler."""
    from ufl.algorithms import apply_function_pullbacks as afp
    applier = afp.FunctionPullbackApplier
    if not hasattr(applier, "reference_value"):
        applier.reference_value = lambda self, o: o


def reference_grad(f):
    """Gradient of a P1 (identity-mapped) field or test function with respect to the
    reference cell coordinates: shape (value size, reference dim). grad(f) J = this.
    Not differentiable by `ufl.derivative` (UFL has no Gateaux rule for ReferenceValue):
    write variations by hand with the test function's `reference_grad`."""
    enable_reference_value_pullback()
    return ufl.classes.ReferenceGrad(ufl.classes.ReferenceValue(f))


def evaluate_literal(expr):
    """The value of a UFL expression of literals only (no form arguments), as a UFL literal
    tree: algebra lowered and derivatives applied (UFL's internal passes, whose module paths
    are UFL 2022.2's); float() of a scalar result is its number."""
    from ufl.algorithms.apply_algebra_lowering import apply_algebra_lowering
    from ufl.algorithms.apply_derivatives import apply_derivatives
    return apply_derivatives(apply_algebra_lowering(expr))


def cellwise_scalar_space(mesh):
    """DG0 scalar space (one value per cell) on a mesh."""
    return fem.FunctionSpace(mesh, ("DG", 0))


def cell_dof(V, cell):
    """The first dof of a local cell in a space's dofmap (its only one for DG0)."""
    return V.dofmap.cell_dofs(cell)[0]


def mesh_xpath(k):
    """XPath of the k-th mesh (1-based, in the order of `write_mesh`) of an XDMF file as
    dolfinx writes it; `XDMFFile.write_function` points a function's grid at the mesh under
    this path (its default: the first mesh)."""
    return f"/Xdmf/Domain/Grid[@GridType='Uniform'][{int(k)}]"


def write_function_on_mesh(xdmf_file, u, t, k):
    """Write u at time t [s] into an open `XDMFFile`, its grid pointing at the k-th mesh."""
    xdmf_file.write_function(u, t, mesh_xpath(k))


def set_snes_linesearch_type(snes, prefix, kind):
    """Line-search type of a SNES with options prefix ``prefix`` (e.g. "l2", "bt"), taken at
    the next ``snes.setFromOptions()``; petsc4py 3.18 has no SNES.getLineSearch, so the
    option is set in the options database."""
    from petsc4py import PETSc
    PETSc.Options()[prefix + "snes_linesearch_type"] = kind


def cell_coordinates(mesh, nper):
    """(cells, nper, 3) reference coordinates of the local cells (owned and ghost) [m],
    in dolfinx's cell and geometry-node order."""
    nc = num_local_cells(mesh)
    return mesh.geometry.x[geometry_dofmap_array(mesh, nc, nper)]


def cellwise_field(mesh, values):
    """A DG0 vector field with one row of `values` (cells, k) per local cell (owned and
    ghost, the order of `cell_coordinates`)."""
    values = np.asarray(values, dtype=np.float64)
    nc, k = values.shape
    W = fem.VectorFunctionSpace(mesh, ("DG", 0), dim=k)
    f = fem.Function(W)
    dofs = np.asarray(W.dofmap.list.array, dtype=np.int64).reshape(-1)[:nc]
    f.x.array.reshape(-1, k)[dofs] = values
    return f


@njit(cache=True)
def _scatter_gather(values, src, out, dst):
    """out[dst[k]] = values[src[k]]."""
    for k in range(src.size):
        out[dst[k]] = values[src[k]]


class PackedVectorForm:
    """Per-step assembly of a rank-1 form (a component's internal force) into an array.

    `fem.assemble_vector(b, form)` packs the form's coefficients with `pack_coefficients`,
    which allocates and fills a fresh (cells, stride) array each call (26 us of the net's
    300 us in T092). Here the packed array is kept: the entries that come from the field `u`
    are refilled by one index gather per call, and those of the `static` fields (data fixed
    for the run, e.g. per-cell frames) are packed once. Whether every u entry is a plain
    copy of one dof value is PROBED, not assumed: u set to its dof numbers must pack to
    integers there, and a random u must then pack to exactly u[index]. If the probe fails
    (other elements, dof transformations) or the form has coefficients other than u and
    `static`, dolfinx packs every call, as before. Constants are packed every call (cheap),
    so changed `fem.Constant` values are seen. Results are bit-identical to
    `fem.assemble_vector` (tested).
    """

    def __init__(self, form, u, static=()):
        self.form = form
        self._u = u.x.array
        self._coeffs = None
        if len(form.coefficients) != 1 + len(static):
            return
        packed = _cpp.fem.pack_coefficients(form)
        saved = self._u.copy()
        try:
            n = self._u.size
            self._u[:] = np.arange(n, dtype=np.float64)
            by_number = _cpp.fem.pack_coefficients(form)
            rand = np.random.default_rng(0).standard_normal(n)
            self._u[:] = rand
            by_random = _cpp.fem.pack_coefficients(form)
            if set(by_number) != set(packed) or set(by_random) != set(packed):
                return
            gather = {}
            for key in packed:
                a, r = by_number[key].ravel(), by_random[key].ravel()
                dst = np.nonzero(a != r)[0]              # the entries that follow u
                src = np.rint(a[dst]).astype(np.int64)
                if not (np.array_equal(src, a[dst]) and np.array_equal(r[dst], rand[src])):
                    return
                gather[key] = (dst, src)
            self._gather = gather
            self._coeffs = packed
        finally:
            self._u[:] = saved

    @property
    def gathers(self):
        """True if the coefficients are packed by the index gather (else by dolfinx)."""
        return self._coeffs is not None

    def assemble(self, b):
        """b += the form's vector at the current values of `u` (b: float64 array)."""
        consts = _cpp.fem.pack_constants(self.form)
        if self._coeffs is None:
            coeffs = _cpp.fem.pack_coefficients(self.form)
        else:
            coeffs = self._coeffs
            for key, (dst, src) in self._gather.items():
                _scatter_gather(self._u, src, coeffs[key].reshape(-1), dst)
        _cpp.fem.assemble_vector(b, self.form, consts, coeffs)
