"""The optional run outputs (reactions, probes, rock frames for ParaView, contacts, filtered
forces) behind one small interface, so the run loop calls a list of them.

An observer is built from the Simulation and its output folder and lives for one `run`:

    open(out, sim, saved)   saved: what its `state()` returned at the checkpoint a restart
                            continues from (files are cut back to their sizes then and
                            appended to), or None for a fresh run (files written anew)
    at_output(t, step)      at each output row, at time t = step * dt [s] (collective: every
                            rank calls it; only rank 0 writes)
    state()                 a picklable dict kept in the checkpoint's loop record
    close(summary)          at the end: close files, add its entries to the summary dict

`make_observers(sim, saved)` returns the ones the scene enables, in the order they run (the
force filter last: it reads the finished CSV files of the others).
"""


def csv_table(path, columns, enabled=True, saved=None):
    """A CSV table of fixed columns on rank 0 (`outputs.CsvTable`: rows flushed as written, LF,
    never through a symbolic link). saved: the table's `csv_mark` at the checkpoint a restart
    continues from (the file is checked against it, cut back and appended to), or None."""
    from .outputs import CsvTable
    if enabled and saved and "size" in saved:
        return CsvTable.continued(path, columns, saved["size"], saved["sha256"])
    return CsvTable(path, columns, enabled)


def csv_mark(table):
    """{size, sha256} of a table's rows so far (rank 0), {} elsewhere: for `state()`."""
    return table.mark() if table.enabled else {}


class OutputObserver:
    """Base: no state, nothing to add to the summary."""
    name = "observer"

    def open(self, out, sim, saved=None):
        self.out, self.sim = out, sim

    def at_output(self, t, step):
        pass

    def state(self):
        return {}

    def close(self, summary):
        pass


def make_observers(sim, saved=None):
    """The observers the scene enables, opened (collective). saved: {name: state} from a
    checkpoint's loop record, or None."""
    from .reactions_output import ReactionsOutput
    from .probes import ProbesOutput
    from .rock_vtk import RockFrames
    from .contacts_output import ContactsOutput
    from .signal_filter import FilteredForces
    saved = saved or {}
    obs = []
    for cls in (ReactionsOutput, ProbesOutput, RockFrames, ContactsOutput, FilteredForces):
        if cls.enabled(sim):
            ob = cls()
            ob.open(sim.out, sim, saved.get(cls.name))
            obs.append(ob)
    return obs
