"""contacts.csv ([output].contacts = true): per (rock, partner) contact force and cumulative
impulse. Velocity Verlet gives a rock exactly the impulse sum of F_k h of its contact forces,
so over a bounce that starts and ends in the run, m (v_end - v_0) - m g t = J to round-off."""
import os

import numpy as np
import pytest

from coupling.outputs import read_csv
from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUIET = ["output.plots=false", "output.xdmf=false", "output.progress=false", "output.contacts=true"]

DROP = """
[time]
end = 0.3
dt = 1e-5
[gravity]
vector = [0.0, -9.81, 0.0]
[output]
interval = 0.01
[dem]
young = 1.0e7
restitution = 0.5
friction = 0.4
[[rock]]
name = "ball"
radius = 0.1
mass = 5.0
position = [0.0, 0.3, 0.0]
velocity = [0.5, -2.0, 0.0]
angular_velocity = [0.0, 0.0, 3.0]
[[wall]]
name = "floor"
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
"""


def _run(scene, out, sets=()):
    sim = Simulation(load_scene(scene, QUIET + list(sets)), out=str(out))
    try:
        s = sim.run(progress=False)
        g = sim.dem.gravity.copy()
        m = sim.dem.mass.copy()
    finally:
        sim.destroy()
    return s, g, m


def test_sphere_dropped_on_a_plane_impulse_is_the_momentum_change(tmp_path):
    p = tmp_path / "drop.toml"
    p.write_text(DROP)
    s, g, m = _run(str(p), tmp_path / "out")
    J = np.array(s["contact_impulses"]["ball|floor"])
    v0 = np.array([0.5, -2.0, 0.0])
    v1 = np.array(s["final_velocities"]["ball"])
    assert J[1] > m[0] * 2.0                             # it bounced (more than the incoming momentum)
    dp = m[0] * (v1 - v0) - m[0] * g * s["simulated_s"]
    assert np.abs(J - dp).max() <= 1e-10 * np.linalg.norm(dp)
    assert J[0] < 0                                      # friction slowed the sliding
    c = read_csv(tmp_path / "out" / "contacts.csv")
    assert set(c["partner"]) == {"floor"} and set(c["rock"]) == {"ball"}
    F = np.array([c[k] for k in ("Fx", "Fy", "Fz")]).T
    assert F[:, 1].max() > 10 * m[0] * 9.81             # the rows caught the impact
    assert np.abs(F[-1]).max() == 0.0                    # free at the end, J kept
    assert np.abs(np.array([c[k][-1] for k in ("Jx", "Jy", "Jz")]) - J).max() <= 1e-8 * np.linalg.norm(J)


@pytest.mark.parametrize("dashpot", ["explicit", "implicit"])
def test_sphere_on_net_partner_force_is_minus_the_node_forces(tmp_path, dashpot):
    """The net's share = minus the sum of the forces on the nodes at every step (the DEM's
    node forces, plus with the implicit net dashpot the dashpots' -F n, whose +F n the rock
    gets as an impulse: rock_dashpot_force), and it is the whole contact force on the rock
    (its only partner); in a run, the rock's momentum change is J_net + m g t."""
    scene = os.path.join(ROOT, "demos", "sphere_on_net.toml")
    mode = [f"coupling.net_dashpot={dashpot}"]
    sim = Simulation(load_scene(scene, QUIET + ["mesh.divisions=[10,10]"] + mode), out=None)
    dem = sim.dem
    ts = dem.triangle_sets[sim.net_set]
    seen = 0
    try:
        for _ in range(int(0.3 / sim.dt)):
            sim.weak_step()
            parts = dem.partner_forces()
            fd = ts.rock_dashpot_force[0] if len(ts.rock_dashpot_force) else np.zeros(3)
            fn = dem.triangle_node_forces(sim.net_set).sum(axis=0) - fd
            if parts:
                assert [(i, n) for i, n, _ in parts] == [(0, "net")]
                assert np.abs(parts[0][2] + fn).max() <= 1e-12 * np.abs(fn).max()
                contact = dem.force[0] - dem.mass[0] * dem.gravity + fd
                assert np.abs(parts[0][2] - contact).max() <= 1e-9 * np.abs(contact).max()
                seen += 1
            else:
                assert np.abs(fn).max() == 0.0
    finally:
        sim.destroy()
    assert seen > 100
    sim = Simulation(load_scene(scene, QUIET + ["mesh.divisions=[10,10]", "time.end=0.35"] + mode),
                     out=str(tmp_path / "out"))
    try:
        s = sim.run(progress=False)
        g, m, h = sim.dem.gravity.copy(), sim.dem.mass[0], sim.dt / sim.subcycles
        F_end = sim.dem.partner_forces()[0][2]
        fd = sim.dem.triangle_sets[sim.net_set].rock_dashpot_force
        F_end_verlet = F_end - (fd[0] if len(fd) else 0.0)
    finally:
        sim.destroy()
    J = np.array(s["contact_impulses"]["sphere|net"])
    dp = m * (np.array(s["final_velocities"]["sphere"]) - [0.0, -2.0, 0.0]) - m * g * s["simulated_s"]
    # the rock is still on the net at the end: J books its last contact force as F h, velocity
    # Verlet has given it h/2 of its own part so far (an impulse is given whole at the start)
    assert np.linalg.norm(F_end) > 100.0
    assert np.abs(J - dp - 0.5 * h * F_end_verlet).max() <= 1e-9 * np.linalg.norm(dp)
    c = read_csv(tmp_path / "out" / "contacts.csv")
    assert J[1] > m * 2.0 and set(c["partner"]) == {"net"}


def test_contacts_refused_with_strong_coupling(tmp_path):
    scene = os.path.join(ROOT, "demos", "sphere_on_net.toml")
    sim = Simulation(load_scene(scene, QUIET + ["coupling.scheme=\"strong\"", "time.end=0.01",
                                                "mesh.divisions=[4,4]"]), out=str(tmp_path / "o"))
    try:
        with pytest.raises(SceneError, match="contacts"):
            sim.run(progress=False)
    finally:
        sim.destroy()


TWO = """
[time]
end = 0.2
dt = 1e-5
[gravity]
vector = [0.0, 0.0, 0.0]
[output]
interval = 0.01
[dem]
young = 1.0e7
[[rock]]
name = "a"
radius = 0.1
mass = 5.0
position = [0.0, 0.0, 0.0]
velocity = [2.0, 0.1, 0.0]
[[rock]]
name = "b"
radius = 0.15
mass = 12.0
position = [0.4, 0.0, 0.0]
velocity = [-1.0, 0.0, 0.0]
"""


def test_rock_rock_impulses_are_equal_and_opposite(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text(TWO)
    s, g, m = _run(str(p), tmp_path / "out")
    Jab, Jba = (np.array(s["contact_impulses"][k]) for k in ("a|b", "b|a"))
    dva = np.array(s["final_velocities"]["a"]) - [2.0, 0.1, 0.0]
    dvb = np.array(s["final_velocities"]["b"]) - [-1.0, 0.0, 0.0]
    assert Jab[0] < -5.0                                 # they collided
    assert np.abs(Jab - m[0] * dva).max() <= 1e-10 * np.linalg.norm(Jab)
    assert np.abs(Jba - m[1] * dvb).max() <= 1e-10 * np.linalg.norm(Jab)
    assert np.abs(Jab + Jba).max() <= 1e-10 * np.linalg.norm(Jab)
