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
pair conserves momentum to round-off. Only the components a scene declares are built; `dem`
is imported only with rocks, dolfinx only with structural components.
"""
import math
import os
import sys
import time

import numpy as np

from .scene import SceneError


class RunStopped(RuntimeError):
    """A blow-up or an energy-balance failure; the message says where and why."""


class Simulation:
    def __init__(self, scene, out=None, comm=None, allow_code=False):
        """allow_code: the scene may run its code (a [[membrane]] law_file, a gmsh script as
        mesh.file); False refuses such a scene (SceneError), "skip" builds it without running
        the code (`rockfall check`: a user law is stood in for by the default law)."""
        self._t_construct = time.perf_counter()     # summary.json setup_s counts from here
        from .build_structure import load_mesh
        self.scene = scene
        self.allow_code = allow_code
        self.out = out
        if comm is None:
            from mpi4py import MPI
            comm = MPI.COMM_WORLD
        self.comm = comm
        self.rank = comm.rank
        self.X, self.groups = load_mesh(scene, allow_code)
        self.structure = None
        self.dem = None
        self.interface = None
        structural = scene["membrane"] or scene["truss"] or scene["sliding_cable"]
        if structural:
            from .build_structure import build_structure
            self.structure, _ = build_structure(scene, self.X, self.groups, comm, allow_code)
            try:
                self.structure.finalize()
            except SceneError:
                raise
            except ValueError as e:
                from .build_structure import finalize_error
                raise SceneError(f"{scene['_file']}: {finalize_error(scene, str(e))}") from None
            from .build_structure import check_initial_state
            check_initial_state(scene, self.structure)
        if scene["rock"] or scene["wall"]:
            if not scene["rock"]:
                raise SceneError(f"{scene['_file']}: [[wall]]: walls without rocks do nothing")
            from .build_dem import build_dem
            self.dem = build_dem(scene, self.X, self.groups)
        if self.dem is not None and self.structure is not None and scene["membrane"]:
            self._add_net_to_dem()
        if self.dem is not None:
            from .build_dem import check_initial_overlaps
            check_initial_overlaps(scene, self.dem)
        self._choose_dt()

    # -- set-up -----------------------------------------------------------------------
    def _add_net_to_dem(self):
        from dem.hertz_mindlin import ContactMaterial
        from .interface import NetInterface
        from .build_structure import group_cells
        cells = np.vstack([group_cells(self.scene, self.groups, m["group"], "triangle", "[[membrane]]")
                           for m in self.scene["membrane"]])
        self.interface = NetInterface(self.structure, cells)
        st = self.scene["structure"]
        mat = ContactMaterial(young=st["contact_young"], poisson=st["contact_poisson"], name="net")
        x, v = self.interface.pull()
        self.net_set = self.dem.add_triangle_set(x.copy(), self.interface.triangles, mat, velocities=v.copy(),
                                                 moving=True, name="net")
        # after each step gather only the interface nodes near the rocks (identical results)
        self.interface.track(self.dem)

    def _contact_node_dt(self):
        """Stability of the contact spring between a sphere and the lightest net node:
        omega^2 = k_max (1/m_rock + 1/m_node), k_max = 2 E* sqrt(R delta_max) at the largest
        Hertz overlap for the current approach speed (the notes' bound with sum N_i^2 <= 1)."""
        from dem.hertz_mindlin import effective_young, hertz_max_overlap
        m_node = self.interface.min_free_node_mass()
        if not math.isfinite(m_node):
            return math.inf
        net_mat = self.dem.triangle_sets[self.net_set].material
        speed = self._impact_speed()
        overlap = self._initial_net_overlap()
        dt = math.inf
        from dem.hertz_mindlin import damping_ratio
        for i, (cl, mat, name) in enumerate(self.dem.rocks):
            Es = effective_young(mat, net_mat)
            R = float(cl.radii.max())
            # a rock that starts overlapping the net is at least that deep in contact
            d = max(hertz_max_overlap(R, Es, cl.mass, speed), float(overlap[i]))
            k = 2.0 * Es * math.sqrt(R * d)
            omega = math.sqrt(k * (1.0 / cl.mass + 1.0 / m_node))
            # the contact dashpot c = 2 gamma sqrt(m_rock k) acts on a node far lighter than the
            # rock: its damping ratio on the node-contact mode is large, and the explicit step
            # shrinks to (2/omega)(sqrt(1 + xi^2) - xi) (the notes' damped limit)
            m_eff = 1.0 / (1.0 / cl.mass + 1.0 / m_node)
            xi = damping_ratio(mat.restitution) * math.sqrt(cl.mass / m_eff)
            dt = min(dt, 2.0 / omega * (math.sqrt(1.0 + xi * xi) - xi))
        return dt

    def _initial_net_overlap(self):
        """Largest initial overlap [m] of each rock's spheres with the net's triangles (0 if
        none): sphere radius minus the distance of its centre to the nearest triangle."""
        from dem.triangle_geometry import point_triangle_distance2
        x, _ = self.interface.pull()
        x = np.ascontiguousarray(x)
        tri = self.interface.triangles
        sx, sr = self.dem.sphere_positions()
        rock_of = self.dem.sph_rock
        out = np.zeros(len(self.dem.rocks))
        lo = x[tri].min(axis=1)
        hi = x[tri].max(axis=1)
        for k in range(len(sr)):
            p, r = sx[k], float(sr[k])
            near = np.nonzero(((lo - r <= p) & (p <= hi + r)).all(axis=1))[0]
            if not len(near):
                continue
            d2 = min(point_triangle_distance2(p[0], p[1], p[2], x, *(int(n) for n in tri[j])) for j in near)
            out[rock_of[k]] = max(out[rock_of[k]], r - math.sqrt(d2))
        return out

    def _impact_speed(self):
        w = self.dem.angular_velocities
        return max([1.0] + [float(np.linalg.norm(self.dem.vel[i]) + np.linalg.norm(w[i]) * cl.bounding_radius)
                            for i, (cl, _, _) in enumerate(self.dem.rocks)])

    def _choose_dt(self):
        sc = self.scene
        t = sc["time"]
        limits = {}
        if self.structure is not None:
            dt_s, per = self.structure.stable_dt()
            limits.update({f"structure:{k}": v for k, v in per.items()})
            limits["structure"] = dt_s
        strong = sc["coupling"]["scheme"] == "strong"
        if strong and self.interface is None:
            raise SceneError(f"{sc['_file']}: coupling.scheme: \"strong\" needs rocks and a membrane (a DEM-FEM interface)")
        if self.interface is not None:
            limits["contact-net node"] = self._contact_node_dt()
            # a net node in contact carries the membrane's and the contact's stiffness: their
            # frequencies add in quadrature (omega^2 <= omega_s^2 + omega_c^2, Weyl)
            limits["structure+contact"] = 1.0 / math.sqrt(1.0 / limits["structure"] ** 2 +
                                                          1.0 / limits["contact-net node"] ** 2)
        # strong coupling treats the contact on the net implicitly: its node limit does not bind
        binding = {k: v for k, v in limits.items() if not (strong and k in ("contact-net node", "structure+contact"))}
        stable = min(binding.values()) if binding else math.inf
        self.dem_dt_recommended = None
        if self.dem is not None:
            self.dem_dt_recommended, self.dem_reasons = self.dem.recommended_time_step(self._impact_speed())
        if t["dt"] == "auto":
            dt = t["safety"] * stable if math.isfinite(stable) else self.dem_dt_recommended
        else:
            dt = t["dt"]
            if dt > stable and not t["force_dt"]:
                worst = min(binding, key=binding.get)
                raise SceneError(f"{sc['_file']}: time.dt: {dt:.4g} s is above the stable step {stable:.4g} s "
                                 f"(set by {worst}); lower it, use \"auto\", or set time.force_dt = true")
        if dt > t["end"]:
            dt = t["end"]
        self.dt = dt
        self.stable_dt = stable
        self.limits = limits
        self._name_binding_limit(binding)
        sub = sc["coupling"]["subcycles"]
        if self.dem is None:
            self.subcycles = 0
        elif sub == "auto":
            self.subcycles = max(1, int(math.ceil(dt / self.dem_dt_recommended * (1 - 1e-12))))
        else:
            if sub != int(sub) or sub < 1:
                raise SceneError(f"{sc['_file']}: coupling.subcycles: must be \"auto\" or an integer >= 1 (got {sub})")
            self.subcycles = int(sub)
        self.n_steps = int(math.ceil(t["end"] / dt - 1e-9))
        from .scene import check_run_size
        check_run_size(sc, dt, self.n_steps, self.subcycles, stable,
                       min(binding, key=binding.get) if binding else "the DEM contact step",
                       self.structure is not None)
        self.strong = None
        if strong:
            from .strong_coupling import StrongCoupling
            self.strong = StrongCoupling(self, sc["coupling"]["max_iterations"], sc["coupling"]["tolerance"])

    def _name_binding_limit(self, binding):
        """binding_limit: the named limit that sets the stable step (the aggregate "structure"
        is reported by its component); dt_net: the net's own stable step (the smallest
        membrane component's) [s]; dt_over_net: dt / dt_net (None without a membrane)."""
        named = {k: v for k, v in binding.items() if k != "structure"}
        self.binding_limit = min(named, key=named.get) if named else "DEM contact step"
        mem = [self.limits[f"structure:{c.name}"] for c in (self.structure.components if self.structure else [])
               if getattr(c, "cell_name", None) == "triangle" and f"structure:{c.name}" in self.limits]
        self.dt_net = min(mem) if mem else None
        self.dt_over_net = self.dt / self.dt_net if self.dt_net else None

    def time_step_report(self):
        """{binding_limit, dt_net, dt_over_net} for describe() and summary.json."""
        return {"binding_limit": self.binding_limit, "dt_net": self.dt_net, "dt_over_net": self.dt_over_net}

    # -- report -----------------------------------------------------------------------
    def describe(self):
        """Components, counts, stable steps and the chosen dt (for `rockfall check`)."""
        d = {"scene": self.scene["scene"]["name"], "ranks": self.comm.size, "components": []}
        if self.X is not None:
            d["nodes"] = int(len(self.X))
        if self.structure is not None:
            for c in self.structure.components:
                kind = type(c).__name__
                count = len(c.cells) if hasattr(c, "cells") else len(c.path)
                unit = {"Membrane": "triangles", "Truss": "elements", "Brake": "elements",
                        "FollowerPressure": "triangles"}.get(kind, "path nodes")
                d["components"].append({"name": c.name, "kind": kind, unit: int(count),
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
        k_r = dem_energy["kinetic"] if dem_energy else 0.0
        k_s = e_struct["kinetic"] if e_struct else 0.0
        strain = (e_struct["strain"] if e_struct else 0.0) + (dem_energy["elastic"] if dem_energy else 0.0)
        grav = (e_struct["gravity_potential"] if e_struct else 0.0) + (dem_energy["potential"] if dem_energy else 0.0)
        diss = (e_struct["dissipated"] if e_struct else 0.0) + (dem_energy["dissipated"] if dem_energy else 0.0)
        work = e_struct["load_work"] if e_struct else 0.0
        # the contact work between rocks and net is internal to the coupled system: the DEM's
        # work_on_triangles is not counted, the net's gain shows in its kinetic/strain energy
        total = k_r + k_s + strain + grav + diss - work
        return [k_r, k_s, strain, grav, diss, work], total

    def energy_part_names(self):
        """Names of the energy.csv columns after balance_error: the parts of `strain` (each
        structural component `strain:<name>`, the rocks' contact springs `strain_contacts`),
        then of `dissipated` (`dissipated_damping`, `rope_friction:<cable>`,
        `plastic_work:<brake>`, `dissipated_contact_normal`, `dissipated_contact_friction`).
        Each group sums to its total (to round-off)."""
        strain, diss = self._part_components()
        names = [f"strain:{c.name}" for c in strain]
        if self.dem is not None:
            names.append("strain_contacts")
        if self.structure is not None:
            names.append("dissipated_damping")
        names += [f"{getattr(c, 'dissipation_kind', 'dissipated')}:{c.name}" for c in diss]
        if self.dem is not None:
            names += ["dissipated_contact_normal", "dissipated_contact_friction"]
        return names

    def _part_components(self):
        comps = self.structure.components if self.structure is not None else []
        return ([c for c in comps if not getattr(c, "is_load", False)],
                [c for c in comps if hasattr(c, "dissipated")])

    def _energy_parts(self, e_struct, dem_energy):
        """The values of `energy_part_names` at this output row [J]."""
        strain, diss = self._part_components()
        vals = [e_struct["strain_by"][c.name] for c in strain] if e_struct else []
        if self.dem is not None:
            vals.append(dem_energy["elastic"] if dem_energy else 0.0)
        if self.structure is not None:
            vals.append(e_struct["dissipated_by"]["damping"])
            vals += [e_struct["dissipated_by"][c.name] for c in diss]
        if self.dem is not None:
            vals += [dem_energy["dissipated_normal"], dem_energy["dissipated_friction"]] if dem_energy else [0.0, 0.0]
        return vals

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
            from structure_fenicsx.dynamic_relaxation import RelaxationDiverged, relax, residual_max
            safety = sc["time"]["safety"]
            dt_r = safety * self.limits["structure"]
            scale_to = None
            if st["relax_mass_scaling"]:
                mem = [self.limits[f"structure:{c.name}"] for c in s.components
                       if getattr(c, "cell_name", None) == "triangle"]
                scale_to = safety * min(mem) if mem else None
            t0 = time.perf_counter()
            try:
                ok, steps, res = relax(s, dt_r, tol=st["relax_tolerance"], max_steps=st["relax_max_steps"],
                                       mass_scale_to=scale_to, safety=safety)
            except RelaxationDiverged as e:
                raise RunStopped(f"dead-load relaxation: {e}") from None
            if not ok:
                raise RunStopped(f"dead-load relaxation did not converge in {steps} steps "
                                 f"(residual {res:.3g} N); raise structure.relax_max_steps or relax_tolerance")
            s.reset_clock()
            self.save_dead_load()
            R = s.reactions()
            # the supports balance the total applied load (weight + point loads, as vectors)
            load = s.comm.allreduce((s.f_grav + s.f_load + s.state.f_ext).reshape(-1, 3).sum(axis=0))
            info = {"relax_steps": steps, "relax_residual_N": res, "relax_wall_s": time.perf_counter() - t0,
                    "reaction_N": R.tolist(), "weight_N": s.total_mass() * float(np.linalg.norm(s.gravity)),
                    "applied_load_N": load.tolist(), "reaction_imbalance_N": float(np.linalg.norm(R + load))}
            if self.rank == 0:
                print(f"dead-load equilibrium: {steps} relaxation steps, residual {res:.3g} N, support "
                      f"reactions {np.linalg.norm(R):.6g} N balance the applied load (weight + point "
                      f"loads) {np.linalg.norm(load):.6g} N to {info['reaction_imbalance_N']:.3g} N")
        if info is not None and st["relax"] and "method" not in info and "initial_state" not in info:
            from .static_dead_load import equilibrium_signature
            info.update(method="relax", **equilibrium_signature(self))
            if getattr(self, "_static_failure", None):
                info["static_failure"] = self._static_failure
            if st["dead_load"] == "polish":
                from .static_dead_load import polish
                polish(self, info)
        if self.interface is not None:
            x, v = self.interface.pull()
            self.dem.set_triangle_nodes(x, v, self.net_set)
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

    def run(self, progress=None, restart=None, stop_after=None, handle_signals=False, overwrite=False):
        """Run to time.end; writes outputs in self.out; returns the summary dict.

        A new run needs self.out missing or empty; overwrite=True deletes the rockfall outputs
        in it first (coupling.outputs.prepare_folder).
        restart: a folder with a checkpoint.npz of this scene (outputs are appended there);
        stop_after: stop at the first step boundary at or after this simulated time [s] with a
        checkpoint (as an interrupt does; RunStopped); handle_signals: SIGINT/SIGTERM stop the
        run at the next step boundary with a checkpoint instead of killing it."""
        from . import checkpoint as ckpt
        from .atomic_files import remove_stale_temps
        from .outputs import RunOutputs, prepare_folder
        sc = self.scene
        s, dem, itf = self.structure, self.dem, self.interface
        dt, nsub = self.dt, self.subcycles
        every = max(1, int(round(sc["output"]["interval"] / dt)))
        xdmf_every = every * max(1, int(round(sc["output"]["xdmf_interval"] / (every * dt))))
        ck_int = sc["output"]["checkpoint_interval"]
        ck_every = max(1, int(round(ck_int / dt))) if ck_int > 0 else 0
        ck_dir = self.out if (ck_int > 0 or restart is not None) else None
        force_cols = []
        if s is not None:
            force_cols = [c.name for c in s.components if hasattr(c, "axial_force") or hasattr(c, "max_axial_force")]
        if restart is not None:
            if os.path.abspath(restart) != os.path.abspath(self.out):
                raise ValueError(f"--restart {restart}: the outputs continue in the checkpoint's folder "
                                 f"(give no --out, or the same folder)")
            data = ckpt.load(restart, sc)
            loop = ckpt.restore(self, data)
            loop["restarts"] = loop.get("restarts", 0) + 1
            if loop["step"] > self.n_steps:
                raise ValueError(f"--restart {restart}: the checkpoint is at t = {loop['step'] * dt:.6g} s, "
                                 f"beyond time.end = {sc['time']['end']:g} s")
            self._on_root(lambda: remove_stale_temps(self.out))
            out = ckpt.AppendOutputs(self.out, force_cols, self.comm, data["files"])
            deadload = loop["deadload"]
            if self.rank == 0:
                print(f"restart from {os.path.join(restart, ckpt.FILE)}: step {loop['step']}, "
                      f"t = {loop['step'] * dt:.6g} s")
        else:
            self._on_root(lambda: prepare_folder(self.out, overwrite))
            deadload = self.prepare_structure()
            self._initial_interface_force()
            x_old = v_old = None
            if itf is not None:
                x_old, v_old = itf.pull()
                x_old, v_old = x_old.copy(), v_old.copy()
            loop = dict(step=0, peak={c: 0.0 for c in force_cols}, max_u=0.0, max_err=0.0, e0=None,
                        scale=0.0, dem_e=dem.energy_balance() if dem is not None else None,
                        x_old=x_old, v_old=v_old, prev_cols=None, warned=[], wall=0.0,
                        deadload=deadload, restarts=0)
            out = RunOutputs(self.out, force_cols, self.rank, self.energy_part_names())
        peak, max_u, max_err = loop["peak"], loop["max_u"], loop["max_err"]
        e0, scale, dem_e = loop["e0"], loop["scale"], loop["dem_e"]
        x_old, v_old = loop["x_old"], loop["v_old"]
        prev_cols, warned = loop["prev_cols"], loop["warned"]
        start = loop["step"]
        # the optional outputs (coupling/output_observer.py): reactions, probes, rock frames,
        # contacts, filtered forces
        from .output_observer import make_observers
        self._output_every, self._xdmf_every = every, xdmf_every
        observers = make_observers(self, loop.get("observers") if restart is not None else None)
        xdmf = None
        if s is not None and sc["output"]["xdmf"] and any(hasattr(c, "mesh") for c in s.components):
            from structure_fenicsx.output import XdmfWriter
            name = "structure.xdmf" if not loop["restarts"] else f"structure.restart{loop['restarts']}.xdmf"
            xdmf = XdmfWriter(s, os.path.join(self.out, name), tmp_stem=self._xdmf_temp(name))
        if progress is None:
            progress = sc["output"]["progress"] and sys.stderr.isatty() and self.rank == 0
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=self.n_steps, initial=start, unit="step", dynamic_ncols=True, file=sys.stderr)
        f_avg = np.zeros((len(itf.nodes), 3)) if (itf is not None and nsub > 1) else None

        def checkpoint(at_step):
            if ck_dir is None:
                return
            if itf is not None:
                # the node positions / velocities the DEM last saw (with one DEM step per
                # structure step _dem_advance does not keep its own copy)
                np.copyto(x_old, itf.x)
                np.copyto(v_old, itf.v)
            loop.update(step=at_step, peak=peak, max_u=max_u, max_err=max_err, e0=e0, scale=scale, dem_e=dem_e,
                        x_old=x_old, v_old=v_old, prev_cols=prev_cols, warned=warned,
                        wall=loop_wall0 + time.perf_counter() - t0,
                        observers={ob.name: ob.state() for ob in observers})
            ckpt.save(self, loop, out, ck_dir)

        self._signalled = None
        old_handlers = self._install_signals() if handle_signals else None
        stop = None
        stop_step = None
        loop_wall0 = loop["wall"]
        t0 = time.perf_counter()
        setup_s = t0 - self._t_construct            # construction to the first step (dead load included)
        step = start
        try:
            for step in range(start, self.n_steps):
                t_n = step * dt
                if step > start and ck_every and step % ck_every == 0:
                    checkpoint(step)
                why = self._interrupted(step, t_n, stop_after)
                if why is not None:
                    checkpoint(step)
                    stop, stop_step = why, step
                    break
                write = step % every == 0
                if write and dem is not None:
                    self._write_rocks(out, t_n)
                if self.strong is not None:
                    it, rel = self.strong.step(dt)
                    if not (rel <= sc["coupling"]["max_residual"]):
                        raise RunStopped(f"strong coupling diverged at step {step} (t = {t_n:.6g} s): relative interface "
                                         f"force residual {rel:.3g} after {it} iterations > coupling.max_residual = "
                                         f"{sc['coupling']['max_residual']:g}; lower time.dt (the contact on the "
                                         f"lightest net nodes limits it to ~{self.limits.get('contact-net node', math.nan):.3g} s)")
                elif s is not None:
                    s.step(dt)
                e_s = s.energies() if (s is not None and write) else None
                balance_stop = None
                if write:
                    cols, total = self._energy_row(e_s, dem_e)
                    if e0 is None:
                        e0 = total
                    # relative to the energy in motion: kinetic + strain + dissipated + load work
                    scale = max(scale, cols[0] + cols[1] + abs(cols[2]) + abs(cols[4]) + abs(cols[5]))
                    err = (total - e0) / max(scale, 1e-30)
                    max_err = max(max_err, abs(err))
                    out.energy.row([t_n] + cols + [err] + self._energy_parts(e_s, dem_e))
                    if s is not None:
                        U = s.displacement()
                        self._check_structure(U, s, step, t_n)
                        max_u = max(max_u, float(np.linalg.norm(U, axis=1).max()))
                        row = []
                        for c in s.components:
                            if c.name in peak:
                                f = float(np.max(c.axial_force())) if hasattr(c, "axial_force") else c.max_axial_force()
                                peak[c.name] = max(peak[c.name], f)
                                row.append(f)
                        if force_cols:
                            out.forces.row([t_n] + row)
                        if xdmf is not None and step % xdmf_every == 0:
                            xdmf.write(t_n)
                    for ob in observers:
                        ob.at_output(t_n, step)
                    try:
                        self._check_balance(err, cols, prev_cols, step, t_n, warned)
                    except RunStopped as e:
                        balance_stop = str(e)     # finish the step: the state stays consistent
                    prev_cols = cols
                if dem is not None:
                    if self.strong is None:
                        self._dem_advance(x_old, v_old, f_avg, dt, nsub)
                    dem_e = dem.energy_balance() if (step + 1) % every == 0 else dem_e
                    if write:
                        self._check_rocks(step, t_n)
                if balance_stop is not None:
                    # an energy-balance stop leaves a finite state: checkpoint it (a restart
                    # with a larger checks.balance_stop continues the run)
                    checkpoint(step + 1)
                    stop, stop_step = balance_stop, step + 1
                    break
                if bar is not None and step % 50 == 49:
                    bar.update(50)
                    bar.set_postfix_str(f"t={t_n + dt:.4f}s")
            else:
                step = self.n_steps
                stop_step = step
                # always at the end, before the last rocks row (a restart with a later
                # time.end continues from here)
                checkpoint(step)
        except RunStopped as e:
            # a blow-up: the state is not usable, the last periodic checkpoint stays
            stop, stop_step = str(e), step
        finally:
            if bar is not None:
                bar.close()
            if xdmf is not None:
                xdmf.close()            # also on an unexpected error: the file stays readable
            if old_handlers is not None:
                self._restore_signals(old_handlers)
        wall = loop_wall0 + time.perf_counter() - t0
        t_end = stop_step * dt
        if stop is None and dem is not None:
            self._write_rocks(out, t_end)
        summary = {"scene": sc["scene"]["name"], "wall_time_s": wall, "steps": stop_step,
                   "simulated_s": t_end, "dt": dt, "stable_dt": self.stable_dt if math.isfinite(self.stable_dt) else None,
                   "subcycles": nsub, "ranks": self.comm.size, "max_energy_balance_error": max_err,
                   "final_positions": {}, "final_velocities": {}, "max_net_displacement": max_u, "peak_forces": peak,
                   "stopped": stop, "dead_load": deadload, "restarts": loop["restarts"],
                   "checkpoint": os.path.join(ck_dir, ckpt.FILE) if ck_dir else None,
                   "coupling": self.strong.summary() if self.strong is not None else {"scheme": "weak"}}
        summary["setup_s"] = setup_s
        summary.update(self.time_step_report())
        if dem is not None:
            for i, (_, _, name) in enumerate(dem.rocks):
                summary["final_positions"][name] = dem.pos[i].tolist()
                summary["final_velocities"][name] = dem.vel[i].tolist()
        for ob in observers:
            ob.close(summary)
        out.write_summary(summary)
        out.close()
        if sc["output"]["plots"] and self.rank == 0:
            from .plots import make_plots
            make_plots(self.out, sc["gravity"]["vector"])
        if stop is not None:
            raise RunStopped(stop)
        return summary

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

    # -- interrupts -------------------------------------------------------------------
    def _install_signals(self):
        import signal
        import threading
        if threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            self._signalled = signal.Signals(signum).name

        old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
        return old

    def _restore_signals(self, old):
        import signal
        for sig, h in old.items():
            signal.signal(sig, h)

    def _interrupted(self, step, t, stop_after):
        """The reason to stop at this step boundary (a signal or stop_after), or None; the
        same on every rank (signals are compared every 20 steps under MPI)."""
        why = None
        if stop_after is not None and t >= stop_after - 1e-9 * self.dt:
            why = f"stopped at step {step} (t = {t:.6g} s) as asked (stop_after = {stop_after:g} s)"
        sig = self._signalled
        if self.comm.size > 1:
            if step % 20:
                return why
            sig = self.comm.allreduce(1 if sig else 0) and (sig or "signal")
        if sig and why is None:
            why = f"interrupted by {sig} at step {step} (t = {t:.6g} s)"
        if why is not None and self.out is not None:
            why += f"; continue with --restart {self.out}"
        return why

    # -- run checks ---------------------------------------------------------------------
    ENERGY_NAMES = ("kinetic_rocks", "kinetic_structure", "strain", "gravity_potential", "dissipated", "external_work")

    def _check_balance(self, err, cols, prev, step, t, warned):
        """Warn once past checks.balance_warn, stop past checks.balance_stop, naming the step and
        the energy term that moved most since the previous output row."""
        ch = self.scene["checks"]
        if abs(err) < ch["balance_warn"] or prev is None:
            return
        k = int(np.argmax(np.abs(np.subtract(cols, prev))))
        what = f"{self.ENERGY_NAMES[k]} changed most ({prev[k]:.4g} -> {cols[k]:.4g} J)"
        if abs(err) >= ch["balance_stop"]:
            raise RunStopped(f"energy balance error {err:+.3g} at step {step} (t = {t:.6g} s) exceeds "
                             f"checks.balance_stop = {ch['balance_stop']:g}; {what}")
        if not warned and self.rank == 0:
            warned.append(step)
            print(f"rockfall: warning: energy balance error {err:+.3g} at step {step} (t = {t:.6g} s) "
                  f"exceeds checks.balance_warn = {ch['balance_warn']:g}; {what}", file=sys.stderr)

    def _check_structure(self, U, s, step, t):
        bad = ~np.isfinite(U).all(axis=1)
        if bad.any():
            node = int(np.nonzero(bad)[0][0])
            comp = next((c.name for c in s.components if node in set(c.node_ids().tolist())), "?")
            raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): node {node} of component {comp!r} has a "
                             f"non-finite displacement (is dt = {self.dt:.3g} s too large?)")
        vmax = self.scene["checks"]["max_speed"]
        v = np.abs(s.state.v).reshape(-1, 3).max(axis=1) if s.state.n_owned else np.zeros(0)
        fast = s.comm.allreduce(float(v.max(initial=0.0)))
        if fast > vmax:
            node = int(np.argmax(v) + s.state.node_range[0]) if len(v) and v.max() == fast else -1
            raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): a structure node moves at {fast:.3g} m/s "
                             f"> checks.max_speed = {vmax:g} m/s" + (f" (node {node})" if node >= 0 else ""))

    def _check_rocks(self, step, t):
        dem = self.dem
        vmax = self.scene["checks"]["max_speed"]
        for i, (_, _, name) in enumerate(dem.rocks):
            if not (np.isfinite(dem.pos[i]).all() and np.isfinite(dem.vel[i]).all()):
                raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): rock {name!r} has a non-finite state")
            sp = float(np.linalg.norm(dem.vel[i]))
            if sp > vmax:
                raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): rock {name!r} moves at {sp:.3g} m/s "
                                 f"> checks.max_speed = {vmax:g} m/s")

    def weak_step(self):
        """One weakly coupled step of dt outside `run` (tests, benchmarks, studies driving the
        loop themselves): structure t_n -> t_n+1 with the interface force of t_n, then the DEM
        with the new node positions. Returns the forces on the interface nodes of t_n+1 (a
        reused array: the DEM's)."""
        self.structure.step(self.dt)
        self._dem_advance(None, None, None, self.dt, 1)
        return self.dem.triangle_node_forces(self.net_set)

    def _dem_advance(self, x_old, v_old, f_avg, dt, nsub):
        """DEM from t_n to t_n+1 in nsub sub-steps; the net nodes move linearly in time from
        x_old, v_old (the nodes of t_n, updated here) and the sub-steps' forces are averaged in
        f_avg (n, 3). With nsub = 1 none of the three is used (pass None)."""
        dem, itf = self.dem, self.interface
        if itf is None:
            for _ in range(nsub):
                dem.step(dt / nsub)
            return
        x_new, v_new = itf.pull()
        # after a near-only gather the DEM's nodes moved by at most the structure's largest
        # node step (far nodes keep their values): a bound that spares the DEM a node pass
        hint = None if itf.last_pull_full else self.structure.max_node_step * (1.0 + 1e-9) + 1e-12
        if nsub == 1:
            # one DEM step: its node forces are zero outside the nodes it touched (it clears
            # last step's), so only those rows and last step's change
            dem.set_triangle_nodes(x_new, v_new, self.net_set, hint)
            dem.step(dt)
            itf.push_rows(dem.triangle_node_forces(self.net_set), dem.triangle_touched_nodes(self.net_set))
            return
        h = dt / nsub
        # the sub-steps' nodes in one kept array: the DEM keeps its compiled-call arguments
        # while it is handed the same array objects
        xk = getattr(self, "_x_sub", None)
        if xk is None or xk.shape != x_new.shape:
            xk = self._x_sub = np.empty_like(x_new)
        for k in range(1, nsub + 1):
            a = k / nsub
            if k == nsub:
                np.copyto(xk, x_new)
            else:
                np.multiply(x_old, 1 - a, out=xk)
                xk += a * x_new
            dem.set_triangle_nodes(xk, v_new, self.net_set, None if hint is None else hint / nsub)
            dem.step(h)
            if k == 1:
                np.copyto(f_avg, dem.triangle_node_forces(self.net_set))
            else:
                f_avg += dem.triangle_node_forces(self.net_set)
        f_avg /= nsub
        itf.push(f_avg)
        x_old[:] = x_new
        v_old[:] = v_new

    def _write_rocks(self, out, t):
        dem = self.dem
        w = dem.angular_velocities
        for i, (_, _, name) in enumerate(dem.rocks):
            out.rocks.row([t, name] + dem.pos[i].tolist() + dem.vel[i].tolist() + w[i].tolist())

    def destroy(self):
        if getattr(self, "strong", None) is not None:
            self.strong.destroy()
        if self.interface is not None:
            self.interface.destroy()
        if self.structure is not None:
            self.structure.destroy()
