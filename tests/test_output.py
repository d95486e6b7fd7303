"""XDMF output with several meshes: every time step of a component points at its own mesh
(dolfinx 0.5.2's write_function points them all at the first one unless given the mesh's
XPath)."""
import re

import numpy as np
from mpi4py import MPI

from meshes.flat_net import rectangle
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.output import XdmfWriter
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss


def _grids(path):
    """{collection name: [xpointer mesh indices of its time steps]}"""
    out, cur = {}, None
    for line in open(path):
        m = re.search(r'<Grid Name="([^"]+)" GridType="Collection"', line)
        if m:
            cur = out.setdefault(m.group(1), [])
        elif cur is not None and "xpointer" in line:
            k = re.search(r"\[@GridType='Uniform'\]\[(\d+)\]", line)
            if k:
                cur.append(int(k.group(1)))
    return out


def test_each_component_points_at_its_own_mesh(tmp_path):
    X, cells, edge = rectangle(4, 4, 1.0, 1.0)
    low = np.nonzero(np.isclose(X[:, 1], 0.0))[0]
    low = low[np.argsort(X[low, 0])]
    s = Structure(X, MPI.COMM_WORLD)
    s.add(Membrane(cells, 8.6e-3, 581.4, 0.23e8, 1.40e8, 0.81e8, 0.3, name="net"))
    s.add(Truss(np.column_stack([low[:-1], low[1:]]), E=1e11, A=1e-4, density=7850, name="rope"))
    s.fix(edge)
    s.finalize()
    path = str(tmp_path / "structure.xdmf")
    w = XdmfWriter(s, path)
    for t in (0.0, 0.1, 0.2):
        w.write(t)
    w.close()
    g = _grids(path)
    assert g["net_displacement"] == [1, 1, 1]
    assert g["rope_displacement"] == [2, 2, 2]
    s.destroy()
