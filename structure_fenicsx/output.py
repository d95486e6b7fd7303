"""XDMF output of the structure's displacement for ParaView: one file, one grid per component."""
import os

from dolfinx.io import XDMFFile

from . import compat


class XdmfWriter:
    """Writes each FEM component's mesh once and its displacement at every `write(t)`.

    Open with `XdmfWriter(structure, "out/structure.xdmf")`; data go to the matching .h5.
    dolfinx rewrites the file after each write, so a run that stops keeps what was written.
    Each component's time series points at its own mesh (`compat.write_function_on_mesh`; by
    default dolfinx points every function at the first mesh of the file).

    tmp_stem (the same on every rank): the pair is written as `tmp_stem.xdmf` / `.h5` while
    open and renamed to the final names at `close` (h5 first, then the XDMF with its data
    references pointed at the final h5), so a final name never holds a half-written file.
    The h5 is streamed (dolfinx appends to it at every write), which is why it is renamed
    rather than written in one piece; a process killed outright leaves the pair under the
    hidden temporary names (its frames are readable there), never under the final ones.
    """

    def __init__(self, structure, path, tmp_stem=None):
        self.final = str(path)
        self.path = str(path) if tmp_stem is None else str(tmp_stem) + ".xdmf"
        self.comm = structure.comm
        self.components = [c for c in structure.components if hasattr(c, "mesh")]
        self.file = XDMFFile(structure.comm, self.path, "w")
        for c in self.components:
            self.file.write_mesh(c.mesh)

    def write(self, t):
        for k, c in enumerate(self.components, start=1):
            c.pull_displacement()
            compat.write_function_on_mesh(self.file, c.u, t, k)

    def _point_data_at(self, h5_old, h5_new):
        """Point the XDMF file's data references at the h5 file h5_new instead of h5_old."""
        with open(self.path) as f:
            lines = f.readlines()
        for i, line in enumerate(lines):
            if h5_old in line:
                lines[i] = line.replace(f">{h5_old}:", f">{h5_new}:")
        with open(self.path, "w") as f:
            f.writelines(lines)

    def close(self):
        self.file.close()
        if self.path == self.final:
            return
        self.comm.Barrier()
        if self.comm.rank == 0:
            h5_tmp = os.path.splitext(self.path)[0] + ".h5"
            h5 = os.path.splitext(self.final)[0] + ".h5"
            self._point_data_at(os.path.basename(h5_tmp), os.path.basename(h5))
            os.replace(h5_tmp, h5)
            os.replace(self.path, self.final)
        self.comm.Barrier()
