"""Checkpoint and restart of a coupled run: `rockfall run SCENE --restart DIR`.

`DIR/checkpoint.npz` holds everything a step changes, taken at a step boundary (the start of
step n, before that step's output rows):

- the structure: `Structure.state_dict()` (displacement, half-step velocities, v_n, the
  interface force, time, step count, the energy accumulators, and every component's
  `Component.state_dict()`: its internal state and, for a sliding cable, the kernel's
  warm-start arrays, so the return mapping repeats bit for bit);
- the DEM: `DemSystem.state_dict()` (rock arrays, forces, contact histories, counters);
- strong coupling: `StrongCoupling.state_dict()` (the last two interface forces, the Aitken
  factor, the counters);
- the loop (coupling.run_loop.LOOP_RECORD): the loop state (step, wall time so far, dead-load
  info, restarts), the stepper's x_old/v_old, and each observer's `state_dict()` (the energy
  bookkeeping, peak forces, max_u, the tables' marks);
- the CSV tables' byte sizes and the SHA-256 of those bytes: on restart each table must
  start with exactly those bytes (else the folder holds another run's outputs: refused); it
  is cut back to that size and appended to, so rows written after the checkpoint (by a run
  killed later) are not duplicated;
- `scene_hash`: a SHA-256 of the resolved scene without the keys a restart may change
  (RESTART_FREE) and of the contents of the files it reads (mesh, law files, extension
  files, initial state), with one digest per key (`scene_keys`); a restart of another scene is refused
  with a line naming the keys that differ.

Format (VERSION 3): one uncompressed .npz read with allow_pickle=False, so loading cannot
run code. Its member `header` is UTF-8 JSON {"format", "version", "scene_hash", "data"};
`data` is the state tree in tagged JSON: lists as lists, every JSON object is one tag -
{"$a": name} an array member of the npz, {"$s": name} a numpy scalar (a 0-d member, its
dtype kept), {"$t": [...]} a tuple, {"$d": [[key, value], ...]} a dict - and floats are
written with repr, so the state round-trips bit for bit. Anything else (a pickle, a
truncated or foreign file, a member a zip would inflate, a tag that does not parse) is
refused with one line (CheckpointError, a ValueError).

Per-node structure arrays are gathered to rank 0 in global node order (the ranks own
contiguous node ranges), so a checkpoint can be restarted on any number of ranks; the DEM
and the interface arrays are the same on every rank, rank 0's are saved. Rank 0 writes the
file atomically (coupling.atomic_files).
"""
import hashlib
import json
import os
import zipfile

import numpy as np

from .atomic_files import atomic_write
from .outputs import CsvTable, RunOutputs

FILE = "checkpoint.npz"
FORMAT = "rockfall-checkpoint"
VERSION = 3
# keys a restart may change: the end time, names, outputs other than the row interval and the
# observers (an observer's state is in the checkpoint: one added at a restart would start from
# nothing, one removed would drop its state), the run checks
RESTART_FREE = {("time", "end"), ("scene", "name"), ("scene", "description"), ("output", "xdmf"),
                ("output", "xdmf_interval"), ("output", "plots"), ("output", "progress"),
                ("output", "checkpoint_interval")}
RESTART_FREE_TABLES = ("checks",)
RESTART_FREE_DOC = ("time.end", "scene.name/description", "output.* other than output.interval and output.observers",
                    "checks.*")



class CheckpointError(ValueError):
    """A checkpoint file that cannot be read or does not belong to this run (one line)."""


def _canon(v):
    if isinstance(v, (set, frozenset)):
        return sorted(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return repr(v)


def _file_digest(scene, rel, where):
    from .scene import resolve_path
    try:
        path = resolve_path(scene, rel, where)
        with open(path, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()
    except Exception:               # an unreadable file: the scene check reports it
        return None


def scene_keys(scene):
    """{dotted key: SHA-256 of its canonical JSON} of the resolved scene minus RESTART_FREE and
    the '_' bookkeeping keys (an array-of-tables entry is one key, e.g. "rock.0"), plus
    "file:<key>" digests of the contents of the files the scene reads."""
    flat = {}
    for table, value in scene.items():
        if table.startswith("_") or table in RESTART_FREE_TABLES:
            continue
        if isinstance(value, dict):
            for k, v in value.items():
                if not k.startswith("_") and (table, k) not in RESTART_FREE:
                    flat[f"{table}.{k}"] = v
        elif isinstance(value, list):
            for i, e in enumerate(value):
                flat[f"{table}.{i}"] = {k: v for k, v in e.items() if not k.startswith("_")} \
                    if isinstance(e, dict) else e
        else:
            flat[table] = value
    if scene.get("mesh") and scene["mesh"].get("file"):
        flat["file:mesh.file"] = _file_digest(scene, scene["mesh"]["file"], "[mesh].file")
    for i, m in enumerate(scene.get("membrane") or ()):
        if m.get("law_file"):
            flat[f"file:membrane.{i}.law_file"] = _file_digest(scene, m["law_file"], "law_file")
    for i, rel in enumerate((scene.get("extensions") or {}).get("files") or ()):
        flat[f"file:extensions.files.{i}"] = _file_digest(scene, rel, "[extensions].files")
    st = scene.get("structure") or {}
    if st.get("initial_state"):
        flat["file:structure.initial_state"] = _file_digest(scene, st["initial_state"], "initial_state")
    return {k: hashlib.sha256(json.dumps(v, sort_keys=True, default=_canon).encode()).hexdigest()
            for k, v in flat.items()}


def scene_hash(scene):
    """One SHA-256 over scene_keys (what a restart must find unchanged)."""
    return hashlib.sha256(json.dumps(scene_keys(scene), sort_keys=True).encode()).hexdigest()


def _scene_mismatch(path, header, scene):
    """The one-line refusal naming the keys that differ from the checkpoint's scene."""
    saved = header.get("scene_keys")
    now = scene_keys(scene)
    if isinstance(saved, dict):
        diff = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
    else:
        diff = []
    what = (f"{', '.join(diff[:4])}{', ...' if len(diff) > 4 else ''} differ" if diff else "another scene")
    return CheckpointError(f"{path}: the checkpoint belongs to another scene ({what}; a restart may change only "
                           f"{', '.join(RESTART_FREE_DOC)})")


# -- the state tree <-> JSON + arrays ------------------------------------------------------
def _encode(v, arrays):
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, (int, float)) and not isinstance(v, np.generic):
        return v
    if isinstance(v, np.ndarray):
        if v.dtype.hasobject:
            raise TypeError("checkpoint: an object array cannot be stored")
        name = f"a{len(arrays)}"
        arrays[name] = v
        return {"$a": name}
    if isinstance(v, np.generic):
        name = f"a{len(arrays)}"
        arrays[name] = np.array(v)
        return {"$s": name}
    if isinstance(v, tuple):
        return {"$t": [_encode(x, arrays) for x in v]}
    if isinstance(v, list):
        return [_encode(x, arrays) for x in v]
    if isinstance(v, dict):
        return {"$d": [[_encode(k, arrays), _encode(x, arrays)] for k, x in v.items()]}
    raise TypeError(f"checkpoint: cannot store a {type(v).__name__}")


def _decode(v, arrays, path):
    if v is None or isinstance(v, (bool, str, int, float)):
        return v
    if isinstance(v, list):
        return [_decode(x, arrays, path) for x in v]
    if isinstance(v, dict) and len(v) == 1:
        (tag, x), = v.items()
        if tag in ("$a", "$s") and isinstance(x, str) and x in arrays:
            a = arrays[x]
            return a if tag == "$a" else a[()]
        if tag == "$t" and isinstance(x, list):
            return tuple(_decode(e, arrays, path) for e in x)
        if tag == "$d" and isinstance(x, list) and all(isinstance(p, list) and len(p) == 2 for p in x):
            out = {}
            for k, e in x:
                k = _decode(k, arrays, path)
                try:
                    out[k] = _decode(e, arrays, path)
                except TypeError:               # an unhashable key
                    raise CheckpointError(f"{path}: not a rockfall checkpoint (a malformed entry)") from None
            return out
    raise CheckpointError(f"{path}: not a rockfall checkpoint (a malformed entry)")


def _write(path, header, arrays):
    arrays = dict(arrays)
    arrays["header"] = np.frombuffer(json.dumps(header, allow_nan=True).encode("utf-8"), np.uint8)
    with atomic_write(path, "wb", sync=True) as f:
        np.savez(f, **arrays)


def _read(path):
    """(header dict, {name: array}) of a checkpoint file; CheckpointError otherwise."""
    bad = f"{path}: not a rockfall checkpoint file"
    try:
        size = os.path.getsize(path)
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():     # savez stores: a member larger than the file is a bomb
                if info.compress_type != zipfile.ZIP_STORED or info.file_size > size:
                    raise CheckpointError(f"{bad} (a compressed or oversized member)")
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        header = json.loads(bytes(arrays.pop("header")).decode("utf-8"))
    except CheckpointError:
        raise
    except Exception as e:
        why = "pickled data" if "pickle" in str(e) else type(e).__name__
        raise CheckpointError(f"{bad} ({why}; truncated, damaged or another format)") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{bad} (no rockfall header)")
    if header.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {header.get('version')!r} (this code reads {VERSION})")
    return header, arrays


def save(sim, loop, out_tables, directory):
    """Write DIR/checkpoint.npz (collective; rank 0 writes, atomically). loop: the run loop's
    record (coupling.run_loop: its own, the stepper's and the observers' state dicts); the
    structure, the DEM and the strong coupling give their own states."""
    comm = sim.comm
    data = {"ranks": comm.size, "dt": sim.dt, "scene": sim.scene["scene"]["name"],
            "loop": dict(loop), "files": out_tables.marks()}
    if sim.structure is not None:
        data["structure"] = sim.structure.state_dict()
    if sim.dem is not None:
        data["dem"] = sim.dem.save_state()
    if sim.strong is not None:
        data["strong"] = sim.strong.state_dict()
    if comm.rank == 0:
        os.makedirs(directory, exist_ok=True)
        arrays = {}
        header = {"format": FORMAT, "version": VERSION, "scene_hash": scene_hash(sim.scene),
                  "scene_keys": scene_keys(sim.scene), "data": _encode(data, arrays)}
        _write(os.path.join(directory, FILE), header, arrays)
    comm.Barrier()
    return data


def load(directory, scene=None):
    """The state tree of DIR/checkpoint.npz; with `scene`, refuses a checkpoint of another
    scene (CheckpointError). Reads data only: nothing in the file is executed."""
    path = os.path.join(directory, FILE)
    if not os.path.exists(path):
        old = os.path.join(directory, "checkpoint.pkl")
        hint = (" (checkpoint.pkl is the old pickle format, which is not read: it could run code)"
                if os.path.exists(old) else " (run with output.checkpoint_interval > 0 first)")
        raise CheckpointError(f"{path}: no checkpoint{hint}")
    header, arrays = _read(path)
    if scene is not None and header.get("scene_hash") != scene_hash(scene):
        raise _scene_mismatch(path, header, scene)
    try:
        data = _decode(header.get("data"), arrays, path)
    except RecursionError:
        raise CheckpointError(f"{path}: not a rockfall checkpoint (nested too deeply)") from None
    if not isinstance(data, dict) or not isinstance(data.get("loop"), dict) or "dt" not in data:
        raise CheckpointError(f"{path}: not a rockfall checkpoint (no loop state)")
    return data


def restore(sim, data):
    """Put the checkpoint's state into a freshly built Simulation of the same scene; returns
    the loop record for the run loop to hand out (collective). A state that does not fit the scene: CheckpointError."""
    try:
        return _restore(sim, data)
    except CheckpointError:
        raise
    except (KeyError, TypeError, IndexError, AttributeError, ValueError, OverflowError, RecursionError) as e:
        msg = str(e).splitlines()[0] if str(e) else ""
        raise CheckpointError(f"--restart: the checkpoint's state does not fit this scene "
                              f"({type(e).__name__}{': ' + msg if msg else ''})") from None


def _restore(sim, data):
    where = "--restart"
    if abs(data["dt"] - sim.dt) > 1e-15 * sim.dt:
        raise CheckpointError(f"{where}: the checkpoint ran with dt = {data['dt']:.6g} s, the scene now gives "
                              f"{sim.dt:.6g} s (keep time.dt and the mesh as they were)")
    if (sim.structure is None) != ("structure" not in data) or (sim.dem is None) != ("dem" not in data):
        raise CheckpointError(f"{where}: the checkpoint's components (structure / rocks) differ from the scene's")
    if sim.structure is not None:
        sim.structure.load_state_dict(data["structure"])
    if sim.dem is not None:
        sim.dem.restore_state(data["dem"])
        sim.model.sync_net()
    if sim.strong is not None:
        if "strong" not in data:
            raise CheckpointError(f"{where}: the checkpoint ran with the weak coupling scheme")
        sim.strong.load_state_dict(data["strong"])
    return dict(data["loop"])


class AppendOutputs(RunOutputs):
    """RunOutputs continuing the files of an interrupted run (rank 0 writes; collective: a
    table that is not the checkpoint's raises CheckpointError on every rank)."""

    def __init__(self, out, force_columns, comm, marks):
        from .outputs import ENERGY_COLUMNS, ROCK_COLUMNS
        self.out = out
        self.rank = comm.rank
        cols = {"rocks": ROCK_COLUMNS, "energy": ENERGY_COLUMNS, "forces": ["t"] + list(force_columns)}
        error = None
        if self.rank == 0:
            try:
                if not isinstance(marks, dict):
                    raise CheckpointError(f"{out}: the checkpoint records no output files")
                for name in self.TABLES:
                    m = marks.get(name)
                    if not (isinstance(m, dict) and isinstance(m.get("size"), int) and m["size"] >= 0
                            and isinstance(m.get("sha256"), str)):
                        raise CheckpointError(f"{out}: the checkpoint records no {name}.csv")
                    setattr(self, name, CsvTable.continued(os.path.join(out, f"{name}.csv"), cols[name],
                                                           m["size"], m["sha256"]))
            except ValueError as e:
                error = str(e)
                for name in self.TABLES:
                    t = getattr(self, name, None)
                    if t is not None:
                        t.close()
        else:
            for name in self.TABLES:
                setattr(self, name, CsvTable(None, cols[name], False))
        error = comm.bcast(error, root=0)
        if error is not None:
            raise CheckpointError(error)
