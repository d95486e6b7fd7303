"""Membrane (net) element: eq. 9-14 with the Münsch-Reinhardt law, checked analytically."""
import numpy as np
import pytest

from meshes.flat_net import rectangle
from structure_fenicsx.membrane import Membrane, membrane_stress_numpy, element_frames
from structure_fenicsx.munsch_reinhardt import stiffness_matrix
from structure_fenicsx.structure import Structure

NET = dict(thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def build(X, cells, **kw):
    s = Structure(X)
    m = s.add(Membrane(cells, **{**NET, **kw}))
    s.finalize()
    return s, m


def analytic_stress(F, theta, C, prestress=np.zeros(3)):
    """Eq. 11 stress tensor for a homogeneous in-plane deformation F (3x3), material axis at theta."""
    E = 0.5 * (F.T @ F - np.eye(3))
    e1 = np.array([np.cos(theta), np.sin(theta), 0.0])
    e2 = np.array([-np.sin(theta), np.cos(theta), 0.0])
    eps = np.array([e1 @ E @ e1, e2 @ E @ e2, 2 * e1 @ E @ e2])
    S = prestress + C @ eps
    return S[0] * np.outer(e1, e1) + S[1] * np.outer(e2, e2) + S[2] * (np.outer(e1, e2) + np.outer(e2, e1))


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 90.0])
@pytest.mark.parametrize("kind", ["uniaxial", "biaxial"])
@pytest.mark.parametrize("shuffle", [False, True])
def test_stretch_stress_equals_eq11(theta_deg, kind, shuffle):
    X, cells, _ = rectangle(3, 2, 1.5, 1.0)
    if shuffle:  # any node order of the cells, including reversed orientation
        rng = np.random.default_rng(3)
        cells = np.array([rng.permutation(c) for c in cells])
    theta = np.radians(theta_deg)
    s, m = build(X, cells, direction=(np.cos(theta), np.sin(theta), 0.0))
    F = np.diag([1.05, 1.0, 1.0]) if kind == "uniaxial" else np.array([[1.04, 0.0, 0], [0.0, 0.97, 0], [0, 0, 1]])
    s.set_displacement(X @ (F - np.eye(3)).T)
    m.pull_displacement()
    S, _ = m.stress_tensor()
    ref = analytic_stress(F, theta, m.C)
    scale = np.abs(ref).max()
    assert np.abs(S - ref[None]).max() <= 1e-10 * scale
    # the covariant-basis implementation of eq. 9-14 agrees as well
    x = X + X @ (F - np.eye(3)).T
    Sv = membrane_stress_numpy(X[cells], x[cells], m.direction, m.C, m.prestress)
    e1, e2, _, _ = element_frames(X[cells], m.direction)
    T = (Sv[:, 0, None, None] * np.einsum("ci,cj->cij", e1, e1) + Sv[:, 1, None, None] * np.einsum("ci,cj->cij", e2, e2)
         + Sv[:, 2, None, None] * (np.einsum("ci,cj->cij", e1, e2) + np.einsum("ci,cj->cij", e2, e1)))
    assert np.abs(T - ref[None]).max() <= 1e-10 * scale
    s.destroy()


def test_shear_and_rotated_stretch_in_3d():
    """A net in an oblique plane, stretched and sheared in-plane: the stress is eq. 11 in the
    projected material frame, with nodal forces those of the analytic stress."""
    X0, cells, _ = rectangle(2, 2)
    R = rotation((1.0, 2.0, 0.5), 0.7)
    X = X0 @ R.T
    d = R @ np.array([np.cos(0.4), np.sin(0.4), 0.3])   # has a normal component: it is projected
    s, m = build(X, cells, direction=d)
    F2 = np.array([[1.03, 0.02, 0], [0.01, 0.98, 0], [0, 0, 1]])
    F = R @ F2 @ R.T
    s.set_displacement(X @ (F - np.eye(3)).T)
    m.pull_displacement()
    S, _ = m.stress_tensor()
    ref = R @ analytic_stress(F2, 0.4, m.C) @ R.T
    assert np.abs(S - ref[None]).max() <= 1e-10 * np.abs(ref).max()
    s.destroy()


def test_poisson_conventions():
    Cp = stiffness_matrix(0.23e8, 1.4e8, 0.81e8, 0.3, convention="paper")
    Cr = stiffness_matrix(0.23e8, 1.4e8, 0.81e8, 0.3, convention="reference")
    for C in (Cp, Cr):
        assert abs(C[0, 1] - C[1, 0]) <= 1e-12 * C[0, 1]       # eq. 12 makes it symmetric
        assert np.all(np.linalg.eigvalsh(C) > 0)
    # paper: nu_yx = nu_xy Ex/Ey -> C12 = nu_xy Ex / (1 - nu_xy^2 Ex/Ey)
    nyx = 0.3 * 0.23 / 1.4
    assert Cp[0, 1] == pytest.approx(0.3 * 0.23e8 / (1 - 0.3 * nyx), rel=1e-14)
    # reference code: the given nu is nu_12 with nu_21 = nu_12 Ey/Ex -> C12 = nu_12 Ey / (1 - nu_12 nu_21)
    assert Cr[0, 1] == pytest.approx(0.3 * 1.4e8 / (1 - 0.3 * 0.3 * 1.4 / 0.23), rel=1e-14)
    # the diagonal terms of eq. 11, Ex / (1 - nu_xy nu_yx): the two conventions differ by
    # (1 - 0.3 nyx) / (1 - 0.09 Ey/Ex) = 2.18 in C11 (the note's "about 2x apart")
    assert Cp[0, 0] == pytest.approx(0.23e8 / (1 - 0.3 * nyx), rel=1e-14)
    assert Cr[0, 0] == pytest.approx(0.23e8 / (1 - 0.3 * 0.3 * 1.4 / 0.23), rel=1e-14)
    assert Cp[2, 2] == pytest.approx(0.81e8, rel=1e-14) and Cr[2, 2] == pytest.approx(0.81e8, rel=1e-14)


@pytest.mark.parametrize("prestress", [(0.0, 0.0, 0.0), (2e4, 1e4, 3e3)])
def test_rigid_body_motion_gives_zero_or_rotated_force(prestress):
    X, cells, _ = rectangle(3, 3, 1.0, 1.0)
    s, m = build(X, cells, prestress=prestress, direction=(1, 1, 0))
    f0 = s.internal_force().copy().reshape(-1, 3)
    R = rotation((0.3, -1.0, 0.8), 1.3)           # a large rotation (75 deg)
    c = np.array([0.4, -2.0, 7.0])
    s.set_displacement(X @ R.T + c - X)
    f = s.internal_force().reshape(-1, 3)
    scale = NET["Ey"] * NET["thickness"] * 1.0    # force scale E t h
    if not any(prestress):
        assert np.abs(f).max() <= 1e-10 * scale
    else:
        # the prestress is a material (2nd PK) stress: it rotates with the body
        assert np.abs(f - f0 @ R.T).max() <= 1e-10 * scale
        assert np.abs(f0).max() > 1.0
    s.destroy()


def test_lumped_mass_sums_to_total():
    X, cells, _ = rectangle(5, 4, 2.0, 1.3)
    X[:, 2] = 0.3 * np.sin(X[:, 0]) * X[:, 1]       # a curved net
    s, m = build(X, cells)
    a = X[cells[:, 1]] - X[cells[:, 0]]
    b = X[cells[:, 2]] - X[cells[:, 0]]
    area = 0.5 * np.linalg.norm(np.cross(a, b), axis=1).sum()
    total = NET["density"] * NET["thickness"] * area
    assert s.total_mass() == pytest.approx(total, rel=1e-13)
    # x, y and z carry the same mass
    m3 = s.state.m.reshape(-1, 3)
    assert np.array_equal(m3[:, 0], m3[:, 1]) and np.array_equal(m3[:, 0], m3[:, 2])
    s.destroy()


def test_force_is_gradient_of_strain_energy():
    """Internal force = dW/du (finite differences on a random large deformation)."""
    X, cells, _ = rectangle(2, 2)
    s, m = build(X, cells, prestress=(1e4, 5e3, 1e3), direction=(0.6, 0.8, 0))
    rng = np.random.default_rng(0)
    U = 0.05 * rng.standard_normal(X.shape)
    s.set_displacement(U)
    f = s.internal_force().copy()
    h = 1e-7
    for k in rng.choice(3 * len(X), 6, replace=False):
        up = U.copy().ravel(); up[k] += h
        dn = U.copy().ravel(); dn[k] -= h
        W = []
        for V in (up, dn):
            s.set_displacement(V.reshape(-1, 3)); m.pull_displacement(); W.append(m.strain_energy())
        assert (W[0] - W[1]) / (2 * h) == pytest.approx(f[k], rel=1e-5, abs=1e-6 * np.abs(f).max())
    s.destroy()


@pytest.mark.parametrize("kw,msg", [
    (dict(thickness=-1e-3), "thickness"),
    (dict(density=0.0), "density"),
    (dict(Ex=-1.0), "E_x"),
    (dict(G=0.0), "G"),
    (dict(nu_yx=0.2), "eq. 12"),
    (dict(direction=(0, 0, 1)), "normal to triangle"),
])
def test_bad_input(kw, msg):
    X, cells, _ = rectangle(2, 2)
    with pytest.raises(ValueError, match=msg):
        build(X, cells, **kw)


def test_bad_mesh():
    X, cells, _ = rectangle(2, 2)
    with pytest.raises(ValueError, match="no triangle"):
        build(X, cells[:0])
    Xd = X.copy()
    Xd[cells[3, 2]] = 0.5 * (Xd[cells[3, 0]] + Xd[cells[3, 1]])   # a collinear triangle
    with pytest.raises(ValueError, match="triangle 3 .*degenerate"):
        build(Xd, cells)
    with pytest.raises(ValueError, match="does not exist"):
        build(X, np.vstack([cells, [[0, 1, 99]]]))
