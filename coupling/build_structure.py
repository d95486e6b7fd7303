"""Builds the structure a scene declares: mesh + groups -> Structure with its components.

Imports dolfinx (through structure_fenicsx) only when called, so DEM-only scenes never load it.
"""
import math

import numpy as np

from .scene import SceneError, resolve_path

# The largest structure a scene may request, refused before anything is allocated: the set-up
# (mesh, dolfinx forms and vectors, nodal state, DEM triangle set) takes ~4 kB per node (max
# RSS of `rockfall check` on a 300 x 300 rectangle: 561 MB, against 199 MB on 16 x 16), so
# 10^6 nodes need ~4 GB before the run allocates its outputs.
MAX_MESH_NODES = 1_000_000


def load_mesh(scene, allow_code=False):
    """(X (N, 3), groups) of the scene's [mesh], or (None, {}) when it has none. A gmsh script
    as mesh.file runs only with allow_code=True (coupling.scene_code)."""
    m = scene["mesh"]
    if m is None:
        return None, {}
    fname = scene["_file"]
    if m["generator"] == "rectangle":
        from meshes.flat_net import rectangle_groups
        nx, ny = m["divisions"]
        if nx < 1 or ny < 1:
            raise SceneError(f"{fname}: [mesh].divisions: must be >= 1 (got {m['divisions']})")
        if min(m["size"]) <= 0:
            raise SceneError(f"{fname}: [mesh].size: must be > 0 (got {m['size']})")
        n = (nx + 1) * (ny + 1)
        if n > MAX_MESH_NODES:
            raise SceneError(f"{fname}: [mesh].divisions: {nx} x {ny} squares make {n:.4g} nodes, more than "
                             f"{MAX_MESH_NODES:g} (memory)")
        u = np.asarray(m["axis_u"]) / np.linalg.norm(m["axis_u"])
        v = np.asarray(m["axis_v"]) / np.linalg.norm(m["axis_v"])
        if np.linalg.norm(v - (v @ u) * u) < 1e-9:
            raise SceneError(f"{fname}: [mesh].axis_v: is parallel to axis_u (got {m['axis_v']} and {m['axis_u']})")
        try:
            return rectangle_groups(m["size"], m["divisions"], m["origin"], m["axis_u"], m["axis_v"])
        except ValueError as e:
            raise SceneError(f"{fname}: [mesh]: {e}") from None
    from meshes.gmsh_io import read_msh
    if m["generator"] == "barrier":
        return barrier_mesh(scene)
    path = resolve_path(scene, m["file"], "[mesh].file")
    from .scene_code import code_in_scene, require_consent
    script = [c for c in code_in_scene({**scene, "membrane": []}) if c[0] == "[mesh].file"]
    if script:
        require_consent(scene, "[mesh].file", path, allow_code)
    try:
        X, groups = read_msh(path, allow_script=bool(script))
    except (ValueError, OSError, IndexError, KeyError) as e:
        # a damaged file: any parse failure is the file's problem
        raise SceneError(f"{fname}: [mesh].file: {type(e).__name__ + ': ' if not isinstance(e, ValueError) else ''}"
                         f"{str(e).splitlines()[0] if str(e) else 'cannot be read'}") from None
    if not np.isfinite(X).all() or np.abs(X).max(initial=0.0) > 1e6:
        raise SceneError(f"{fname}: [mesh].file: node coordinates must be finite and within 1e6 m")
    return X, groups


def barrier_node_estimate(g):
    """Nodes the barrier's gmsh mesh will have (net: its structured panels; slope: ~1.15 /
    size^2 nodes per m^2 of face), before meshing."""
    nx = max(1, math.ceil(g["post_spacing"] / g["mesh_size"]))
    ny = max(1, math.ceil(g["net_hanging_length"] / g["mesh_size"]))
    net = ((g["n_posts"] - 1) * nx + 1) * (ny + 1)
    width = (g["n_posts"] - 1) * g["post_spacing"] + 30.0
    face = width * g["slope_height"] / math.sin(math.radians(g["slope_angle_deg"]))
    return net, 1.15 * face / g["slope_mesh_size"] ** 2


def barrier_mesh(scene):
    """Mesh the [barrier] with gmsh once per parameter set (cached in meshes/cache/)."""
    import hashlib
    import json
    import os
    from meshes.barrier import BarrierGeometry, build_barrier
    from meshes.gmsh_io import read_msh
    try:
        geom = BarrierGeometry.from_dict({k: v for k, v in scene["barrier"].items() if not k.startswith("_")})
        geom.check()
    except ValueError as e:
        raise SceneError(f"{scene['_file']}: [barrier]: {e}") from None
    net, slope = barrier_node_estimate(scene["barrier"])
    for key, n in (("mesh_size", net), ("slope_mesh_size", slope)):
        if n > MAX_MESH_NODES:
            raise SceneError(f"{scene['_file']}: [barrier].{key}: {scene['barrier'][key]:g} m would mesh about "
                             f"{n:.3g} nodes, more than {MAX_MESH_NODES:g} (memory)")
    key = hashlib.sha1(json.dumps(geom.to_dict(), sort_keys=True).encode()).hexdigest()[:12]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(root, "meshes", "cache", f"barrier_{key}.msh")
    if not os.path.exists(path):
        tmp = path + f".{os.getpid()}.msh"
        build_barrier(geom, tmp)
        os.replace(tmp, path)
    return read_msh(path)


def group_cells(scene, groups, name, kind, where):
    if name not in groups:
        raise SceneError(f"{scene['_file']}: {where}: group {name!r} is not in the mesh "
                         f"(groups: {', '.join(sorted(groups)) or 'none'})")
    k, cells = groups[name]
    if kind is not None and k != kind:
        raise SceneError(f"{scene['_file']}: {where}: group {name!r} holds {k}s, expected {kind}s")
    return cells


def select_nodes(scene, groups, n_nodes, entry, where):
    """Node ids of an entry with `group` or `nodes`."""
    if entry.get("group") is not None:
        nodes = np.unique(group_cells(scene, groups, entry["group"], None, where + ".group"))
    else:
        nodes = np.asarray(entry["nodes"], np.int64)
        bad = nodes[(nodes < 0) | (nodes >= n_nodes)] if n_nodes else nodes
        if len(bad):
            raise SceneError(f"{scene['_file']}: {where}.nodes: node {int(bad[0])} does not exist "
                             f"(the mesh has {n_nodes} nodes)")
    if len(nodes) == 0:
        raise SceneError(f"{scene['_file']}: {where}: selects no node")
    return nodes


def cable_path(scene, groups, n_nodes, entry, where):
    from meshes.gmsh_io import ordered_path
    if entry.get("group") is not None:
        seg = group_cells(scene, groups, entry["group"], "line", where + ".group")
        try:
            return ordered_path(seg, where)
        except ValueError as e:
            raise SceneError(f"{scene['_file']}: {e}") from None
    return select_nodes(scene, groups, n_nodes, {"nodes": entry["nodes"]}, where)


MR_KEYS = ("Ex", "Ey", "G", "nu_xy", "poisson_convention")
_LOADED_LAW_FILES = set()


def membrane_law(scene, m, where, allow_code=False):
    """Keyword arguments of Membrane for the entry's law (Münsch-Reinhardt from Ex.. or a named
    law with law_params; a law_file registers user laws first, only with allow_code=True).
    allow_code="skip" (rockfall check): the law_file is not run, and a law it would register
    is stood in for by Münsch-Reinhardt with the entry's Ex.. (the law is not checked)."""
    from structure_fenicsx import material_laws
    fname = scene["_file"]
    if m["law_file"] and allow_code == "skip":
        if m["law"] not in material_laws.names("membrane"):
            return {k: m[k] for k in MR_KEYS}
    elif m["law_file"]:
        import os
        from .scene_code import require_consent
        path = os.path.realpath(resolve_path(scene, m["law_file"], where + ".law_file"))
        require_consent(scene, where + ".law_file", path, allow_code)
        if path not in _LOADED_LAW_FILES:
            try:
                material_laws.load_file(path)
            except Exception as e:  # a user's file: report any error as one line
                raise SceneError(f"{fname}: {where}.law_file: {type(e).__name__}: {e}".splitlines()[0]) from None
            _LOADED_LAW_FILES.add(path)
    if m["law"] == "munsch_reinhardt" and m["law_params"] is None:
        return {k: m[k] for k in MR_KEYS}
    clash = [k for k in MR_KEYS if k in m["_given"]]
    if clash:
        raise SceneError(f"{fname}: {where}.{clash[0]}: give the law's parameters in law_params when law = {m['law']!r}")
    if m["law"] not in material_laws.names("membrane"):
        raise SceneError(f"{fname}: {where}.law: unknown membrane law {m['law']!r} "
                         f"(known: {', '.join(material_laws.names('membrane'))})")
    return {"law": m["law"], "law_params": dict(m["law_params"] or {})}


def _component_key(where, message):
    """The key a component's construction error is about: a material law's parameter check
    is about law_params (or nu_xy for the Münsch-Reinhardt positivity), else the entry."""
    if not where.startswith("[[membrane]]"):
        return where
    if message.startswith("material law"):
        return where + ".law_params"
    if "nu_xy" in message:
        return where + ".nu_xy"
    if "direction" in message:
        return where + ".direction"
    return where


def finalize_error(scene, message):
    """`KEY: problem` for an error of Structure.finalize, whose message starts with the
    component's name: the key of that component's entry."""
    first = message.splitlines()[0] if message else "cannot build the structure"
    for sec in ("membrane", "truss", "sliding_cable", "component"):
        for i, c in enumerate(scene[sec]):
            if first.startswith(f"{c['name']}: "):
                return f"{_component_key(f'[[{sec}]] {i}', first)}: {first[len(c['name']) + 2:]}"
    return first


def build_structure(scene, X, groups, comm, allow_code=False):
    """Structure with every declared component, support, mass and load (not finalized);
    allow_code: see membrane_law."""
    from structure_fenicsx.component import kind
    from structure_fenicsx.structure import Structure
    Membrane = kind("membrane")

    fname = scene["_file"]
    N = len(X)
    s = Structure(X, comm)
    s.gravity = np.asarray(scene["gravity"]["vector"], float)
    s.damping = scene["structure"]["damping"]
    used = np.zeros(N, bool)
    where = ""
    try:
        for i, m in enumerate(scene["membrane"]):
            where = f"[[membrane]] {i}"
            cells = group_cells(scene, groups, m["group"], "triangle", f"[[membrane]] {i}.group")
            used[cells.ravel()] = True
            s.add(Membrane(cells, thickness=m["thickness"], density=m["density"], direction=m["direction"],
                           prestress=m["prestress"], name=m["name"], wrinkling=m["wrinkling"],
                           **membrane_law(scene, m, f"[[membrane]] {i}", allow_code)))
        for i, t in enumerate(scene["truss"]):
            where = f"[[truss]] {i}"
            cells = group_cells(scene, groups, t["group"], "line", f"[[truss]] {i}.group")
            used[cells.ravel()] = True
            cls, law = truss_law(scene, t, f"[[truss]] {i}")
            s.add(cls(cells, A=t["A"], density=t["density"], prestress=t["prestress"],
                      no_compression=t["no_compression"], name=t["name"], **law, **truss_rest(t)))
        for i, c in enumerate(scene["sliding_cable"]):
            where = f"[[sliding_cable]] {i}"
            SlidingCableComponent = kind("sliding_cable")
            path = cable_path(scene, groups, N, c, f"[[sliding_cable]] {i}")
            used[path] = True
            s.add(SlidingCableComponent(path, E=c["E"], A=c["A"], density=c["density"], prestress=c["prestress"],
                                        friction=c["friction"], no_compression=c["no_compression"], name=c["name"],
                                        **cable_options(c)))
        for i, c in enumerate(scene["component"]):
            where = f"[[component]] {i}"
            nodes = select_nodes(scene, groups, N, c, where)
            used[nodes] = True
            s.add(scene_component(scene, c, nodes, where))
        add_surface_loads(scene, groups, s)
        for i, sup in enumerate(scene["support"]):
            where = f"[[support]] {i}"
            s.fix(select_nodes(scene, groups, N, sup, f"[[support]] {i}"), sup["dofs"])
        for i, pm in enumerate(scene["point_mass"]):
            where = f"[[point_mass]] {i}"
            nodes = select_nodes(scene, groups, N, pm, f"[[point_mass]] {i}")
            mass = pm["mass"] if pm["mass"] is not None else pm["total"] / len(nodes)
            s.add_point_mass(nodes, mass)
            used[nodes] = True
        for i, pl in enumerate(scene["point_load"]):
            where = f"[[point_load]] {i}"
            s.add_point_load(select_nodes(scene, groups, N, pl, f"[[point_load]] {i}"), pl["force"])
    except SceneError:
        raise
    except ValueError as e:
        raise SceneError(f"{fname}: {_component_key(where, str(e))}: {str(e).splitlines()[0]}") from None
    return s, used


def scene_component(scene, entry, nodes, where):
    """A [[component]] entry built by its registered kind: factory(nodes, name=name, **params)
    (structure_fenicsx.component); the factory's ValueError or TypeError is the entry's
    params' problem, a result that is not a Component its kind's."""
    from structure_fenicsx import component
    fname = scene["_file"]
    try:
        factory = component.kind(entry["kind"])
    except ValueError as e:
        raise SceneError(f"{fname}: {where}.kind: {e}") from None
    try:
        built = factory(nodes, name=entry["name"], **(entry["params"] or {}))
    except (ValueError, TypeError) as e:
        raise SceneError(f"{fname}: {where}.params: {_first_line(e)}") from None
    try:
        component.check(built)
    except TypeError as e:
        raise SceneError(f"{fname}: {where}.kind: {entry['kind']!r} built {_first_line(e)}") from None
    if built.name != entry["name"]:
        raise SceneError(f"{fname}: {where}.kind: {entry['kind']!r} built a component named {built.name!r}, "
                         f"not {entry['name']!r} (a kind's factory takes name=)")
    return built


def _first_line(e):
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def check_initial_state(scene, structure):
    """SceneError naming [structure].initial_state unless its file is a saved state of this
    structure (an npz with `u` of shape (nodes, 3), finite); read without pickles."""
    rel = scene["structure"]["initial_state"]
    if not rel:
        return
    fname = scene["_file"]
    path = resolve_path(scene, rel, "[structure].initial_state")
    try:
        with np.load(path, allow_pickle=False) as d:
            if "u" not in d.files:
                raise ValueError("not a saved structural state (no displacement 'u')")
            U = d["u"]
    except Exception as e:   # noqa: BLE001 (a damaged or foreign file: any failure is its problem)
        raise SceneError(f"{fname}: [structure].initial_state: {rel}: {str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    if U.shape != (structure.state.N, 3):
        raise SceneError(f"{fname}: [structure].initial_state: {rel} holds {U.shape} displacements, the "
                         f"structure has {structure.state.N} nodes")
    if not np.isfinite(U).all():
        raise SceneError(f"{fname}: [structure].initial_state: {rel} holds non-finite displacements")


def truss_law(scene, t, where):
    """(component class, keyword arguments) of a [[truss]] entry's law: the linear bar from E,
    a registered truss law with law_params, or the elastic-plastic brake (Brake)."""
    from structure_fenicsx import material_laws
    from structure_fenicsx.component import kind
    fname = scene["_file"]
    if t["law"] == "linear" and t["law_params"] is None:
        return kind("truss"), {"E": t["E"]}
    if "E" in t["_given"]:
        raise SceneError(f"{fname}: {where}.E: give the law's parameters in law_params when law = {t['law']!r}")
    if t["law"] not in material_laws.names("truss"):
        raise SceneError(f"{fname}: {where}.law: unknown truss law {t['law']!r} "
                         f"(known: {', '.join(material_laws.names('truss'))})")
    law = {"law": t["law"], "law_params": dict(t["law_params"] or {})}
    return kind("brake" if material_laws.get(t["law"], "truss").plastic else "truss"), law


def truss_rest(t):
    """The rest-state keywords of a [[truss]] entry, only those given (a drawn truss builds
    exactly as before)."""
    out = {}
    if t["unstretched_length"] is not None:
        out["unstretched_length"] = t["unstretched_length"]
    if t["initial_strain"] != 0.0:
        out["initial_strain"] = t["initial_strain"]
    return out


def cable_options(c):
    """unstretched_length / friction_rule of a [[sliding_cable]] entry, only when given."""
    out = {}
    if c["unstretched_length"] is not None:
        out["unstretched_length"] = c["unstretched_length"]
    if c["friction_rule"] != "bisector":
        out["friction_rule"] = c["friction_rule"]
    return out


def _loaded_cells(scene, groups, entry, where, cell_name, section):
    """The cells of a load's group, which must lie on the nodes of the scene's [[section]]
    components (a pressure loads membranes, a line load trusses)."""
    cells = group_cells(scene, groups, entry["group"], cell_name, where + ".group")
    used = set()
    for c in scene[section]:
        used.update(np.unique(groups[c["group"]][1]).tolist() if c["group"] in groups else [])
    if not set(np.unique(cells).tolist()) <= used:
        raise SceneError(f"{scene['_file']}: {where}.group: {entry['group']!r} has nodes outside every "
                         f"[[{section}]]")
    return cells


def add_surface_loads(scene, groups, s):
    """[[pressure]] (dead: constant nodal loads; follower: a FollowerPressure component) and
    [[line_load]] (dead nodal loads) on the structure being built."""
    from structure_fenicsx.component import kind
    from structure_fenicsx.pressure import dead_pressure_forces
    from structure_fenicsx.truss import line_load_forces
    X = s.state.X
    for i, p in enumerate(scene["pressure"]):
        cells = _loaded_cells(scene, groups, p, f"[[pressure]] {i}", "triangle", "membrane")
        if p["follower"]:
            s.add(kind("follower_pressure")(cells, p["pressure"], towards=p["towards"], name=f"pressure{i}"))
        else:
            f = dead_pressure_forces(X[cells], p["pressure"], direction=p["direction"], towards=p["towards"])
            s.add_point_load(cells.ravel(), f.reshape(-1, 3))
    for i, q in enumerate(scene["line_load"]):
        cells = _loaded_cells(scene, groups, q, f"[[line_load]] {i}", "line", "truss")
        s.add_point_load(cells.ravel(), line_load_forces(X[cells], q["force"]).reshape(-1, 3))
