"""Scene files: TOML, SI units, every key declared here with its type, unit, default and meaning.

A scene declares any subset of components; only what it declares is built (and imported).
`load_scene(path, overrides)` returns a plain nested dict with defaults filled in, or raises
`SceneError` with one line naming the file, the key and the problem. Unknown keys and wrong
types are errors. `schema_markdown()` renders this schema as the reference table of the docs
(docs/scene.md is generated from it and checked by a test).

Sections
- `[scene]`, `[time]`, `[gravity]`, `[output]`, `[coupling]`, `[dem]`, `[structure]`: tables.
- `[mesh]`: the structure's nodes and cells (a generator or a gmsh file) with named groups.
- `[[membrane]]`, `[[truss]]`, `[[sliding_cable]]`, `[[pressure]]`, `[[line_load]]`,
  `[[support]]`, `[[point_mass]]`, `[[point_load]]`, `[[rock]]`, `[[wall]]`: arrays of
  tables, any number (zero included).
"""
import math
import os
import tomllib

REQUIRED = object()


class SceneError(ValueError):
    """A scene problem; str(err) is the one-line message shown to the user."""


class Key:
    """One scene key: kind in {float, int, bool, str, vec3, floats, ints, strs, dt, vec2,
    ints2, float_or_str}; unit; default (REQUIRED if none); doc; check(value) -> error or None;
    choices for strings."""

    def __init__(self, kind, default, unit, doc, check=None, choices=None):
        self.kind, self.default, self.unit, self.doc = kind, default, unit, doc
        self.check, self.choices = check, choices


def positive(v):
    return None if v > 0 else f"must be > 0 (got {v})"


def nonneg(v):
    return None if v >= 0 else f"must be >= 0 (got {v})"


def unit_interval_open_closed(v):
    return None if 0 < v <= 1 else f"must be in (0, 1] (got {v})"


def poisson(v):
    return None if -1 < v < 0.5 else f"must be in (-1, 0.5) (got {v})"


def nonzero_vec(v):
    return None if any(abs(c) > 0 for c in v) else "must be a non-zero vector"


def fraction(v):
    return None if 0 < v <= 1 else f"must be in (0, 1] (got {v})"


MATERIAL_KEYS = {
    "young": Key("float", None, "Pa", "contact Young's modulus E_DE (default: [dem].young)", positive),
    "poisson": Key("float", None, "-", "contact Poisson ratio (default: [dem].poisson)", poisson),
    "restitution": Key("float", None, "-", "coefficient of restitution (default: [dem].restitution)", unit_interval_open_closed),
    "friction": Key("float", None, "-", "Coulomb friction coefficient (default: [dem].friction)", nonneg),
}

NODE_SELECT = {
    "group": Key("str", None, "-", "a node or cell group of [mesh] (the nodes of its cells)"),
    "nodes": Key("ints", None, "-", "explicit node ids of [mesh] (instead of group)"),
}

TABLES = {
    "scene": {
        "name": Key("str", "scene", "-", "a name for outputs and messages"),
        "description": Key("str", "", "-", "free text"),
    },
    "time": {
        "end": Key("float", REQUIRED, "s", "simulated end time", positive),
        "dt": Key("float_or_str", "auto", "s", "time step, or \"auto\" = safety x the smallest stable step"),
        "safety": Key("float", 0.8, "-", "fraction of the stable step used by dt = \"auto\"", fraction),
        "force_dt": Key("bool", False, "-", "accept a given dt above the stable step (it may blow up)"),
    },
    "gravity": {
        "vector": Key("vec3", [0.0, -9.81, 0.0], "m/s2", "gravitational acceleration (the paper: y is vertical)"),
    },
    "output": {
        "interval": Key("float", 0.01, "s", "time between output rows (and XDMF frames, see xdmf_interval)", positive),
        "xdmf": Key("bool", True, "-", "write structure.xdmf (+ .h5) for ParaView"),
        "xdmf_interval": Key("float", 0.0, "s", "time between XDMF frames, rounded to a multiple of `interval`; 0: every output row (dolfinx rewrites the whole XDMF file at each frame, so many frames cost time growing with their number)", nonneg),
        "plots": Key("bool", True, "-", "write PNG plots at the end"),
        "progress": Key("bool", True, "-", "progress bar on a terminal"),
        "checkpoint_interval": Key("float", 0.1, "s", "simulated time between checkpoints (DIR/checkpoint.pkl, also written at the end and when a run is interrupted or stopped by the energy check; `rockfall run --restart DIR` continues from it); 0: none", nonneg),
    },
    "checks": {
        "balance_warn": Key("float", 0.01, "-", "warn once when the relative energy balance error passes this", positive),
        "balance_stop": Key("float", 0.10, "-", "stop the run (exit 3, outputs kept) when it passes this", positive),
        "max_speed": Key("float", 500.0, "m/s", "stop when a rock or structure node moves faster (a blow-up)", positive),
    },
    "coupling": {
        "scheme": Key("str", "weak", "-", "\"weak\": one pass per step; \"strong\": Gauss-Seidel iterations with Aitken relaxation",
                      choices=("weak", "strong")),
        "max_iterations": Key("int", 20, "-", "strong coupling: iterations per step at most", positive),
        "tolerance": Key("float", 1e-8, "-", "strong coupling: relative interface residual to stop at", positive),
        "max_residual": Key("float", 0.1, "-", "strong coupling: a step whose iterations end above this relative residual stops the run (the iteration diverged: lower time.dt)", positive),
        "subcycles": Key("float_or_str", "auto", "-", "DEM steps per structure step, or \"auto\" (from the contact step)"),
    },
    "dem": {
        "parameter_set": Key("str", "none", "-", "the paper's DEM parameter sets (section 5.1): \"A\" (mu 0.4, e 0.6, E 1e6, alpha 146.25 deg), \"B\" (0.4, 0.6, 2e6, 168.75), \"C\" (0.4, 0.3, 2e6, 45); sets friction, restitution, young and each rock's default rotation_angle",
                             choices=("none", "A", "B", "C")),
        "young": Key("float", 1.0e6, "Pa", "default contact Young's modulus E_DE of rocks (paper set A: 1e6)", positive),
        "poisson": Key("float", 0.25, "-", "default contact Poisson ratio", poisson),
        "restitution": Key("float", 0.6, "-", "default coefficient of restitution e_DE", unit_interval_open_closed),
        "friction": Key("float", 0.4, "-", "default Coulomb friction mu_DE", nonneg),
    },
    "structure": {
        "damping": Key("float", 0.0, "1/s", "mass-proportional damping alpha (force -alpha m v)", nonneg),
        "contact_young": Key("float", math.inf, "Pa", "the net's contact modulus for the DEM (inf: the net is a rigid wall for the contact law, as in the paper)", positive),
        "contact_poisson": Key("float", 0.25, "-", "the net's contact Poisson ratio", poisson),
        "relax": Key("bool", False, "-", "find the dead-load equilibrium (dynamic relaxation) before the run", None),
        "relax_tolerance": Key("float", 1e-6, "-", "relaxation stops when max residual <= this x max applied nodal force", positive),
        "relax_max_steps": Key("int", 200000, "-", "relaxation gives up after this many steps (an error)", positive),
        "relax_mass_scaling": Key("bool", True, "-", "relax with fictitious masses on the nodes of members stiffer than the membranes (ropes, the sliding cable), so the relaxation step is the membranes' (T092: 30 150 steps instead of 93 500; the equilibrium does not depend on the masses, but with friction or several equilibria the relaxation path picks the state: T092 has two, its net's lower part bowed +-9 cm in z, and this one lies 0.9 J lower)", None),
        "initial_state": Key("str", None, "-", "start from a saved structural state (deadload.npz of an earlier run with relax = true) instead of the mesh's reference state"),
    },
    "barrier": {
        "n_posts": Key("int", 3, "-", "number of posts (paper: 3)", positive),
        "post_spacing": Key("float", 9.0, "m", "post spacing along x (paper: 9 m)", positive),
        "post_height": Key("float", 8.0, "m", "post length (paper: 8 m)", positive),
        "post_inclination_deg": Key("float", 30.0, "deg", "posts lean out of the face by this angle from vertical (assumed)"),
        "post_foot_height": Key("float", 15.0, "m", "height of the post feet above the slope toe (assumed)", positive),
        "slope_angle_deg": Key("float", 80.0, "deg", "slope face angle from horizontal, near-vertical (assumed)"),
        "slope_height": Key("float", 35.0, "m", "modelled face height", positive),
        "net_hanging_length": Key("float", 12.0, "m", "net length from the top rope down (assumed)"),
        "mesh_size": Key("float", 0.5, "m", "net element size", positive),
        "retention_rise": Key("float", 4.0, "m", "retention anchors above the post heads (assumed)"),
        "retention_spread": Key("float", 3.0, "m", "retention anchors' offset along x from each post (assumed)", positive),
        "lateral_offset": Key("float", 6.0, "m", "lateral anchors beyond the outer posts (assumed)", positive),
        "top_anchor_offset": Key("float", 4.0, "m", "top-rope roller and anchors beyond the outer posts (assumed)", positive),
        "roller": Key("bool", True, "-", "a deflection roller on the first side of the top rope (paper Fig. 3A)"),
        "slope_mesh_size": Key("float", 3.0, "m", "triangle size of the rigid slope wall", positive),
    },
    "mesh": {
        "generator": Key("str", "rectangle", "-", "\"rectangle\" (structured flat net), \"barrier\" (the attenuator of [barrier], meshed by gmsh) or \"file\" (gmsh .msh with physical groups)",
                         choices=("rectangle", "barrier", "file")),
        "file": Key("str", None, "-", "gmsh .msh file (generator = \"file\"), relative to the scene file"),
        "size": Key("vec2", [4.0, 4.0], "m", "rectangle: side lengths along axis_u and axis_v"),
        "divisions": Key("ints2", [16, 16], "-", "rectangle: squares along u and v (2 triangles each)"),
        "origin": Key("vec3", [0.0, 0.0, 0.0], "m", "rectangle: position of its corner (u, v) = (0, 0)"),
        "axis_u": Key("vec3", [1.0, 0.0, 0.0], "-", "rectangle: first in-plane direction", nonzero_vec),
        "axis_v": Key("vec3", [0.0, 0.0, 1.0], "-", "rectangle: second in-plane direction (orthogonalised)", nonzero_vec),
    },
}

ARRAYS = {
    "membrane": {
        "name": Key("str", None, "-", "component name (default: membrane<i>)"),
        "group": Key("str", "net", "-", "triangle group of [mesh]"),
        "thickness": Key("float", 8.6e-3, "m", "membrane thickness (SPIDER S4/130: 8.6e-3)", positive),
        "density": Key("float", 581.4, "kg/m3", "density", positive),
        "Ex": Key("float", 0.23e8, "Pa", "Young's modulus along the material x axis", positive),
        "Ey": Key("float", 1.40e8, "Pa", "Young's modulus along the material y axis", positive),
        "G": Key("float", 0.81e8, "Pa", "shear modulus", positive),
        "nu_xy": Key("float", 0.30, "-", "Poisson ratio (read by poisson_convention)", nonneg),
        "poisson_convention": Key("str", "paper", "-", "\"paper\": nu_yx = nu_xy Ex/Ey (eq. 12); \"reference\": the reference code's nu_21 = nu_12 Ey/Ex",
                                  choices=("paper", "reference")),
        "direction": Key("vec3", [1.0, 0.0, 0.0], "-", "material x axis, projected on each element", nonzero_vec),
        "prestress": Key("vec3", [0.0, 0.0, 0.0], "Pa", "2nd PK prestress (S11, S22, S12) in the material frame"),
        "law": Key("str", "munsch_reinhardt", "-", "membrane law by name (structure_fenicsx.material_laws: munsch_reinhardt, saint_venant_kirchhoff, neo_hookean, tension_only_orthotropic, or one registered by law_file); other than munsch_reinhardt, its parameters go in law_params and Ex..poisson_convention must not be given"),
        "law_params": Key("params", None, "SI", "the law's parameters, e.g. { mu = 2e6 } (units as the law documents)"),
        "law_file": Key("str", None, "-", "a Python file that registers user laws (material_laws.register), relative to the scene file"),
        "wrinkling": Key("bool", False, "-", "tension-field modification: the minor principal stress is never negative (a wire net carries no compression)"),
    },
    "truss": {
        "name": Key("str", None, "-", "component name (default: truss<i>)"),
        "group": Key("str", REQUIRED, "-", "line group of [mesh]"),
        "E": Key("float", None, "Pa", "Young's modulus of the default linear law (required unless law and law_params are given)", positive),
        "A": Key("float", REQUIRED, "m2", "cross-section area", positive),
        "density": Key("float", 7850.0, "kg/m3", "density", positive),
        "prestress": Key("float", 0.0, "Pa", "2nd PK prestress"),
        "no_compression": Key("bool", False, "-", "a slack element carries no force (ropes)"),
        "law": Key("str", "linear", "-", "truss law by name (structure_fenicsx.material_laws: linear, bilinear, brake, or one registered by a membrane's law_file); other than linear, its parameters go in law_params and E must not be given. \"brake\": elastic-plastic energy absorber (law_params E, plateau_force [N], hardening [N], hardening_type; docs/loads-and-brakes.md)"),
        "law_params": Key("params", None, "SI", "the law's parameters, e.g. { E = 1e11, plateau_force = 5e4 } (units as the law documents)"),
        "unstretched_length": Key("float", None, "m", "rest length of the whole group (each element's rest length is its drawn length times unstretched_length / drawn length; a rope drawn straight with more length sags); default: as drawn", positive),
        "initial_strain": Key("float", 0.0, "-", "Green-Lagrange strain offset in the law, S = S_pre + S_law(eps + initial_strain): axial force E A initial_strain at the drawn geometry for the linear law"),
    },
    "sliding_cable": {
        "name": Key("str", None, "-", "component name (default: cable<i>)"),
        "group": Key("str", None, "-", "line group of [mesh] forming one path (ordered from one end)"),
        "nodes": Key("ints", None, "-", "explicit ordered path of node ids (instead of group)"),
        "E": Key("float", 1.13e11, "Pa", "Young's modulus (paper top rope)", positive),
        "A": Key("float", 1.645e-4, "m2", "cross-section area", positive),
        "density": Key("float", 7850.0, "kg/m3", "density", positive),
        "prestress": Key("float", 0.0, "Pa", "2nd PK prestress"),
        "friction": Key("float", 0.25, "-", "friction coefficient at every interior node", nonneg),
        "no_compression": Key("bool", True, "-", "a slack rope carries nothing"),
        "unstretched_length": Key("float", None, "m", "unstretched rope length (shared by the chains in proportion to their drawn lengths); default: the drawn path length", positive),
        "friction_rule": Key("str", "bisector", "-", "normal force of the friction law at a node: \"bisector\" (the resultant's component along the angle bisector; capstan limit exp(mu phi)) or \"resultant\" (the paper's literal |N_a e_a - N_b e_b|; limit exp(mu phi / sqrt(1 - mu^2)))",
                             choices=("bisector", "resultant")),
    },
    "pressure": {
        "group": Key("str", REQUIRED, "-", "triangle group of [mesh] (the triangles of a [[membrane]])"),
        "pressure": Key("float", REQUIRED, "Pa", "pressure: force per area along the normal (or along direction)"),
        "follower": Key("bool", False, "-", "true: along the CURRENT normal, per current area (assembled each step); false: a dead load along the reference normal or direction, per reference area"),
        "direction": Key("vec3", None, "-", "dead load only: a fixed direction instead of the reference normal", nonzero_vec),
        "towards": Key("vec3", None, "-", "orient each triangle's normal to the side of this vector (default: the right-hand rule of the triangle's node order)", nonzero_vec),
    },
    "line_load": {
        "group": Key("str", REQUIRED, "-", "line group of [mesh] (the elements of a [[truss]])"),
        "force": Key("vec3", REQUIRED, "N/m", "dead force per drawn length"),
    },
    "support": {
        **NODE_SELECT,
        "dofs": Key("str", "xyz", "-", "held directions, letters of xyz"),
    },
    "point_mass": {
        **NODE_SELECT,
        "mass": Key("float", None, "kg", "mass at each node", nonneg),
        "total": Key("float", None, "kg", "total mass split equally over the nodes (instead of mass)", nonneg),
    },
    "point_load": {
        **NODE_SELECT,
        "force": Key("vec3", REQUIRED, "N", "constant force on each node"),
    },
    "rock": {
        "name": Key("str", None, "-", "rock name (default: rock<i>)"),
        "cluster": Key("str", None, "-", "cluster file (CSV of x, y, z, r), relative to the scene file or the project"),
        "radius": Key("float", None, "m", "a single sphere of this radius (instead of cluster)", positive),
        "mass": Key("float", None, "kg", "measured mass (or give density)", positive),
        "density": Key("float", None, "kg/m3", "density (or give mass)", positive),
        "position": Key("vec3", REQUIRED, "m", "initial centre of mass"),
        "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", "initial velocity"),
        "angular_velocity": Key("vec3", [0.0, 0.0, 0.0], "rad/s", "initial angular velocity, world frame"),
        "rotation_axis": Key("vec3", [0.0, 0.0, 1.0], "-", "initial orientation: the cluster file's geometry is rotated about its centre of mass by rotation_angle about this axis", nonzero_vec),
        "rotation_angle": Key("float", 0.0, "deg", "initial orientation angle (e.g. the paper's alpha_DE)"),
        **MATERIAL_KEYS,
    },
    "wall": {
        "name": Key("str", None, "-", "wall name (default: wall<i>)"),
        "type": Key("str", "plane", "-", "\"plane\" (infinite) or \"triangles\" (a triangle group of [mesh], rigid)",
                    choices=("plane", "triangles")),
        "point": Key("vec3", [0.0, 0.0, 0.0], "m", "plane: a point on it"),
        "normal": Key("vec3", [0.0, 1.0, 0.0], "-", "plane: normal pointing to the free side", nonzero_vec),
        "group": Key("str", None, "-", "triangles: triangle group of [mesh]"),
        **MATERIAL_KEYS,
    },
}


def _type_ok(kind, v):
    num = (int, float)
    if kind == "float":
        return isinstance(v, num) and not isinstance(v, bool)
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "str":
        return isinstance(v, str)
    if kind in ("vec3", "vec2"):
        n = 3 if kind == "vec3" else 2
        return isinstance(v, list) and len(v) == n and all(isinstance(c, num) and not isinstance(c, bool) for c in v)
    if kind == "ints2":
        return isinstance(v, list) and len(v) == 2 and all(isinstance(c, int) and not isinstance(c, bool) for c in v)
    if kind == "ints":
        return isinstance(v, list) and all(isinstance(c, int) and not isinstance(c, bool) for c in v)
    if kind == "float_or_str":
        return isinstance(v, str) or (isinstance(v, num) and not isinstance(v, bool))
    if kind == "params":
        return isinstance(v, dict) and all(isinstance(x, (int, float, str)) and not isinstance(x, bool) for x in v.values())
    raise AssertionError(kind)


KIND_TEXT = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
             "vec3": "a list of 3 numbers", "vec2": "a list of 2 numbers", "ints2": "a list of 2 integers",
             "ints": "a list of integers", "float_or_str": "a number or \"auto\"",
             "params": "a table of numbers (or strings)"}


def _fill(where, schema, given, fname):
    if not isinstance(given, dict):
        raise SceneError(f"{fname}: {where}: must be a table")
    for k in given:
        if k not in schema:
            close = [s for s in schema if s.lower() == k.lower() or s.startswith(k[:3])]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SceneError(f"{fname}: {where}.{k}: unknown key{hint}")
    out = {}
    for k, spec in schema.items():
        if k in given:
            v = given[k]
            if not _type_ok(spec.kind, v):
                raise SceneError(f"{fname}: {where}.{k}: must be {KIND_TEXT[spec.kind]} (got {v!r})")
            if spec.kind == "float":
                v = float(v)
            elif spec.kind in ("vec3", "vec2"):
                v = [float(c) for c in v]
            if spec.kind == "float_or_str" and isinstance(v, str) and v != "auto":
                raise SceneError(f"{fname}: {where}.{k}: must be a number or \"auto\" (got {v!r})")
            if spec.kind == "float_or_str" and not isinstance(v, str):
                v = float(v)
                if not v > 0:
                    raise SceneError(f"{fname}: {where}.{k}: must be > 0 (got {v})")
            if isinstance(v, float) and not math.isfinite(v) and not (k == "contact_young" and v == math.inf):
                raise SceneError(f"{fname}: {where}.{k}: must be finite (got {v})")
            if spec.choices and v not in spec.choices:
                raise SceneError(f"{fname}: {where}.{k}: must be one of {', '.join(spec.choices)} (got {v!r})")
            if spec.check is not None and v is not None:
                err = spec.check(v)
                if err:
                    raise SceneError(f"{fname}: {where}.{k}: {err}")
            out[k] = v
            out.setdefault("_given", set()).add(k)
        elif spec.default is REQUIRED:
            raise SceneError(f"{fname}: {where}.{k}: required key is missing")
        else:
            d = spec.default
            out[k] = list(d) if isinstance(d, list) else d
    out.setdefault("_given", set())
    return out


def _cross_checks(sc, fname):
    def need_one(where, d, a, b):
        if (d.get(a) is None) == (d.get(b) is None):
            raise SceneError(f"{fname}: {where}: give exactly one of {a!r} and {b!r}")

    for i, r in enumerate(sc["rock"]):
        need_one(f"[[rock]] {i}", r, "cluster", "radius")
        need_one(f"[[rock]] {i}", r, "mass", "density")
    for sec in ("support", "point_mass", "point_load"):
        for i, s in enumerate(sc[sec]):
            need_one(f"[[{sec}]] {i}", s, "group", "nodes")
    for i, s in enumerate(sc["sliding_cable"]):
        need_one(f"[[sliding_cable]] {i}", s, "group", "nodes")
    for i, s in enumerate(sc["point_mass"]):
        need_one(f"[[point_mass]] {i}", s, "mass", "total")
    for i, s in enumerate(sc["support"]):
        if not s["dofs"] or any(ch not in "xyz" for ch in s["dofs"]) or len(set(s["dofs"])) != len(s["dofs"]):
            raise SceneError(f"{fname}: [[support]] {i}.dofs: must be letters of xyz without repeats (got {s['dofs']!r})")
    for i, t in enumerate(sc["truss"]):
        if t["law"] == "linear" and t["law_params"] is None and t["E"] is None:
            raise SceneError(f"{fname}: [[truss]] {i}.E: required (or give law and law_params)")
        if "unstretched_length" in t["_given"] and "initial_strain" in t["_given"]:
            raise SceneError(f"{fname}: [[truss]] {i}.initial_strain: give unstretched_length or initial_strain, not both")
    for i, p in enumerate(sc["pressure"]):
        if p["follower"] and p["direction"] is not None:
            raise SceneError(f"{fname}: [[pressure]] {i}.direction: a follower pressure acts along the current normal (no direction)")
    for i, w in enumerate(sc["wall"]):
        if w["type"] == "triangles" and not w.get("group"):
            raise SceneError(f"{fname}: [[wall]] {i}.group: a triangle wall needs a group of [mesh]")
    structural = sc["membrane"] or sc["truss"] or sc["sliding_cable"]
    if structural and sc["mesh"] is None:
        raise SceneError(f"{fname}: [mesh]: the scene declares structural components but no [mesh]")
    if sc["mesh"] is not None and sc["mesh"]["generator"] == "barrier" and sc["barrier"] is None:
        sc["barrier"] = _fill("[barrier]", TABLES["barrier"], {}, fname)
    if sc["barrier"] is not None and (sc["mesh"] is None or sc["mesh"]["generator"] != "barrier"):
        raise SceneError(f"{fname}: [barrier]: given, but [mesh].generator is not \"barrier\"")
    if sc["mesh"] is not None and sc["mesh"]["generator"] == "file" and not sc["mesh"]["file"]:
        raise SceneError(f"{fname}: [mesh].file: generator = \"file\" needs a file")
    if not structural and not sc["rock"]:
        raise SceneError(f"{fname}: the scene declares nothing to simulate (no rock, membrane, truss or sliding_cable)")
    names = set()
    for sec in ("membrane", "truss", "sliding_cable"):
        for i, c in enumerate(sc[sec]):
            c["name"] = c["name"] or f"{'cable' if sec == 'sliding_cable' else sec}{i}"
            if c["name"] in names:
                raise SceneError(f"{fname}: [[{sec}]] {i}.name: {c['name']!r} is used twice")
            names.add(c["name"])
    for sec, stem in (("rock", "rock"), ("wall", "wall")):
        for i, c in enumerate(sc[sec]):
            c["name"] = c["name"] or f"{stem}{i}"


def apply_override(raw, assignment, fname="--set"):
    """Apply `KEY=VALUE` (VALUE in TOML syntax; KEY like time.end or rock.0.velocity)."""
    if "=" not in assignment:
        raise SceneError(f"{fname}: {assignment!r}: expected KEY=VALUE")
    key, text = assignment.split("=", 1)
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text            # a bare word: take it as a string
    parts = key.strip().split(".")
    node = raw
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise SceneError(f"{fname}: {key}: {p!r} is not an index of the {len(node)} entries")
            node = node[int(p)]
        else:
            if p in ARRAYS and p not in node:
                raise SceneError(f"{fname}: {key}: the scene has no [[{p}]]")
            node = node.setdefault(p, {})
    last = parts[-1]
    if isinstance(node, list):
        raise SceneError(f"{fname}: {key}: needs an index, e.g. {key}.0.<key>")
    node[last] = value


def read_raw(path, overrides=()):
    """The scene file's TOML as a dict with `--set` overrides applied (not validated)."""
    fname = str(path)
    if not os.path.exists(fname):
        raise SceneError(f"{fname}: scene file not found")
    try:
        with open(fname, "rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{fname}: not valid TOML: {e}") from None
    for o in overrides:
        apply_override(raw, o)
    return raw


def load_scene(path, overrides=()):
    """Read, validate and complete a scene file. Raises SceneError (one line)."""
    fname = str(path)
    return validate(read_raw(fname, overrides), fname, base_dir=os.path.dirname(os.path.abspath(fname)))


PARAMETER_SETS = {   # paper section 5.1: mu_DE, e_DE, E_DE [Pa], alpha_DE [deg]
    "A": dict(friction=0.4, restitution=0.6, young=1.0e6, alpha=146.25),
    "B": dict(friction=0.4, restitution=0.6, young=2.0e6, alpha=168.75),
    "C": dict(friction=0.4, restitution=0.3, young=2.0e6, alpha=45.0),
}


def _apply_parameter_set(sc, raw, fname):
    name = sc["dem"]["parameter_set"]
    if name == "none":
        return
    ps = PARAMETER_SETS[name]
    for k in ("friction", "restitution", "young"):
        if k in raw.get("dem", {}):
            raise SceneError(f"{fname}: [dem].{k}: given together with parameter_set = \"{name}\" (which sets it)")
        sc["dem"][k] = ps[k]
    for i, r in enumerate(raw.get("rock", [])):
        if "rotation_angle" not in r:
            sc["rock"][i]["rotation_angle"] = ps["alpha"]


def validate(raw, fname="scene", base_dir="."):
    for k in raw:
        if k not in TABLES and k not in ARRAYS:
            raise SceneError(f"{fname}: [{k}]: unknown section")
    sc = {}
    for sec, schema in TABLES.items():
        if sec in ("mesh", "barrier"):
            sc[sec] = _fill(f"[{sec}]", schema, raw[sec], fname) if sec in raw else None
        elif sec == "time":
            if sec not in raw:
                raise SceneError(f"{fname}: [time]: required section is missing (at least time.end)")
            sc[sec] = _fill(f"[{sec}]", schema, raw[sec], fname)
        else:
            sc[sec] = _fill(f"[{sec}]", schema, raw.get(sec, {}), fname)
    for sec, schema in ARRAYS.items():
        given = raw.get(sec, [])
        if isinstance(given, dict):
            raise SceneError(f"{fname}: [{sec}]: write [[{sec}]] (an array of tables)")
        sc[sec] = [_fill(f"[[{sec}]] {i}", schema, g, fname) for i, g in enumerate(given)]
    _cross_checks(sc, fname)
    _apply_parameter_set(sc, raw, fname)
    sc["_file"] = fname
    sc["_dir"] = base_dir
    return sc


def resolve_path(scene, rel, where):
    """A file named in the scene: relative to the scene file, else to the project root."""
    if os.path.isabs(rel):
        cands = [rel]
    else:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        cands = [os.path.join(scene["_dir"], rel), os.path.join(root, rel)]
    for c in cands:
        if os.path.exists(c):
            return c
    raise SceneError(f"{scene['_file']}: {where}: file not found: {rel}")


def schema_markdown():
    """The scene reference (every key, type, unit, default, meaning) as Markdown."""
    lines = ["# Scene file reference", "",
             "Scene files are TOML, SI units. Unknown keys and wrong types are errors. "
             "Tables are `[name]`, repeated components `[[name]]`. Generated from `coupling/scene.py`.", ""]

    def fmt_default(d):
        if d is REQUIRED:
            return "**required**"
        if d is None:
            return "-"
        if isinstance(d, str):
            return f'"{d}"'
        if isinstance(d, bool):
            return str(d).lower()
        if isinstance(d, float) and math.isinf(d):
            return "inf"
        return str(d)

    for title, group, fmt in (("Tables", TABLES, "[{}]"), ("Components (arrays of tables)", ARRAYS, "[[{}]]")):
        lines += [f"## {title}", ""]
        for sec, schema in group.items():
            lines += [f"### `{fmt.format(sec)}`", "", "| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
            for k, spec in schema.items():
                doc = spec.doc + (f" (one of: {', '.join(spec.choices)})" if spec.choices else "")
                lines.append(f"| `{k}` | {KIND_TEXT[spec.kind]} | {spec.unit} | {fmt_default(spec.default)} | {doc} |")
            lines.append("")
    return "\n".join(lines) + "\n"
