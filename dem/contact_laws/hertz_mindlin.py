"""Hertz-Mindlin spring-dashpot contact law (HM+D): the default contact law.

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

Pair parameter row: [E*, G*, gamma, mu].  All quantities SI: Pa, m, kg, s, N.
"""
import math

import numba

from ..contact_material import effective_shear, effective_young, pair_friction_restitution
from . import ContactLaw, LawFunctions
from .coulomb_spring import coulomb_spring

# Thornton, Cummins & Cleary (2013), appendix B: alpha(e) for the clipped Hertzian dashpot.
_THORNTON_H = (-6.918798, -16.41105, 146.8049, -796.4559, 2928.711, -7206.864, 11494.29,
               -11342.18, 6276.757, -1489.915)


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
    """Mindlin tangential spring k_t = 8 G* sqrt(R* delta) with Coulomb limit mu * fn (fn >= 0,
    N), sq = sqrt(R* delta) (m); the other arguments as in `hm_force` (xi updated in place).
    Returns (Ft0, Ft1, Ft2, dissipated_friction, stored tangential energy) (N, J)."""
    return coulomb_spring(fn, 8.0 * Gs * sq, vt0, vt1, vt2, n0, n1, n2, xi, mu, dt)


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


# ---- the law's functions as the kernels call them (par = [E*, G*, gamma, mu])
@numba.njit(cache=True)
def force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, ms, par, dt):
    """`hm_force` with the pair's parameter row (dem.contact_laws.LawFunctions.force)."""
    return hm_force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, par[0], par[1], ms, par[2],
                    par[3], dt)


# The triangle kernel's pieces.  They evaluate the same formulas as hm_force in the operation
# order the triangle kernel has always used (so its results are unchanged bit for bit).
@numba.njit(cache=True)
def elastic_force(delta, R, par):
    """Hertz force 4/3 E* sqrt(R*) delta^1.5 (N)."""
    return (4.0 / 3.0) * par[0] * math.sqrt(R) * delta * math.sqrt(delta)


@numba.njit(cache=True)
def elastic_energy(fe, delta, R, par):
    """Hertz potential 2/5 F_e delta (J)."""
    return 0.4 * fe * delta


@numba.njit(cache=True)
def damped_normal(fe, delta, rate, R, ms, par):
    """F_e + c_n rate with c_n = 2 gamma sqrt(m* k_n), k_n = 2 E* sqrt(R* delta), clipped at 0
    (a dashpot never pulls), N."""
    sq = math.sqrt(R * delta)
    fn = fe + 2.0 * par[2] * math.sqrt(ms * 2.0 * par[0] * sq) * rate
    if fn < 0.0:
        fn = 0.0
    return fn


@numba.njit(cache=True)
def has_dashpot(par):
    return par[2] > 0.0


@numba.njit(cache=True)
def patch_dashpot(F, rate, R, ms, par):
    """2 gamma sqrt(m* k_b) rate (N), k_b the Hertz stiffness at the overlap carrying F."""
    Es = par[0]
    db = (F / ((4.0 / 3.0) * Es * math.sqrt(R))) ** (2.0 / 3.0)
    kb = 2.0 * Es * math.sqrt(R * db)
    return 2.0 * par[2] * math.sqrt(ms * kb) * rate


@numba.njit(cache=True)
def tangential_force(fn, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par, dt):
    """`hm_tangential` at overlap delta (m)."""
    return hm_tangential(fn, math.sqrt(R * delta), vt0, vt1, vt2, n0, n1, n2, xi, par[1],
                         par[3], dt)


class HertzMindlin(ContactLaw):
    """Hertz-Mindlin with the clipped Hertzian dashpot (the module docstring); no parameters
    of its own: E*, G* from the materials, gamma from the pair's restitution, mu its friction."""
    name = "hertz_mindlin"
    n_params = 4
    functions = LawFunctions(force, elastic_force, elastic_energy, damped_normal, has_dashpot,
                             patch_dashpot, tangential_force)

    def pair_params(self, m1, m2):
        """[E*, G*, gamma, mu] of a material pair."""
        mu, e = pair_friction_restitution(m1, m2)
        return [effective_young(m1, m2), effective_shear(m1, m2), damping_ratio(e), mu]

    def contact_duration(self, m1, m2, R, ms, speed):
        return hertz_contact_duration(R, effective_young(m1, m2), ms, speed)

    def peak_stiffness(self, m1, m2, R, ms, speed):
        """k_n = 2 E* sqrt(R* delta_max) at the elastic peak overlap (N/m)."""
        Es = effective_young(m1, m2)
        dmax = hertz_max_overlap(R, Es, ms, speed)
        return 2.0 * Es * math.sqrt(R * dmax)

    def node_contact_spring(self, rock, net, R, m_rock, speed, overlap):
        Es = effective_young(rock, net)
        k = 2.0 * Es * math.sqrt(R * max(hertz_max_overlap(R, Es, m_rock, speed), overlap))
        return k, 2.0 * damping_ratio(rock.restitution) * math.sqrt(m_rock * k)

    def node_contact_dt(self, rock, net, R, m_rock, m_node, speed, overlap):
        Es = effective_young(rock, net)
        # a rock that starts overlapping the net is at least that deep in contact
        d = max(hertz_max_overlap(R, Es, m_rock, speed), overlap)
        k = 2.0 * Es * math.sqrt(R * d)
        omega = math.sqrt(k * (1.0 / m_rock + 1.0 / m_node))
        # the contact dashpot c = 2 gamma sqrt(m_rock k) acts on a node far lighter than the
        # rock: its damping ratio on the node-contact mode is large, and the explicit step
        # shrinks to (2/omega)(sqrt(1 + xi^2) - xi) (the notes' damped limit)
        m_eff = 1.0 / (1.0 / m_rock + 1.0 / m_node)
        xi = damping_ratio(rock.restitution) * math.sqrt(m_rock / m_eff)
        return 2.0 / omega * (math.sqrt(1.0 + xi * xi) - xi)
