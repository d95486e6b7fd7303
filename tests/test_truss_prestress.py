"""Truss rest state: initial strain (prestress force) and unstretched length (elastic catenary)."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from structure_fenicsx.static_solver import solve
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss, line_load_forces

E, A, RHO = 2.1e11, 2.0e-3, 7850.0


def fixed_bar(n=3, L=6.0, **kw):
    X = np.zeros((n + 1, 3))
    X[:, 0] = np.linspace(0.0, L, n + 1)
    X[:, 1] = 0.3 * X[:, 0]                      # inclined: the force must not depend on the axis
    s = Structure(X)
    t = s.add(Truss(np.column_stack([np.arange(n), np.arange(1, n + 1)]), A=A, density=RHO, **kw))
    s.fix(np.arange(n + 1))
    s.finalize()
    return s, t


@pytest.mark.parametrize("eps0", [1e-3, -2e-4, 0.02])
def test_initial_strain_gives_prestress_force(eps0):
    s, t = fixed_bar(E=E, initial_strain=eps0)
    N = t.axial_force()
    assert np.allclose(N, E * A * eps0, rtol=1e-10, atol=0)
    # the nodal forces: an interior node is in equilibrium, an end carries N along the axis
    f = s.internal_force().reshape(-1, 3)
    d = np.array([1.0, 0.3, 0.0]) / math.hypot(1.0, 0.3)
    assert f[0] @ d == pytest.approx(-E * A * eps0, rel=1e-10)
    assert np.abs(f[1]).max() <= 1e-9 * abs(E * A * eps0)
    # the stored energy of the pre-strain, E A L eps0^2 / 2
    t.pull_displacement()
    assert t.strain_energy() == pytest.approx(0.5 * E * A * 6.0 * math.hypot(1, 0.3) * eps0 ** 2, rel=1e-9)
    s.destroy()


def test_initial_strain_with_a_registered_law():
    eps0, E1, E2, k = 3e-3, 1e10, 1e11, 1e-3
    s, t = fixed_bar(law="bilinear", law_params={"E1": E1, "E2": E2, "eps_k": k}, initial_strain=eps0)
    S = E1 * k + E2 * (eps0 - k)
    assert np.allclose(t.axial_force(), S * A, rtol=1e-10, atol=0)
    s.destroy()


def test_unstretched_length_force_from_rest_length():
    Lu = 0.99 * 6.0 * math.hypot(1.0, 0.3)
    s, t = fixed_bar(E=E, unstretched_length=Lu)
    lam = 1.0 / 0.99
    N_exact = E * A * 0.5 * (lam ** 2 - 1.0) * lam          # S A l / L_rest
    assert np.allclose(t.axial_force(), N_exact, rtol=1e-12)
    # mass is the rope's: rho A L_u
    assert s.total_mass() == pytest.approx(RHO * A * Lu, rel=1e-12)
    s.destroy()


def test_line_load_forces_sum_to_the_load():
    X = np.array([[[0.0, 0, 0], [3.0, 4.0, 0]], [[3.0, 4.0, 0], [3.0, 4.0, 2.0]]])
    f = line_load_forces(X, (0.0, -10.0, 1.0))
    assert np.allclose(f.sum(axis=(0, 1)), np.array([0.0, -10.0, 1.0]) * 7.0, rtol=1e-14)


# -- elastic catenary ---------------------------------------------------------------------
SPAN, LU, EC, AC, RC, G = 10.0, 10.5, 2.0e7, 1.0e-4, 7850.0, 9.81


def stretch(T):
    """lam with E A lam (lam^2 - 1) / 2 = T (the truss's St. Venant-Kirchhoff bar)."""
    hi = 2.0 + (2.0 * T / (EC * AC)) ** (1.0 / 3.0)
    return brentq(lambda l: EC * AC * l * (l * l - 1.0) / 2.0 - T, 1.0, hi, xtol=1e-15, rtol=1e-15)


def elastic_catenary():
    """(mid-span sag [m], horizontal tension H [N]) of a rope of unstretched length LU hung
    between two points SPAN apart at one height: with s the unstretched arc length from the
    middle, V = w s, T = sqrt(H^2 + V^2), dx/ds = lam(T) H/T, dy/ds = lam(T) V/T,
    w = rho A g per unstretched length (Irvine 1981 for this stress-strain law)."""
    w = RC * AC * G

    def half_span(H):
        return quad(lambda s: stretch(math.hypot(H, w * s)) * H / math.hypot(H, w * s), 0.0, LU / 2,
                    epsabs=1e-13, epsrel=1e-13)[0]
    H = brentq(lambda H: 2 * half_span(H) - SPAN, 1.0, 1e5, xtol=1e-13, rtol=1e-14)
    sag = quad(lambda s: stretch(math.hypot(H, w * s)) * w * s / math.hypot(H, w * s), 0.0, LU / 2,
               epsabs=1e-13, epsrel=1e-13)[0]
    return sag, H


def fe_sag(n):
    X = np.zeros((n + 1, 3))
    X[:, 0] = np.linspace(0.0, SPAN, n + 1)
    s = Structure(X)
    s.add(Truss(np.column_stack([np.arange(n), np.arange(1, n + 1)]), E=EC, A=AC, density=RC,
                unstretched_length=LU, name="rope"))
    s.fix([0, n])
    s.gravity = np.array([0.0, -G, 0.0])
    s.finalize()
    xi = X[:, 0] / SPAN
    U = np.zeros_like(X)
    U[:, 1] = -4.0 * 1.3 * xi * (1 - xi)          # a taut first guess (parabola, 1.3 m sag)
    s.set_displacement(U)
    ok, its, res = solve(s, tol=1e-12)
    assert ok
    Ud = s.displacement()
    Hx = -s.state.f_int.reshape(-1, 3)[0, 0]       # the support's pull along the span
    s.destroy()
    return -Ud[n // 2, 1], abs(Hx)


def test_rope_with_unstretched_length_sags_to_the_elastic_catenary():
    sag, H = elastic_catenary()
    errs, herr = [], []
    for n in (8, 16, 32):
        d, h = fe_sag(n)
        errs.append(abs(d - sag) / sag)
        herr.append(abs(h - H) / H)
    # second order in the element length (the lumped weight's polygon; measured sag errors
    # 6.7e-3, 1.7e-3, 4.2e-4, horizontal tension 5.0e-3, 1.3e-3, 3.1e-4)
    assert errs[2] < 1e-3 and herr[2] < 1e-3
    for e in (errs, herr):
        assert e[0] / e[1] > 3.5 and e[1] / e[2] > 3.5
    # the elasticity matters here: the inextensible catenary's sag differs by more
    c = brentq(lambda c: 2 * c * math.sinh(SPAN / (2 * c)) - LU, 0.5, 100.0)
    sag_inext = c * (math.cosh(SPAN / (2 * c)) - 1)
    assert abs(sag_inext - sag) > 10 * errs[2] * sag
