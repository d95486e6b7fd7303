"""Time per coupled step: the 626 kg, 100-sphere T092 cluster hitting a ~5 000-triangle net,
beside the structure step and the DEM step measured separately on the same state.

Run: .venv/bin/python benchmarks/coupled_step.py [--n 50] [--steps 200] [--repeats 5] [--no-small]
     mpirun -n 2 .venv/bin/python benchmarks/coupled_step.py --n 158 --no-small   (50 000 triangles)
Prints medians over repeats (warm-up and JIT apart) and, last, one JSON line with
coupled_step_ms (interface gather restricted to the nodes near the rock, `NetInterface.track`),
coupled_step_full_gather_ms (every interface node gathered to every rank each step, as
`Simulation` does unless it calls `track`), structure_step_ms, dem_step_ms, ratio, triangles,
spheres, machine, ranks. Also the reference-code scale: a 200-triangle membrane and one sphere
(`small_*`). dt is 5e-5 s forced (time.force_dt): the figure is a cost per step; since the
contact-node limit got its dashpot term, the stable step of this scene is below 5e-5 s.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks._machine import machine, median_ms  # noqa: E402
from coupling.scene import load_scene  # noqa: E402
from coupling.simulation import Simulation  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def build(n, cluster=True, dt="5e-5"):
    """sphere_on_net with an n x n net; with `cluster`, the T092 cluster instead of the sphere,
    0.15 m above the net at 10 m/s."""
    path = SCENE
    sets = [f"mesh.divisions=[{n},{n}]", "time.end=1.0", "output.plots=false", "output.xdmf=false",
            f"time.dt={dt}", "rock.0.velocity=[0,-10,0]"] + (["time.force_dt=true"] if dt != "auto" else [])
    if cluster:
        text = open(SCENE).read().replace("radius = 0.3\nmass = 100.0",
                                          "cluster = \"meshes/clusters/t092.csv\"\nmass = 626.0")
        path = os.path.join(ROOT, "out", "bench_cluster_on_net.toml")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text)
        sets.append("rock.0.position=[0.1,0.45,0.05]")
    return Simulation(load_scene(path, sets), out=None)


def measure(n, cluster, steps, repeats, track=True, dt="5e-5"):
    sim = build(n, cluster, dt)
    s, dem, itf, dt = sim.structure, sim.dem, sim.interface, sim.dt
    if track:
        itf.track(dem)
    coupled = sim.weak_step

    # run into contact first (the rock starts 0.15 m above the net at 10 m/s)
    t0 = time.perf_counter()
    for _ in range(int(round(400 * 5e-5 / dt))):     # 0.02 s: 400 steps at dt = 5e-5
        coupled()
    warm = time.perf_counter() - t0
    n_contact = int(np.count_nonzero(np.abs(dem.triangle_node_forces(sim.net_set)).sum(axis=1)))
    c_ms = median_ms(coupled, steps, repeats)
    s_ms = median_ms(lambda: s.step(dt), steps, repeats)
    d_ms = median_ms(lambda: dem.step(dt), steps, repeats)
    res = dict(triangles=len(itf.triangles), spheres=int(dem.rocks[0][0].n_spheres), nodes_in_contact=n_contact,
               interface_nodes=len(itf.nodes), near_nodes=len(getattr(itf, "_near", itf.nodes)),
               full_gathers=itf.n_full_gathers, dt=dt,
               coupled_step_ms=round(c_ms, 4), structure_step_ms=round(s_ms, 4), dem_step_ms=round(d_ms, 4),
               ratio=round(c_ms / (s_ms + d_ms), 3), warmup_s=round(warm, 2))
    sim.destroy()
    return res


def main():
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=50, help="squares per side: 2 n^2 triangles (50 -> 5000)")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--no-small", action="store_true", help="skip the 200-triangle case")
    p.add_argument("--dt", default="5e-5", help='time step [s] (forced) or "auto" (needed on fine nets)')
    a = p.parse_args()
    big = measure(a.n, True, a.steps, a.repeats, track=True, dt=a.dt)
    full = measure(a.n, True, a.steps, a.repeats, track=False, dt=a.dt)
    big["coupled_step_full_gather_ms"] = full["coupled_step_ms"]
    say = print if comm.rank == 0 else (lambda *x, **k: None)
    say(f"cluster ({big['spheres']} spheres) on {big['triangles']} triangles, {comm.size} rank(s): coupled step "
        f"{big['coupled_step_ms']:.3f} ms (near-rock gather, {big['near_nodes']} of {big['interface_nodes']} nodes; "
        f"all nodes: {full['coupled_step_ms']:.3f} ms), structure {big['structure_step_ms']:.3f} ms + "
        f"DEM {big['dem_step_ms']:.3f} ms (ratio {big['ratio']:.2f}); {big['nodes_in_contact']} nodes in contact")
    out = dict(big)
    if not a.no_small:
        small = measure(10, False, a.steps, a.repeats)
        # a speed ratio against another code needs both run side by side on the same case and
        # machine (docs/performance.md); this prints this code's figure only
        say(f"sphere on {small['triangles']} triangles (reference-code scale): "
            f"coupled step {small['coupled_step_ms']:.4f} ms")
        out.update({f"small_{k}": v for k, v in small.items() if k in ("triangles", "coupled_step_ms")})
    out["machine"] = machine()
    out["ranks"] = comm.size
    say(json.dumps(out))


if __name__ == "__main__":
    main()
