"""The coupled loop: momentum, angular momentum, DEM-only scenes without dolfinx, ranks."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from coupling.scene import load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def free_floating(tmp_path, extra=()):
    """Sphere on an UNSUPPORTED net, no gravity: nothing external acts on rock + net."""
    text = open(SCENE).read().replace("[[support]]\ngroup = \"boundary\"\n", "")
    p = tmp_path / "free.toml"
    p.write_text(text)
    sc = load_scene(str(p), ["gravity.vector=[0,0,0]", "rock.0.position=[0.1,0.32,0.05]",
                             "rock.0.velocity=[0.5,-3,0.2]", "rock.0.angular_velocity=[2,1,-3]",
                             "dem.friction=0.4", "time.end=0.08", "output.plots=false",
                             "output.xdmf=false"] + list(extra))
    return Simulation(sc, out=str(tmp_path / "out"))


def net_momentum(s):
    st = s.state
    p = (st.m * st.v).reshape(-1, 3).sum(axis=0)          # half-step velocities
    x = (st.X[st.node_range[0]:st.node_range[1]] + st.u.reshape(-1, 3))
    xm = x - 0.5 * s._dt_last * st.v.reshape(-1, 3)         # positions at the half step
    L = np.cross(xm, (st.m * st.v).reshape(-1, 3)).sum(axis=0)
    return s.comm.allreduce(p), s.comm.allreduce(L)


def rock_momentum(dem, dt):
    """Rock momentum at the half step t_n+1/2 (leapfrog pairing with the net's velocities)."""
    F, T = dem.rock_force(0)
    m = dem.rocks[0][0].mass
    v_half = dem.vel[0] - 0.5 * dt * F / m
    x_half = dem.pos[0] - 0.5 * dt * v_half
    L_half = dem.angmom[0] - 0.5 * dt * T
    return m * v_half, np.cross(x_half, m * v_half) + L_half


def test_momentum_conserved_through_impact(tmp_path):
    """Linear momentum to 1e-8 (measured ~1e-15). Angular momentum: the rock's torque uses the
    same contact point P = sum w_i x_i at which the nodes receive -w_i F, so the pair's moment
    about any point cancels exactly and no overlap lever-arm error arises (the bound a
    sphere-centre or surface-point lever would allow, sum |F| delta dt, is not needed): we
    assert conservation to 1e-10 relative (measured ~5e-16)."""
    sim = free_floating(tmp_path)
    s, dem, dt = sim.structure, sim.dem, sim.dt
    P0 = dem.rocks[0][0].mass * dem.vel[0].copy()
    contact_steps, worst, L0, L_worst = 0, 0.0, None, 0.0
    for k in range(sim.n_steps):
        sim.weak_step()
        pn, Ln = net_momentum(s)
        pr, Lr = rock_momentum(dem, dt)
        worst = max(worst, np.linalg.norm(pn + pr - P0) / np.linalg.norm(P0))
        L0 = Ln + Lr if L0 is None else L0
        L_worst = max(L_worst, np.linalg.norm(Ln + Lr - L0) / np.linalg.norm(L0))
        contact_steps += bool(np.abs(dem.triangle_node_forces(sim.net_set)).sum() > 0)
    assert contact_steps > 20                       # it really hit the net (and slid: mu = 0.4)
    assert np.linalg.norm(pn) > 0.1 * np.linalg.norm(P0)     # and gave the net momentum
    assert worst <= 1e-8
    assert L_worst <= 1e-10
    sim.destroy()


def test_dem_only_scene_runs_without_dolfinx(tmp_path):
    blocker = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('dolfinx', 'petsc4py', 'ufl', 'ffcx', 'basix'):\n"
        "            raise ImportError('blocked: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "from coupling.cli import main\n"
        f"rc = main(['run', {os.path.join(ROOT, 'demos', 'rock_on_slope.toml')!r}, '--out', {str(tmp_path)!r},"
        " '--set', 'time.end=0.3', '--set', 'output.plots=false'])\n"
        "assert not any(m.split('.')[0] in ('dolfinx', 'petsc4py', 'ufl') for m in sys.modules), 'imported'\n"
        "sys.exit(rc)\n")
    r = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.load(open(tmp_path / "summary.json"))
    assert summary["steps"] == 6000 and summary["final_positions"]["T089"][1] < 6.0
