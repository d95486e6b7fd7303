"""Tension-field (wrinkling) option of the membrane: no compression, unchanged when taut,
the tension field of a sheared membrane (Wagner's ratio for an isotropic law)."""
import numpy as np
import pytest

from meshes.flat_net import rectangle
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure

NET = dict(thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)
SVK = dict(thickness=1e-3, density=1e3, law="saint_venant_kirchhoff", law_params=dict(E=1e8, nu=0.3))


def build(X, cells, **kw):
    s = Structure(X)
    m = s.add(Membrane(cells, **kw))
    s.finalize()
    return s, m


def state(s, m, U):
    s.set_displacement(U)
    f = s.internal_force().copy()
    m.pull_displacement()
    S, _ = m.stress_tensor()
    return f, S


def principal(S):
    return np.linalg.eigvalsh(S[:, :2, :2])           # ascending: [:, 0] minor, [:, 1] major


LAWS = [dict(NET, direction=(1, 0, 0)), dict(NET, direction=(np.cos(0.5), np.sin(0.5), 0)),
        dict(NET, direction=(0, 1, 0)), SVK]


@pytest.mark.parametrize("kw", LAWS)
def test_uniaxial_compression_carries_nothing(kw):
    X, cells, _ = rectangle(6, 1, 3.0, 0.5)
    a = 0.02
    U = X @ np.diag([-a, 0.0, 0.0]).T                  # the strip shortened by 2 %
    out = {}
    for wr in (False, True):
        s, m = build(X, cells, wrinkling=wr, **kw)
        out[wr] = state(s, m, U)
        scale = np.abs(m.C).max() * a
        s.destroy()
    assert np.abs(out[False][1]).max() > 0.1 * scale     # the plain law pushes back
    assert np.abs(out[True][1]).max() <= 1e-10 * scale
    assert np.abs(out[True][0]).max() <= 1e-10 * np.abs(out[False][0]).max()


@pytest.mark.parametrize("kw", LAWS)
@pytest.mark.parametrize("prestress", [(0.0, 0.0, 0.0), (2e4, 1e4, 3e3)])
def test_biaxial_tension_equals_plain_law(kw, prestress):
    X, cells, _ = rectangle(3, 3)
    rng = np.random.default_rng(1)
    cells = np.array([rng.permutation(c) for c in cells])
    F = np.array([[1.03, 0.004, 0], [0.002, 1.02, 0], [0, 0, 1]])
    U = X @ (F - np.eye(3)).T
    out = {}
    for wr in (False, True):
        s, m = build(X, cells, wrinkling=wr, prestress=prestress, **kw)
        out[wr] = state(s, m, U)
        s.destroy()
    assert principal(out[False][1])[:, 0].min() > 0      # really biaxial tension
    for k in (0, 1):
        assert np.abs(out[True][k] - out[False][k]).max() <= 1e-12 * np.abs(out[False][k]).max()


@pytest.mark.parametrize("kw", [dict(NET, direction=(1, 0, 0)), dict(NET, direction=(1, 1, 0)), SVK])
def test_shear_past_prestress_gives_tension_field(kw):
    """A square membrane, prestressed 10 kPa, sheared (non-uniformly, up to 2 %): the plain law
    shows compressive minor principal stresses; with wrinkling none is below -1e-10 * scale,
    the major ones stay tensile, and nothing changes where the membrane stayed taut."""
    X, cells, _ = rectangle(6, 6)
    gamma = 0.02 * (0.5 + 0.5 * np.sin(np.pi * X[:, 0]))
    U = np.column_stack([gamma * X[:, 1], np.zeros(len(X)), np.zeros(len(X))])
    out = {}
    for wr in (False, True):
        s, m = build(X, cells, wrinkling=wr, prestress=(1e4, 1e4, 0.0), **kw)
        out[wr] = principal(state(s, m, U)[1])
        scale = np.abs(m.C).max() * 0.02
        s.destroy()
    plain, wr = out[False], out[True]
    compressed = plain[:, 0] < -0.01 * scale
    assert compressed.mean() > 0.5                         # compression in most elements
    assert wr[:, 0].min() >= -1e-10 * scale               # none left with wrinkling
    assert (wr[compressed, 0] <= 1e-10 * scale).all()     # uniaxial there: the minor one is zero
    assert wr[compressed, 1].min() > 0.01 * scale         # and the tension field carries
    taut = plain[:, 0] > 0
    assert np.abs(wr[taut] - plain[taut]).max(initial=0.0) <= 1e-10 * scale


def test_wagner_tension_field_of_isotropic_shear():
    """Small homogeneous shear gamma of an isotropic (nu = 0.3) membrane: the tension field is
    uniaxial at 45 deg with sigma = E gamma / 2, so the shear stress is (1 + nu)/2 of the plain
    G gamma (Wagner's diagonal tension field); to O(gamma)."""
    X, cells, _ = rectangle(2, 2)
    g = 1e-5
    U = np.column_stack([g * X[:, 1], np.zeros(len(X)), np.zeros(len(X))])
    S = {}
    for wr in (False, True):
        s, m = build(X, cells, wrinkling=wr, **SVK)
        S[wr] = state(s, m, U)[1]
        s.destroy()
    E, nu = 1e8, 0.3
    assert S[False][:, 0, 1] == pytest.approx(E / (2 * (1 + nu)) * g, rel=1e-4)
    assert S[True][:, 0, 1] == pytest.approx(0.5 * (1 + nu) * S[False][:, 0, 1], rel=1e-4)
    w, v = np.linalg.eigh(S[True][:, :2, :2])
    assert w[:, 1] == pytest.approx(E * g / 2, rel=1e-4)
    assert np.abs(np.abs(v[:, 0, 1]) - np.sqrt(0.5)).max() < 1e-4      # tension at 45 deg


def test_wrinkled_force_is_gradient_of_relaxed_energy_isotropic():
    """For an isotropic law the modified stress derives from the relaxed energy (finite
    differences on a wrinkled, non-uniform state)."""
    X, cells, _ = rectangle(3, 3)
    s, m = build(X, cells, wrinkling=True, **SVK)
    rng = np.random.default_rng(4)
    U = np.column_stack([0.01 * X[:, 1] * (1 + X[:, 0]), -0.002 * X[:, 1], np.zeros(len(X))])
    U += 1e-4 * rng.standard_normal(U.shape)
    f, S = state(s, m, U)
    w = principal(S)
    assert (w[:, 0] > -1e-10 * w[:, 1].max()).all() and (w[:, 0] < 1e-6 * w[:, 1].max()).sum() >= 10
    h = 1e-8
    for k in rng.choice(3 * len(X), 8, replace=False):
        W = []
        for sg in (1, -1):
            V = U.copy().ravel(); V[k] += sg * h
            state(s, m, V.reshape(-1, 3)); W.append(m.strain_energy())
        assert (W[0] - W[1]) / (2 * h) == pytest.approx(f[k], rel=1e-4, abs=1e-5 * np.abs(f).max())
    s.destroy()
