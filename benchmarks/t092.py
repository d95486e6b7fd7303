"""The full T092 run (2 s simulated) on one core: wall time of the impact run, the dead-load
relaxation timed apart.

Run: .venv/bin/python benchmarks/t092.py [--set KEY=VALUE ...]
 or: mpirun -n 2 .venv/bin/python benchmarks/t092.py ... (the structure partitioned; rank 0 prints)
Prints the run's figures and, last, one JSON line with wall_s, simulated_s, steps, triangles,
spheres, dt, peak_rss_mb, final_position, relax_wall_s (the dead load, whatever its method),
dead_load_method (structure.dead_load: --set structure.dead_load="polish" etc.),
dead_load_energy_J, energy_balance_error, machine, ranks.
"""
import argparse
import json
import os
import resource
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from mpi4py import MPI  # noqa: E402

from benchmarks._machine import machine  # noqa: E402
from coupling.scene import load_scene  # noqa: E402
from coupling.simulation import Simulation  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default=os.path.join(ROOT, "out", "bench_t092"))
    a = p.parse_args()
    sets = ["output.plots=false", "output.progress=false"] + a.set
    sc = load_scene(os.path.join(ROOT, "demos", "t092.toml"), sets)
    t0 = time.perf_counter()
    sim = Simulation(sc, out=a.out)
    setup_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    info = sim.prepare_structure()
    relax_s = time.perf_counter() - t1
    sc["structure"]["relax"] = False            # already relaxed: run() must not redo it
    summary = sim.run(progress=False, overwrite=True)     # its own folder: deadload.npz, reruns
    comm = MPI.COMM_WORLD
    rss = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)
    res = {"wall_s": round(summary["wall_time_s"], 3), "simulated_s": round(summary["simulated_s"], 4),
           "steps": summary["steps"], "triangles": len(sim.interface.triangles),
           "spheres": int(sim.dem.rocks[0][0].n_spheres), "dt": summary["dt"], "peak_rss_mb": round(rss, 1),
           "final_position": [round(v, 4) for v in summary["final_positions"]["T092"]],
           "relax_wall_s": round(relax_s, 2), "relax_steps": (info or {}).get("relax_steps"),
           "dead_load_method": (info or {}).get("method"),
           "dead_load_energy_J": (info or {}).get("potential_energy_J"),
           "setup_s": round(setup_s, 2), "energy_balance_error": round(summary["max_energy_balance_error"], 5),
           "overrides": a.set, "machine": machine(), "ranks": comm.size}
    sim.destroy()
    if comm.rank != 0:
        return
    print(f"T092: {res['wall_s']} s wall for {res['simulated_s']} s simulated ({res['steps']} steps of {res['dt']:.3g} s), "
          f"relaxation {res['relax_wall_s']} s, final position {res['final_position']}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
