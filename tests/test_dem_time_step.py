"""Time-step advice: the recommended dt resolves the contact; a too large dt warns."""
import math
import warnings

import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial, hertz_contact_duration
from dem.system import DemSystem


def falling(E=2e6, v=12.0):
    s = DemSystem(gravity=(0, 0, 0))
    rock = ContactMaterial(E, 0.25, friction=0.4, restitution=0.6)
    s.add_rock(Cluster.sphere(0.1, mass=10.0), rock, position=(0, 0.1 + 1e-4, 0),
               velocity=(0, -v, 0))
    s.add_plane((0, 0, 0), (0, 1, 0), ContactMaterial(math.inf, 0.3))
    return s


def test_recommended_dt_and_reasons():
    s = falling(E=3e10, v=30.0)          # concrete-stiff rock at 30 m/s
    dt, why = s.recommended_time_step(impact_speed=30.0)
    tc = hertz_contact_duration(0.1, 3e10 / (1 - 0.25 ** 2), 10.0, 30.0)
    assert why["contact_duration"] == pytest.approx(tc, rel=1e-12)
    assert dt <= tc / 50 * (1 + 1e-12)
    assert why["dt_spring_stability"] > dt
    assert set(why) >= {"dt_contact", "dt_rayleigh", "limited_by", "contact_pair"}
    # at the recommended step the impact runs without a warning and without blowing up
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(400):
            s.step(dt)
    assert s.vel[0, 1] > 0


def test_too_large_dt_warns():
    s = falling(E=3e10, v=30.0)
    dt, why = s.recommended_time_step(impact_speed=30.0)
    with pytest.warns(UserWarning, match="resolves the .* contact .* by only"):
        for _ in range(50):
            s.step(why["contact_duration"] / 10)
