"""Run under 1 or N MPI ranks: a prestressed net pinned at its corners, held by ropes from
its edge nodes to anchors and hung from a sliding top rope with friction, sagging under
gravity and a point load. Writes the final global displacement (rank 0) to the .npy path
given as argv[1]. Used by tests/test_mpi.py."""
import sys

import numpy as np
from mpi4py import MPI

sys.path.insert(0, __file__.rsplit("/tests/", 1)[0])
from meshes.flat_net import rectangle, node_at  # noqa: E402
from structure_fenicsx.membrane import Membrane  # noqa: E402
from structure_fenicsx.sliding_cable import SlidingCableComponent  # noqa: E402
from structure_fenicsx.structure import Structure  # noqa: E402
from structure_fenicsx.truss import Truss  # noqa: E402

X, cells, edge = rectangle(12, 10, 3.0, 2.5)
rng = np.random.default_rng(5)
cells = np.array([rng.permutation(c) for c in cells])            # arbitrary node order
# rope anchors below the four edge midpoints; ropes share the edge nodes with the net
mids = [node_at(X, p) for p in ((1.5, 0, 0), (1.5, 2.5, 0), (0, 1.25, 0), (3.0, 1.25, 0))]
anchors = X[mids] + np.array([0.0, 0.0, -1.0])
top = np.nonzero(np.isclose(X[:, 1], 2.5))[0]
top = top[np.argsort(X[top, 0])]
cable_anchors = np.array([[-0.5, 2.5, 0.3], [3.5, 2.5, 0.3]])
Xall = np.vstack([X, anchors, cable_anchors])
n_a = len(X) + 4
cable_path = np.concatenate([[n_a], top, [n_a + 1]])
ropes = np.array([[mids[i], len(X) + i] for i in range(4)])
corners = [node_at(X, p) for p in ((0, 0, 0), (3, 0, 0), (0, 2.5, 0), (3, 2.5, 0))]

s = Structure(Xall, MPI.COMM_WORLD)
s.add(Membrane(cells, 8.6e-3, 581.4, 0.23e8, 1.40e8, 0.81e8, 0.3, direction=(1, 0.2, 0), prestress=(2e4, 1e4, 0)))
s.add(Truss(ropes, E=1.1e11, A=1.16e-4, density=7850, no_compression=True, name="ropes"))
s.add(SlidingCableComponent(cable_path, E=1.13e11, A=1.645e-4, density=7850, friction=0.25,
                            unstretched_length=0.999 * np.linalg.norm(np.diff(Xall[cable_path], axis=0), axis=1).sum(),
                            name="top_rope"))
s.fix(corners)
s.fix(np.arange(len(X), len(Xall)))
s.gravity = np.array([0.0, 0.0, -9.81])
s.damping = 2.0
s.add_point_load([node_at(X, (1.2, 1.0, 0))], (0.0, 0.0, -300.0))
s.finalize()
dt = 0.8 * s.stable_dt()[0]
if len(sys.argv) > 2 and sys.argv[2] in ("sub", "sub_ropes"):
    # the top rope (with "sub_ropes" the truss ropes instead) in 4 sub-steps per step
    fast = ("top_rope",) if sys.argv[2] == "sub" else ("ropes",)
    per = s.stable_dt()[1]
    dt = min(0.8 * min(v for k, v in per.items() if k not in fast), 3.2 * min(per[k] for k in fast))
    s.sub_step([c for c in s.components if c.name in fast], 4)
for k in range(1500):
    s.step(dt)
U = s.displacement()
e = s.energies()
if MPI.COMM_WORLD.rank == 0:
    np.save(sys.argv[1], U)
    print("ranks", MPI.COMM_WORLD.size, "max |u|", np.abs(U).max(), "strain", e["strain"])
s.destroy()
