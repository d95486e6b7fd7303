"""The few dolfinx calls that differ between versions live here (Debian 12 ships 0.5.2).

Everything else in the package uses the stable public API (``fem.form``, ``fem.Function``,
``fem.assemble_vector(array, form)``, ``fem.assemble_scalar``).
"""
import logging

import numpy as np
import ufl
import dolfinx
from dolfinx import fem
from dolfinx import mesh as dmesh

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
