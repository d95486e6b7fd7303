"""Convergence study: error against run time for a refinement ladder (`rockfall convergence`).

For each parameter a ladder of runs refines it by a constant ratio while everything else
stays fixed; the finest run is the reference, and for each coarser run the error of

    position      final rock centre of mass position, max over rocks of |x - x_ref| [m]
    deflection    max net displacement over the run (`max_net_displacement`), |d - d_ref| [m]
    rope_force    peak rope/post/cable force (max of `peak_forces`), |F - F_ref| [N]
    speed         final rock speed (at time.end, "exit"), max over rocks of ||v| - |v_ref|| [m/s]

is written to convergence.csv with the run's wall time, and plotted against the wall time
(log-log, convergence.png). The observed order per parameter and quantity is the slope of
log(error) against log(h) (least squares over the ladder), and the last pairwise order
log(e_k-1 / e_k) / log(ratio) between the two finest non-reference levels.

Ladders:

    dt       time.dt: the scene's "auto" step (or its given dt) is the coarsest level,
             halved per level (time.force_dt = false: every level is stable); h = dt.
    h        mesh.divisions (rectangle meshes) doubled per level, or barrier.mesh_size
             halved per level; the scene's value is the second finest level (16 x 16 and 4
             levels: 4, 8, 16, 32); h = the element size. time.dt is fixed for all levels to
             the finest mesh's auto step, so only the mesh changes.
    spheres  the rock (rock.0, or every rock) as a cluster of n equal overlapping spheres
             (dem.generators.fill_ellipsoid of the sphere / fill_box of the cluster file's
             bounding box), n x 4 per level, written to the output folder; h = n^(-1/3)
             (the relative sphere spacing). time.dt is fixed to the smallest auto step.

A fixed end time should make the quantities smooth functions of the parameters (a rock
that bounces off the net: stop while it is in contact, e.g. --set time.end=0.3 on
demos/sphere_on_net.toml).
"""
import csv
import math
import os

import numpy as np

from .scene import SceneError, read_raw, validate

QUANTITIES = {
    "position": ("final rock position", "m"),
    "deflection": ("max net deflection", "m"),
    "rope_force": ("peak rope force", "N"),
    "speed": ("final rock speed", "m/s"),
}
PARAMS = ("h", "dt", "spheres")
FORCED = ["output.plots=false", "output.xdmf=false", "output.progress=false", "output.checkpoint_interval=0"]


def _scene(path, overrides, edit=None):
    raw = read_raw(path, overrides)
    if edit is not None:
        edit(raw)
    return validate(raw, str(path), base_dir=os.path.dirname(os.path.abspath(str(path))))


# consent for the scene's code and for replacing old outputs: set by study() for its runs
_POLICY = {"allow_code": False, "overwrite": False}


def _run(scene, out, comm=None):
    from .simulation import Simulation
    sim = Simulation(scene, out=out, comm=comm, allow_code=_POLICY["allow_code"])
    try:
        s = sim.run(progress=False, overwrite=_POLICY["overwrite"])
    finally:
        sim.destroy()
    return s


def _auto_dt(scene, comm=None):
    from .simulation import Simulation
    sim = Simulation(scene, out=None, comm=comm, allow_code=_POLICY["allow_code"])
    try:
        return sim.dt
    finally:
        sim.destroy()


def _quantities(summary):
    pos = {k: np.array(v) for k, v in summary["final_positions"].items()}
    vel = {k: float(np.linalg.norm(v)) for k, v in summary.get("final_velocities", {}).items()}
    forces = summary["peak_forces"]
    return {"position": pos, "deflection": summary["max_net_displacement"],
            "rope_force": max(forces.values()) if forces else None, "speed": vel}


def _error(q, ref, name):
    a, b = q[name], ref[name]
    if name == "position":
        return max(float(np.linalg.norm(a[k] - b[k])) for k in b) if b else math.nan
    if name == "speed":
        return max(abs(a[k] - b[k]) for k in b) if b else math.nan
    if a is None or b is None or (name == "deflection" and b == 0.0):
        return math.nan
    return abs(a - b)


# -- ladders: (label, h, edit of the raw scene / overrides) ---------------------------
def ladder(param, path, sets, levels, workdir, comm=None):
    """[(label, h, scene)] from coarse to fine."""
    base = _scene(path, sets)
    if param == "dt":
        dt0 = base["time"]["dt"] if base["time"]["dt"] != "auto" else _auto_dt(base, comm)
        out = []
        for k in range(levels):
            dt = dt0 / 2 ** k
            sc = _scene(path, list(sets) + [f"time.dt={dt!r}", "time.force_dt=false"])
            out.append((f"dt={dt:.4g}", dt, sc))
        return out
    if param == "h":
        mesh = base["mesh"]
        if mesh is None:
            raise SceneError(f"{path}: --param h: the scene has no [mesh]")
        if mesh["generator"] == "rectangle":
            n0 = mesh["divisions"]
            size = mesh["size"]
            # the scene's divisions are the second finest level (the finest: 2x finer)
            c = 2 ** (levels - 2)
            cfg = [[max(1, n0[0] * 2 ** k // c), max(1, n0[1] * 2 ** k // c)] for k in range(levels)]
            sets_k = [[f"mesh.divisions=[{a},{b}]"] for a, b in cfg]
            hs = [max(size[0] / a, size[1] / b) for a, b in cfg]
            labels = [f"divisions={a}x{b}" for a, b in cfg]
        elif mesh["generator"] == "barrier":
            h0 = base["barrier"]["mesh_size"]
            hs = [h0 * 2 ** (levels - 2) / 2 ** k for k in range(levels)]
            sets_k = [[f"barrier.mesh_size={h!r}"] for h in hs]
            labels = [f"mesh_size={h:.4g}" for h in hs]
        else:
            raise SceneError(f"{path}: --param h: needs mesh.generator = \"rectangle\" or \"barrier\" "
                             f"(a mesh file cannot be refined here)")
        fine = _scene(path, list(sets) + sets_k[-1])
        dt = fine["time"]["dt"] if fine["time"]["dt"] != "auto" else _auto_dt(fine, comm)
        fix = [f"time.dt={dt!r}", "time.force_dt=false"]
        return [(lab, h, _scene(path, list(sets) + sk + fix)) for lab, h, sk in zip(labels, hs, sets_k)]
    if param == "spheres":
        return _sphere_ladder(path, sets, base, levels, workdir, comm)
    raise SceneError(f"--param: {param!r} is not one of {', '.join(PARAMS)}")


def _sphere_ladder(path, sets, base, levels, workdir, comm=None):
    from dem.cluster_io import read_cluster_file, write_cluster_file
    from dem.generators import fill_box, fill_ellipsoid
    from .scene import resolve_path
    if not base["rock"]:
        raise SceneError(f"{path}: --param spheres: the scene has no rock")
    n0 = 8
    rank0 = comm is None or comm.rank == 0
    os.makedirs(workdir, exist_ok=True)
    rungs = []
    for k in range(levels):
        n_target = n0 * 4 ** k
        files = []
        n_actual = None
        for i, r in enumerate(base["rock"]):
            if r["radius"] is not None:
                c, rad = fill_ellipsoid([2 * r["radius"]] * 3, n_target)
            else:
                cc, rr, _ = read_cluster_file(resolve_path(base, r["cluster"], f"[[rock]] {i}.cluster"))
                dims = (cc + rr[:, None]).max(axis=0) - (cc - rr[:, None]).min(axis=0)
                c, rad = fill_box(dims, n_target)
            p = os.path.abspath(os.path.join(workdir, f"rock{i}_n{n_target}.csv"))
            if rank0:
                write_cluster_file(p, c, rad, comment=f"rockfall convergence: {len(rad)} spheres (asked {n_target})")
            files.append(p)
            n_actual = len(rad) if n_actual is None else n_actual
        if comm is not None:
            comm.Barrier()

        def edit(raw, files=files):
            for i, rk in enumerate(raw.get("rock", [])):
                rk.pop("radius", None)
                rk["cluster"] = files[i]
        rungs.append((f"spheres={n_actual}", n_actual ** (-1.0 / 3.0), edit))
    scenes = [_scene(path, sets, edit) for _, _, edit in rungs]
    dt = min(sc["time"]["dt"] if sc["time"]["dt"] != "auto" else _auto_dt(sc, comm) for sc in scenes)
    fix = [f"time.dt={dt!r}", "time.force_dt=false"]
    return [(lab, h, _scene(path, list(sets) + fix, edit)) for lab, h, edit in rungs]


def observed_order(hs, errs):
    """(least-squares slope of log e vs log h, last pairwise order) over the finite, positive
    errors; nan where fewer than two."""
    pts = [(h, e) for h, e in zip(hs, errs) if e is not None and math.isfinite(e) and e > 0]
    if len(pts) < 2:
        return math.nan, math.nan
    lh = np.log([p[0] for p in pts])
    le = np.log([p[1] for p in pts])
    slope = float(np.polyfit(lh, le, 1)[0])
    pair = float((le[-2] - le[-1]) / (lh[-2] - lh[-1]))
    return slope, pair


def study(path, params=("dt", "h"), levels=3, out="out/convergence", sets=(), comm=None, log=print,
          allow_code=False, overwrite=False):
    """Run the ladders; write convergence.csv / convergence.png in `out`; returns
    {param: {"levels": [...], "orders": {quantity: (slope, last pairwise)}}}. allow_code,
    overwrite: as for Simulation / Simulation.run, for every run."""
    saved = dict(_POLICY)
    _POLICY.update(allow_code=allow_code, overwrite=overwrite)
    try:
        return _study(path, params, levels, out, sets, comm, log)
    finally:
        _POLICY.update(saved)


def _study(path, params, levels, out, sets, comm, log):
    from mpi4py import MPI
    comm = comm or MPI.COMM_WORLD
    rank0 = comm.rank == 0
    if levels < 3:
        raise SceneError("--levels: at least 3 (two errors against the finest run give one order)")
    sets = FORCED + list(sets)
    from .scene_code import code_in_scene, require_consent
    first = _scene(path, sets)
    for key, code_path, _ in code_in_scene(first):       # refuse before any run (exit 2)
        require_consent(first, key, code_path, _POLICY["allow_code"])
    results = {}
    rows = []
    shared = None
    for param in params:
        psets = sets
        if param in ("dt", "spheres"):
            # the same structure at every level: relax its dead load once for these ladders
            if shared is None:
                base = _scene(path, sets)
                shared = []
                if base["structure"] is not None and base["structure"]["relax"] and base["mesh"] is not None:
                    from .sweep import _shared_dead_load
                    shared = _shared_dead_load(path, sets, out, comm, _POLICY["allow_code"])
            psets = sets + shared
        rungs = ladder(param, path, psets, levels, os.path.join(out, f"{param}_clusters"), comm)
        runs = []
        for k, (label, h, scene) in enumerate(rungs):
            d = os.path.join(out, f"{param}_{k}")
            s = _run(scene, d, comm)
            if s.get("stopped"):
                raise RuntimeError(f"{param} level {k} ({label}) stopped: {s['stopped']}")
            runs.append((label, h, s, _quantities(s)))
            if rank0:
                log(f"  {param:>7s} level {k}: {label:<22s} h = {h:.4g}  wall {s['wall_time_s']:.3g} s, "
                    f"{s['steps']} steps, energy balance {s['max_energy_balance_error']:.2g}")
        ref = runs[-1][3]
        levels_out = []
        for label, h, s, q in runs[:-1]:
            errs = {name: _error(q, ref, name) for name in QUANTITIES}
            levels_out.append({"label": label, "h": h, "wall_time_s": s["wall_time_s"], "steps": s["steps"],
                               "errors": errs})
            rows.append([param, label, h, s["wall_time_s"], s["steps"]] + [errs[n] for n in QUANTITIES])
        lab, h, s, q = runs[-1]
        rows.append([param, lab + " (reference)", h, s["wall_time_s"], s["steps"]] + [0.0] * len(QUANTITIES))
        orders = {name: observed_order([l["h"] for l in levels_out], [l["errors"][name] for l in levels_out])
                  for name in QUANTITIES}
        results[param] = {"levels": levels_out, "orders": orders, "reference": {"label": lab, "h": h,
                                                                                 "wall_time_s": s["wall_time_s"]}}
    if rank0:
        os.makedirs(out, exist_ok=True)
        from .atomic_files import atomic_write
        with atomic_write(os.path.join(out, "convergence.csv"), "w") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["param", "level", "h", "wall_time_s", "steps"] + [f"err_{n}" for n in QUANTITIES])
            for r in rows:
                w.writerow([v if isinstance(v, str) else f"{v:.10g}" for v in r])
        plot(results, os.path.join(out, "convergence.png"))
        report(results, log)
    return results


def report(results, log=print):
    log("compared at time.end: " + "; ".join(f"{n} = {d} [{u}]" for n, (d, u) in QUANTITIES.items()))
    for param, r in results.items():
        log(f"{param}: reference {r['reference']['label']} ({r['reference']['wall_time_s']:.3g} s wall)")
        head = f"  {'level':<22s} {'wall s':>8s}" + "".join(f" {n:>12s}" for n in QUANTITIES)
        log(head)
        for l in r["levels"]:
            log(f"  {l['label']:<22s} {l['wall_time_s']:>8.3g}" +
                "".join(f" {l['errors'][n]:>12.4g}" for n in QUANTITIES))
        log(f"  {'observed order (fit)':<31s}" + "".join(f" {r['orders'][n][0]:>12.3g}" for n in QUANTITIES))
        log(f"  {'observed order (last pair)':<31s}" + "".join(f" {r['orders'][n][1]:>12.3g}" for n in QUANTITIES))


def plot(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(QUANTITIES)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.8))
    for ax, n in zip(axes, names):
        for param, r in results.items():
            pts = [(l["wall_time_s"], l["errors"][n]) for l in r["levels"]
                   if math.isfinite(l["errors"][n]) and l["errors"][n] > 0]
            if pts:
                t, e = zip(*pts)
                p = r["orders"][n][0]
                ax.loglog(t, e, "o-", label=f"{param} (order {p:.2g})")
        desc, unit = QUANTITIES[n]
        ax.set_title(desc)
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(f"error [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "not in this scene", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    from .atomic_files import atomic_write
    with atomic_write(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)
