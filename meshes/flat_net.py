"""Structured triangle meshes of flat rectangular nets (tests, demos, benchmarks).

No gmsh needed: a rectangle [0, Lx] x [0, Ly] in the plane z = 0 (or any plane by rotating the
returned coordinates), nx x ny squares each split into two triangles along alternating
diagonals (so the mesh has no preferred diagonal direction).
"""
import numpy as np


def rectangle(nx, ny, lx=1.0, ly=1.0):
    """Return (X (N, 3) [m], cells (2 nx ny, 3) int64, boundary node ids)."""
    if nx < 1 or ny < 1:
        raise ValueError(f"rectangle needs nx, ny >= 1, got {nx}, {ny}")
    xs = np.linspace(0.0, lx, nx + 1)
    ys = np.linspace(0.0, ly, ny + 1)
    gx, gy = np.meshgrid(xs, ys)
    X = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    a = j * (nx + 1) + i
    b, c, d = a + 1, a + nx + 1, a + nx + 2
    alt = (i + j) % 2 == 0
    t1 = np.where(alt[:, None], np.column_stack([a, b, d]), np.column_stack([a, b, c]))
    t2 = np.where(alt[:, None], np.column_stack([a, d, c]), np.column_stack([b, d, c]))
    cells = np.empty((2 * len(a), 3), dtype=np.int64)
    cells[0::2], cells[1::2] = t1, t2
    on_edge = (np.isclose(X[:, 0], 0) | np.isclose(X[:, 0], lx) |
               np.isclose(X[:, 1], 0) | np.isclose(X[:, 1], ly))
    return X, cells, np.nonzero(on_edge)[0]


def node_at(X, point):
    """Index of the node nearest to `point`."""
    return int(np.argmin(np.linalg.norm(X - np.asarray(point, dtype=float), axis=1)))
