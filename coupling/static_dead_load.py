"""The dead-load equilibrium of a scene's structure by the static (Newton) solve.

`structure.dead_load = "static"`: solve statically, an error (RunStopped) if that fails;
`"auto"`: solve statically and fall back to dynamic relaxation with a message when it fails
(the displacement and the cables' friction state are put back first); `"polish"` (the
default): the relaxation calls `polish` once its residual is below `polish_from`, and the
static solve closes the relaxation's equilibrium there (`polish_shift_m` says how far it
moved the relaxed state), or, when it fails within its budget, puts the relaxed state back
and the relaxation goes on. The result is reported in summary.json's `dead_load` (method,
iterations, residual, potential energy, wall time). See docs/static.md.
"""
import time

import numpy as np


MAX_IT = 100      # Newton iterations per solve (the regularised fall-back gets 8x as many)
# polish: the first equilibrium (regularised) and the whole solve within these many iterations,
# else the relaxation goes on (measured from relaxations to 1e-3, first + the rest: T092
# 10 + 5, barrier.mesh_size = 1.0 6 + 1; barrier.rope_elements = 4's first needs 60 and
# mesh_size 0.25's several hundred, where relaxing on is cheaper)
POLISH_FIRST, POLISH_BUDGET = 15, 60


def potential_energy(structure):
    """Strain energy + gravity potential - work of the point loads [J] at the current
    displacement, measured from the reference state (collective)."""
    st = structure.state
    strain = 0.0
    for c in structure.components:
        c.pull_displacement()
        strain += c.strain_energy()
    grav = -st.sum(float(np.dot(structure.f_grav, st.u)))
    load = -st.sum(float(np.dot(structure.f_load, st.u)))
    return float(strain + grav + load)


def equilibrium_signature(sim):
    """Numbers that tell nearby equilibria apart: the potential energy [J] and the mean
    out-of-plane (z) displacement of the net's nodes [m] (T092's two dead-load states differ
    by the sign of the net's lower bow in z)."""
    s = sim.structure
    out = {"potential_energy_J": potential_energy(s)}
    U = s.displacement()
    net = sim.groups.get("net") if isinstance(sim.groups, dict) else None   # (kind, cells)
    if net is not None and len(net[1]):
        ids = np.unique(np.asarray(net[1]).ravel())
        ids = ids[ids < len(U)]
        out["net_mean_uz_m"] = float(U[ids, 2].mean())
    out["max_displacement_m"] = float(np.linalg.norm(U, axis=1).max())
    return out


def _cable_states(s):
    return {c.name: c.get_state() for c in s.components if c.static_history() is not None}


def _restore(s, u0, cables0):
    """Put the displacement and the cables' friction states back (a failed solve)."""
    s.state.u[:] = u0
    for c in s.components:
        if c.name in cables0:
            c.set_state(cables0[c.name])


def static_dead_load(sim):
    """Run the static dead load on sim.structure; returns the info dict, or None when
    dead_load = "auto" falls back to relaxation."""
    from structure_fenicsx import static_solver
    from .run_stopped import RunStopped
    sc, s = sim.scene, sim.structure
    st = sc["structure"]
    mode = st["dead_load"]
    t0 = time.perf_counter()
    u0 = s.state.u.copy()
    cables0 = _cable_states(s)
    why = None
    try:
        solver = static_solver.StaticSolver(s)
    except NotImplementedError as e:
        solver, why = None, str(e)
    if solver is not None:
        try:
            ok, its, res = solver.solve(tol=st["static_tolerance"], max_it=MAX_IT,
                                        load_steps=st["static_load_steps"])
            extra = dict(solver.info)
        finally:
            solver.destroy()
        if not ok:
            why = (f"no equilibrium after {its} iterations (residual {res:.3g} N, load factor "
                   f"{extra['reached_load_factor']:.3g} reached)")
    if why is not None:
        _restore(s, u0, cables0)
        msg = f"static dead load failed: {why}"
        if mode == "static":
            raise RunStopped(msg + "; set structure.dead_load = \"relax\" or \"auto\"")
        if sim.rank == 0:
            print(msg + "; falling back to dynamic relaxation")
        sim._static_failure = msg
        return None
    s.reset_clock()
    sim.save_dead_load()
    R = s.reactions()
    weight = s.total_mass() * float(np.linalg.norm(s.gravity))
    info = {"method": "static", "static_iterations": its,
            "friction_iterations": extra["friction_iterations"],
            "regularised": extra["regularised"], "load_steps": extra["load_steps"],
            "residual_N": res, "wall_s": time.perf_counter() - t0,
            "reaction_N": R.tolist(), "weight_N": weight}
    info.update(equilibrium_signature(sim))
    if sim.rank == 0:
        print(f"dead-load equilibrium (static): {its} Newton iterations, "
              f"{extra['friction_iterations']} friction updates, residual {res:.3g} N, "
              f"potential energy {info['potential_energy_J']:.6g} J")
    return info


def polish(sim):
    """dead_load = "polish", called by the relaxation at polish_from: the static solve from
    the relaxed state, its first equilibrium by pseudo-transient continuation scaled by the
    tangent's diagonal (`StaticSolver.regularised`: the relaxed barrier's tangent is nearly
    singular along the compressed net's bow modes, where Newton's steps overshoot), within
    POLISH_FIRST / POLISH_BUDGET iterations. Returns (True, figures for summary.json) with
    the equilibrium left in the structure, or (False, {"static_failure": why}) with the
    relaxed state (displacement, friction state) put back (collective)."""
    from structure_fenicsx import static_solver
    s, st = sim.structure, sim.scene["structure"]
    t0 = time.perf_counter()
    U0 = s.displacement()
    u0, cables0 = s.state.u.copy(), _cable_states(s)
    solver = static_solver.StaticSolver(s)
    try:
        ok, its, res = solver.solve(tol=st["static_tolerance"], max_it=MAX_IT, load_steps=1,
                                    first="regularised", first_max_it=POLISH_FIRST,
                                    budget=POLISH_BUDGET)
        extra = dict(solver.info)
    finally:
        solver.destroy()
    if not ok:
        _restore(s, u0, cables0)
        return False, {"static_failure": f"static polish failed after {its} iterations (residual {res:.3g} N)"}
    shift = float(np.linalg.norm(s.displacement() - U0, axis=1).max())
    if sim.rank == 0:
        print(f"dead-load equilibrium polished (static): {its} Newton iterations, residual "
              f"{res:.3g} N, moved the relaxed state by at most {shift:.3g} m")
    return True, {"method": "relax+static", "static_iterations": its,
                  "friction_iterations": extra["friction_iterations"], "residual_N": res,
                  "static_wall_s": time.perf_counter() - t0, "polish_shift_m": shift}
