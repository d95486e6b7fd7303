"""Material-law registry: the energy path reproduces the direct Münsch-Reinhardt law, the
built-in laws give their analytic stresses, parameters are validated, user files register laws."""
import numpy as np
import pytest
import ufl
from dolfinx import fem

from meshes.flat_net import rectangle
from structure_fenicsx import material_laws as ml
from structure_fenicsx.membrane import Membrane, local_frame, green_lagrange_voigt
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

NET = dict(thickness=8.6e-3, density=581.4)
MR = dict(Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)


def build(X, cells, **kw):
    s = Structure(X)
    m = s.add(Membrane(cells, **{**NET, **kw}))
    s.finalize()
    return s, m


def direct_force(m):
    """The committed direct implementation: S = S_pre + C {E}, force t S . dE (no energy)."""
    mesh, u = m.V.mesh, m.u
    e1, e2, P = local_frame(mesh, m._dir)
    eps = green_lagrange_voigt(u, e1, e2, P)
    S = m._Spre + fem.Constant(mesh, m.C) * eps
    dx = ufl.dx(metadata={"quadrature_degree": 1})
    form = fem.form(m._t * ufl.dot(S, ufl.derivative(eps, u, ufl.TestFunction(m.V))) * dx)
    b = np.zeros_like(m._b)
    fem.assemble_vector(b, form)
    return b


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.6, 0.8, 0.3)])
def test_munsch_reinhardt_energy_path_equals_direct(direction):
    X, cells, _ = rectangle(4, 3, 2.0, 1.5)
    s, m = build(X, cells, **MR, direction=direction, prestress=(2e4, 1e4, 5e3))
    assert m.law.name == "munsch_reinhardt" and m.law.has_energy
    rng = np.random.default_rng(11)
    s.set_displacement(0.2 * rng.standard_normal(X.shape))        # large: strains of order 0.3
    m.pull_displacement()
    m._b[:] = 0.0
    fem.assemble_vector(m._b, m._force_form)
    ref = direct_force(m)
    assert np.abs(ref).max() > 1e4                      # a real, large force
    assert np.abs(m._b - ref).max() <= 1e-12 * np.abs(ref).max()
    # the same law selected by name with a params dict is the same component
    s2, m2 = build(X, cells, law="munsch_reinhardt", law_params=MR, direction=direction,
                   prestress=(2e4, 1e4, 5e3))
    s2.state.u[:] = s.state.u
    assert np.array_equal(s2.internal_force(), s.internal_force())
    assert m2.stable_dt() == m.stable_dt()
    s.destroy(); s2.destroy()


def homogeneous(F2, theta):
    """Deformation F (3x3, in-plane 2x2 block) and the material frame at angle theta."""
    F = np.eye(3)
    F[:2, :2] = F2
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    E = 0.5 * (F2.T @ F2 - np.eye(2))
    return F, R.T @ E @ R, R          # strain in the material frame


def stress_in_frame(m, R):
    S, _ = m.stress_tensor()
    return np.einsum("ia,cij,jb->cab", R, S[:, :2, :2], R)


@pytest.mark.parametrize("law,params,analytic", [
    ("saint_venant_kirchhoff", dict(E=2e9, nu=0.3),
     lambda E, p: p["E"] / (1 - p["nu"] ** 2) * ((1 - p["nu"]) * E + p["nu"] * np.trace(E) * np.eye(2))),
    ("neo_hookean", dict(mu=1e6),
     lambda E, p: p["mu"] * (np.eye(2) - np.linalg.inv(np.eye(2) + 2 * E) / np.linalg.det(np.eye(2) + 2 * E))),
    ("tension_only_orthotropic", dict(Ex=3e7, Ey=1e8, G=1e6),
     lambda E, p: np.array([[p["Ex"] * max(E[0, 0], 0), p["G"] * 2 * E[0, 1]],
                            [p["G"] * 2 * E[0, 1], p["Ey"] * max(E[1, 1], 0)]])),
])
@pytest.mark.parametrize("F2", [np.array([[1.3, 0.1], [0.0, 0.85]]), np.array([[0.9, 0.0], [0.05, 1.2]])])
def test_builtin_law_analytic_stress(law, params, analytic, F2):
    theta = 0.5
    X, cells, _ = rectangle(2, 2)
    s, m = build(X, cells, law=law, law_params=params, direction=(np.cos(theta), np.sin(theta), 0))
    F, E, R = homogeneous(F2, theta)
    s.set_displacement(X @ (F - np.eye(3)).T)
    m.pull_displacement()
    S = stress_in_frame(m, R)
    ref = analytic(E, m.law_params)
    assert np.abs(S - ref[None]).max() <= 1e-12 * np.abs(ref).max()
    s.destroy()


def test_neo_hookean_small_strain_tangent_and_energy_gradient():
    """mu (tr C + 1/det C - 3)/2 linearises to plane stress with E = 3 mu, nu = 1/2, and the
    internal force is the gradient of the stored energy (finite differences)."""
    law = ml.get("neo_hookean")
    C0 = law.evaluate({"mu": 1.0}, (0.0, 0.0, 0.0), order=2)
    assert np.allclose(C0, 3.0 / 0.75 * np.array([[1, 0.5, 0], [0.5, 1, 0], [0, 0, 0.25]]), rtol=1e-14)
    X, cells, _ = rectangle(2, 2)
    s, m = build(X, cells, law="neo_hookean", law_params={"mu": 1e6}, prestress=(1e4, 0, 2e3))
    rng = np.random.default_rng(2)
    U = 0.05 * rng.standard_normal(X.shape)
    s.set_displacement(U)
    f = s.internal_force().copy()
    h = 1e-7
    for k in rng.choice(3 * len(X), 5, replace=False):
        W = []
        for sg in (1, -1):
            V = U.copy().ravel(); V[k] += sg * h
            s.set_displacement(V.reshape(-1, 3)); m.pull_displacement(); W.append(m.strain_energy())
        assert (W[0] - W[1]) / (2 * h) == pytest.approx(f[k], rel=1e-5, abs=1e-6 * np.abs(f).max())
    s.destroy()


@pytest.mark.parametrize("kind,law,params,name", [
    ("membrane", "munsch_reinhardt", dict(MR, Ex=-1.0), "'Ex'"),
    ("membrane", "munsch_reinhardt", dict(MR, nu_xy=-0.1), "'nu_xy'"),
    ("membrane", "munsch_reinhardt", dict(MR, nu_xy=4.0), "positive definite"),
    ("membrane", "munsch_reinhardt", dict(MR, poisson_convention="kratos"), "'poisson_convention'"),
    ("membrane", "saint_venant_kirchhoff", dict(E=1e9, nu=0.5), "'nu'"),
    ("membrane", "saint_venant_kirchhoff", dict(E=float("nan"), nu=0.3), "'E'"),
    ("membrane", "neo_hookean", dict(mu=0.0), "'mu'"),
    ("membrane", "neo_hookean", dict(), "'mu' is required"),
    ("membrane", "neo_hookean", dict(mu=1e6, nu=0.3), "unknown parameter"),
    ("membrane", "tension_only_orthotropic", dict(Ex=1e7, Ey=1e7, G=-1.0), "'G'"),
    ("truss", "bilinear", dict(E1=1e9, E2=1e11, eps_k=0.0), "'eps_k'"),
    ("truss", "linear", dict(E="steel"), "'E'"),
])
def test_parameter_validation_names_the_parameter(kind, law, params, name):
    with pytest.raises(ValueError, match=name):
        ml.get(law, kind).resolve(params)


def test_registry_errors():
    with pytest.raises(ValueError, match="unknown membrane material law"):
        ml.get("rubber")
    with pytest.raises(ValueError, match="already registered"):
        ml.register("neo_hookean", psi=lambda E, c: ufl.tr(E), overwrite=True)
    assert {"munsch_reinhardt", "neo_hookean", "saint_venant_kirchhoff", "tension_only_orthotropic"} <= set(ml.names())
    X, cells, _ = rectangle(1, 1)
    with pytest.raises(ValueError, match="belong in law_params"):
        Membrane(cells, **NET, Ex=1e7, law="neo_hookean", law_params={"mu": 1.0})


def test_user_law_from_file(tmp_path):
    """A file calling register(...) adds a law (here Mooney-Rivlin, incompressible membrane);
    its stress is the analytic one. A stress-only law has no energy (NaN)."""
    f = tmp_path / "my_laws.py"
    f.write_text(
        "def psi(E, c):\n"
        "    C = ufl.Identity(2) + 2 * E\n"
        "    I1 = ufl.tr(C) + 1 / ufl.det(C)\n"
        "    I2 = 1 / ufl.det(C) * ufl.tr(ufl.inv(C)) + ufl.det(C)\n"
        "    return 0.5 * c['c1'] * (I1 - 3) + 0.5 * c['c2'] * (I2 - 3)\n"
        "register('test_mooney_rivlin', psi=psi, params=[Parameter('c1', 'Pa', lower=0.0),\n"
        "         Parameter('c2', 'Pa', lower=0.0, lower_inclusive=True)])\n"
        "register('test_linear_stress', stress=lambda E, c: c['k'] * E, params=[Parameter('k', 'Pa', lower=0.0)])\n")
    names = ml.load_file(f)
    assert names == ["test_linear_stress", "test_mooney_rivlin"]
    with pytest.raises(ValueError, match="already registered"):
        ml.load_file(f)
    empty = tmp_path / "empty.py"
    empty.write_text("x = 1\n")
    with pytest.raises(ValueError, match="registered no law"):
        ml.load_file(empty)
    # c2 = 0 reduces to neo-Hookean with mu = c1
    X, cells, _ = rectangle(2, 2)
    F, E, R = homogeneous(np.array([[1.2, 0.1], [0.0, 0.9]]), 0.0)
    out = []
    for law, params in (("test_mooney_rivlin", dict(c1=1e6, c2=0.0)), ("neo_hookean", dict(mu=1e6)),
                        ("test_linear_stress", dict(k=1e6))):
        s, m = build(X, cells, law=law, law_params=params)
        s.set_displacement(X @ (F - np.eye(3)).T)
        m.pull_displacement()
        out.append((stress_in_frame(m, R), m.strain_energy()))
        s.destroy()
    assert np.abs(out[0][0] - out[1][0]).max() <= 1e-12 * np.abs(out[1][0]).max()
    assert out[0][1] == pytest.approx(out[1][1], rel=1e-12)
    assert np.abs(out[2][0] - 1e6 * E[None]).max() <= 1e-12 * 1e6 * np.abs(E).max()
    assert np.isnan(out[2][1])


def test_truss_laws():
    """Truss law by name: 'linear' equals the default bar to round-off; 'bilinear' gives its
    analytic axial force beyond the knee; with no_compression its slack energy is constant."""
    L, l = 2.0, 2.1
    X = np.array([[0.0, 0, 0], [L, 0, 0]])
    cells = np.array([[0, 1]])
    eps = 0.5 * (l ** 2 - L ** 2) / L ** 2
    res = []
    for kw in (dict(E=1e11), dict(law="linear", law_params={"E": 1e11}),
               dict(law="bilinear", law_params=dict(E1=1e9, E2=1e11, eps_k=0.02), no_compression=True,
                    prestress=1e6)):
        s = Structure(X)
        t = s.add(Truss(cells, A=1e-4, density=7850.0, **kw))
        s.finalize()
        s.state.u[3] = l - L if s.state.n_owned == 2 else 0.0
        res.append((s.internal_force().copy(), t.axial_force()[0], t, s))
    assert np.array_equal(res[0][0], res[1][0]) and res[0][1] == res[1][1]
    S = 1e6 + 1e9 * 0.02 + 1e11 * (eps - 0.02)
    assert res[2][1] == pytest.approx(S * 1e-4 * l / L, rel=1e-12)
    assert res[2][2].stable_dt() == pytest.approx(L / np.sqrt((1e11 + 1e6) / 7850), rel=1e-14)
    t, s = res[2][2], res[2][3]
    energies = []
    for lc in (1.99, 1.9):             # both slack: S_pre + E1 eps < 0
        s.state.u[3] = lc - L if s.state.n_owned == 2 else 0.0
        t.pull_displacement()
        energies.append(t.strain_energy())
        assert np.all(s.internal_force() == 0.0) and t.axial_force()[0] == 0.0
    eps0 = -1e6 / 1e9
    assert energies[0] == energies[1] == pytest.approx(1e-4 * L * (1e6 * eps0 + 0.5e9 * eps0 ** 2), rel=1e-9)
    for r in res:
        r[3].destroy()
