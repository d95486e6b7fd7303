"""Hertz-Mindlin spring-dashpot contact law (HM+D) and its parameters.

Normal force (on the sphere, along the contact normal n that points towards it)::

    F_n = max(0, 4/3 E* sqrt(R*) delta^1.5 + c_n * d(delta)/dt),
    k_n = 2 E* sqrt(R* delta),   c_n = 2 gamma sqrt(m* k_n)

so the dashpot never pulls: the total normal force is clipped at zero.  The damping ratio gamma
comes from the coefficient of restitution e through the fit of Thornton, Cummins & Cleary (2013,
Powder Technol. 233, appendix B), which is derived for exactly this clipped Hertzian law; the
fit is then polished by a few secant steps on the contact ODE integrated numerically
(`restitution_of_gamma`), so the map returns e to about 1e-6 (checked in the tests by a full DEM
impact).

Tangential force: an incremental spring k_t = 8 G* sqrt(R* delta) on the accumulated tangential
displacement xi (kept per contact pair in world coordinates, projected and rescaled onto the
current tangent plane every step so that it follows the contact frame), limited by Coulomb's
law |F_t| <= mu F_n.  No tangential dashpot: the friction slip is the only tangential loss.

All quantities SI: Pa, m, kg, s, N.
"""
import math
from dataclasses import dataclass

import numba

# Thornton, Cummins & Cleary (2013), appendix B: alpha(e) for the clipped Hertzian dashpot.
_THORNTON_H = (-6.918798, -16.41105, 146.8049, -796.4559, 2928.711, -7206.864, 11494.29,
               -11342.18, 6276.757, -1489.915)


@dataclass(frozen=True)
class ContactMaterial:
    """Contact properties of one body (rock, plane, triangle set).

    young: Young's modulus E in Pa (> 0; ``math.inf`` for a rigid wall).
    poisson: Poisson ratio nu in (-1, 0.5).
    friction: Coulomb coefficient mu >= 0, or None (the partner's value is used).
    restitution: coefficient of restitution e in (0, 1], or None (the partner's value is used).

    A pair uses E* and G* from both bodies and the smaller of the two friction and restitution
    values given (a wall that leaves them None takes the rock's).
    """
    young: float
    poisson: float
    friction: float | None = None
    restitution: float | None = None
    name: str = "material"

    def __post_init__(self):
        if not (self.young > 0):
            raise ValueError(f"{self.name}: Young's modulus {self.young} must be > 0")
        if not (-1.0 < self.poisson < 0.5):
            raise ValueError(f"{self.name}: Poisson ratio {self.poisson} must be in (-1, 0.5)")
        if self.friction is not None and not (self.friction >= 0 and math.isfinite(self.friction)):
            raise ValueError(f"{self.name}: friction {self.friction} must be >= 0")
        if self.restitution is not None and not (0.0 < self.restitution <= 1.0):
            raise ValueError(f"{self.name}: restitution {self.restitution} must be in (0, 1]")

    @property
    def shear(self):
        """Shear modulus G = E / (2 (1 + nu)) in Pa."""
        return self.young / (2.0 * (1.0 + self.poisson))


def effective_young(m1: ContactMaterial, m2: ContactMaterial) -> float:
    """E* = 1 / ((1-nu1^2)/E1 + (1-nu2^2)/E2) in Pa (a rigid body contributes 0)."""
    s = 0.0
    for m in (m1, m2):
        if math.isfinite(m.young):
            s += (1.0 - m.poisson ** 2) / m.young
    if s == 0.0:
        raise ValueError(f"contact {m1.name}-{m2.name}: both bodies rigid, E* undefined")
    return 1.0 / s


def effective_shear(m1: ContactMaterial, m2: ContactMaterial) -> float:
    """G* = 1 / ((2-nu1)/G1 + (2-nu2)/G2) in Pa (a rigid body contributes 0)."""
    s = 0.0
    for m in (m1, m2):
        if math.isfinite(m.young):
            s += (2.0 - m.poisson) / m.shear
    if s == 0.0:
        raise ValueError(f"contact {m1.name}-{m2.name}: both bodies rigid, G* undefined")
    return 1.0 / s


def pair_friction_restitution(m1: ContactMaterial, m2: ContactMaterial):
    """(mu, e) of a pair: the smaller of the values given; at least one must give each."""
    mus = [m.friction for m in (m1, m2) if m.friction is not None]
    es = [m.restitution for m in (m1, m2) if m.restitution is not None]
    if not mus:
        raise ValueError(f"contact {m1.name}-{m2.name}: no friction coefficient given")
    if not es:
        raise ValueError(f"contact {m1.name}-{m2.name}: no restitution coefficient given")
    return min(mus), min(es)


def gamma_thornton(e: float) -> float:
    """Damping ratio gamma for restitution e from the Thornton et al. (2013) fit (no polish)."""
    if not (0.0 < e <= 1.0):
        raise ValueError(f"restitution {e} must be in (0, 1]")
    if e == 1.0:
        return 0.0
    alpha = 0.0
    for h in reversed(_THORNTON_H):
        alpha = e * (h + alpha)
    return math.sqrt(1.0 / (1.0 - (1.0 + e) ** 2 * math.exp(alpha)) - 1.0)


@numba.njit(cache=True)
def restitution_of_gamma(gamma):
    """Restitution of the clipped Hertzian dashpot with damping ratio gamma.

    Integrates the dimensionless contact ODE x'' = -x^1.5 - 2 gamma sqrt(1.5) x^0.25 x'
    (units: delta scaled by the maximum elastic overlap's scale, time by the Hertz time) with
    RK4 from x=0, x'=1 until the (clipped) force vanishes with x' < 0; e = -x'_end.
    The law scales so that e depends on gamma only (independent of speed, mass, E*, R*).
    """
    # m x'' = -(4/3)E sqrt(R) x^1.5 - 2 gamma sqrt(m 2E sqrt(R x)) x'. Scale x = X*L, t = T*tau
    # with v0 = L/tau and (4/3)E sqrt(R) L^1.5 tau^2 / (m L) = 1: x'' = -X^1.5 - g X^0.25 X'
    # where g = 2 gamma sqrt(2 E sqrt(R) L^0.5 tau^2 / m) = 2 gamma sqrt(1.5).
    g = 2.0 * gamma * math.sqrt(1.5)
    h = 2.0e-4
    x = 0.0
    v = 1.0
    for _ in range(10_000_000):
        # RK4 on (x, v) with the clipped acceleration
        k1x = v
        k1v = _acc(x, v, g)
        k2x = v + 0.5 * h * k1v
        k2v = _acc(x + 0.5 * h * k1x, k2x, g)
        k3x = v + 0.5 * h * k2v
        k3v = _acc(x + 0.5 * h * k2x, k3x, g)
        k4x = v + h * k3v
        k4v = _acc(x + h * k3x, k4x, g)
        xn = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if xn <= 0.0:
            # separation between steps: interpolate the crossing linearly in x
            s = x / (x - xn)
            return -(v + s * (vn - v))
        if vn < 0.0 and _acc(xn, vn, g) == 0.0:
            # force clipped to zero: free flight from here at constant speed
            return -vn
        x = xn
        v = vn
    return -v


@numba.njit(cache=True)
def _acc(x, v, g):
    if x <= 0.0:
        return 0.0
    a = -x ** 1.5 - g * x ** 0.25 * v
    return a if a < 0.0 else 0.0


_GAMMA_CACHE = {}


def damping_ratio(e: float) -> float:
    """Damping ratio gamma (c_n = 2 gamma sqrt(m* k_n)) that yields restitution e.

    Thornton et al. (2013) fit, polished by secant steps on `restitution_of_gamma` so that the
    clipped Hertzian contact returns e to ~1e-6.  Raises ValueError if e is not in (0, 1].
    """
    if not (0.0 < e <= 1.0):
        raise ValueError(f"restitution {e} must be in (0, 1]")
    if e == 1.0:
        return 0.0
    key = float(e)
    if key in _GAMMA_CACHE:
        return _GAMMA_CACHE[key]
    g0 = gamma_thornton(e)
    g1 = g0 * 1.01 + 1e-6
    f0 = restitution_of_gamma(g0) - e
    f1 = restitution_of_gamma(g1) - e
    for _ in range(20):
        if abs(f1) < 1e-9 or f1 == f0:
            break
        g2 = max(g1 - f1 * (g1 - g0) / (f1 - f0), 1e-12)
        g0, f0 = g1, f1
        g1, f1 = g2, restitution_of_gamma(g2) - e
    _GAMMA_CACHE[key] = g1
    return g1


@numba.njit(cache=True)
def hm_tangential(fn, sq, vt0, vt1, vt2, n0, n1, n2, xi, Gs, mu, dt):
    """Mindlin tangential spring with Coulomb limit mu * fn (fn >= 0, N), sq = sqrt(R* delta)
    (m); the other arguments as in `hm_force` (xi updated in place).
    Returns (Ft0, Ft1, Ft2, dissipated_friction, stored tangential energy) (N, J)."""
    # tangential spring: follow the contact frame (project, keep the length), then accumulate
    x0 = xi[0]
    x1 = xi[1]
    x2 = xi[2]
    old = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if old > 0.0:
        p = x0 * n0 + x1 * n1 + x2 * n2
        x0 -= p * n0
        x1 -= p * n1
        x2 -= p * n2
        new = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if new > 0.0:
            s = old / new
            x0 *= s
            x1 *= s
            x2 *= s
    x0 += vt0 * dt
    x1 += vt1 * dt
    x2 += vt2 * dt
    kt = 8.0 * Gs * sq
    f0 = -kt * x0
    f1 = -kt * x1
    f2 = -kt * x2
    ft = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    lim = mu * fn
    if ft > lim:
        # slip: the spring is cut back to the Coulomb limit
        if ft > 0.0:
            s = lim / ft
            f0 *= s
            f1 *= s
            f2 *= s
        ft = lim
        x0 = -f0 / kt
        x1 = -f1 / kt
        x2 = -f2 / kt
    xi[0] = x0
    xi[1] = x1
    xi[2] = x2
    # tangential energy bookkeeping: work put into the spring minus the change of its stored
    # energy is the friction dissipation.  This also books the energy the incremental spring
    # gains or loses when k_t changes with the overlap, so the balance closes exactly.
    e_t = 0.5 * ft * ft / kt
    d_t = -(f0 * vt0 + f1 * vt1 + f2 * vt2) * dt - (e_t - xi[3])
    xi[3] = e_t
    return f0, f1, f2, d_t, e_t


@numba.njit(cache=True)
def hm_force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, Es, Gs, ms, gamma, mu, dt):
    """One Hertz-Mindlin contact evaluation.

    delta: overlap (m, > 0); rate: d(delta)/dt (m/s, > 0 while approaching);
    vt*: tangential relative velocity of the body the force acts on (m/s);
    n*: unit normal pointing towards that body; xi: (4,) contact history, updated in place:
    xi[:3] tangential spring vector (m), xi[3] its stored energy (J); R, Es, Gs, ms: R*, E*, G*, m*; gamma: damping ratio; mu: friction; dt: step (s).
    Returns (F_n, Ft0, Ft1, Ft2, dissipated_normal, dissipated_friction, elastic_energy) with
    F_n >= 0 the normal force magnitude along n and Ft the tangential force (N, J).
    """
    sq = math.sqrt(R * delta)
    kn = 2.0 * Es * sq
    fe = (2.0 / 3.0) * kn * delta          # = 4/3 E* sqrt(R) delta^1.5
    fn = fe + 2.0 * gamma * math.sqrt(ms * kn) * rate
    if fn < 0.0:
        fn = 0.0                           # a dashpot never pulls
    d_n = (fn - fe) * rate * dt            # >= 0 in both branches
    f0, f1, f2, d_t, e_t = hm_tangential(fn, sq, vt0, vt1, vt2, n0, n1, n2, xi, Gs, mu, dt)
    e_el = 0.4 * fe * delta + e_t
    return fn, f0, f1, f2, d_n, d_t, e_el


def hertz_contact_duration(R_eff, E_eff, m_eff, speed):
    """Elastic Hertz contact duration t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) in s."""
    if speed <= 0:
        return math.inf
    return 2.868265 * (m_eff ** 2 / (R_eff * E_eff ** 2 * speed)) ** 0.2


def hertz_max_overlap(R_eff, E_eff, m_eff, speed):
    """Elastic Hertz maximum overlap (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) in m."""
    return (15.0 * m_eff * speed ** 2 / (16.0 * E_eff * math.sqrt(R_eff))) ** 0.4


def hertz_peak_force(R_eff, E_eff, m_eff, speed):
    """Elastic Hertz peak force 4/3 E* sqrt(R*) delta_max^1.5 in N."""
    d = hertz_max_overlap(R_eff, E_eff, m_eff, speed)
    return 4.0 / 3.0 * E_eff * math.sqrt(R_eff) * d ** 1.5
