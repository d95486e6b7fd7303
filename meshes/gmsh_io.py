"""Read a gmsh .msh file into global nodes and named physical groups (for scenes).

dolfinx 0.5.2's `gmshio.read_from_msh` is broken in Debian's build, and we want one global node
numbering shared by all parts anyway, so we read the file with the gmsh API ourselves:
nodes keep one global numbering (only nodes used by some physical group are kept), and each
physical group becomes (kind, cells) with kind "triangle" (dim 2), "line" (dim 1) or
"node" (dim 0), in global node ids.
"""
import contextlib

import numpy as np


@contextlib.contextmanager
def gmsh_session():
    """gmsh initialised for the block (gmsh 4.8 has no isInitialized(): we track it ourselves),
    quiet, with a fresh model; finalised after unless an outer block owns the session."""
    import gmsh
    outer = getattr(gmsh_session, "depth", 0) > 0
    if not outer:
        gmsh.initialize(interruptible=False) if "interruptible" in gmsh.initialize.__code__.co_varnames else gmsh.initialize()
    gmsh_session.depth = getattr(gmsh_session, "depth", 0) + 1
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        yield gmsh
    finally:
        gmsh_session.depth -= 1
        if not outer:
            gmsh.finalize()


MSH_MAGIC = b"$MeshFormat"


def is_gmsh_script(path):
    """True unless the file is a gmsh mesh (.msh, ASCII or binary: it starts with
    `$MeshFormat`). gmsh parses anything else as a .geo script, whatever its name, and a
    script can run shell commands (`SystemCall`)."""
    with open(path, "rb") as f:
        head = f.read(256)
    return not head.lstrip().startswith(MSH_MAGIC)


def read_msh(path, allow_script=False):
    """Return (X (N, 3) [m], groups {name: (kind, cells)}). Raises ValueError on a bad file.

    A mesh file is read from a private copy, because gmsh also executes an options file
    `<name>.opt` next to the file it opens. A gmsh script (not a mesh, see is_gmsh_script)
    is executed only with allow_script=True (in place: its includes are relative to it);
    otherwise ValueError."""
    import os
    import shutil
    import tempfile
    path = str(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: mesh file not found")
    script = is_gmsh_script(path)
    if script and not allow_script:
        raise ValueError(f"{path}: a gmsh script, not a mesh (.msh): running it runs code")
    with tempfile.TemporaryDirectory(prefix="rockfall-mesh-") as private:
        source = path
        if not script:
            source = os.path.join(private, "mesh.msh")
            shutil.copyfile(path, source)
        return _read_gmsh(source, path)


def _read_gmsh(source, path):
    with gmsh_session() as gmsh:
        try:
            gmsh.open(source)
        except Exception as e:  # gmsh raises a bare Exception with its own message
            raise ValueError(f"{path}: gmsh cannot read it ({e})") from None
        tags, coords, _ = gmsh.model.mesh.getNodes()
        coords = np.asarray(coords, float).reshape(-1, 3)
        tag_to_row = {int(t): i for i, t in enumerate(tags)}
        kinds = {0: "node", 1: "line", 2: "triangle"}
        want_type = {0: 15, 1: 1, 2: 2}          # gmsh element types: point, 2-node line, 3-node triangle
        raw = {}
        for dim, ptag in gmsh.model.getPhysicalGroups():
            if dim not in kinds:
                continue
            name = gmsh.model.getPhysicalName(dim, ptag) or f"{kinds[dim]}{ptag}"
            cells = []
            for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, ptag):
                etypes, _, enodes = gmsh.model.mesh.getElements(dim, ent)
                for et, en in zip(etypes, enodes):
                    if et != want_type[dim]:
                        raise ValueError(f"{path}: group {name!r} has gmsh element type {et}; only linear "
                                         "points, lines and triangles are supported")
                    cells.append(np.asarray(en, np.int64).reshape(-1, max(dim + 1, 1)))
            if not cells:
                raise ValueError(f"{path}: physical group {name!r} has no mesh elements (was the mesh generated?)")
            if name in raw:
                raise ValueError(f"{path}: two physical groups are named {name!r}")
            raw[name] = (kinds[dim], np.vstack(cells))
    if not raw:
        raise ValueError(f"{path}: no physical groups (name the parts with physical groups)")
    used = np.unique(np.concatenate([c.ravel() for _, c in raw.values()]))
    rows = np.array([tag_to_row[int(t)] for t in used])
    renum = {int(t): i for i, t in enumerate(used)}
    X = coords[rows]
    groups = {}
    for name, (kind, cells) in raw.items():
        mapped = np.vectorize(renum.__getitem__, otypes=[np.int64])(cells)
        groups[name] = (kind, mapped if kind != "node" else mapped.ravel())
    return X, groups


def ordered_path(segments, name="path"):
    """Order 2-node line segments into one path of node ids (from an end). ValueError if the
    segments do not form a single open or closed chain."""
    seg = np.asarray(segments, np.int64)
    if seg.ndim != 2 or seg.shape[1] != 2 or len(seg) == 0:
        raise ValueError(f"{name}: needs line segments")
    nbr = {}
    for a, b in seg:
        nbr.setdefault(int(a), []).append(int(b))
        nbr.setdefault(int(b), []).append(int(a))
    if any(len(v) > 2 for v in nbr.values()):
        n = next(k for k, v in nbr.items() if len(v) > 2)
        raise ValueError(f"{name}: node {n} joins more than two segments (the path branches)")
    ends = sorted(k for k, v in nbr.items() if len(v) == 1)
    start = ends[0] if ends else int(seg[0, 0])
    path, prev = [start], None
    while True:
        nxt = [k for k in nbr[path[-1]] if k != prev]
        if not nxt or (nxt[0] == start):
            break
        prev = path[-1]
        path.append(nxt[0])
    if len(path) != len(nbr):
        raise ValueError(f"{name}: the segments form {len(nbr)} nodes but the chain from node {start} reaches only {len(path)}")
    return np.array(path, np.int64)
