"""The near-rock interface gather (coupling.interface.NetInterface.track) gives the same
coupled run, bit for bit, as gathering every interface node each step; so does writing only
the changed force rows (NetInterface.push_rows) instead of every interface node."""
import os

import numpy as np

from coupling.scene import load_scene
from coupling.simulation import Simulation

SCENE = os.path.join(os.path.dirname(__file__), "..", "demos", "sphere_on_net.toml")


def run(track, steps=900, sparse_push=True):
    sets = ["mesh.divisions=[24,24]", "output.plots=false", "output.xdmf=false", "time.end=1",
            "rock.0.position=[0.1,0.4,0.05]", "rock.0.velocity=[0,-5,0]"]
    sim = Simulation(load_scene(SCENE, sets), out=None)   # scenes track with the default margin
    if track:
        sim.interface.track(sim.dem, margin=0.1)
    else:
        sim.interface.untrack()                                # gather every node each step
    s, dem, itf = sim.structure, sim.dem, sim.interface
    if not sparse_push:
        itf.push_rows = lambda forces, rows: itf.push(forces)   # every node, every step
    touched = 0
    for _ in range(steps):
        f = sim.weak_step()
        touched = max(touched, int(np.count_nonzero(f.any(axis=1))))
    out = (s.displacement(), dem.pos.copy(), dem.vel.copy(), f.copy(), touched,
           itf.n_full_gathers, itf.n_near_gathers, len(getattr(itf, "_near", itf.nodes)), len(itf.nodes))
    sim.destroy()
    return out


def test_near_rock_gather_is_bit_identical():
    full = run(False)
    near = run(True)
    assert full[4] > 3                                  # the sphere pushed into the net
    for a, b in zip(full[:4], near[:4]):
        assert np.array_equal(a, b)
    assert near[6] > 0.9 * 900 and near[5] >= 2         # mostly restricted, rebuilt at least once
    assert near[7] < 0.5 * near[8]                      # and it gathered a minority of the nodes


def test_sparse_force_push_is_bit_identical():
    full = run(True, sparse_push=False)
    rows = run(True)
    assert full[4] > 3
    for a, b in zip(full[:4], rows[:4]):
        assert np.array_equal(a, b)
