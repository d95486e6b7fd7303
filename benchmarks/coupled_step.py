"""Time per coupled step: the 626 kg, 100-sphere T092 cluster hitting a ~5 000-triangle net,
beside the structure step and the DEM step measured separately on the same state.

Run: .venv/bin/python benchmarks/coupled_step.py [--n 50] [--steps 200] [--repeats 5]
Prints medians over repeats (warm-up and JIT apart) and, last, one JSON line with
coupled_step_ms, structure_step_ms, dem_step_ms, ratio, triangles, spheres, machine, ranks.
Also the reference-code scale: a 200-triangle membrane and one sphere (`small_*`).
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks._machine import machine  # noqa: E402
from coupling.scene import load_scene  # noqa: E402
from coupling.simulation import Simulation  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def build(n, cluster=True):
    """sphere_on_net with an n x n net; with `cluster`, the T092 cluster instead of the sphere,
    0.15 m above the net at 10 m/s."""
    path = SCENE
    sets = [f"mesh.divisions=[{n},{n}]", "time.end=1.0", "output.plots=false", "output.xdmf=false",
            "time.dt=5e-5", "rock.0.velocity=[0,-10,0]"]
    if cluster:
        text = open(SCENE).read().replace("radius = 0.3\nmass = 100.0",
                                          "cluster = \"meshes/clusters/t092.csv\"\nmass = 626.0")
        path = os.path.join(ROOT, "out", "bench_cluster_on_net.toml")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text)
        sets.append("rock.0.position=[0.1,0.45,0.05]")
    return Simulation(load_scene(path, sets), out=None)


def median_ms(fn, steps, repeats):
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        t.append((time.perf_counter() - t0) / steps * 1e3)
    return float(np.median(t))


def measure(n, cluster, steps, repeats):
    sim = build(n, cluster)
    s, dem, itf, dt = sim.structure, sim.dem, sim.interface, sim.dt
    x_old, v_old = [a.copy() for a in itf.pull()]
    f = np.zeros((len(itf.nodes), 3))

    def coupled():
        s.step(dt)
        sim._dem_advance(x_old, v_old, f, dt, 1)

    # run into contact first (the rock starts 0.15 m above the net at 10 m/s)
    t0 = time.perf_counter()
    for _ in range(400):
        coupled()
    warm = time.perf_counter() - t0
    n_contact = int(np.count_nonzero(np.abs(dem.triangle_node_forces(sim.net_set)).sum(axis=1)))
    c_ms = median_ms(coupled, steps, repeats)
    s_ms = median_ms(lambda: s.step(dt), steps, repeats)
    d_ms = median_ms(lambda: dem.step(dt), steps, repeats)
    res = dict(triangles=len(itf.triangles), spheres=int(dem.rocks[0][0].n_spheres), nodes_in_contact=n_contact,
               coupled_step_ms=round(c_ms, 4), structure_step_ms=round(s_ms, 4), dem_step_ms=round(d_ms, 4),
               ratio=round(c_ms / (s_ms + d_ms), 3), warmup_s=round(warm, 2))
    sim.destroy()
    return res


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=50, help="squares per side: 2 n^2 triangles (50 -> 5000)")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    big = measure(a.n, True, a.steps, a.repeats)
    small = measure(10, False, a.steps, a.repeats)
    print(f"cluster ({big['spheres']} spheres) on {big['triangles']} triangles: coupled step {big['coupled_step_ms']:.3f} ms, "
          f"structure {big['structure_step_ms']:.3f} ms + DEM {big['dem_step_ms']:.3f} ms (ratio {big['ratio']:.2f}); "
          f"{big['nodes_in_contact']} nodes in contact")
    print(f"sphere on {small['triangles']} triangles (reference-code scale, 66 ms/step there): "
          f"coupled step {small['coupled_step_ms']:.4f} ms -> {66.0 / small['coupled_step_ms']:.0f}x faster")
    out = dict(big)
    out.update({f"small_{k}": v for k, v in small.items() if k in ("triangles", "coupled_step_ms")})
    out["speedup_vs_reference_small"] = round(66.0 / small["coupled_step_ms"], 1)
    out["machine"] = machine()
    out["ranks"] = 1
    print(json.dumps(out))


if __name__ == "__main__":
    main()
