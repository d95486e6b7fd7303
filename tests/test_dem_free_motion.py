"""Free motion of rigid clusters: the parabola, angular momentum, and the tennis-racket flip."""
import numpy as np

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.quaternion import quat_matrix
from dem.system import DemSystem

ROCK = ContactMaterial(1e7, 0.25, friction=0.4, restitution=0.5)


def asymmetric_cluster():
    # three distinct principal moments (I1 < I2 < I3), overlapping spheres
    c = [[-0.3, 0, 0], [0.3, 0, 0], [0, 0.16, 0], [0, -0.16, 0], [0, 0, 0], [0.12, 0.05, 0.04]]
    r = [0.15, 0.15, 0.12, 0.12, 0.15, 0.1]
    return Cluster.from_spheres(c, r, density=2500.0, resolution=80)


def test_parabola_under_gravity():
    s = DemSystem(gravity=(0.0, -9.81, 0.0))
    x0 = np.array([1.0, 12.0, -3.0])
    v0 = np.array([0.5, 12.08, 10.01])
    s.add_rock(asymmetric_cluster(), ROCK, position=x0, velocity=v0,
               angular_velocity=(3.0, -22.0, 5.0))
    dt = 1e-3
    for _ in range(1500):
        s.step(dt)
    t = s.time
    exact = x0 + v0 * t + 0.5 * np.array([0.0, -9.81, 0.0]) * t * t
    v_exact = v0 + np.array([0.0, -9.81, 0.0]) * t
    assert np.abs(s.positions[0] - exact).max() <= 1e-10 * np.abs(exact).max()
    assert np.abs(s.velocities[0] - v_exact).max() <= 1e-10 * np.abs(v_exact).max()


def test_spinning_cluster_keeps_angular_momentum():
    s = DemSystem()
    s.add_rock(asymmetric_cluster(), ROCK, position=(0, 0, 0), angular_velocity=(4.0, 10.0, -7.0))
    L0 = s.angular_momenta[0]
    for _ in range(4000):
        s.step(1e-4)
    L = s.angular_momenta[0]
    assert np.linalg.norm(L - L0) <= 1e-12 * np.linalg.norm(L0)
    # and the angular velocity really changed (the body is tumbling, not a trivial spin)
    assert np.linalg.norm(s.angular_velocities[0] - np.array([4.0, 10.0, -7.0])) > 1.0


def test_tennis_racket_flip_conserves_energy_and_momentum():
    cl = asymmetric_cluster()
    I1, I2, I3 = cl.inertia
    assert I1 < 0.9 * I2 and I2 < 0.9 * I3
    s = DemSystem(gravity=(0, 0, 0))
    # spin at 22 rad/s about the intermediate axis, slightly perturbed
    wb = np.array([0.05, 22.0, 0.05])
    # world angular velocity = principal axes (cluster.rotation) times body components
    s.add_rock(cl, ROCK, position=(0, 0, 0), angular_velocity=cl.rotation @ wb)
    E0 = 0.5 * np.sum(cl.inertia * wb ** 2)
    L0 = s.angular_momenta[0]
    dt = 5e-5
    n = int(round(10.0 / dt))
    w2 = np.empty(n // 20)
    e_err = 0.0
    l_err = 0.0
    for k in range(n):
        s.step(dt)
        if k % 20 == 0:
            R = quat_matrix(s.quat[0])
            wbody = R.T @ s.omega[0]
            w2[k // 20] = wbody[1]
            e = 0.5 * np.sum(cl.inertia * wbody ** 2)
            e_err = max(e_err, abs(e - E0) / E0)
            l_err = max(l_err, np.linalg.norm(s.angmom[0] - L0) / np.linalg.norm(L0))
    flips = np.count_nonzero(np.diff(np.sign(w2)) != 0)
    print(f"flips {flips}, energy error {e_err:.2e}, momentum error {l_err:.2e}")
    assert flips >= 2, flips
    assert e_err < 1e-5, e_err
    assert l_err < 1e-5, l_err
