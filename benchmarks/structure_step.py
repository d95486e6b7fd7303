"""Time per explicit structure step on a 10 000-triangle net with one truss line, beside the
bare `assemble_vector` of the membrane force form on the same mesh.

Run: .venv/bin/python benchmarks/structure_step.py [--n 71] [--repeats 7] [--steps 200]
Prints medians over repeats (warm-up and JIT excluded) and, last, one JSON line with
step_ms, assembly_ms, triangles, ratio, machine, ranks.
"""
import argparse
import json
import logging
import os
import sys
import time

import numpy as np
from mpi4py import MPI

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks._machine import machine, median_ms  # noqa: E402
from benchmarks.cable_step import benchmark as cable_benchmark  # noqa: E402
from meshes.flat_net import rectangle, node_at  # noqa: E402
from structure_fenicsx.membrane import Membrane  # noqa: E402
from structure_fenicsx.structure import Structure  # noqa: E402
from structure_fenicsx.truss import Truss  # noqa: E402
from dolfinx import fem  # noqa: E402

logging.getLogger().setLevel(logging.WARNING)


def build(n):
    X, cells, edge = rectangle(n, n, 10.0, 10.0)
    # one truss line: a rope along the lower edge's nodes (shared with the net)
    low = np.nonzero(np.isclose(X[:, 1], 0.0))[0]
    low = low[np.argsort(X[low, 0])]
    rope = np.column_stack([low[:-1], low[1:]])
    s = Structure(X, MPI.COMM_WORLD)
    net = s.add(Membrane(cells, 8.6e-3, 581.4, 0.23e8, 1.40e8, 0.81e8, 0.3, prestress=(1e4, 1e4, 0), name="net"))
    s.add(Truss(rope, E=1.13e11, A=1.645e-4, density=7850, name="rope"))
    s.fix(edge[~np.isin(edge, low)])
    s.gravity = np.array([0.0, 0.0, -9.81])
    s.damping = 1.0
    s.finalize()
    return s, net, len(cells)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=71, help="squares per side: 2 n^2 triangles (71 -> 10 082)")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--steps", type=int, default=200)
    a = p.parse_args()
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    s, net, ntri = build(a.n)
    setup_s = time.perf_counter() - t0
    dt = 0.8 * s.stable_dt()[0]
    for _ in range(20):                                   # warm-up
        s.step(dt)
    b = net._b
    form = net._force_form

    def bare():
        b[:] = 0.0
        fem.assemble_vector(b, form)

    step_ms = median_ms(lambda: s.step(dt), a.steps, a.repeats)
    asm_ms = median_ms(bare, a.steps, a.repeats)
    res = {"step_ms": round(step_ms, 4), "assembly_ms": round(asm_ms, 4), "triangles": ntri,
           "ratio": round(step_ms / asm_ms, 3), "setup_s": round(setup_s, 2)}
    res["cable_ms"] = round(float(cable_benchmark(200)), 4)
    res["machine"] = machine()
    res["ranks"] = comm.size
    if comm.rank == 0:
        print(f"structure step ({ntri} triangles + {a.n} truss elements): {step_ms:.3f} ms (median of {a.repeats} x {a.steps})")
        print(f"bare membrane force assembly:                     {asm_ms:.3f} ms")
        print(f"ratio step / assembly:                            {step_ms / asm_ms:.2f}")
        print(json.dumps(res))
    s.destroy()


if __name__ == "__main__":
    main()
