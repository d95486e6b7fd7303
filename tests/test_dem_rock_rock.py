"""Rock-rock contacts: spheres of different rocks interact (with friction and history), spheres
of one rock never do; momentum and angular momentum of the pair are conserved exactly."""
import numpy as np

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem


def test_oblique_cluster_collision_conserves_momenta():
    mat = ContactMaterial(1e7, 0.25, friction=0.5, restitution=0.4)
    a = Cluster.from_spheres([[0, 0, 0], [0.2, 0.05, 0], [-0.1, 0.12, 0.08]], [0.12, 0.1, 0.09],
                             density=2500.0, resolution=60)
    b = Cluster.from_spheres([[0, 0, 0], [0.0, 0.22, 0.0], [0.1, -0.1, 0.1]], [0.11, 0.1, 0.1],
                             density=2000.0, resolution=60)
    s = DemSystem(gravity=(0, 0, 0))
    s.add_rock(a, mat, position=(-0.45, 0.05, 0.0), velocity=(4.0, 0.3, 0.2),
               angular_velocity=(0.0, 5.0, 20.0))
    s.add_rock(b, mat, position=(0.45, -0.05, 0.05), velocity=(-3.0, 0.0, -0.4),
               angular_velocity=(8.0, -3.0, 0.0))

    def momenta():
        p = (s.mass[:, None] * s.vel).sum(axis=0)
        L = s.angmom.sum(axis=0) + np.cross(s.pos, s.mass[:, None] * s.vel).sum(axis=0)
        return p, L

    s.step(1e-5)
    p0, L0 = momenta()
    e0 = s.kinetic_energy()
    touched = 0
    for _ in range(20000):
        s.step(1e-5)
        f0 = np.linalg.norm(s.force[0])
        touched += f0 > 0
        # equal and opposite forces; torques balance about the origin
        assert np.linalg.norm(s.force[0] + s.force[1]) <= 1e-12 * max(f0, 1.0)
    p, L = momenta()
    assert touched > 50                                  # they really collided
    assert np.linalg.norm(p - p0) <= 1e-10 * np.linalg.norm(p0)
    assert np.linalg.norm(L - L0) <= 1e-10 * np.linalg.norm(L0)
    assert s.kinetic_energy() < 0.95 * e0               # and lost energy (e < 1, friction)
    assert s.dissipated_friction > 0.0
    # the energy lost is what the dashpots and friction report, up to the O(dt) error
    b = s.energy_balance()
    assert abs(b["total"] - (e0 + 0.0)) < 2e-3 * e0
