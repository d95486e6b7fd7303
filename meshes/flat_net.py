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


def rectangle_groups(size, divisions, origin=(0.0, 0.0, 0.0), axis_u=(1.0, 0.0, 0.0), axis_v=(0.0, 0.0, 1.0)):
    """A rectangle placed in 3D with named groups, for scenes.

    The rectangle spans size[0] along axis_u and size[1] along axis_v (orthogonalised against
    axis_u) from `origin`. Returns (X (N, 3), groups) with groups name -> (kind, cells):
    "net" triangles; node groups "boundary", "corners", "edge_u0", "edge_u1" (v = 0 and v = size[1]
    edges run along u), "edge_v0", "edge_v1"; and line groups "line_u0", "line_u1",
    "line_v0", "line_v1" (the edges as ordered 2-node segments, e.g. for ropes).
    """
    u = np.asarray(axis_u, float)
    u = u / np.linalg.norm(u)
    v = np.asarray(axis_v, float)
    v = v - (v @ u) * u
    if np.linalg.norm(v) < 1e-12:
        raise ValueError("mesh: axis_v is parallel to axis_u")
    v = v / np.linalg.norm(v)
    nx, ny = int(divisions[0]), int(divisions[1])
    lx, ly = float(size[0]), float(size[1])
    if lx <= 0 or ly <= 0:
        raise ValueError(f"mesh: size must be positive, got {size}")
    X2, cells, boundary = rectangle(nx, ny, lx, ly)
    X = np.asarray(origin, float)[None, :] + X2[:, :1] * u[None, :] + X2[:, 1:2] * v[None, :]
    idx = np.arange(len(X2)).reshape(ny + 1, nx + 1)
    edges = {"edge_u0": idx[0, :], "edge_u1": idx[-1, :], "edge_v0": idx[:, 0], "edge_v1": idx[:, -1]}
    groups = {"net": ("triangle", cells), "boundary": ("node", boundary),
              "corners": ("node", np.array([idx[0, 0], idx[0, -1], idx[-1, 0], idx[-1, -1]]))}
    for name, nodes in edges.items():
        groups[name] = ("node", nodes)
        groups["line" + name[4:]] = ("line", np.column_stack([nodes[:-1], nodes[1:]]))
    return X, groups
