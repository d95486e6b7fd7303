"""Time-step limits of the DEM.

The contact-law quantities come from the system's law (ContactLaw.contact_duration and
peak_stiffness); the figures below are Hertz-Mindlin's.
- Hertz contact duration t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) at the impact speed v, for the
  stiffest / shortest pairing of each rock (largest sphere radius, each partner: planes,
  triangle sets, other rocks); accuracy asks for >= 50 steps per contact (a warning is given
  below 20, see DemSystem.step).
- Rayleigh step dt_R = pi r sqrt(rho/G) / (0.1631 nu + 0.8766) of the smallest sphere (rho the
  rock's effective density), the classic DEM bound for wave transmission through particles;
  a fraction 0.3 of it is used.
- The explicit stability limit of the contact spring itself, 2/omega with omega^2 = k_n/m*
  at the maximum overlap (k_n = 2 E* sqrt(R* delta_max)), reported for completeness; for
  Hertz it is always looser than t_c/20.  The peak k_n per pairing is also reported
  ("contact_stiffness_max") because against light net nodes the coupled limit
  omega^2 = k_n (1/m_rock + sum_i w_i^2/m_i) can be the binding one (coupling's business).
The recommended dt is the smallest of t_c/steps_per_contact and 0.3 dt_R.
"""
import math


RAYLEIGH_FRACTION = 0.3


def _partners(system):
    """(label, rock index, rock material, partner material, m*, R* factor) for every pairing
    the system can have (the factor is 1 for walls, 1/2 for two equal spheres of two rocks)."""
    out = []
    for i, (c, mat, name) in enumerate(system.rocks):
        for p in system.planes:
            out.append((f"{name}-{p.name}", i, mat, p.material, c.mass, 1.0))
        for ts in system.triangle_sets:
            out.append((f"{name}-{ts.name}", i, mat, ts.material, c.mass, 1.0))
        for j, (c2, mat2, name2) in enumerate(system.rocks):
            if j > i:
                ms = c.mass * c2.mass / (c.mass + c2.mass)
                out.append((f"{name}-{name2}", i, mat, mat2, ms, 0.5))
    return out


def shortest_contact_duration(system, speed):
    """(t_c s, label) of the shortest contact of any pairing at approach speed (m/s)."""
    best = (math.inf, "none")
    law = system.law
    for label, i, m1, m2, ms, f in _partners(system):
        R = f * float(system.rocks[i][0].radii.max())
        tc = law.contact_duration(m1, m2, R, ms, speed)
        if tc < best[0]:
            best = (tc, label)
    return best


def recommended_time_step(system, impact_speed=None, steps_per_contact=50):
    """Recommended DEM time step (s) and a dict of the reasons.

    impact_speed (m/s): expected approach speed; default: the largest current rock speed
    (centre of mass plus omega times bounding radius), at least 1 m/s."""
    if not system.rocks:
        raise ValueError("DEM system has no rocks")
    if steps_per_contact < 20:
        raise ValueError(f"steps_per_contact {steps_per_contact} must be >= 20")
    if impact_speed is None:
        import numpy as np
        w = system.angular_velocities
        v = [float(np.linalg.norm(system.vel[i]) + np.linalg.norm(w[i]) *
                   system.rocks[i][0].bounding_radius) for i in range(len(system.rocks))]
        impact_speed = max(max(v), 1.0)
    if not (impact_speed > 0):
        raise ValueError(f"impact speed {impact_speed} must be > 0")
    reasons = {"impact_speed": impact_speed}
    tc, label = shortest_contact_duration(system, impact_speed)
    reasons["contact_duration"] = tc
    reasons["contact_pair"] = label
    reasons["dt_contact"] = tc / steps_per_contact
    dtr = math.inf
    for c, mat, name in system.rocks:
        r = float(c.radii.min())
        d = math.pi * r * math.sqrt(c.density / mat.shear) / (0.1631 * mat.poisson + 0.8766)
        dtr = min(dtr, d)
    reasons["rayleigh"] = dtr
    reasons["dt_rayleigh"] = RAYLEIGH_FRACTION * dtr
    # explicit stability of the stiffest contact spring at its peak overlap
    om = 0.0
    kmax = {}
    for label2, i, m1, m2, ms, f in _partners(system):
        R = f * float(system.rocks[i][0].radii.max())
        kn = system.law.peak_stiffness(m1, m2, R, ms, impact_speed)
        om = max(om, math.sqrt(kn / ms))
        kmax[label2] = kn
    reasons["dt_spring_stability"] = 2.0 / om if om > 0 else math.inf
    # peak normal contact stiffness (N/m) per pairing, for the coupled limit of a contact
    # spring on light net nodes: omega^2 = k (1/m_rock + sum_i w_i^2 / m_i)
    reasons["contact_stiffness_max"] = kmax
    dt = min(reasons["dt_contact"], reasons["dt_rayleigh"])
    reasons["dt"] = dt
    reasons["limited_by"] = "contact duration" if dt == reasons["dt_contact"] else "rayleigh"
    return dt, reasons
