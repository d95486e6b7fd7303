"""A scene, built and run: the staggered DEM-FEM loop (paper section 2.3).

Weak coupling, one pass per step, consistent staggering (n -> n+1):

    1. structure: central-difference step t_n -> t_n+1 with the contact forces of t_n
    2. interface: node positions/velocities of t_n+1 -> DEM triangles
    3. DEM: rocks t_n -> t_n+1 (k sub-steps, nodes interpolated in time), contact forces of
       t_n+1 (time-averaged over the sub-steps: the impulse is kept)
    4. interface: forces ON the nodes (barycentric weights of the contact points) ->
       the structure's external force for the next step

The force a rock feels at a contact point and the forces given to the triangle's nodes are
equal and opposite with the same moment (the DEM distributes by barycentric weights), so the
pair conserves momentum to round-off.

`Simulation` is the facade: the scene builds a Model (coupling.model: mesh, structure, rocks,
interface), a TimeStepPolicy (coupling.time_step_policy) chooses dt, and `run` hands a
stepper (coupling.steppers) and a list of observers (coupling.output_observer) to the run
loop (coupling.run_loop).
"""
import math
import os
import time

import numpy as np

from .energy_output import energy_part_names, energy_parts, energy_row
from .run_stopped import RunStopped  # noqa: F401  (public: coupling.simulation.RunStopped)
from .scene import SceneError
from .steppers import DemAdvance, WeakStepper




class Simulation:
    """The facade of a run. Built from a scene: model (coupling.model.Model) and its parts X,
    groups, structure, dem, interface, net_set (with an interface); policy (a TimeStepPolicy)
    and its dt, stable_dt, limits, subcycles, n_steps, dem_dt_recommended, binding_limit,
    dt_net, dt_over_net; strong (a StrongCoupling, or None for the weak scheme)."""

    def __init__(self, scene, out=None, comm=None, allow_code=False):
        """allow_code: the scene may run its code (a [[membrane]] law_file, [extensions] files,
        a gmsh script as mesh.file); False refuses such a scene (SceneError), "skip" builds it
        without running the code (`rockfall check`: a user law is stood in for by the default
        law)."""
        self._t_construct = time.perf_counter()     # summary.json setup_s counts from here
        from .model import Model
        from .time_step_policy import TimeStepPolicy
        self.scene = scene
        self.allow_code = allow_code
        self.out = out
        if comm is None:
            from mpi4py import MPI
            comm = MPI.COMM_WORLD
        self.comm = comm
        self.rank = comm.rank
        self.strong = None
        self.model = m = Model(scene, comm, allow_code)
        self.X, self.groups = m.X, m.groups
        self.structure, self.dem, self.interface = m.structure, m.dem, m.interface
        self._dem_path = None                       # the DEM-advance path of both schemes
        if m.interface is not None:
            self.net_set = m.net_set
            self._dem_path = DemAdvance(m.dem, m.net_set, len(m.interface.nodes))
        self.policy = p = TimeStepPolicy(scene, m)
        self.dt, self.stable_dt, self.limits = p.dt, p.stable_dt, p.limits
        self.subcycles, self.n_steps = p.subcycles, p.n_steps
        self.dem_dt_recommended = p.dem_dt_recommended
        if m.dem is not None:
            self.dem_reasons = p.dem_reasons
        self.binding_limit, self.dt_net, self.dt_over_net = p.binding_limit, p.dt_net, p.dt_over_net
        if p.sub_stepped:
            self.structure.sub_step([c for c in self.structure.components if c.name in p.sub_stepped],
                                    p.sub_steps)
        if p.strong:
            from .strong_coupling import StrongCoupling
            self.strong = StrongCoupling(self, scene["coupling"]["max_iterations"], scene["coupling"]["tolerance"])
        self.net_dashpot = None
        if p.implicit_net_dashpot:
            from .net_dashpot import NetDashpots
            self.net_dashpot = NetDashpots(self)
            self._dem_path.impulses = self.net_dashpot.take_impulses
        self.structure_step = self.net_dashpot.structure_step if self.net_dashpot is not None else \
            (self.structure.step if self.structure is not None else None)

    def _contact_node_dt(self):
        """The contact-net node limit [s] at the rocks' current speed (TimeStepPolicy)."""
        return self.policy.contact_node_dt()

    def time_step_report(self):
        """{binding_limit, dt_net, dt_over_net} for describe() and summary.json."""
        return self.policy.report()

    # -- report -----------------------------------------------------------------------
    def describe(self):
        """Components, counts, stable steps and the chosen dt (for `rockfall check`)."""
        d = {"scene": self.scene["scene"]["name"], "ranks": self.comm.size, "components": []}
        if self.X is not None:
            d["nodes"] = int(len(self.X))
        if self.structure is not None:
            for c in self.structure.components:
                d["components"].append({"name": c.name, "kind": type(c).__name__, c.count_unit: int(c.count()),
                                        "stable_dt": self.limits.get(f"structure:{c.name}")})
            d["structure_mass_kg"] = self.structure.total_mass()
        if self.dem is not None:
            for cl, mat, name in self.dem.rocks:
                d["components"].append({"name": name, "kind": "Rock", "spheres": int(cl.n_spheres),
                                        "mass_kg": cl.mass, "young": mat.young})
            for p in self.dem.planes:
                d["components"].append({"name": p.name, "kind": "Plane"})
            for ts in self.dem.triangle_sets:
                d["components"].append({"name": ts.name, "kind": "TriangleSet", "triangles": int(len(ts.triangles))})
            d["dem_dt_recommended"] = self.dem_dt_recommended
            d["subcycles"] = self.subcycles
        d["stable_dt"] = self.stable_dt if math.isfinite(self.stable_dt) else None
        d["limits"] = self.limits
        d.update(self.time_step_report())
        d["dt"] = self.dt
        d["steps"] = self.n_steps
        return d

    # -- energy ---------------------------------------------------------------------------
    def _energy_row(self, e_struct, dem_energy):
        """The six energy.csv columns and the total [J] (coupling.energy_output.energy_row)."""
        return energy_row(e_struct, dem_energy)

    def energy_part_names(self):
        """Names of the energy.csv columns after balance_error: the parts of `strain` (each
        structural component `strain:<name>`, the rocks' contact springs `strain_contacts`),
        then of `dissipated` (`dissipated_damping`, `rope_friction:<cable>`,
        `plastic_work:<brake>`, `dissipated_contact_normal`, `dissipated_contact_friction`).
        Each group sums to its total (to round-off)."""
        return energy_part_names(self.structure, self.dem)

    def _energy_parts(self, e_struct, dem_energy):
        """The values of `energy_part_names` at this output row [J]."""
        return energy_parts(self.structure, self.dem, e_struct, dem_energy)

    # -- dead load ----------------------------------------------------------------------
    def prepare_structure(self):
        """Start state of the structure: a saved state, or the dead-load equilibrium found by
        dynamic relaxation (kinetic damping), saved to deadload.npz; else the reference."""
        sc, s = self.scene, self.structure
        if s is None:
            return None
        st = sc["structure"]
        info = None
        if st["initial_state"]:
            from .scene import resolve_path
            path = resolve_path(sc, st["initial_state"], "[structure].initial_state")
            try:
                s.load_state(path)
            except (ValueError, KeyError) as e:
                raise SceneError(f"{sc['_file']}: [structure].initial_state: {e}") from None
            info = {"initial_state": path}
        elif st["relax"] and st["dead_load"] in ("static", "auto") and self._static_dead_load() is not None:
            info = self._dead_load_info
        elif st["relax"]:
            info = self._relax(st["relax_tolerance"])
        if info is not None and st["relax"] and "method" not in info and "initial_state" not in info:
            from .static_dead_load import equilibrium_signature
            info.update(method="relax", **equilibrium_signature(self))
            if getattr(self, "_static_failure", None):
                info["static_failure"] = self._static_failure
            info.update(getattr(self, "_polished", {}))
        self.model.sync_net()
        return info

    def _relax(self, tol):
        """Dynamic relaxation (kinetic damping) of the structure to tolerance tol, with
        dead_load = "polish" the static solve tried from polish_from on (its figures or its
        failure in self._polished); saves deadload.npz; returns the info dict (RunStopped if
        the relaxation fails)."""
        from structure_fenicsx.dynamic_relaxation import RelaxationDiverged, relax
        sc, s = self.scene, self.structure
        st = sc["structure"]
        attempt = None
        self._polished = {}
        if st["dead_load"] == "polish":
            def attempt_static():
                from .static_dead_load import polish
                ok, self._polished = polish(self)
                return ok
            attempt = (st["polish_from"], attempt_static)
        safety = sc["time"]["safety"]
        dt_r = safety * s.stable_dt()[0]        # every component's, sub-stepped or not
        scale_to = None
        if st["relax_mass_scaling"]:
            mem = [self.limits[f"structure:{c.name}"] for c in s.components
                   if c.cell_name == "triangle"]
            scale_to = safety * min(mem) if mem else None
        t0 = time.perf_counter()
        try:
            ok, steps, res = relax(s, dt_r, tol=tol, max_steps=st["relax_max_steps"],
                                   mass_scale_to=scale_to, safety=safety,
                                   tangent_masses=st["relax_mass_scaling"] and st["relax_masses"] == "tangent",
                                   attempt=attempt)
        except RelaxationDiverged as e:
            raise RunStopped(f"dead-load relaxation: {e}") from None
        if not ok:
            other = "; or try structure.relax_masses = \"members\"" if s.relax_masses == "tangent" else ""
            raise RunStopped(f"dead-load relaxation did not converge in {steps} steps "
                             f"(residual {res:.3g} N); raise structure.relax_max_steps or relax_tolerance"
                             + other)
        s.reset_clock()
        self.save_dead_load()
        R = s.reactions()
        # the supports balance the total applied load (weight + point loads, as vectors)
        load = s.comm.allreduce((s.f_grav + s.f_load + s.state.f_ext).reshape(-1, 3).sum(axis=0))
        info = {"relax_steps": steps, "relax_residual_N": res, "relax_wall_s": time.perf_counter() - t0,
                "relax_masses": s.relax_masses,
                "reaction_N": R.tolist(), "weight_N": s.total_mass() * float(np.linalg.norm(s.gravity)),
                "applied_load_N": load.tolist(), "reaction_imbalance_N": float(np.linalg.norm(R + load))}
        if self.rank == 0:
            polished = self._polished.get("residual_N")
            how = (f"{steps} relaxation steps, residual {res:.3g} N" if polished is None else
                   f"{steps} relaxation steps to {res:.3g} N, then the static solve to {polished:.3g} N")
            print(f"dead-load equilibrium: {how}, support reactions {np.linalg.norm(R):.6g} N balance "
                  f"the applied load (weight + point loads) {np.linalg.norm(load):.6g} N to "
                  f"{info['reaction_imbalance_N']:.3g} N")
            if "static_failure" in self._polished:
                print(f"dead load: {self._polished['static_failure']}; relaxed on to structure.relax_tolerance")
        return info

    def save_dead_load(self):
        """The structure's state as out/deadload.npz (written atomically by rank 0; collective;
        nothing without an output folder)."""
        if not self.out:
            return
        from .atomic_files import atomic_write
        if self.rank == 0:
            os.makedirs(self.out, exist_ok=True)
            with atomic_write(os.path.join(self.out, "deadload.npz")) as f:
                self.structure.save_state(f)
        else:
            self.structure.save_state(None)

    def _static_dead_load(self):
        """The dead load by the static solve (structure.dead_load = "static" or "auto"); None
        when "auto" falls back to relaxation (the state is reset to the reference)."""
        from .static_dead_load import static_dead_load
        info = static_dead_load(self)
        self._dead_load_info = info
        return info

    # -- run ----------------------------------------------------------------------------
    def _initial_interface_force(self):
        """The interface force of t_0 before the first structure step (weak scheme).

        The DEM computes its contact forces of the initial state at its first step (for the
        rocks' first half kick); without this the structure's first step would see zero
        interface force, so a rock that starts overlapping the net would push the net one
        step late (momentum and energy lost). The forces are computed with the net nodes of
        t_0 (exactly what the DEM's first step would do with them) and pushed as f_ext."""
        dem, itf = self.dem, self.interface
        if dem is None or itf is None:
            return
        dem.initial_forces()
        itf.push(dem.triangle_node_forces(self.net_set))

    def run(self, progress=None, restart=None, stop_after=None, handle_signals=False, overwrite=False,
            observers=()):
        """Run to time.end; writes outputs in self.out; returns the summary dict.

        A new run needs self.out missing or empty; overwrite=True deletes the rockfall outputs
        in it first (coupling.outputs.prepare_folder).
        restart: a folder with a checkpoint.npz of this scene (outputs are appended there);
        stop_after: stop at the first step boundary at or after this simulated time [s] with a
        checkpoint (as an interrupt does; RunStopped); handle_signals: SIGINT/SIGTERM stop the
        run at the next step boundary with a checkpoint instead of killing it.
        observers: names of observers registered with coupling.output_observer.register, run
        after the scene's optional outputs, added to the scene's [output] observers (a name in
        both runs once; give the same names to a restart of the run); an unknown name is a
        SceneError listing the registered ones."""
        from .run_loop import RunLoop
        return RunLoop(self, progress, restart, stop_after, handle_signals, overwrite, observers).run()

    def _on_root(self, fn):
        """fn() on rank 0; its ValueError is raised on every rank (collective)."""
        error = None
        if self.rank == 0:
            try:
                fn()
            except ValueError as e:
                error = str(e)
        if self.comm.size > 1:
            error = self.comm.bcast(error, root=0)
        if error is not None:
            raise ValueError(error)

    def _xdmf_temp(self, name):
        """The hidden temporary stem the XDMF/h5 pair is written under until it is closed."""
        from .atomic_files import temp_name
        stem = temp_name(os.path.join(self.out, os.path.splitext(name)[0])) if self.rank == 0 else None
        return self.comm.bcast(stem, root=0) if self.comm.size > 1 else stem

    def weak_step(self):
        """One weakly coupled step of dt outside `run` (tests, benchmarks, studies driving the
        loop themselves): structure t_n -> t_n+1 with the interface force of t_n, then the DEM
        with the new node positions. Returns the forces on the interface nodes of t_n+1 (a
        reused array: the DEM's)."""
        self.structure_step(self.dt)
        self._dem_advance(None, None, None, self.dt, 1)
        return self.dem.triangle_node_forces(self.net_set)

    def _dem_advance(self, x_old, v_old, f_avg, dt, nsub):
        """The weak scheme's DEM half: from t_n to t_n+1 in nsub sub-steps; the net nodes
        move linearly in time from x_old, v_old (the nodes of t_n, updated here) and the
        sub-steps' forces are averaged in f_avg (n, 3), then pushed to the structure. With
        nsub = 1 none of the three is used (pass None). (coupling.steppers.WeakStepper)"""
        WeakStepper.advance(self, x_old, v_old, f_avg, dt, nsub)

    def destroy(self):
        if getattr(self, "strong", None) is not None:
            self.strong.destroy()
        self.model.destroy()
