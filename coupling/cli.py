"""Command-line entry point `rockfall` (contract: shared DESIGN.md section 3).

    rockfall run [SCENE.toml] [--out DIR] [--set KEY=VALUE ...] [--restart DIR] [--overwrite] [--allow-code]
    rockfall convergence SCENE.toml [--param h|dt|spheres ...] [--levels N] [--out DIR] [--set ...]
                         [--overwrite] [--allow-code]
    rockfall check SCENE.toml [--set KEY=VALUE ...]
    rockfall sweep SCENE.toml --vary KEY=V1,V2,... [--vary ...] [--out DIR] [--jobs N] [--overwrite] [--allow-code]
    rockfall static SCENE.toml [--out DIR] [--set KEY=VALUE ...] [--overwrite] [--allow-code]

With no SCENE, `rockfall run` runs the embedded default scene. Every problem prints one line
`rockfall: error: ...` on stderr (no traceback unless --debug, which every sub-command takes):
exit 2 for a scene or input problem (SceneError; also ValueError and OSError, which the
project's constructors and file readers raise for bad arguments), 3 for a run stopped (a
blow-up, the energy check, an interrupt; outputs so far are kept), 4 for any other exception
(a bug: please report it with the --debug output). See docs/input-checks.md.

Before numpy, MPI and UFL load, `process_setup.setup()` pins the BLAS/OpenMP threads to one
(results must not depend on the thread count), picks Open MPI's quick point-to-point layer
for a single rank and a light pkg_resources (see coupling/process_setup.py).
"""
import os

from coupling import process_setup

process_setup.setup()

import argparse  # noqa: E402  (after the thread pinning, as every import below)
import json  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_SCENE = os.path.join(ROOT, "demos", "t092.toml")      # the embedded default: T092, set A


def _err(msg, code=2):
    print(f"rockfall: error: {msg}", file=sys.stderr)
    return code


def _load(args):
    from .scene import load_scene
    path = args.scene or DEFAULT_SCENE
    return load_scene(path, args.set or ())


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def cmd_check(args):
    from .simulation import Simulation
    from .scene_code import code_in_scene, stood_in
    scene = _load(args)
    code = code_in_scene(scene)
    from mpi4py import MPI
    for key, path, what in code if MPI.COMM_WORLD.rank == 0 else ():
        print(f"not run by check: {key}: {path}, {what}; `run` needs --allow-code")
    scene, unchecked, law_stood_in = _extension_names(scene, MPI.COMM_WORLD.rank == 0)
    if any(key == "[mesh].file" for key, _, _ in code) or any(k.endswith(".kind") for k, _ in unchecked):
        if MPI.COMM_WORLD.rank == 0:
            print(f"scene: {scene['scene']['name']}  ({scene['_file']})")
            if any(key == "[mesh].file" for key, _, _ in code):
                print("mesh nodes: unknown (check does not run the gmsh script, and cannot count its nodes or "
                      "check what is built on the mesh without running it)")
        return 0
    stand_in = stood_in(scene) or law_stood_in
    sim = Simulation(scene, out=None, allow_code="skip")
    d = sim.describe()
    if sim.rank == 0:
        print(f"scene: {d['scene']}  ({scene['_file']})")
        if "nodes" in d:
            print(f"mesh nodes: {d['nodes']}")
        for c in d["components"]:
            rest = ", ".join(f"{k} {_fmt(v)}" for k, v in c.items() if k not in ("name", "kind") and v is not None
                            and not (stand_in and k == "stable_dt"))
            print(f"  {c['kind']:<22s} {c['name']:<16s} {rest}")
        if stand_in:
            print(f"  stable steps and dt: not computed (they depend on the law {stand_in[0]!r} the "
                  f"{'law_file' if stood_in(scene) else '[extensions] file'} would register; check stood in the "
                  f"default law to check the rest)")
            sim.destroy()
            return 0
        for k, v in d["limits"].items():
            print(f"  stable step {k:<30s} {_fmt(v)} s")
        ratio = f" (dt / dt_net = {d['dt_over_net']:.3g}, dt_net {_fmt(d['dt_net'])} s)" if d["dt_over_net"] else ""
        print(f"  binding limit: {d['binding_limit']}{ratio}")
        if d["sub_steps"]:
            sub = d["sub_steps"]
            print(f"  sub-stepped: {', '.join(sub['components'])}, {sub['n']} sub-steps of {_fmt(sub['dt'])} s per step")
        if d.get("dem_dt_recommended"):
            print(f"  DEM recommended step (contact accuracy)   {_fmt(d['dem_dt_recommended'])} s, "
                  f"{d['subcycles']} DEM sub-step(s) per step")
        print(f"dt: {_fmt(d['dt'])} s ({'auto' if scene['time']['dt'] == 'auto' else 'given'}), "
              f"steps: {d['steps']}, end: {_fmt(scene['time']['end'])} s, ranks: {d['ranks']}")
    sim.destroy()
    return 0


def _extension_names(scene, root):
    """(scene to check, [(key, name)] not checked, [contact law stood in]) for `rockfall check`:
    a name only an [extensions] file would register is not checked (one printed line); an
    unknown contact law is stood in for by the default law, an unknown component kind leaves
    the model unbuilt. Without extension files the scene's observers must be registered."""
    from .extensions import unregistered
    from .output_observer import registered
    missing = unregistered(scene)
    if not scene["extensions"]["files"]:
        registered(scene["output"]["observers"], scene["_file"], "[output].observers")
        return scene, [], []
    if not missing:
        return scene, [], []
    kinds = any(k.endswith(".kind") for k, _ in missing)
    law = [n for k, n in missing if k == "[dem].law"]
    if root:
        rest = ("the model is not built without its component kind" if kinds else
                "the default contact law stood in to check the rest" if law else "the rest is checked")
        print(f"not checked: {', '.join(f'{k} {n!r}' for k, n in missing)} (an [extensions] file would register "
              f"{'them' if len(missing) > 1 else 'it'}; check does not run it): {rest}")
    if law and not kinds:
        from dem import contact_laws
        scene = {**scene, "dem": {**scene["dem"], "law": contact_laws.DEFAULT, "law_params": None}}
    return scene, missing, law


def cmd_run(args):
    from .simulation import Simulation, RunStopped
    from .outputs import default_folder
    scene = _load(args)
    restart = getattr(args, "restart", None)
    if restart and args.out and os.path.abspath(args.out) != os.path.abspath(restart):
        return _err(f"--restart {restart}: outputs continue in that folder; --out {args.out} differs")
    if restart and args.overwrite:
        return _err(f"--restart {restart}: --overwrite would delete the run it continues; give one of them")
    out = restart or args.out or default_folder(scene)
    sim = Simulation(scene, out=out, allow_code=args.allow_code)
    try:
        summary = sim.run(restart=restart, handle_signals=True, overwrite=args.overwrite)
    except RunStopped as e:
        return _err(f"run stopped: {e}; outputs so far are in {out}", 3)
    finally:
        sim.destroy()
    if sim.rank == 0:
        keys = ("wall_time_s", "steps", "dt", "max_energy_balance_error", "final_positions",
                "max_net_displacement", "peak_forces")
        for k in keys:
            print(f"{k:>26s}: {json.dumps(summary[k], default=float) if not isinstance(summary[k], float) else _fmt(summary[k])}")
        print(f"{'outputs':>26s}: {out}")
    return 0


def cmd_sweep(args):
    from .sweep import sweep
    if not args.vary:
        return _err("sweep needs at least one --vary KEY=V1,V2,...")
    scene = args.scene or DEFAULT_SCENE
    out = args.out or os.path.join("out", "sweep_" + os.path.splitext(os.path.basename(scene))[0])
    results = sweep(scene, args.vary, out, jobs=args.jobs, extra_sets=args.set or (),
                    allow_code=args.allow_code, overwrite=args.overwrite)
    failed = [i for i, r in results.items() if "error" in r]
    return 3 if failed else 0


def cmd_convergence(args):
    from .convergence import study
    if args.scene is None:
        return _err("convergence needs a SCENE")
    params = args.param or ["dt", "h"]
    out = args.out or os.path.join("out", "convergence_" + os.path.splitext(os.path.basename(args.scene))[0])
    from mpi4py import MPI
    try:
        study(args.scene, params, args.levels, out, args.set or (),
              log=print if MPI.COMM_WORLD.rank == 0 else (lambda *a: None),
              allow_code=args.allow_code, overwrite=args.overwrite)
    except RuntimeError as e:
        return _err(str(e), 3)
    if MPI.COMM_WORLD.rank == 0:
        print(f"outputs: {os.path.join(out, 'convergence.csv')}, {os.path.join(out, 'convergence.png')}")
    return 0


def cmd_static(args):
    """Static equilibrium of the scene's structure (no time integration, no time.end needed)."""
    from .scene import load_scene
    from .static_analysis import run_static
    if args.scene is None:
        return _err("static needs a SCENE")
    scene = load_scene(args.scene, ["time.end=1.0"] + list(args.set or ()))
    from .outputs import default_folder
    out = args.out or default_folder(scene) + "_static"
    summary = run_static(scene, out, allow_code=args.allow_code, overwrite=args.overwrite)
    if not summary["converged"]:
        return _err(f"static analysis: no equilibrium after {summary['iterations']} iterations "
                    f"(residual {summary['residual_N']:.3g} N, load factor "
                    f"{summary['reached_load_factor']:.3g} reached); summary in {out}", 3)
    print(f"static equilibrium: {summary['iterations']} iterations, residual "
          f"{summary['residual_N']:.3g} N, max displacement {summary['max_displacement_m']:.4g} m, "
          f"reactions {json.dumps([round(v, 6) for v in summary['reaction_N']])} N")
    print(f"{'outputs':>10s}: {out}")
    return 0


def _add_static_parser(sub):
    q = sub.add_parser("static", help="static equilibrium of a scene's structure under gravity and loads "
                                      "(Newton; writes displacement, reactions, member forces)")
    q.add_argument("scene", nargs="?", help="scene file (TOML)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key")
    q.add_argument("--out", help="output folder (default out/<scene name>_static)")
    _code_flags(q)


def _code_flags(q):
    q.add_argument("--allow-code", action="store_true",
                   help="let the scene run its code: a [[membrane]] law_file or an [extensions] files entry "
                        "(Python), or a gmsh script as mesh.file (see docs/security.md); without it such a scene "
                        "is refused")
    q.add_argument("--overwrite", action="store_true",
                   help="delete the rockfall outputs already in the output folder first (else a non-empty "
                        "folder is refused)")


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: one line `rockfall: error: ...`, exit 2."""

    def error(self, message):
        where = "" if self.prog == "rockfall" else f"{self.prog}: "
        print(f"rockfall: error: {where}{message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


EXIT_INPUT, EXIT_STOPPED, EXIT_INTERNAL = 2, 3, 4


def _one_line(text):
    lines = [x.strip() for x in str(text).splitlines() if x.strip()]
    return lines[0] if lines else ""


def _report(e):
    """(exit code, one-line message) of an exception escaping a sub-command."""
    from .scene import SceneError
    try:
        from .simulation import RunStopped
    except Exception:   # noqa: BLE001 (the message must come out even if that import fails)
        RunStopped = ()
    if isinstance(e, SceneError):
        return EXIT_INPUT, _one_line(e)
    if isinstance(e, RunStopped):
        return EXIT_STOPPED, f"run stopped: {_one_line(e)}"
    if isinstance(e, KeyboardInterrupt):
        return 130, "interrupted"
    if isinstance(e, MemoryError):
        return EXIT_INPUT, "out of memory: the scene needs more memory than this machine has (a smaller mesh or fewer rocks)"
    if isinstance(e, OSError):
        where = f"{e.filename}: " if e.filename else ""
        return EXIT_INPUT, f"{where}{e.strerror or _one_line(e) or type(e).__name__}"
    if isinstance(e, ValueError):
        return EXIT_INPUT, _one_line(e) or type(e).__name__
    return EXIT_INTERNAL, (f"internal error: {type(e).__name__}: {_one_line(e)}; please report it "
                           f"with the output of the same command with --debug")


def _warning_line(message, category, filename, lineno, line=None):
    return f"rockfall: warning: {_one_line(message)}\n"


def main(argv=None):
    import warnings
    logging.getLogger().setLevel(logging.WARNING)
    warnings.formatwarning = _warning_line
    p = _Parser(prog="rockfall", description="DEM-FEM rockfall barrier simulator")
    sub = p.add_subparsers(dest="cmd", required=True)
    for name, help_ in (("run", "run a scene (no scene: the embedded default)"),
                        ("check", "validate a scene and print components, counts, stable steps and dt")):
        q = sub.add_parser(name, help=help_)
        q.add_argument("scene", nargs="?", help="scene file (TOML)")
        q.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set time.end=0.5 --set rock.0.velocity=[0,-5,0]")
        if name == "run":
            q.add_argument("--out", help="output folder (default out/<scene name>)")
            q.add_argument("--restart", metavar="DIR",
                           help="continue the run from DIR/checkpoint.npz (outputs appended in DIR; "
                                "a later time.end extends it)")
            _code_flags(q)
    q = sub.add_parser("sweep", help="a parameter study: every combination of the --vary values, in parallel")
    q.add_argument("scene", nargs="?", help="scene file (TOML; default: the embedded default)")
    q.add_argument("--vary", action="append", metavar="KEY=V1,V2,...", help="a key and its values, e.g. dem.friction=0.15,0.25,0.4")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key in every run")
    q.add_argument("--out", help="output folder (default out/sweep_<scene>)")
    q.add_argument("--jobs", type=int, help="parallel runs without MPI (default: the cores)")
    _code_flags(q)
    q = sub.add_parser("convergence", help="refinement ladders (mesh size h, time step dt, spheres per rock): "
                                            "error against wall time and the observed order")
    q.add_argument("scene", nargs="?", help="scene file (TOML)")
    q.add_argument("--param", action="append", choices=("h", "dt", "spheres"),
                   help="a parameter to refine (repeat for several; default: dt and h)")
    q.add_argument("--levels", type=int, default=4, help="runs per ladder, the finest is the reference (default 4)")
    q.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key in every run")
    q.add_argument("--out", help="output folder (default out/convergence_<scene>)")
    _code_flags(q)
    _add_static_parser(sub)
    for q in sub.choices.values():
        q.add_argument("--debug", action="store_true",
                       help="show the full traceback of an error (for a bug report)")
    args = p.parse_args(argv)
    try:
        return {"run": cmd_run, "check": cmd_check, "sweep": cmd_sweep,
                "convergence": cmd_convergence, "static": cmd_static}[args.cmd](args)
    except (Exception, KeyboardInterrupt) as e:      # noqa: BLE001 (the CLI's error contract)
        if args.debug:
            raise
        code, msg = _report(e)
        return _err(msg, code)


if __name__ == "__main__":
    sys.exit(main())
