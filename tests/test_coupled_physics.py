"""Coupled rock-net physics: energy balance (elastic and damped) and static reactions."""
import os

import numpy as np
import pytest

from coupling.scene import load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
QUIET = ["output.plots=false", "output.xdmf=false"]


def run(tmp_path, sets):
    sim = Simulation(load_scene(SCENE, QUIET + sets), out=str(tmp_path))
    try:
        return sim.run(progress=False)
    finally:
        sim.destroy()


@pytest.mark.parametrize("sets", [
    ["dem.restitution=1.0", "dem.friction=0.0"],          # elastic, frictionless
    ["dem.restitution=1.0", "dem.friction=0.4"],          # elastic contact, Coulomb slip booked
])
def test_elastic_bounce_conserves_energy(tmp_path, sets):
    """No damping, e = 1: kinetic + strain + contact + gravity (+ friction work) constant
    within 1 % through two bounces (measured 1e-4 and 9e-4)."""
    s = run(tmp_path, ["time.end=1.0"] + sets)
    assert s["stopped"] is None and s["max_net_displacement"] > 0.1
    assert s["max_energy_balance_error"] <= 0.01


@pytest.mark.parametrize("sets", [["structure.damping=4.0"], ["dem.restitution=0.3"]])
def test_damped_bounce_balance_accounts_dissipation(tmp_path, sets):
    """With net damping or a strong contact dashpot the dissipated energy is accounted so that
    the balance error stays within 1 % (measured 2e-3 and 6e-3)."""
    s = run(tmp_path, ["time.end=1.0"] + sets)
    assert s["max_energy_balance_error"] <= 0.01


def test_rock_at_rest_reactions_equal_weights(tmp_path):
    """The sphere released onto the pinned, prestressed net is brought to rest by kinetic
    damping of the coupled system (all velocities zeroed at kinetic-energy peaks); the
    support reactions then equal rock weight + net weight within 0.1 %."""
    sim = Simulation(load_scene(SCENE, QUIET + ["time.end=1.0", "rock.0.position=[0.1,0.31,0.05]",
                                                "rock.0.velocity=[0,0,0]"]), out=None)
    s, dem = sim.structure, sim.dem
    ke_old, peaks = 0.0, 0
    for k in range(60000):
        sim.weak_step()
        ke = s.kinetic_energy_half() + dem.kinetic_energy()
        if ke < ke_old:
            s.state.v[:] = 0.0
            s._started = False
            dem.vel[:] = 0.0
            dem.angmom[:] = 0.0
            ke, peaks = 0.0, peaks + 1
        ke_old = ke
        if k > 2000 and k % 500 == 0 and np.linalg.norm(dem.vel[0]) < 1e-4:
            R = s.reactions()
            W = (s.total_mass() + dem.rocks[0][0].mass) * 9.81
            if abs(R[1] - W) <= 1e-4 * W:
                break
    R = s.reactions()
    W = (s.total_mass() + dem.rocks[0][0].mass) * 9.81
    assert peaks > 5
    assert abs(R[1] - W) <= 1e-3 * W
    assert np.hypot(R[0], R[2]) <= 1e-3 * W
    assert dem.pos[0, 1] < 0.31                       # it rests in the sag, on the net
    sim.destroy()
