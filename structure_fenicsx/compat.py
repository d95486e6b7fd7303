"""The few dolfinx calls that differ between versions live here (Debian 12 ships 0.5.2).

Everything else in the package uses the stable public API (``fem.form``, ``fem.Function``,
``fem.assemble_vector(array, form)``, ``fem.assemble_scalar``); the per-step force assembly
goes through `PackedVectorForm` (dolfinx's C++ assembler with pre-packed data).
"""
import logging

import numpy as np
import ufl
import dolfinx
import dolfinx.cpp as _cpp
from dolfinx import fem
from dolfinx import mesh as dmesh
from numba import njit

DOLFINX_VERSION = tuple(int(p) for p in dolfinx.__version__.split(".")[:2])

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
    """
    element = ufl.VectorElement("Lagrange", ufl.Cell(cell_name, geometric_dimension=3), 1)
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


# UFL 2022.2 maps every form argument f to ReferenceValue(f) when it applies pullbacks, also
# inside a ReferenceValue the form already holds, which then fails ("Can only take reference
# value of form arguments"). Leaving an explicit ReferenceValue as it is lets a form use the
# reference gradient `reference_grad`; forms without ReferenceValue are unaffected.
from ufl.algorithms import apply_function_pullbacks as _afp  # noqa: E402

if not hasattr(_afp.FunctionPullbackApplier, "reference_value"):
    _afp.FunctionPullbackApplier.reference_value = lambda self, o: o


def reference_grad(f):
    """Gradient of a P1 (identity-mapped) field or test function with respect to the
    reference cell coordinates: shape (value size, reference dim). grad(f) J = this.
    Not differentiable by `ufl.derivative` (UFL has no Gateaux rule for ReferenceValue):
    write variations by hand with the test function's `reference_grad`."""
    return ufl.classes.ReferenceGrad(ufl.classes.ReferenceValue(f))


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
