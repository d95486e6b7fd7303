"""A static analysis of a scene's structure (`rockfall static SCENE`): the Newton equilibrium
under gravity and the point loads, written as displacement.npz, reactions.csv,
member_forces.csv and summary.json. No time integration (a scene needs no time.end); rocks
and walls are ignored. See docs/static.md."""
import json
import os
import time

import numpy as np


def _write_csv(path, header, rows):
    from .atomic_files import atomic_write
    with atomic_write(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(repr(float(v)) if not isinstance(v, str) else v for v in r) + "\n")


def node_reactions(structure):
    """(node ids, (n, 3) reactions [N]) at the nodes with a held dof: f_int - loads on held
    dofs (the force the structure puts on its supports; serial)."""
    s, st = structure, structure.state
    r = s.nodal_reactions()
    held = np.nonzero((~s.free).reshape(-1, 3).any(axis=1))[0]
    used = np.zeros(st.N, bool)
    for c in s.components:
        used[c.node_ids()] = True
    held = held[used[held]]
    return held, r[held]


def member_forces(structure):
    """Rows (component, element, axial force [N]) of every truss and sliding cable."""
    rows = []
    for c in structure.components:
        if not c.reports_axial_force:
            continue
        N = np.asarray(c.axial_force())
        rows += [(c.name, str(i), float(v)) for i, v in enumerate(N)]
    return rows


def run_static(scene, out, log=print, allow_code=False, overwrite=False):
    """Solve and write the outputs in `out` (a new or empty folder, or one of rockfall outputs
    with overwrite); returns the summary dict (converged False: nothing but summary.json is
    written). allow_code: as for `Simulation`."""
    from structure_fenicsx import static_solver
    from .simulation import Simulation
    from .scene import SceneError
    from .static_dead_load import equilibrium_signature
    t0 = time.perf_counter()
    from .outputs import prepare_folder
    prepare_folder(out, overwrite)
    sim = Simulation(scene, out=None, allow_code=allow_code)
    try:
        s = sim.structure
        if s is None:
            raise SceneError(f"{scene['_file']}: static analysis needs a structure "
                             "([[membrane]], [[truss]], [[sliding_cable]] or [[component]])")
        st = scene["structure"]
        if st["initial_state"]:
            from .scene import resolve_path
            s.load_state(resolve_path(scene, st["initial_state"], "[structure].initial_state"))
        setup = time.perf_counter() - t0
        solver = static_solver.StaticSolver(s)
        try:
            ok, its, res = solver.solve(tol=st["static_tolerance"], max_it=50,
                                        load_steps=st["static_load_steps"])
            extra = dict(solver.info)
        finally:
            solver.destroy()
        W = s.total_mass() * float(np.linalg.norm(s.gravity))
        summary = {"analysis": "static", "converged": bool(ok), "iterations": int(its),
                   "friction_iterations": extra["friction_iterations"],
                   "regularised": extra["regularised"], "load_steps": extra["load_steps"],
                   "reached_load_factor": extra["reached_load_factor"], "residual_N": res,
                   "reaction_N": s.reactions().tolist(), "weight_N": W,
                   "setup_s": setup}
        if ok:
            summary.update(equilibrium_signature(sim))
            U = s.displacement()
            from .atomic_files import atomic_write
            with atomic_write(os.path.join(out, "displacement.npz")) as f:
                np.savez(f, X=s.state.X, u=U)
            ids, R = node_reactions(s)
            _write_csv(os.path.join(out, "reactions.csv"), ["node", "Rx", "Ry", "Rz"],
                       [(str(i), *r) for i, r in zip(ids, R)])
            _write_csv(os.path.join(out, "member_forces.csv"), ["component", "element", "N"],
                       member_forces(s))
        summary["wall_time_s"] = time.perf_counter() - t0
        from .atomic_files import write_text
        write_text(os.path.join(out, "summary.json"), json.dumps(summary, indent=1))
        return summary
    finally:
        sim.destroy()
