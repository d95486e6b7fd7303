"""Cost growth with the net size: the sphere-on-net scene (demos/sphere_on_net.toml, a 0.3 m,
100 kg sphere on a pinned, prestressed 4 m SPIDER net) with mesh.divisions = n x n
(2 n^2 triangles: about 1k, 5k, 20k, 50k) at dt = "auto" (the stable step shrinks with h).

For each size, in a fresh subprocess (so its peak memory is its own ru_maxrss): build, run the
sphere into contact, then time the coupled step (structure step + near-rock interface gather +
DEM step + force push) and the structure step alone; time per simulated second = step / dt.
Setup (mesh, forms, JIT from a warm cache) is reported apart. Each row also names the binding
stable-step limit and dt / dt_net, the ratio of the step used to the net's own stable step
(`rockfall check`'s figures), and the table ends with the growth exponent of the wall time per
simulated second between consecutive sizes, p in cost ~ N^p (N = triangles).

Run: .venv/bin/python benchmarks/scaling.py [--sizes 22,50,100,158] [--steps 100] [--repeats 5]
     (under mpirun -n 2 each size runs on 2 ranks: the child is the MPI job)
Prints a table and, last, one JSON line {"sizes": [...], "growth_exponents": [...],
"growth_exponent_second_to_last" (from the second size to the last), "machine", "ranks"}.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def child(n, steps, repeats):
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    from benchmarks._machine import median_ms
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    t0 = time.perf_counter()
    sets = [f"mesh.divisions=[{n},{n}]", "output.plots=false", "output.xdmf=false", "time.end=10",
            "rock.0.position=[0.1,0.32,0.05]", "rock.0.velocity=[0,-5,0]"]
    sim = Simulation(load_scene(SCENE, sets), out=None)
    setup = time.perf_counter() - t0
    s, dem, itf, dt = sim.structure, sim.dem, sim.interface, sim.dt
    itf.track(dem)
    coupled = sim.weak_step

    # into contact: the sphere's surface starts 2 cm above the net at 5 m/s
    k = 0
    while np.abs(coupled()).sum() == 0.0 and k < 20000:
        k += 1
    for _ in range(50):
        coupled()

    c = median_ms(coupled, steps, repeats) * 1e-3
    st = median_ms(lambda: s.step(dt), steps, repeats) * 1e-3
    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    res = {"n": n, "triangles": len(itf.triangles), "nodes": int(s.state.N), "dt": dt,
           "coupled_step_ms": round(c * 1e3, 4), "structure_step_ms": round(st * 1e3, 4),
           "dt_net": sim.dt_net, "dt_over_net": round(sim.dt_over_net, 4), "binding_limit": sim.binding_limit,
           "wall_per_simulated_s": round(c / dt, 2), "peak_rss_mb": round(rss, 1),
           "near_nodes": int(len(itf._near)), "setup_s": round(setup, 2), "steps_to_contact": k}
    sim.destroy()
    if comm.rank == 0:
        print(json.dumps(res))
    return res


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default="22,50,100,158", help="n per side (2 n^2 triangles)")
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child is not None:
        child(a.child, a.steps, a.repeats)
        return
    from mpi4py import MPI
    ranks = MPI.COMM_WORLD.size
    rows = []
    for n in [int(v) for v in a.sizes.split(",")]:
        if ranks > 1:
            # under mpirun every rank runs the sizes in-process (mpirun cannot be nested);
            # peak memory is then the process's high-water mark over the sizes so far
            rows.append(child(n, a.steps, a.repeats))
            continue
        cmd = [sys.executable, os.path.abspath(__file__), "--child", str(n), "--steps", str(a.steps),
               "--repeats", str(a.repeats)]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stdout, out.stderr, file=sys.stderr)
            raise SystemExit(f"size {n} failed")
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    if MPI.COMM_WORLD.rank != 0:
        return
    print(f"{'triangles':>9} {'nodes':>7} {'dt [s]':>9} {'dt/dt_net':>9} {'coupled ms':>10} {'structure ms':>12} "
          f"{'wall/sim s':>10} {'peak MB':>8} {'near nodes':>10}  binding limit")
    for r in rows:
        print(f"{r['triangles']:>9} {r['nodes']:>7} {r['dt']:>9.3g} {r['dt_over_net']:>9.3f} "
              f"{r['coupled_step_ms']:>10.3f} {r['structure_step_ms']:>12.3f} {r['wall_per_simulated_s']:>10.1f} "
              f"{r['peak_rss_mb']:>8.0f} {r['near_nodes']:>10}  {r['binding_limit']}")
    def exponent(a, b):
        return round(float(np.log(b["wall_per_simulated_s"] / a["wall_per_simulated_s"]) /
                           np.log(b["triangles"] / a["triangles"])), 2)
    growth = [exponent(a, b) for a, b in zip(rows, rows[1:])]
    for (a, b), p in zip(zip(rows, rows[1:]), growth):
        print(f"cost growth {a['triangles']} -> {b['triangles']} triangles: N^{p}")
    # the figure: from the second size (~5 000 triangles) to the last (~50 000)
    overall = exponent(rows[1], rows[-1]) if len(rows) > 2 else None
    if overall is not None:
        print(f"cost growth {rows[1]['triangles']} -> {rows[-1]['triangles']} triangles: N^{overall}")
    from benchmarks._machine import machine
    print(json.dumps({"sizes": rows, "growth_exponents": growth, "growth_exponent_second_to_last": overall,
                      "machine": machine(), "ranks": ranks}))


if __name__ == "__main__":
    main()
