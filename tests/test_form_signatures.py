"""A form's signature (the key of the FFCx cache) must not depend on which forms the process
compiled before it, else a run whose forms are partly cached compiles some of them anew."""
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from structure_fenicsx import compat


def _mesh():
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.2], [1.0, 1.0, 0.0]])
    cells = np.array([[0, 1, 2], [1, 3, 2]], dtype=np.int64)
    if MPI.COMM_WORLD.rank != 0:
        x, cells = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return compat.create_mesh(MPI.COMM_WORLD, cells, x, "triangle")


def test_signature_does_not_change_when_another_form_is_compiled(tmp_path):
    mesh = _mesh()
    V = compat.vector_space(mesh)
    u, v = fem.Function(V), ufl.TestFunction(V)

    def mass():
        return 7.85e3 * ufl.dot(ufl.as_vector((1.0, 1.0, 1.0)), v) * ufl.dx

    before = mass().signature()
    # a form that cannot be in any cache yet: FFCx generates its code (a cache miss)
    fem.form(ufl.inner(ufl.grad(u), ufl.grad(v)) * 3.25 * ufl.dx,
             jit_params={"cache_dir": str(tmp_path / "ffcx")})
    assert mass().signature() == before
