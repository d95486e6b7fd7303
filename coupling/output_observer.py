"""What the run loop calls besides the steppers: observers, behind one small interface.

Every output of a run is an observer: the energy rows and their balance check, the forces
rows and the structure's blow-up check, the XDMF frames, the rocks rows and their checks,
the progress bar, the optional outputs (reactions, probes, rock frames, contacts, filtered
forces) and any observer registered here. An observer is built with no arguments and lives
for one `Simulation.run`; every hook is optional (the base class's do nothing, and the loop
calls only the hooks a class overrides):

    open(out, sim, saved)   out: the output folder; saved: what its `state_dict()` returned at
                            the checkpoint a restart continues from (`load_state_dict(saved)`
                            by default; files are cut back to their sizes then and appended
                            to), or None for a fresh run (files written anew)
    before_step(step, t)    every step, before it: the state of t = step * dt [s]
    at_output(t, step)      at each output row (step % output.interval steps == 0), after the
                            structure's half of the step and before the rocks' half; may
                            return a reason to stop the run after this step (with a
                            checkpoint: the state stays consistent); raise
                            simulation.RunStopped for a state that is not usable
    after_step(step, t)     every step, after it (t is still that of its start)
    state_dict()            a dict of plain values and numpy arrays kept in the checkpoint
    end()                   after the loop, also on an unexpected error: release files
    close(summary)          at a normal end or a stop: close files, add entries to summary

All hooks are collective: every rank calls them; only rank 0 writes files (`sim.rank`).
Per-step hooks run on the hot path: keep them to a comparison unless they act.

An observer is an extension: one file with a subclass of OutputObserver and one call of
`register(name, cls)`; a scene's `[output] observers = [name, ...]` or
`Simulation.run(observers=[name, ...])` enables it for a run (after the scene's optional
outputs, before the force filter, which reads their finished files); a scene loads the file
with `[extensions] files` (coupling.extensions, run only with --allow-code).
"""
from .scene import SceneError


def csv_table(path, columns, enabled=True, saved=None):
    """A CSV table of fixed columns on rank 0 (`outputs.CsvTable`: rows flushed as written, LF,
    never through a symbolic link). saved: the table's `csv_mark` at the checkpoint a restart
    continues from (the file is checked against it, cut back and appended to), or None."""
    from .outputs import CsvTable
    if enabled and saved and "size" in saved:
        return CsvTable.continued(path, columns, saved["size"], saved["sha256"])
    return CsvTable(path, columns, enabled)


def csv_mark(table):
    """{size, sha256} of a table's rows so far (rank 0), {} elsewhere: for `state_dict()`."""
    return table.mark() if table.enabled else {}


class OutputObserver:
    """Base: no state, nothing to add to the summary. `name` keys its state in the checkpoint."""
    name = "observer"

    def open(self, out, sim, saved=None):
        self.out, self.sim = out, sim
        if saved is not None:
            self.load_state_dict(saved)

    def before_step(self, step, t):
        pass

    def at_output(self, t, step):
        pass

    def after_step(self, step, t):
        pass

    def state_dict(self):
        return {}

    def load_state_dict(self, d):
        pass

    def end(self):
        pass

    def close(self, summary):
        pass


def overrides(ob, hook):
    """True when ob's class defines its own `hook` (the loop calls only those)."""
    return getattr(type(ob), hook) is not getattr(OutputObserver, hook)


# -- the registry of named observers (extensions) ---------------------------------------
OBSERVERS = {}


def register(name, cls):
    """Make `cls` (an OutputObserver subclass) selectable as `name`; returns cls."""
    if not (isinstance(name, str) and name):
        raise ValueError(f"observer name must be a non-empty string, got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, OutputObserver)):
        raise TypeError(f"observer {name!r}: {cls!r} is not an OutputObserver subclass")
    OBSERVERS[name] = cls
    return cls


def registered(names, where, key="observers"):
    """The classes of `names` (a list of registered names); an unknown one: one SceneError
    line naming `where`, `key` and the known names."""
    out = []
    for n in names:
        if n not in OBSERVERS:
            known = ", ".join(sorted(OBSERVERS)) or "none registered"
            raise SceneError(f"{where}: {key}: unknown observer {n!r} (known: {known})")
        out.append(OBSERVERS[n])
    return out

