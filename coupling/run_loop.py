"""The run loop of `Simulation.run`: a stepper advances the coupled system one step of dt,
observers (coupling.output_observer) write the outputs and check the run around it, and the
loop takes checkpoints and handles interrupts at step boundaries.

One step n (t_n = n dt):
    boundary: a periodic checkpoint (every output.checkpoint_interval), then a signal or
              stop_after ends the run here (with a checkpoint)
    observers' before_step          (rocks rows of t_n)
    stepper.structure_half          (strong: the whole iterated step)
    at an output row: observers' at_output (energy row, forces row + structure check, XDMF,
              the optional outputs, the balance check, which may ask to stop after the step)
    stepper.rocks_half              (weak: the DEM t_n -> t_n+1 with the new nodes)
    observers' after_step           (the DEM energies for the next row, rock checks, progress)
At the end: a checkpoint, the summary, the observers' close, summary.json, the plots.

A blow-up (RunStopped from a check) stops at once and keeps the last periodic checkpoint (the
state is not usable); an energy-balance stop or an interrupt finishes the step and
checkpoints it, so `--restart` continues the run.
"""
import math
import os
import sys
import time

from .output_observer import overrides


class LoopState:
    """The loop's own state: step (the next step to run), wall (loop wall time so far [s]),
    deadload (the dead-load info of the run's start), restarts (how many so far)."""
    KEYS = ("step", "wall", "deadload", "restarts")

    def __init__(self, deadload=None):
        self.step, self.wall, self.deadload, self.restarts = 0, 0.0, deadload, 0

    def state_dict(self):
        return {k: getattr(self, k) for k in self.KEYS}

    def load_state_dict(self, d):
        self.step, self.wall, self.deadload = d["step"], d["wall"], d["deadload"]
        self.restarts = d.get("restarts", 0)


# the checkpoint's loop record: its keys in the order they are stored
LOOP_RECORD = ("step", "peak", "max_u", "max_err", "e0", "scale", "dem_e", "x_old", "v_old", "prev_cols",
               "warned", "wall", "deadload", "restarts", "observers")


class RunLoop:
    def __init__(self, sim, progress=None, restart=None, stop_after=None, handle_signals=False,
                 overwrite=False, observers=()):
        self.sim = sim
        self.progress, self.restart, self.stop_after = progress, restart, stop_after
        self.handle_signals, self.overwrite = handle_signals, overwrite
        # the scene's [output] observers, then those of the call; a name in both runs once
        self.scene_names = list(sim.scene["output"].get("observers", ()))
        self.names = list(dict.fromkeys(self.scene_names + list(observers)))

    # -- set-up -------------------------------------------------------------------------
    def _start(self):
        """Tables, loop state, stepper and the checkpoint's loop record (None: a fresh run)."""
        from . import checkpoint as ckpt
        from .atomic_files import remove_stale_temps
        from .outputs import RunOutputs, prepare_folder
        from .steppers import make_stepper
        from .structure_output import force_columns
        sim, sc, restart = self.sim, self.sim.scene, self.restart
        self.force_cols = force_columns(sim.structure)
        if restart is not None:
            if os.path.abspath(restart) != os.path.abspath(sim.out):
                raise ValueError(f"--restart {restart}: the outputs continue in the checkpoint's folder "
                                 f"(give no --out, or the same folder)")
            data = ckpt.load(restart, sc)
            record = ckpt.restore(sim, data)
            self.state = LoopState()
            self.state.load_state_dict(record)
            self.state.restarts += 1
            if self.state.step > sim.n_steps:
                raise ValueError(f"--restart {restart}: the checkpoint is at t = {self.state.step * sim.dt:.6g} s, "
                                 f"beyond time.end = {sc['time']['end']:g} s")
            sim._on_root(lambda: remove_stale_temps(sim.out))
            self.tables = ckpt.AppendOutputs(sim.out, self.force_cols, sim.comm, data["files"])
            if sim.rank == 0:
                print(f"restart from {os.path.join(restart, ckpt.FILE)}: step {self.state.step}, "
                      f"t = {self.state.step * sim.dt:.6g} s")
            self.stepper = make_stepper(sim)
            self.stepper.load_state_dict(record)
            return record
        sim._on_root(lambda: prepare_folder(sim.out, self.overwrite))
        self.state = LoopState(sim.prepare_structure())
        sim._initial_interface_force()
        self.stepper = make_stepper(sim)
        self.stepper.start()
        self.tables = RunOutputs(sim.out, self.force_cols, sim.rank, sim.energy_part_names())
        return None

    def _observers(self, record):
        """The observers in the order they run (see the module docstring), opened."""
        from .energy_output import BalanceCheck, EnergyRows
        from .progress import ProgressBar
        from .rock_output import RockChecks, RockRows
        from .structure_output import StructureRows, XdmfFrames
        sim, sc, t = self.sim, self.sim.scene, self.tables
        every = max(1, int(round(sc["output"]["interval"] / sim.dt)))
        xdmf_every = every * max(1, int(round(sc["output"]["xdmf_interval"] / (every * sim.dt))))
        sim._output_every, sim._xdmf_every = every, xdmf_every
        self.every = every
        self.energy = EnergyRows(t.energy, every)
        self.structure_rows = StructureRows(t.forces, self.force_cols) if sim.structure is not None else None
        rows = [self.energy] + ([self.structure_rows] if self.structure_rows else [])
        balance = BalanceCheck(self.energy)
        checks = []
        if sim.dem is not None:
            rows.insert(0, RockRows(t.rocks, every))
            checks.append(RockChecks(every))
        # these keep their states at the top level of the loop record (LOOP_RECORD)
        for ob in rows + [balance] + checks:
            ob.open(sim.out, sim, record)
        # the optional outputs (reactions, probes, rock frames, contacts, the registered ones
        # asked for, filtered forces): their states are kept by name in the loop record
        self.optional = make_observers(sim, record.get("observers") if record is not None else None, self.names)
        late = []
        if XdmfFrames.enabled(sim):
            late.append(XdmfFrames(self.state.restarts, xdmf_every))
        progress = self.progress
        if progress is None:
            progress = sc["output"]["progress"] and sys.stderr.isatty() and sim.rank == 0
        bar = [ProgressBar(self.state.step)] if progress else []
        for ob in late + bar:
            ob.open(sim.out, sim, None)
        self.all = rows + late + self.optional + [balance] + checks + bar
        self.before = [ob.before_step for ob in self.all if overrides(ob, "before_step")]
        self.at_output = [ob.at_output for ob in self.all if overrides(ob, "at_output")]
        self.after = [ob.after_step for ob in self.all if overrides(ob, "after_step")]

    # -- checkpoints ----------------------------------------------------------------------
    def _record(self):
        parts = {**self.state.state_dict(), **self.energy.state_dict(), **self.stepper.state_dict(),
                 "observers": {ob.name: ob.state_dict() for ob in self.optional}}
        parts.update(self.structure_rows.state_dict() if self.structure_rows else {"peak": {}, "max_u": 0.0})
        return {k: parts[k] for k in LOOP_RECORD}

    def checkpoint(self, at_step):
        from . import checkpoint as ckpt
        if self.ck_dir is None:
            return
        self.state.step = at_step
        self.state.wall = self.wall0 + time.perf_counter() - self.t0
        ckpt.save(self.sim, self._record(), self.tables, self.ck_dir)

    # -- interrupts -----------------------------------------------------------------------
    def _install_signals(self):
        import signal
        import threading
        if threading.current_thread() is not threading.main_thread():
            return None

        def handler(signum, frame):
            self.signalled = signal.Signals(signum).name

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
        if stop_after is not None and t >= stop_after - 1e-9 * self.sim.dt:
            why = f"stopped at step {step} (t = {t:.6g} s) as asked (stop_after = {stop_after:g} s)"
        sig = self.signalled
        if self.sim.comm.size > 1:
            if step % 20:
                return why
            sig = self.sim.comm.allreduce(1 if sig else 0) and (sig or "signal")
        if sig and why is None:
            why = f"interrupted by {sig} at step {step} (t = {t:.6g} s)"
        if why is not None and self.sim.out is not None:
            why += f"; continue with --restart {self.sim.out}"
        return why

    # -- the loop -------------------------------------------------------------------------
    def run(self):
        from .output_observer import registered
        from .run_stopped import RunStopped
        sim, sc = self.sim, self.sim.scene
        registered(self.scene_names, sc["_file"], "[output].observers")     # an unknown name: refused
        registered(self.names, sc["_file"])                                  # before any work
        dt = sim.dt
        ck_int = sc["output"]["checkpoint_interval"]
        ck_every = max(1, int(round(ck_int / dt))) if ck_int > 0 else 0
        self.ck_dir = sim.out if (ck_int > 0 or self.restart is not None) else None
        record = self._start()
        self._observers(record)
        structure_half, rocks_half = self.stepper.structure_half, self.stepper.rocks_half
        before, at_output, after = self.before, self.at_output, self.after
        every = self.every
        self.signalled = None
        old_handlers = self._install_signals() if self.handle_signals else None
        stop = None
        stop_step = None
        start = self.state.step
        self.wall0 = self.state.wall
        self.t0 = t0 = time.perf_counter()
        setup_s = t0 - sim._t_construct            # construction to the first step (dead load included)
        step = start
        try:
            for step in range(start, sim.n_steps):
                t_n = step * dt
                if step > start and ck_every and step % ck_every == 0:
                    self.checkpoint(step)
                why = self._interrupted(step, t_n, self.stop_after)
                if why is not None:
                    self.checkpoint(step)
                    stop, stop_step = why, step
                    break
                for hook in before:
                    hook(step, t_n)
                if structure_half is not None:
                    structure_half(step, t_n)
                ask_stop = None
                if step % every == 0:
                    for hook in at_output:
                        why = hook(t_n, step)
                        if why is not None:
                            ask_stop = why
                if rocks_half is not None:
                    rocks_half()
                for hook in after:
                    hook(step, t_n)
                if ask_stop is not None:
                    # an energy-balance stop leaves a finite state: checkpoint it (a restart
                    # with a larger checks.balance_stop continues the run)
                    self.checkpoint(step + 1)
                    stop, stop_step = ask_stop, step + 1
                    break
            else:
                step = sim.n_steps
                stop_step = step
                # always at the end, before the last rocks row (a restart with a later
                # time.end continues from here)
                self.checkpoint(step)
        except RunStopped as e:
            # a blow-up: the state is not usable, the last periodic checkpoint stays
            stop, stop_step = str(e), step
        finally:
            for ob in self.all:
                ob.end()
            if old_handlers is not None:
                self._restore_signals(old_handlers)
        wall = self.wall0 + time.perf_counter() - t0
        return self._finish(stop, stop_step, wall, setup_s)

    def _finish(self, stop, stop_step, wall, setup_s):
        from . import checkpoint as ckpt
        sim, sc, dem = self.sim, self.sim.scene, self.sim.dem
        t_end = stop_step * sim.dt
        sr = self.structure_rows
        summary = {"scene": sc["scene"]["name"], "wall_time_s": wall, "steps": stop_step,
                   "simulated_s": t_end, "dt": sim.dt,
                   "stable_dt": sim.stable_dt if math.isfinite(sim.stable_dt) else None,
                   "subcycles": sim.subcycles, "ranks": sim.comm.size, "max_energy_balance_error": self.energy.max_err,
                   "final_positions": {}, "final_velocities": {}, "max_net_displacement": sr.max_u if sr else 0.0,
                   "peak_forces": sr.peak if sr else {},
                   "stopped": stop, "dead_load": self.state.deadload, "restarts": self.state.restarts,
                   "checkpoint": os.path.join(self.ck_dir, ckpt.FILE) if self.ck_dir else None,
                   "coupling": sim.strong.summary() if sim.strong is not None else {"scheme": "weak"}}
        summary["setup_s"] = setup_s
        summary.update(sim.time_step_report())
        if dem is not None:
            for i, (_, _, name) in enumerate(dem.rocks):
                summary["final_positions"][name] = dem.pos[i].tolist()
                summary["final_velocities"][name] = dem.vel[i].tolist()
        for ob in self.all:
            ob.close(summary)
        self.tables.write_summary(summary)
        self.tables.close()
        if sc["output"]["plots"] and sim.rank == 0:
            from .plots import make_plots
            make_plots(sim.out, sc["gravity"]["vector"])
        if stop is not None:
            from .run_stopped import RunStopped
            raise RunStopped(stop)
        return summary


def make_observers(sim, saved=None, names=()):
    """The optional observers the scene enables and the registered ones named, opened
    (collective), in the order they run: the force filter last (it reads the finished CSV
    files of the others). saved: {name: state} from a checkpoint's loop record, or None."""
    from .reactions_output import ReactionsOutput
    from .probes import ProbesOutput
    from .rock_vtk import RockFrames
    from .contacts_output import ContactsOutput
    from .signal_filter import FilteredForces
    from .output_observer import registered
    extra = registered(names, sim.scene["_file"])
    saved = saved or {}
    obs = []
    for cls in (ReactionsOutput, ProbesOutput, RockFrames, ContactsOutput):
        if cls.enabled(sim):
            obs.append(cls)
    obs += extra
    if FilteredForces.enabled(sim):
        obs.append(FilteredForces)
    opened = []
    for cls in obs:
        ob = cls()
        ob.open(sim.out, sim, saved.get(cls.name))
        opened.append(ob)
    return opened
