"""Parameter studies: `rockfall sweep SCENE --vary KEY=V1,V2,... [--vary ...]` (paper Fig. 10-11).

Every combination of the varied values is one run in its own folder `OUT/run_<i>` (the full
`rockfall run` outputs), executed in parallel: over MPI ranks when started under mpirun (each
rank takes every size-th run, in-process on its own communicator), else over a pool of worker
processes (`--jobs`, default: the cores). When the scene relaxes its dead load and no varied
key touches the structure, the relaxation is done once and every run starts from it.
A summary table (`OUT/sweep.csv`, printed) lists the varied values, final rock positions, the
maximum net displacement, peak rope forces, energy balance error and wall time of each run.
"""
import csv
import itertools
import json
import os
import subprocess
import sys
import time

from .scene import SceneError, load_scene

STRUCTURE_FREE_PREFIXES = ("dem.", "rock.", "time.", "output.", "coupling.", "wall.")


def parse_vary(items):
    """[('dem.friction', ['0.15', '0.4']), ...] from KEY=V1,V2 strings (values in TOML syntax)."""
    out = []
    for it in items:
        if "=" not in it:
            raise SceneError(f"--vary {it!r}: expected KEY=V1,V2,...")
        k, vals = it.split("=", 1)
        vs = [v.strip() for v in vals.split(",") if v.strip()]
        if not vs:
            raise SceneError(f"--vary {it!r}: no values")
        out.append((k.strip(), vs))
    return out


def combinations(vary):
    keys = [k for k, _ in vary]
    return [dict(zip(keys, combo)) for combo in itertools.product(*[v for _, v in vary])]


def run_one(scene_path, sets, out, allow_code=False, overwrite=False):
    """One run in this process (MPI rank branch): returns its summary (or the error)."""
    from mpi4py import MPI
    from .simulation import Simulation, RunStopped
    t0 = time.perf_counter()
    try:
        sc = load_scene(scene_path, sets)
        sim = Simulation(sc, out=out, comm=MPI.COMM_SELF, allow_code=allow_code)
        try:
            s = sim.run(progress=False, overwrite=overwrite)
        finally:
            sim.destroy()
        return s
    except (SceneError, RunStopped, ValueError) as e:
        return {"error": str(e), "wall_time_s": time.perf_counter() - t0}


def sweep(scene_path, vary_items, out, jobs=None, extra_sets=(), allow_code=False, overwrite=False):
    """Run every combination; `scene_path` and `out` relative to the caller's working
    directory (made absolute here: the worker processes run in that directory too)."""
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    scene_path, out = os.path.abspath(scene_path), os.path.abspath(out)
    vary = parse_vary(vary_items)
    base = load_scene(scene_path, extra_sets)           # validates the scene and the keys
    from .scene_code import code_in_scene, require_consent
    for key, path, _ in code_in_scene(base):             # refuse before any run (exit 2)
        require_consent(base, key, path, allow_code)
    combos = combinations(vary)
    for c in combos:
        load_scene(scene_path, list(extra_sets) + [f"{k}={v}" for k, v in c.items()])
    os.makedirs(out, exist_ok=True)
    if not overwrite and comm.rank == 0:             # refuse before any run: exit 2, nothing run
        from .outputs import prepare_folder
        for i in range(len(combos)):
            prepare_folder(os.path.join(out, f"run_{i}"))
    code = {"allow_code": allow_code, "overwrite": overwrite}
    shared = list(extra_sets)
    if base["structure"]["relax"] and base["mesh"] is not None and all(
            k.startswith(STRUCTURE_FREE_PREFIXES) for k, _ in vary):
        shared += _shared_dead_load(scene_path, extra_sets, out, comm, allow_code)
    runs = [(i, c, shared + [f"{k}={v}" for k, v in c.items()]) for i, c in enumerate(combos)]
    results = {}
    if comm.size > 1:
        for i, c, sets in runs[comm.rank::comm.size]:
            results[i] = run_one(scene_path, sets, os.path.join(out, f"run_{i}"), **code)
        gathered = comm.gather(results, root=0)
        if comm.rank == 0:
            results = {k: v for d in gathered for k, v in d.items()}
    else:
        results = _pool(scene_path, runs, out, jobs or os.cpu_count() or 1, **code)
    if comm.rank == 0:
        table = _table(vary, combos, results)
        _write_table(os.path.join(out, "sweep.csv"), table)
        _print_table(table)
    return results


def _shared_dead_load(scene_path, extra_sets, out, comm, allow_code=False):
    """Relax the structure once (rank 0) and point every run at the saved state."""
    from .simulation import Simulation
    d = os.path.join(out, "dead_load")
    path = os.path.join(d, "deadload.npz")
    if comm.rank == 0:
        from mpi4py import MPI
        sc = load_scene(scene_path, list(extra_sets))
        sim = Simulation(sc, out=d, comm=MPI.COMM_SELF, allow_code=allow_code)
        sim.prepare_structure()
        sim.destroy()
    comm.Barrier()
    return ["structure.relax=false", f"structure.initial_state={json.dumps(os.path.abspath(path))}"]


def _pool(scene_path, runs, out, jobs, allow_code=False, overwrite=False):
    exe = [sys.executable, "-m", "coupling.cli", "run", scene_path]
    exe += ["--allow-code"] * bool(allow_code) + ["--overwrite"] * bool(overwrite)
    # the workers run in the caller's directory (relative paths in --set mean the same as
    # for a single `rockfall run`); the project root goes on their import path
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    pending = list(runs)
    active = {}
    results = {}
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    while pending or active:
        while pending and len(active) < jobs:
            i, c, sets = pending.pop(0)
            d = os.path.join(out, f"run_{i}")
            cmd = exe + ["--out", d] + sum((["--set", s] for s in sets + ["output.progress=false"]), [])
            log = open(os.path.join(out, f"run_{i}.log"), "w")
            active[i] = (subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=os.getcwd(), env=env), log, d)
        time.sleep(0.2)
        for i in list(active):
            p, log, d = active[i]
            if p.poll() is not None:
                log.close()
                sp = os.path.join(d, "summary.json")
                if p.returncode == 0 and os.path.exists(sp):
                    results[i] = json.load(open(sp))
                else:
                    results[i] = {"error": open(os.path.join(out, f"run_{i}.log")).read().strip().splitlines()[-1:]}
                del active[i]
    return results


def _table(vary, combos, results):
    keys = [k for k, _ in vary]
    rows = []
    for i, c in enumerate(combos):
        r = results.get(i, {})
        row = {"run": i, **{k: c[k] for k in keys}}
        if "error" in r:
            row["error"] = str(r["error"])
        else:
            for name, p in (r.get("final_positions") or {}).items():
                for ax, v in zip("xyz", p):
                    row[f"{name}_{ax}"] = round(v, 4)
            row["max_net_displacement"] = round(r.get("max_net_displacement", 0.0), 4)
            for name, f in (r.get("peak_forces") or {}).items():
                row[f"peak_{name}_kN"] = round(f / 1e3, 2)
            row["energy_balance_error"] = round(r.get("max_energy_balance_error", 0.0), 5)
            row["wall_time_s"] = round(r.get("wall_time_s", 0.0), 2)
        rows.append(row)
    return rows


def _write_table(path, rows):
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    from .atomic_files import atomic_write
    with atomic_write(path, "w") as f:
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def _print_table(rows):
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    widths = {c: max(len(c), *(len(str(r.get(c, ""))) for r in rows)) for c in cols}
    print("  ".join(c.rjust(widths[c]) for c in cols))
    for r in rows:
        print("  ".join(str(r.get(c, "")).rjust(widths[c]) for c in cols))
