"""XDMF output of the structure's displacement for ParaView: one file, one grid per component."""
import os
import re
import time

from dolfinx.io import XDMFFile


class XdmfWriter:
    """Writes each FEM component's mesh once and its displacement at every `write(t)`.

    Open with `XdmfWriter(structure, "out/structure.xdmf")`; data go to the matching .h5.
    dolfinx rewrites the file after each write, so a run that stops keeps what was written.

    tmp_stem (the same on every rank): the pair is written as `tmp_stem.xdmf` / `.h5` while
    open and renamed to the final names at `close` (h5 first, then the XDMF with its data
    references pointed at the final h5), so a final name never holds a half-written file.
    The h5 is streamed (dolfinx appends to it at every write), which is why it is renamed
    rather than written in one piece; a process killed outright leaves the pair under the
    hidden temporary names (its frames are readable there), never under the final ones.

    dolfinx 0.5.2 points every function grid at the FIRST mesh of the file
    (`Grid[@GridType='Uniform'][1]`); with several meshes in one file we repoint each
    component's time series at its own mesh. The file grows with every write, so the repoint
    runs at most every `repoint_interval` seconds of wall time and always at `close` (a run
    killed outright may leave the last few seconds' grids pointing at the first mesh).
    """

    def __init__(self, structure, path, repoint_interval=5.0, tmp_stem=None):
        self.repoint_interval = float(repoint_interval)
        self._last_repoint = -float("inf")
        self.final = str(path)
        self.path = str(path) if tmp_stem is None else str(tmp_stem) + ".xdmf"
        self.comm = structure.comm
        self.components = [c for c in structure.components if hasattr(c, "mesh")]
        self.file = XDMFFile(structure.comm, self.path, "w")
        for c in self.components:
            self.file.write_mesh(c.mesh)

    def write(self, t):
        for c in self.components:
            c.pull_displacement()
            self.file.write_function(c.u, t)
        if len(self.components) > 1:
            now = self.comm.bcast(time.monotonic() if self.comm.rank == 0 else None, root=0)
            if now - self._last_repoint >= self.repoint_interval:
                self.comm.Barrier()
                if self.comm.rank == 0:
                    self._repoint()
                self.comm.Barrier()
                self._last_repoint = now

    def _repoint(self, rename_h5=None):
        """Point each function grid at its own mesh; rename_h5 (old, new): also point the
        data references at another h5 file name."""
        index = {c.u.name: k for k, c in enumerate(self.components, start=1)}
        coll = re.compile(r'<Grid Name="([^"]+)" GridType="Collection"')
        with open(self.path) as f:
            lines = f.readlines()
        current = None
        for i, line in enumerate(lines):
            m = coll.search(line) if len(self.components) > 1 else None
            if m:
                current = index.get(m.group(1))
            elif current is not None and "xpointer" in line:
                lines[i] = re.sub(r"\[@GridType='Uniform'\]\[\d+\]", f"[@GridType='Uniform'][{current}]", line)
            if rename_h5 is not None and rename_h5[0] in lines[i]:
                lines[i] = lines[i].replace(f">{rename_h5[0]}:", f">{rename_h5[1]}:")
        with open(self.path, "w") as f:
            f.writelines(lines)

    def close(self):
        self.file.close()
        if self.path == self.final:
            if len(self.components) > 1 and self.comm.rank == 0:
                self._repoint()
            return
        self.comm.Barrier()
        if self.comm.rank == 0:
            h5_tmp = os.path.splitext(self.path)[0] + ".h5"
            h5 = os.path.splitext(self.final)[0] + ".h5"
            self._repoint((os.path.basename(h5_tmp), os.path.basename(h5)))
            os.replace(h5_tmp, h5)
            os.replace(self.path, self.final)
        self.comm.Barrier()
