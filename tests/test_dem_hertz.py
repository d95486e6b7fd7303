"""Hertz-Mindlin contact law: Chung & Ooi (2011) benchmarks, restitution, energy bookkeeping."""
import math

import numpy as np
import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import (ContactMaterial, damping_ratio, gamma_thornton,
                               hertz_contact_duration, restitution_of_gamma)
from dem.system import DemSystem

RIGID = ContactMaterial(math.inf, 0.3, name="rigid wall")


def two_sphere_impact(E, nu, rho, R=0.010, v=10.0, steps_per_contact=4000):
    mat = ContactMaterial(E, nu, friction=0.0, restitution=1.0)
    s = DemSystem(gravity=(0, 0, 0))
    sph = Cluster.sphere(R, density=rho)
    gap = 1e-9
    s.add_rock(sph, mat, position=(-R - gap, 0, 0), velocity=(v, 0, 0))
    s.add_rock(sph, mat, position=(R + gap, 0, 0), velocity=(-v, 0, 0))
    m = sph.mass
    Es = 1.0 / (2 * (1 - nu ** 2) / E)
    dt = hertz_contact_duration(R / 2, Es, m / 2, 2 * v) / steps_per_contact
    return s, dt, lambda: (2 * R - (s.pos[1, 0] - s.pos[0, 0]), -s.force[0, 0])


def sphere_plane_impact(E, nu, rho, R=0.10, v=0.2, steps_per_contact=4000, e=1.0, mu=0.0):
    mat = ContactMaterial(E, nu, friction=mu, restitution=e)
    s = DemSystem(gravity=(0, 0, 0))
    sph = Cluster.sphere(R, density=rho)
    s.add_rock(sph, mat, position=(0, R + 1e-9, 0), velocity=(0, -v, 0))
    s.add_plane((0, 0, 0), (0, 1, 0), RIGID)
    Es = E / (1 - nu ** 2)
    dt = hertz_contact_duration(R, Es, sph.mass, v) / steps_per_contact
    return s, dt, lambda: (R - s.pos[0, 1], s.force[0, 1])


def run_contact(s, dt, probe, max_steps=200000):
    fmax = dmax = 0.0
    t_in = t_out = None
    forces = []
    for _ in range(max_steps):
        s.step(dt)
        d, f = probe()
        forces.append(f)
        if d > 0 and t_in is None:
            t_in = s.time - dt * 0.5  # crossing between the steps (resolution dt)
        if t_in is not None and d <= 0:
            t_out = s.time - dt * 0.5
            break
        fmax = max(fmax, f)
        dmax = max(dmax, d)
    return fmax, dmax, t_out - t_in, np.array(forces)


@pytest.mark.parametrize("name,E,nu,rho,F,d,tc", [
    ("glass", 4.8e10, 0.20, 2800.0, 10.70e3, 274.1e-6, 40.3e-6),
    ("limestone", 2.0e10, 0.25, 2500.0, 7.11e3, 368.3e-6, 54.2e-6),
])
def test_chung_ooi_1_two_spheres(name, E, nu, rho, F, d, tc):
    s, dt, probe = two_sphere_impact(E, nu, rho)
    fmax, dmax, tcon, _ = run_contact(s, dt, probe)
    assert fmax == pytest.approx(F, rel=0.01)
    assert dmax == pytest.approx(d, rel=0.01)
    assert tcon == pytest.approx(tc, rel=0.01)
    # elastic: both rebound with the impact speed
    assert s.vel[0, 0] == pytest.approx(-10.0, rel=1e-3)
    assert s.vel[1, 0] == pytest.approx(10.0, rel=1e-3)


def test_chung_ooi_2_sphere_on_rigid_plane():
    s, dt, probe = sphere_plane_impact(7.0e10, 0.33, 2700.0)
    fmax, dmax, tcon, _ = run_contact(s, dt, probe)
    assert fmax == pytest.approx(11.47e3, rel=0.01)
    assert dmax == pytest.approx(49.3e-6, rel=0.01)
    assert tcon == pytest.approx(726e-6, rel=0.01)


@pytest.mark.parametrize("e", [0.1, 0.2, 0.3, 0.5, 0.6, 0.7, 0.9])
def test_restitution_returned_and_dashpot_never_pulls(e):
    # the paper's soft rock (E_DE = 2e6 Pa) on a rigid plane at 12 m/s
    s, dt, probe = sphere_plane_impact(2e6, 0.25, 2500.0, R=0.1, v=12.0,
                                       steps_per_contact=1000, e=e)
    _, _, _, forces = run_contact(s, dt, probe)
    assert forces.min() >= 0.0
    # the force was clipped at zero before separation (the dashpot wanted to pull)
    if e < 0.9:
        assert np.count_nonzero(forces[:-1] == 0.0) > 0
    assert s.vel[0, 1] / 12.0 == pytest.approx(e, rel=0.01)


def test_restitution_map_matches_thornton_fit():
    # the polished map stays close to the published fit, and the ODE returns e
    for e in (0.1, 0.3, 0.6, 0.9):
        g = damping_ratio(e)
        assert abs(g - gamma_thornton(e)) / g < 0.01
        assert restitution_of_gamma(g) == pytest.approx(e, rel=1e-6)


def _bounce_energy_error(dt):
    mat = ContactMaterial(1e7, 0.25, friction=0.3, restitution=0.5)
    s = DemSystem()
    c = Cluster.from_spheres([[0, 0, 0], [0.2, 0.05, 0], [-0.1, 0.1, 0.1]], [0.1, 0.08, 0.09],
                             density=2500.0, resolution=60)
    s.add_rock(c, mat, position=(0, 0.3, 0), velocity=(3.0, -4.0, 1.0))
    s.add_plane((0, 0, 0), (0, 1, 0), RIGID)
    e0 = s.energy_balance()["total"]
    for _ in range(int(round(0.4 / dt))):
        s.step(dt)
    b = s.energy_balance()
    return e0, b, b["total"] - e0


def test_energy_balance_oblique_bounce_with_friction():
    # kinetic + potential + contact elastic + dissipated (dashpot + friction) is conserved up
    # to the O(dt) error of evaluating the dashpot with half-step velocities
    e0, b, err = _bounce_energy_error(2e-5)
    assert b["dissipated"] > 0.3 * e0               # a real loss happened (several bounces)
    assert abs(err) < 2e-3 * e0, err
    _, _, err2 = _bounce_energy_error(1e-5)
    assert abs(err2) < 0.6 * abs(err)               # first-order convergence of the balance
