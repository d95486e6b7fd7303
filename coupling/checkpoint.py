"""Checkpoint and restart of a coupled run: `rockfall run SCENE --restart DIR`.

`DIR/checkpoint.pkl` (pickle, numpy arrays) holds everything a step changes, taken at a step
boundary (the start of step n, before that step's output rows):

- the structure: displacement, half-step velocity, the previous half-step velocity, v_n,
  the interface force `state.f_ext`, `_started`, time, step count, the energy accumulators
  (damping dissipation, load and interface work and their half-step tails), every
  component's internal state (`get_state`, and for a sliding cable the kernel's warm-start
  arrays, so the return mapping repeats bit for bit);
- the DEM: `DemSystem.save_state()` (rock arrays, forces, contact histories, counters);
- strong coupling: the last two interface forces, the Aitken factor, the counters;
- the loop: the step, x_old/v_old, the energy bookkeeping (e0, scale, max_err, the last DEM
  energy row, the previous output row), peak forces, max_u, the wall time so far, the dead
  load info;
- the output files' byte sizes: on restart they are cut back to those sizes and appended
  to, so rows written after the checkpoint (by a run killed later) are not duplicated.

Per-node structure arrays are gathered to rank 0 in global node order (the ranks own
contiguous node ranges), so a checkpoint can be restarted on any number of ranks; the DEM
and the interface arrays are the same on every rank, rank 0's are saved. The file is written
by rank 0 to a temporary file and moved into place with os.replace (atomic).
"""
import os
import pickle

import numpy as np

from .outputs import CsvTable, RunOutputs

FILE = "checkpoint.pkl"
VERSION = 2      # 2: DEM rock state as one block, triangle-set state arrays

# Structure attributes a step changes (scalars); the per-node arrays are listed separately
_S_SCALARS = ("_started", "time", "steps", "dissipated", "external_work", "interface_work",
              "_dt_last", "_dissip_tail", "_dissip_inc")
_S_ARRAYS_SMALL = ("_work_tail", "_work_inc")          # 2-vectors, the same on every rank
_S_NODE = ("_v_prev_half", "_vn")                     # owned per-node arrays on Structure
_ST_NODE = ("u", "v", "f_ext")                        # owned per-node arrays on NodalState
_STRONG = ("_F", "_F_prev", "_omega", "steps", "total_iterations", "max_iterations_used",
           "max_residual", "not_converged", "dem_time")


def _plain(obj):
    """numpy arrays and scalars of an object's __dict__ (a kernel's warm-start state)."""
    out = {}
    for k, v in obj.__dict__.items():
        if isinstance(v, np.ndarray) or isinstance(v, (bool, int, float, np.generic)):
            out[k] = v.copy() if isinstance(v, np.ndarray) else v
    return out


def _structure_state(s):
    comm = s.comm
    d = {}
    for k in _S_NODE:
        d[k] = getattr(s, k)
    for k in _ST_NODE:
        d["state." + k] = getattr(s.state, k)
    parts = comm.gather({k: np.array(v, copy=True) for k, v in d.items()}, root=0)
    out = {"N": s.state.N}
    if comm.rank == 0:
        out["node"] = {k: np.concatenate([p[k] for p in parts]) for k in d}
    out["scalars"] = {k: getattr(s, k) for k in _S_SCALARS if hasattr(s, k)}
    out["small"] = {k: np.array(getattr(s, k)) for k in _S_ARRAYS_SMALL if hasattr(s, k)}
    comps = {}
    for c in s.components:
        cs = {}
        if hasattr(c, "get_state"):
            cs["state"] = {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in c.get_state().items()}
        if hasattr(c, "cable"):
            cs["kernel"] = _plain(c.cable)
        if cs:
            comps[c.name] = cs
    out["components"] = comps
    return out


def _restore_structure(s, d):
    st = s.state
    if d["N"] != st.N:
        raise ValueError(f"checkpoint has {d['N']} structure nodes, the scene has {st.N}")
    lo, hi = st.node_range
    for k, g in d["node"].items():
        part = g[3 * lo:3 * hi]
        if k.startswith("state."):
            getattr(st, k[6:])[:] = part
        else:
            getattr(s, k)[:] = part
    for k, v in d["scalars"].items():
        setattr(s, k, v)
    for k, v in d["small"].items():
        setattr(s, k, np.array(v, copy=True))
    for c in s.components:
        cs = d["components"].get(c.name)
        if not cs:
            continue
        if "state" in cs and hasattr(c, "set_state"):
            c.set_state(cs["state"])
        if "kernel" in cs and hasattr(c, "cable"):
            for k, v in cs["kernel"].items():
                cur = c.cable.__dict__.get(k)
                if isinstance(cur, np.ndarray) and isinstance(v, np.ndarray) and cur.shape == v.shape:
                    cur[...] = v                    # in place: other objects may reference it
                else:
                    setattr(c.cable, k, v.copy() if isinstance(v, np.ndarray) else v)


def file_sizes(out):
    """Byte sizes of the CSV tables (rank 0; None elsewhere)."""
    if out.rank != 0:
        return None
    return {name: getattr(out, name).f.tell() for name in ("rocks", "energy", "forces")}


def save(sim, loop, out_tables, directory):
    """Write DIR/checkpoint.pkl (collective; rank 0 writes, atomically)."""
    comm = sim.comm
    data = {"version": VERSION, "ranks": comm.size, "dt": sim.dt, "scene": sim.scene["scene"]["name"],
            "loop": dict(loop), "files": file_sizes(out_tables)}
    if sim.structure is not None:
        data["structure"] = _structure_state(sim.structure)
    if sim.dem is not None:
        data["dem"] = sim.dem.save_state()
    if sim.strong is not None:
        data["strong"] = {k: (np.array(getattr(sim.strong, k)) if isinstance(getattr(sim.strong, k), np.ndarray)
                              else getattr(sim.strong, k)) for k in _STRONG}
    if comm.rank == 0:
        os.makedirs(directory, exist_ok=True)
        path = os.path.join(directory, FILE)
        tmp = path + f".tmp{os.getpid()}"
        with open(tmp, "wb") as f:
            pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    comm.Barrier()
    return data


def load(directory):
    path = os.path.join(directory, FILE)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no checkpoint (run with output.checkpoint_interval > 0 first)")
    with open(path, "rb") as f:
        data = pickle.load(f)
    if data.get("version") != VERSION:
        raise ValueError(f"{path}: checkpoint version {data.get('version')} (this code reads {VERSION})")
    return data


def restore(sim, data):
    """Put the checkpoint's state into a freshly built Simulation of the same scene; returns
    the loop dict (collective)."""
    where = "--restart"
    if abs(data["dt"] - sim.dt) > 1e-15 * sim.dt:
        raise ValueError(f"{where}: the checkpoint ran with dt = {data['dt']:.6g} s, the scene now gives "
                         f"{sim.dt:.6g} s (keep time.dt and the mesh as they were)")
    if (sim.structure is None) != ("structure" not in data) or (sim.dem is None) != ("dem" not in data):
        raise ValueError(f"{where}: the checkpoint's components (structure / rocks) differ from the scene's")
    if sim.structure is not None:
        _restore_structure(sim.structure, data["structure"])
    if sim.dem is not None:
        sim.dem.restore_state(data["dem"])
        if sim.interface is not None:
            x, v = sim.interface.pull()
            sim.dem.set_triangle_nodes(x, v, sim.net_set)
    if sim.strong is not None:
        if "strong" not in data:
            raise ValueError(f"{where}: the checkpoint ran with the weak coupling scheme")
        for k, v in data["strong"].items():
            cur = getattr(sim.strong, k)
            if isinstance(cur, np.ndarray):
                cur[...] = v
            else:
                setattr(sim.strong, k, v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v)
    return dict(data["loop"])


class _AppendTable(CsvTable):
    """A CSV table cut back to `size` bytes and appended to (no new header)."""

    def __init__(self, path, columns, size, enabled=True):
        self.enabled = enabled
        self.columns = columns
        if enabled:
            import csv
            if not os.path.exists(path):
                raise FileNotFoundError(f"{path}: missing (restart appends to the run's outputs)")
            with open(path, "r+b") as f:
                f.truncate(size)
            self.f = open(path, "a", newline="")
            self.w = csv.writer(self.f)


class AppendOutputs(RunOutputs):
    """RunOutputs continuing the files of an interrupted run (rank 0 writes)."""

    def __init__(self, out, force_columns, rank, sizes):
        from .outputs import ENERGY_COLUMNS, ROCK_COLUMNS
        self.out = out
        self.rank = rank
        on = rank == 0
        sizes = sizes or {}
        self.rocks = _AppendTable(os.path.join(out, "rocks.csv"), ROCK_COLUMNS, sizes.get("rocks"), on)
        self.energy = _AppendTable(os.path.join(out, "energy.csv"), ENERGY_COLUMNS, sizes.get("energy"), on)
        self.forces = _AppendTable(os.path.join(out, "forces.csv"), ["t"] + list(force_columns), sizes.get("forces"), on)
