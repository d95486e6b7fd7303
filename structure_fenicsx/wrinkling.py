"""Tension-field (wrinkling) modification of a membrane stress: a wire net carries no compression.

What is computed (all in UFL, in the element's material frame, Voigt {S11, S22, S12}), from
the plain 2nd PK stress S = S_pre + S_law(E) and the law's current tangent C = dS/d{E}:

1. Principal values s1 >= s2 of S, closed form for 2x2: m +- r, m = (S11+S22)/2,
   r = sqrt(((S11-S22)/2)^2 + S12^2). Taut (s2 >= 0): S unchanged.
2. Wrinkled (s2 < 0): the wrinkles run along the major direction n1; the membrane takes an
   extra, stress-free wrinkling strain w n2 (x) n2 across them, with w chosen so that the
   stress across the wrinkles vanishes, n2.S(E - w n2n2).n2 = 0. Linearised with the current
   tangent: w = s2 / C_nn, C_nn = {n2n2}.C.{n2n2}, and

        S_w = S - (s2 / C_nn) C {n2 (x) n2}.

   This is the modification of the stress-strain relation for wrinkled membranes of
   Nakashino & Natori (2005, AIAA J. 43(1):206-215, "Efficient modification scheme of
   stress-strain tensor for wrinkled membranes") in its one-step form, with the principal
   stress direction as the wrinkle direction (Roddeman et al. 1987, J. Appl. Mech. 54:884-892,
   mixed stress/strain criterion). For an isotropic linear law it is exact: S_w = E eps1 n1n1,
   the uniaxial tension field with the Poisson contraction released. The projector n2 (x) n2 =
   (s1 I - S)/(2 r) needs no eigenvector.
3. Positive part: S_w may keep a small shear in (n1, n2) for an anisotropic law (the principal
   stress and strain directions differ). The final stress is the positive part of S_w,
   sum_i <lambda_i> m_i m_i, in closed form lambda1 (S_w - lambda2 I)/(lambda1 - lambda2) when
   lambda2 < 0 < lambda1, so the minor principal stress is never negative, to round-off, for
   every law.
4. Slack (Roddeman's mixed criterion): the major principal Green-Lagrange strain <= 0, or equal
   biaxial compression (r below a round-off floor): S = 0.

Why this choice: the explicit scheme needs a stress without jumps. Steps 1-3 are continuous
(Lipschitz) in E: at s2 = 0 the correction vanishes, and the matrix positive part is
1-Lipschitz. For an isotropic linear law the slack switch is continuous too (the tension field
E eps1 vanishes with eps1). For an anisotropic law in an oblique state the one-step wrinkle
direction is approximate and the stress jumps at the slack switch by that error: measured on
the paper's net law with the strain along 30 deg to the material axes, uniaxial compressive
strain a gives, without the switch, up to 0.17 max(C) a (a fixed-point update of the
direction was tried and diverges near slack). Where the wrinkle direction follows the material
axes (0 or 90 deg) the scheme is exact and continuous. Only UFL conditionals on principal values are used, so the form compiles once,
keeps one quadrature point, and is differentiable by `ufl.derivative` (the static tangent).
An exact anisotropic tension field would iterate on the wrinkle angle (Nakashino & Natori's
full scheme); the positive part replaces that iteration at the price of a small energy
inconsistency for anisotropic laws.

Energy (the relaxed energy, Pipkin 1986, IMA J. Appl. Math. 36:85-99, to second order):
taut psi; wrinkled psi - s2^2 / (2 C_nn); slack additionally minus lambda1'^2 / (2 C'_mm),
with C'_mm the tangent along n1 with n2 relaxed. Exact for an isotropic linear law (the force is
then the gradient of this energy); for anisotropic laws the energy balance of a wrinkling run
carries an error of the order of the dropped shear.
"""
import ufl


def principal(S):
    """(s1, s2, r) of a Voigt stress {S11, S22, S12}: s1 >= s2, r = (s1 - s2)/2."""
    m = 0.5 * (S[0] + S[1])
    d = 0.5 * (S[0] - S[1])
    r = ufl.sqrt(d * d + S[2] * S[2])
    return m + r, m - r, r


def positive_part(S, tiny):
    """Positive part of a symmetric 2x2 tensor given in Voigt stress form {S11, S22, S12}."""
    s1, s2, r = principal(S)
    rs = ufl.max_value(r, tiny)
    mixed = (s1 / (2.0 * rs)) * ufl.as_vector([S[0] - s2, S[1] - s2, S[2]])
    zero = ufl.as_vector([0.0, 0.0, 0.0])
    return ufl.conditional(ufl.ge(s2, 0.0), S, ufl.conditional(ufl.le(s1, 0.0), zero, mixed))


def _minor_projector(T, tiny):
    """Voigt strain {p11, p22, 2 p12} of n2 (x) n2, n2 the minor principal direction of T."""
    t1, _, r = principal(T)
    rs = 2.0 * ufl.max_value(r, tiny)
    return ufl.as_vector([(t1 - T[0]) / rs, (t1 - T[1]) / rs, -2.0 * T[2] / rs])


def _modify(S, C, dE, tiny):
    """S_w = S - (n2.S.n2 / C_nn) C {n2 n2}: no stress across the direction n2."""
    CdE = C * dE
    Cnn = ufl.max_value(ufl.dot(dE, CdE), tiny)
    s_nn = ufl.dot(dE, S)
    return S - (s_nn / Cnn) * CdE, s_nn, Cnn, CdE


def tension_field(S, C, psi, eps, tiny):
    """Wrinkling-modified (stress, energy) from the plain Voigt stress S, the Voigt tangent
    C (3x3, S = C {E11, E22, 2E12} to first order), the energy density psi (or None) and the
    Voigt strain eps {E11, E22, 2E12}.

    tiny [Pa]: a round-off floor of the principal stress difference (equal-biaxial states)."""
    s1, s2, r = principal(S)
    dE = _minor_projector(S, tiny)
    Sw, s_nn, Cnn, CdE = _modify(S, C, dE, tiny)
    Sp = positive_part(Sw, tiny)
    zero = ufl.as_vector([0.0, 0.0, 0.0])
    wrinkled = ufl.lt(s2, 0.0)
    e_major, _, _ = principal(ufl.as_vector([eps[0], eps[1], 0.5 * eps[2]]))
    slack = ufl.Or(ufl.le(e_major, 0.0), ufl.lt(r, tiny))
    S_out = ufl.conditional(wrinkled, ufl.conditional(slack, zero, Sp), S)
    if psi is None:
        return S_out, None
    # relaxed energy to second order (see the module doc): psi(E - w n2n2) = psi - s_nn^2/(2 C_nn)
    dEm = ufl.as_vector([1.0 - dE[0], 1.0 - dE[1], -dE[2]])          # n1 (x) n1 = I - n2 (x) n2
    Cmm = ufl.dot(dEm, C * dEm) - ufl.dot(dEm, CdE) ** 2 / Cnn
    lam1 = ufl.dot(dEm, Sw)                                           # n1.S_w.n1
    psi_w = psi - 0.5 * s_nn * s_nn / Cnn
    psi_slack = psi_w - 0.5 * lam1 * lam1 / ufl.max_value(Cmm, tiny)
    psi_out = ufl.conditional(wrinkled, ufl.conditional(slack, psi_slack, psi_w), psi)
    return S_out, psi_out
