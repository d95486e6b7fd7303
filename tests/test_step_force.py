"""The per-step membrane force (reference-gradient kernel with per-cell frame data, packed by
an index gather) equals the spatial UFL force that the energy and the static tangent use, and
the packed assembly equals dolfinx's own `fem.assemble_vector` bit for bit."""
import numpy as np
import pytest
import ufl
from dolfinx import fem

from meshes.flat_net import rectangle
from structure_fenicsx import compat
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure

NET = dict(thickness=8.6e-3, density=581.4)
MR = dict(Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)


def curved_net(n=6):
    """A doubly curved, tilted 6 x 6 patch: every cell has its own normal and frame."""
    X, cells, _ = rectangle(n, n, 2.0, 1.5)
    x, y = X[:, 0], X[:, 1]
    Z = np.stack([x, y, 0.3 * np.sin(1.7 * x) * np.cos(1.3 * y) + 0.2 * x * y], axis=1)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return Z @ R.T, cells


def spatial_force(m):
    """The spatial form (`_force_ufl`: pseudo-inverse gradient, frames from J) assembled by
    dolfinx at the displacement last pulled."""
    b = np.zeros_like(m._b)
    fem.assemble_vector(b, fem.form(m._force_ufl))
    return b


@pytest.mark.parametrize("law", [None, ("saint_venant_kirchhoff", {"E": 1e8, "nu": 0.3}),
                                 ("tension_only_orthotropic", {"Ex": 0.23e8, "Ey": 1.4e8, "G": 1e6})])
@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.3, -0.5, 0.8)])
def test_reference_step_force_equals_spatial_force(law, direction):
    X, cells = curved_net()
    kw = dict(MR) if law is None else dict(law=law[0], law_params=law[1])
    s = Structure(X)
    m = s.add(Membrane(cells, **NET, **kw, direction=direction, prestress=(2e4, 1e4, 5e3)))
    s.finalize()
    assert m._force_form is not None and m._force.gathers
    rng = np.random.default_rng(5)
    s.set_displacement(0.15 * rng.standard_normal(X.shape))          # strains of order 0.2
    m.pull_displacement()
    m._b[:] = 0.0
    m._force.assemble(m._b)
    ref = spatial_force(m)
    assert np.abs(ref).max() > 1e3                                   # a real, large force
    # both evaluate the same expression in a different order: round-off only
    assert np.abs(m._b - ref).max() <= 1e-12 * np.abs(ref).max()
    s.destroy()


def test_packed_assembly_is_bit_identical_and_probes_its_fields():
    X, cells = curved_net()
    s = Structure(X)
    m = s.add(Membrane(cells, **NET, **MR, direction=(1.0, 0.2, 0.0)))
    s.finalize()
    s.set_displacement(0.1 * np.random.default_rng(2).standard_normal(X.shape))
    m.pull_displacement()
    for form, static in ((m._force_form, m._static_fields), (fem.form(m._force_ufl), ())):
        packed = compat.PackedVectorForm(form, m.u, static)
        assert packed.gathers
        a = np.zeros_like(m._b)
        packed.assemble(a)
        b = np.zeros_like(m._b)
        fem.assemble_vector(b, form)
        assert np.array_equal(a, b)
    # a second coefficient that is NOT declared static: dolfinx packs it every call
    w = fem.Function(m.V)
    w.x.array[:] = 1e-3
    form = fem.form(ufl.inner(m.u + w, ufl.TestFunction(m.V)) * ufl.dx)
    packed = compat.PackedVectorForm(form, m.u)
    assert not packed.gathers
    before = m.u.x.array.copy()
    w.x.array[:] = 2e-3                                              # seen, not frozen
    a = np.zeros_like(m._b)
    packed.assemble(a)
    b = np.zeros_like(m._b)
    fem.assemble_vector(b, form)
    assert np.array_equal(a, b) and np.array_equal(m.u.x.array, before)
    s.destroy()


def test_wrinkling_membrane_keeps_the_spatial_form():
    """The tension field switches on signs of principal values that are exactly zero in
    some states, so its per-step force stays the spatial form bit for bit."""
    X, cells, _ = rectangle(3, 3, 1.0, 1.0)
    s = Structure(X)
    m = s.add(Membrane(cells, **NET, **MR, wrinkling=True))
    s.finalize()
    assert not hasattr(m, "_step_force_ufl")
    s.set_displacement(0.05 * np.random.default_rng(3).standard_normal(X.shape))
    m.pull_displacement()
    m._b[:] = 0.0
    m._force.assemble(m._b)
    assert np.array_equal(m._b, spatial_force(m))
    s.destroy()
