"""Linear spring-dashpot contact law (Cundall & Strack's linear model with a viscous dashpot).

Normal force (on the body, along the contact normal n that points towards it)::

    F_n = k_n delta + c_n d(delta)/dt,   c_n = 2 xi sqrt(m* k_n),
    xi = -ln e / sqrt(pi^2 + ln^2 e)     (so that e = exp(-pi xi / sqrt(1 - xi^2)))

The dashpot is not clipped: the contact is the damped oscillator m* delta'' + c_n delta' +
k_n delta = 0 while delta > 0, so it lasts pi / omega_d (omega_d = sqrt(k_n/m*) sqrt(1 - xi^2))
and returns exactly the restitution e, independent of the impact speed.  The price: near the
end of a damped contact F_n is slightly tensile (Coulomb's limit then uses max(F_n, 0)).
Tangential force: a spring k_t = tangential_ratio x k_n on the accumulated tangential
displacement, limited by mu max(F_n, 0) (dem.contact_laws.coulomb_spring).

Parameters ([dem] law_params): normal_stiffness k_n (N/m, required), tangential_ratio
k_t/k_n (default 2/7).  Per pair from the materials: e and mu (the smaller given, as for
Hertz-Mindlin); Young's moduli are not used.
Pair parameter row: [k_n, xi, k_t, mu].  SI units.
"""
import math

import numba

from ..contact_material import pair_friction_restitution
from . import ContactLaw, LawFunctions, finite_positive
from .coulomb_spring import coulomb_spring


def damping_ratio(e):
    """xi of the linear dashpot that gives restitution e in (0, 1]."""
    if not (0.0 < e <= 1.0):
        raise ValueError(f"restitution {e} must be in (0, 1]")
    ln = math.log(e)
    return -ln / math.sqrt(math.pi ** 2 + ln * ln)


@numba.njit(cache=True)
def elastic_force(delta, R, par):
    return par[0] * delta


@numba.njit(cache=True)
def elastic_energy(fe, delta, R, par):
    return 0.5 * fe * delta


@numba.njit(cache=True)
def damped_normal(fe, delta, rate, R, ms, par):
    return fe + 2.0 * par[1] * math.sqrt(ms * par[0]) * rate


@numba.njit(cache=True)
def has_dashpot(par):
    return par[1] > 0.0


@numba.njit(cache=True)
def patch_dashpot(F, rate, R, ms, par):
    return 2.0 * par[1] * math.sqrt(ms * par[0]) * rate


@numba.njit(cache=True)
def tangential_force(fn, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par, dt):
    return coulomb_spring(max(fn, 0.0), par[2], vt0, vt1, vt2, n0, n1, n2, xi, par[3], dt)


@numba.njit(cache=True)
def force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, ms, par, dt):
    fe = elastic_force(delta, R, par)
    fn = damped_normal(fe, delta, rate, R, ms, par)
    d_n = (fn - fe) * rate * dt
    f0, f1, f2, d_t, e_t = tangential_force(fn, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par,
                                            dt)
    return fn, f0, f1, f2, d_n, d_t, elastic_energy(fe, delta, R, par) + e_t


class LinearSpringDashpot(ContactLaw):
    """The linear spring-dashpot law (module docstring); parameters normal_stiffness (N/m)
    and tangential_ratio (-)."""
    name = "linear_spring_dashpot"
    n_params = 4
    functions = LawFunctions(force, elastic_force, elastic_energy, damped_normal, has_dashpot,
                             patch_dashpot, tangential_force)

    def __init__(self, normal_stiffness=None, tangential_ratio=2.0 / 7.0):
        if normal_stiffness is None:
            raise ValueError("law_params.normal_stiffness (N/m) is required")
        self.kn = finite_positive(normal_stiffness, "normal_stiffness")
        self.kt = self.kn * finite_positive(tangential_ratio, "tangential_ratio")

    def pair_params(self, m1, m2):
        mu, e = pair_friction_restitution(m1, m2)
        return [self.kn, damping_ratio(e), self.kt, mu]

    def contact_duration(self, m1, m2, R, ms, speed):
        """pi / omega_0 (s): the undamped contact, a little shorter than the damped one."""
        return math.pi / math.sqrt(self.kn / ms)

    def peak_stiffness(self, m1, m2, R, ms, speed):
        return self.kn

    def node_contact_spring(self, rock, net, R, m_rock, speed, overlap):
        return self.kn, 2.0 * damping_ratio(pair_friction_restitution(rock, net)[1]) * math.sqrt(m_rock * self.kn)

    def node_contact_dt(self, rock, net, R, m_rock, m_node, speed, overlap):
        omega = math.sqrt(self.kn * (1.0 / m_rock + 1.0 / m_node))
        m_eff = 1.0 / (1.0 / m_rock + 1.0 / m_node)
        xi = damping_ratio(pair_friction_restitution(rock, net)[1]) * math.sqrt(m_rock / m_eff)
        return 2.0 / omega * (math.sqrt(1.0 + xi * xi) - xi)
