"""Run outputs in --out DIR (contract: shared DESIGN.md section 3).

rocks.csv   t, rock, x, y, z, vx, vy, vz, wx, wy, wz   (centre of mass; angular velocity, world frame)
energy.csv  t, kinetic_rocks, kinetic_structure, strain, gravity_potential, dissipated,
            external_work, balance_error, then the parts of strain and dissipated
            (coupling.simulation.Simulation.energy_part_names)
forces.csv  t, then one column per rope/post/cable component: its largest axial force [N]
summary.json, PNG plots (plots.py), structure.xdmf (structure_fenicsx.output).

CSV rows (UTF-8, LF line endings) are flushed as they are written, so a run that stops keeps
what it produced; each table keeps its byte count and a SHA-256 of its bytes, which a
checkpoint records so that a restart appends only to the very files it was taken with.
summary.json is written atomically (coupling.atomic_files). The CSV files are created with
O_EXCL | O_NOFOLLOW: a file or a symbolic link already at the name is an error, never
followed. Only rank 0 writes.

The output folder (`prepare_folder`): a new run needs an empty or missing folder; with
overwrite=True the rockfall outputs in it are deleted first (see OUTPUT_SUFFIXES; anything
else in it is refused, never deleted). `default_folder` maps scene.name to out/<name> and
refuses a name that is not one plain folder name.
"""
import csv
import hashlib
import io
import json
import os

from .atomic_files import TEMP_PATTERN, atomic_write, open_existing, open_new

ENERGY_COLUMNS = ["t", "kinetic_rocks", "kinetic_structure", "strain", "gravity_potential",
                  "dissipated", "external_work", "balance_error"]
ROCK_COLUMNS = ["t", "rock", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"]
# the kinds of files rockfall writes in an output folder: what --overwrite may delete
OUTPUT_SUFFIXES = (".csv", ".json", ".npz", ".pkl", ".xdmf", ".h5", ".png", ".log",
                   ".vtk", ".vtu", ".pvtu", ".vtp", ".pvd")
OUTPUT_FOLDERS = ("rocks",)        # sub-folders of outputs (coupling.rock_vtk's frames)


class CsvTable:
    """One CSV file written row by row (rank 0; `enabled=False` elsewhere)."""

    def __init__(self, path, columns, enabled=True, _append=None):
        self.enabled = enabled
        self.columns = columns
        self.path = path
        if not enabled:
            return
        self._buf = io.StringIO()
        self.w = csv.writer(self._buf, lineterminator="\n")
        if _append is None:
            self.f = open_new(path, "wb")
            self.size = 0
            self.digest = hashlib.sha256()
            self._emit(columns)
        else:
            self.f, self.size, self.digest = _append

    @classmethod
    def continued(cls, path, columns, size, sha256):
        """The table of an interrupted run, cut back to the `size` bytes a checkpoint recorded
        and appended to; ValueError unless its first `size` bytes have that SHA-256 (the
        checkpoint was taken with these very files)."""
        try:
            f = open_existing(path, "r+b")
        except FileNotFoundError:
            raise ValueError(f"{path}: missing (a restart appends to the run's outputs)") from None
        except OSError as e:
            raise ValueError(f"{path}: cannot open it ({e.strerror}; a symbolic link is not followed)") from None
        head = f.read(size)
        digest = hashlib.sha256(head)
        if len(head) != size or digest.hexdigest() != sha256:
            f.close()
            raise ValueError(f"{path}: does not hold the rows the checkpoint was taken with "
                             f"(outputs of another run?); refusing to restart into it")
        f.seek(size)
        f.truncate(size)
        return cls(path, columns, True, _append=(f, size, digest))

    def _emit(self, values):
        self.w.writerow(values)
        data = self._buf.getvalue().encode("utf-8")
        self._buf.seek(0)
        self._buf.truncate()
        self.f.write(data)
        self.f.flush()
        self.size += len(data)
        self.digest.update(data)

    def row(self, values):
        if self.enabled:
            self._emit([v if isinstance(v, str) else f"{v:.10g}" for v in values])

    def mark(self):
        """{size, sha256} of what is written so far (for a checkpoint)."""
        return {"size": self.size, "sha256": self.digest.hexdigest()}

    def close(self):
        if self.enabled:
            self.f.close()


class RunOutputs:
    """Opens the CSV files in `out` (rank 0 only) and writes rows."""

    TABLES = ("rocks", "energy", "forces")

    def __init__(self, out, force_columns, rank=0, energy_columns=()):
        self.out = out
        self.rank = rank
        on = rank == 0
        if on:
            os.makedirs(out, exist_ok=True)
        self.rocks = CsvTable(os.path.join(out, "rocks.csv"), ROCK_COLUMNS, on)
        self.energy = CsvTable(os.path.join(out, "energy.csv"), ENERGY_COLUMNS + list(energy_columns), on)
        self.forces = CsvTable(os.path.join(out, "forces.csv"), ["t"] + list(force_columns), on)

    def marks(self):
        """{table: {size, sha256}} on rank 0, None elsewhere."""
        if self.rank != 0:
            return None
        return {name: getattr(self, name).mark() for name in self.TABLES}

    def write_summary(self, summary):
        if self.rank == 0:
            with atomic_write(os.path.join(self.out, "summary.json"), "w") as f:
                json.dump(summary, f, indent=2, default=float)

    def close(self):
        for t in (self.rocks, self.energy, self.forces):
            t.close()


def default_folder(scene, root="out"):
    """out/<scene.name> (spaces -> '_'); SceneError for a name that is not one plain folder
    name (a path separator, '.', '..', a leading '.', a NUL), so outputs stay inside `root`."""
    from .scene import SceneError
    name = str(scene["scene"]["name"]).replace(" ", "_")
    if (not name or name.startswith(".") or any(c in name for c in "/\\\0") or os.path.isabs(name)
            or os.path.basename(name) != name):
        raise SceneError(f"{scene['_file']}: scene.name: {scene['scene']['name']!r} cannot name an output "
                         f"folder under {root}/ (use a plain name without '/', '\\' or a leading '.', "
                         f"or give --out DIR)")
    return os.path.join(root, name)


def _is_output(entry, dir_fd=None):
    if entry.is_symlink():
        return True                      # a link is removed itself, never followed
    if entry.name in OUTPUT_FOLDERS and entry.is_dir(follow_symlinks=False):
        return all(_is_output(e) and not e.is_dir(follow_symlinks=False) for e in _entries(entry.name, dir_fd))
    if not entry.is_file(follow_symlinks=False):
        return False
    return TEMP_PATTERN.match(entry.name) is not None or entry.name.lower().endswith(OUTPUT_SUFFIXES)


def _entries(name, dir_fd):
    """The entries of the sub-folder `name` of the folder open as dir_fd (not through a link)."""
    fd = os.open(name, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0), dir_fd=dir_fd)
    try:
        return list(os.scandir(fd))
    finally:
        os.close(fd)


def _remove_entry(e, dir_fd):
    """Unlink a file or link of the folder open as dir_fd; an output sub-folder with its files."""
    if e.name in OUTPUT_FOLDERS and not e.is_symlink() and e.is_dir(follow_symlinks=False):
        fd = os.open(e.name, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0), dir_fd=dir_fd)
        try:
            for sub in os.scandir(fd):
                os.unlink(sub.name, dir_fd=fd)
        finally:
            os.close(fd)
        os.rmdir(e.name, dir_fd=dir_fd)
    else:
        os.unlink(e.name, dir_fd=dir_fd)


def prepare_folder(out, overwrite=False):
    """Make `out` ready for a new run: create it, or accept it empty; with overwrite, delete the
    rockfall outputs in it (entries of `out` itself only; links unlinked, not followed). Raises
    ValueError with one line otherwise."""
    if os.path.lexists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out}: exists and is not a folder")
    os.makedirs(out, exist_ok=True)
    fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        entries = sorted(os.scandir(fd), key=lambda e: e.name)
        if not entries:
            return
        if not overwrite:
            names = ", ".join(e.name for e in entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise ValueError(f"--out {out}: the output folder is not empty ({names}); pass --overwrite to "
                             f"replace its outputs, or --restart {out} to continue its run")
        foreign = [e.name for e in entries if not _is_output(e, fd)]
        if foreign:
            raise ValueError(f"--out {out}: --overwrite deletes only rockfall outputs, and {foreign[0]!r} "
                             f"is not one (a folder or another kind of file); remove it or choose another folder")
        for e in entries:
            _remove_entry(e, fd)
    finally:
        os.close(fd)


def read_csv(path):
    """{column: list of values} (floats where they parse)."""
    with open(path, newline="") as f:
        r = csv.reader(f)
        head = next(r)
        cols = {h: [] for h in head}
        for row in r:
            for h, v in zip(head, row):
                try:
                    cols[h].append(float(v))
                except ValueError:
                    cols[h].append(v)
    return cols
