"""T092 with DEM set A on a coarse version of the barrier (1 m net elements): the paper's
qualitative findings (section 5, Fig. 12-15)."""
import os

import numpy as np

from coupling.outputs import read_csv
from coupling.scene import load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_t092_set_a_is_slowed_spins_back_and_lands_near(tmp_path):
    sc = load_scene(os.path.join(ROOT, "demos", "t092.toml"),
                    ["barrier.mesh_size=1.0", "time.end=1.2", "output.plots=false", "output.xdmf=false"])
    sim = Simulation(sc, out=str(tmp_path))
    summary = sim.run(progress=False)
    z_net = sim.X[sim.groups["post_heads"][1], 2].mean()         # the barrier (net plane) [m]
    sim.destroy()
    r = read_csv(str(tmp_path / "rocks.csv"))
    t, y, z = (np.array(r[k]) for k in ("t", "y", "z"))
    vz, wx = np.array(r["vz"]), np.array(r["wx"])
    ground = int(np.argmax(y < 0.65))                              # first touch of the ground
    assert ground > 0
    in_contact = t < t[ground]
    # slowed horizontally: v_z falls from 10 m/s to a fraction of it
    assert vz[0] > 10.0 and vz[in_contact].min() < 0.5 * vz[0]
    # stops spinning and spins the other way while on the net (Fig. 13-14): +22 -> < 0
    assert wx[0] == 22.0 and wx[in_contact].min() < -2.0
    # lands about a third as far from the barrier as the free-falling rock (eq. 18: 7.6 m
    # from the impact point, i.e. 0.6 + 7.6 m in z)
    g = 9.81
    t_ff = (-12.08 + np.sqrt(12.08 ** 2 + 2 * g * 12.0)) / g
    free = 0.6 + 10.01 * t_ff - z_net
    ours = z[ground] - z_net
    assert 0.2 < ours / free < 0.5
    assert summary["max_energy_balance_error"] < 0.01
