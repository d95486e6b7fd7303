"""Contact properties of one body and the pair properties every contact law draws on.

A ContactMaterial belongs to a rock, a plane or a triangle set; a contact law
(dem.contact_laws) turns the two materials of a pair into its parameter row.  Effective moduli
E*, G* and the pair's friction and restitution are law-independent and live here.
All quantities SI: Pa, -.
"""
import math
from dataclasses import dataclass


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
