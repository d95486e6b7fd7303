"""Scene files: TOML, SI units, every key declared here with its type, unit, default and meaning.

A scene declares any subset of components; only what it declares is built (and imported).
`load_scene(path, overrides)` returns a plain nested dict with defaults filled in, or raises
`SceneError` with one line naming the file, the key and the problem. Unknown keys and wrong
types are errors. `schema_markdown()` renders this schema as the reference table of the docs
(docs/scene.md is generated from it and checked by a test).

Sections
- `[scene]`, `[time]`, `[gravity]`, `[output]`, `[coupling]`, `[dem]`, `[structure]`,
  `[extensions]`: tables. `[extensions] files` names Python files that register extensions
  (coupling.extensions: code, run only with --allow-code).
- `[mesh]`: the structure's nodes and cells (a generator or a gmsh file) with named groups.
- `[[membrane]]`, `[[truss]]`, `[[sliding_cable]]`, `[[component]]`, `[[pressure]]`,
  `[[line_load]]`, `[[support]]`, `[[point_mass]]`, `[[point_load]]`, `[[rock]]`, `[[wall]]`:
  arrays of tables, any number (zero included). `[[component]]` builds a component kind
  registered with `structure_fenicsx.component.register_kind` by name (coupling.build_structure).
"""
import math
import os
import reprlib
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


class Range:
    """A check `lo <(=) v <(=) hi` whose text is shown in docs/scene.md; for vector kinds it
    applies to the magnitude of every element (`each=True`) or to the vector's length."""

    def __init__(self, lo=None, hi=None, lo_open=False, hi_open=False, length=False, signed=False,
                 also=None, extra=""):
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open
        self.length, self.signed, self.also, self.extra = length, signed, also, extra

    def _bad(self, x):
        """None if x is inside, else what it must be ("> 0", "in (0, 1]", "<= 1e+06", ...)."""
        lo, hi = self.lo, self.hi
        low = lo is not None and (x <= lo if self.lo_open else x < lo)
        high = hi is not None and (x >= hi if self.hi_open else x > hi)
        if not (low or high):
            return None
        if low and lo >= 0 and x <= 0 and (lo > 0 or self.lo_open):
            return "> 0"
        if lo is not None and hi is not None:
            return f"in {self.bound_text()}"
        return self.bound_text()

    def __call__(self, v):
        if isinstance(v, list):
            if self.length:
                n = math.sqrt(sum(c * c for c in v)) if all(abs(c) < 1e150 for c in v) else math.inf
                bad = self._bad(n)
                if bad:
                    return f"its length must be {bad} (got {_g(n)})"
            else:
                for c in v:
                    bad = self._bad(c if self.signed else abs(c))
                    if bad:
                        what = "every element" if self.signed else "every element's magnitude"
                        return f"{what} must be {bad} (got {_g(c)})"
        else:
            bad = self._bad(v)
            if bad:
                return f"must be {bad} (got {_g(v)})"
        return self.also(v) if self.also else None

    def bound_text(self):
        if self.lo is None:
            return f"{'<' if self.hi_open else '<='} {_g(self.hi)}"
        if self.hi is None:
            return f"{'>' if self.lo_open else '>='} {_g(self.lo)}"
        return f"{'(' if self.lo_open else '['}{_g(self.lo)}, {_g(self.hi)}{')' if self.hi_open else ']'}"

    @property
    def text(self):
        what = "length " if self.length else ("magnitude " if self.lo is None else "")
        return f"(accepted: {what}{self.bound_text()}{' ' + self.extra if self.extra else ''})"


def _g(x):
    return f"{x:g}" if isinstance(x, (int, float)) and not isinstance(x, bool) else str(x)


# Accepted magnitudes (SI). They bound what the numerics carry in float64 (squares, Hertz
# stiffness sqrt(R d) E, kinetic energies m v^2 and the stable steps built from them stay far
# from overflow and underflow) and are wide enough for any barrier test: a rock of 0.1 mm to
# 1 km, moduli from a foam to diamond, speeds below checks.max_speed.
COORD = 1e6          # m, positions and points
MODULUS = (1e2, 1e13)           # Pa
DENSITY = (1e-2, 1e5)           # kg/m3
MASS_MAX = 1e10                 # kg
LENGTH = (1e-4, 1e4)            # m, radii, sizes, spacings
STRESS_MAX = 1e12               # Pa, prestresses
FORCE_MAX = 1e12                # N
TIME_MAX = 1e6                  # s, end time and intervals
DT_MIN = 1e-12                  # s
UNIT_VEC = Range(1e-9, 1e9, length=True, extra="(only the direction counts)")


def positive(v):
    return None if v > 0 else f"must be > 0 (got {v})"


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxstring, _REPR.maxother = 2, 6, 60, 60


def _name(k):
    """A key as written, unless it is too long or holds control characters."""
    return k if len(k) <= 60 and _control_char(k) is None else _show(k)


def _show(v):
    """A short repr for messages (bounded for huge or deeply nested values)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10 ** 20:
        return f"an integer of {len(str(abs(v)))} digits"
    return _REPR.repr(v)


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


POSITIVE_TIME = Range(0, TIME_MAX, lo_open=True)
MOD = Range(*MODULUS)
DENS = Range(*DENSITY)
LEN = Range(*LENGTH)
POISSON = Range(-1, 0.5, lo_open=True, hi_open=True)
RESTITUTION = Range(0, 1, lo_open=True)
FRICTION = Range(0, 100)
POINT = Range(None, COORD)

MATERIAL_KEYS = {
    "young": Key("float", None, "Pa", "contact Young's modulus E_DE (default: [dem].young)", MOD),
    "poisson": Key("float", None, "-", "contact Poisson ratio (default: [dem].poisson)", POISSON),
    "restitution": Key("float", None, "-", "coefficient of restitution (default: [dem].restitution)", RESTITUTION),
    "friction": Key("float", None, "-", "Coulomb friction coefficient (default: [dem].friction)", FRICTION),
}

NODE_SELECT = {
    "group": Key("str", None, "-", "a node or cell group of [mesh] (the nodes of its cells)"),
    "nodes": Key("ints", None, "-", "explicit node ids of [mesh] (instead of group)", Range(0, None, signed=True)),
}

TABLES = {
    "scene": {
        "name": Key("str", "scene", "-", "a name for outputs and messages"),
        "description": Key("str", "", "-", "free text"),
    },
    "time": {
        "end": Key("float", REQUIRED, "s", "simulated end time (with dt, at most checks.max_steps steps)", POSITIVE_TIME),
        "dt": Key("float_or_str", "auto", "s", "time step, or \"auto\" = safety x the smallest stable step", Range(DT_MIN, TIME_MAX)),
        "safety": Key("float", 0.8, "-", "fraction of the stable step used by dt = \"auto\"", Range(0, 1, lo_open=True)),
        "force_dt": Key("bool", False, "-", "accept a given dt above the stable step (it may blow up)"),
    },
    "gravity": {
        "vector": Key("vec3", [0.0, -9.81, 0.0], "m/s2", "gravitational acceleration (the paper: y is vertical)", Range(None, 1e4)),
    },
    "output": {
        "interval": Key("float", 0.01, "s", "time between output rows (and XDMF frames, see xdmf_interval); at most checks.max_output_rows rows", Range(1e-9, TIME_MAX)),
        "xdmf": Key("bool", True, "-", "write structure.xdmf (+ .h5) for ParaView"),
        "xdmf_interval": Key("float", 0.0, "s", "time between XDMF frames, rounded to a multiple of `interval`; 0: every output row (dolfinx rewrites the whole XDMF file at each frame, so many frames cost time growing with their number; at most checks.max_frames frames)", Range(0, TIME_MAX)),
        "plots": Key("bool", True, "-", "write PNG plots at the end"),
        "progress": Key("bool", True, "-", "progress bar on a terminal"),
        "reactions": Key("str", "anchors", "-", "reactions.csv (docs/outputs.md): \"groups\": the reaction force of each [[support]] entry; \"anchors\": also of each node of a support whose group is a point group and that no membrane uses (each rope anchor, each post foot); \"none\": no file",
                         choices=("anchors", "groups", "none")),
        "force_filter_cfc": Key("float", 60.0, "-", "SAE J211 / ISO 6487 channel frequency class of the zero-phase filter applied after the run to forces.csv and reactions.csv (forces_filtered.csv, reactions_filtered.csv, peak_forces_filtered in summary.json; docs/outputs.md); not applied when output.interval is too long for the class; 0: no filtering", Range(0, 1e5)),
        "rock_frames": Key("bool", True, "-", "write rocks.pvd + rocks/*.vtu: every rock's spheres for ParaView at the structure.xdmf frame times (docs/outputs.md)"),
        "contacts": Key("bool", False, "-", "write contacts.csv: the contact force and cumulative impulse on each rock per partner (net, wall, rock) at each output row (docs/outputs.md)"),
        "observers": Key("strs", [], "-", "names of output observers registered with coupling.output_observer.register (e.g. by an [extensions] file) to enable for the run, after the optional outputs above (as Simulation.run(observers=...); a name given in both is enabled once); an unknown name is an error listing the registered ones; a restart must name the same ones (their state is in the checkpoint)"),
        "checkpoint_interval": Key("float", 0.1, "s", "simulated time between checkpoints (DIR/checkpoint.npz, also written at the end and when a run is interrupted or stopped by the energy check; `rockfall run --restart DIR` continues from it); 0: none; at most checks.max_frames checkpoints", Range(0, TIME_MAX)),
    },
    "extensions": {
        "files": Key("strs", [], "-", "Python files, relative to the scene file, executed once each, in order, before the model is built (each imported as a module of its own), to register what the scene names: a contact law (dem.contact_laws.register), a component kind (structure_fenicsx.component.register_kind), an observer (coupling.output_observer.register); they are code: run only with --allow-code, never by `rockfall check` (docs/security.md, docs/extending.md)"),
    },
    "checks": {
        "balance_warn": Key("float", 0.01, "-", "warn once when the relative energy balance error passes this", Range(0, 1e6, lo_open=True)),
        "balance_stop": Key("float", 0.10, "-", "stop the run (exit 3, outputs kept) when it passes this", Range(0, 1e6, lo_open=True)),
        "max_speed": Key("float", 500.0, "m/s", "stop when a rock or structure node moves faster (a blow-up); a rock may not start faster", Range(0, 1e6, lo_open=True)),
        "max_steps": Key("int", 100_000_000, "-", "refuse a scene whose time.end / dt (times the DEM sub-steps) needs more steps: a mistyped dt or end would otherwise run for days (the T092 scene takes 26 050 steps)", Range(1, 10**12)),
        "max_output_rows": Key("int", 1_000_000, "-", "refuse a scene writing more output rows (time.end / output.interval): each row evaluates the energies (about one step's work) and 1e6 rows make ~100 MB per CSV file per rock", Range(1, 10**9)),
        "max_frames": Key("int", 10_000, "-", "refuse a scene writing more XDMF frames or checkpoints (each rewrites a whole file: the XDMF file grows with every frame, a checkpoint holds the whole state)", Range(1, 10**9)),
        "max_initial_overlap": Key("float", 0.5, "-", "refuse a rock whose spheres start deeper than this fraction of their radius inside the net, a wall or another rock (a shallower start is booked as contact energy; see docs/input-checks.md)", Range(0, 1)),
    },
    "coupling": {
        "scheme": Key("str", "weak", "-", "\"weak\": one pass per step; \"strong\": Gauss-Seidel iterations with Aitken relaxation",
                      choices=("weak", "strong")),
        "max_iterations": Key("int", 20, "-", "strong coupling: iterations per step at most", Range(1, 10**4)),
        "tolerance": Key("float", 1e-8, "-", "strong coupling: relative interface residual to stop at", Range(1e-16, 1)),
        "max_residual": Key("float", 0.1, "-", "strong coupling: a step whose iterations end above this relative residual stops the run (the iteration diverged: lower time.dt)", Range(0, 1e6, lo_open=True)),
        "subcycles": Key("float_or_str", "auto", "-", "DEM steps per structure step, or \"auto\" (from the contact step, and at least the sliding cables' structure.sub_steps)", Range(1, 1e6)),
        "net_dashpot": Key("str", "auto", "-", "weak scheme: the rock-net contact dashpots \"implicit\" in the net's node velocities (so light net nodes do not limit dt; \"auto\" = implicit) or \"explicit\" (applied by the DEM with the nodes' last velocities, dt limited ~ node mass); set only where rocks meet a net in the weak scheme",
                           choices=("auto", "implicit", "explicit")),
    },
    "dem": {
        "parameter_set": Key("str", "none", "-", "the paper's DEM parameter sets (section 5.1): \"A\" (mu 0.4, e 0.6, E 1e6, alpha 146.25 deg), \"B\" (0.4, 0.6, 2e6, 168.75), \"C\" (0.4, 0.3, 2e6, 45); sets friction, restitution, young and each rock's default rotation_angle",
                             choices=("none", "A", "B", "C")),
        "young": Key("float", 1.0e6, "Pa", "default contact Young's modulus E_DE of rocks (paper set A: 1e6)", MOD),
        "poisson": Key("float", 0.25, "-", "default contact Poisson ratio", POISSON),
        "restitution": Key("float", 0.6, "-", "default coefficient of restitution e_DE", RESTITUTION),
        "friction": Key("float", 0.4, "-", "default Coulomb friction mu_DE", FRICTION),
        "law": Key("str", "hertz_mindlin", "-", "contact law of every DEM contact by name (dem.contact_laws: hertz_mindlin, linear_spring_dashpot, or one registered with dem.contact_laws.register); an unknown name is an error listing the known ones"),
        "law_params": Key("params", None, "SI", "the contact law's parameters, e.g. { normal_stiffness = 1e6 } for linear_spring_dashpot (units as the law documents; hertz_mindlin takes none)", Range(None, 1e15)),
    },
    "structure": {
        "damping": Key("float", 0.0, "1/s", "mass-proportional damping alpha (force -alpha m v)", Range(0, 1e6)),
        "contact_young": Key("float", math.inf, "Pa", "the net's contact modulus for the DEM (inf: the net is a rigid wall for the contact law, as in the paper)", Range(*MODULUS, extra="or inf")),
        "contact_poisson": Key("float", 0.25, "-", "the net's contact Poisson ratio", POISSON),
        "sub_steps": Key("float_or_str", "auto", "-", "sub-steps of the sliding cables and trusses (ropes) inside each structure step (structure_fenicsx.sub_stepping): \"auto\" those whose own stable step is below the rest of the structure's and below dt (their nodes then take ceil(dt / (time.safety x the shortest of their steps)) steps of their own within each step; docs/theory.md), \"off\", or an integer >= 2 (those faster than the rest, or all of them if none is); not with coupling.scheme = \"strong\"", Range(1, 1e6),
                          choices=("auto", "off")),
        "relax": Key("bool", False, "-", "find the dead-load equilibrium (dynamic relaxation) before the run", None),
        "relax_tolerance": Key("float", 1e-6, "-", "relaxation stops when max residual <= this x max applied nodal force", Range(1e-15, 1)),
        "relax_max_steps": Key("int", 200000, "-", "relaxation gives up after this many steps (an error)", Range(1, 10**8)),
        "relax_mass_scaling": Key("bool", True, "-", "relax with fictitious masses (the equilibrium does not depend on the masses; with friction or several equilibria the relaxation's path picks the state, see relax_masses)", None),
        "relax_masses": Key("str", "tangent", "-", "the fictitious masses of relax_mass_scaling = true: \"members\" the nodes of members stiffer than the membranes (ropes, the sliding cable) scaled so the relaxation step is the membranes' (T092: 30 150 steps instead of 93 500 with the true masses); \"tangent\" then, once the residual is below 1e-2 of the largest nodal load, every dof's mass from the tangent's row sums (Gershgorin, updated as the state moves), so the net's slow pendulum swing no longer sets the step count (T092: 5 800 steps; it lands on another of the barrier's nearby equilibria, see docs/limits.md); structures with a component without a tangent keep \"members\". summary.json's dead_load.relax_masses says which ran",
                            choices=("tangent", "members")),
        "dead_load": Key("str", "polish", "-", "how `relax = true` finds the dead-load equilibrium: \"relax\" dynamic relaxation to relax_tolerance; \"static\" Newton static solve through every component's tangent (sliding-cable friction as a fixed point of the stick/slip state, a regularised start from the unstressed state; an error if it fails); \"auto\" the static solve, falling back to relaxation with a message when it fails; \"polish\" relaxation to polish_from, then the static solve from there (the relaxation's equilibrium, closed to static_tolerance; where it fails, relaxation to relax_tolerance). summary.json's dead_load says which ran, its residual, potential energy and wall time (docs/static.md)",
                         choices=("relax", "static", "auto", "polish")),
        "polish_from": Key("float", 1e-3, "-", "dead_load = \"polish\": the relaxation stops at this residual (x max applied nodal force, as relax_tolerance; at relax_tolerance if that is larger) and the static solve takes over; where it fails, the relaxation goes on to relax_tolerance", Range(1e-15, 1)),
        "static_tolerance": Key("float", 1e-8, "-", "static solve: ||residual||_2 <= this x ||gravity + loads||_2 (or Newton stalled at round-off)", Range(1e-15, 1)),
        "static_load_steps": Key("int", 1, "-", "static solve: apply the dead load in this many equal steps (the friction state is brought to equilibrium at each)", Range(1, 10**4)),
        "initial_state": Key("str", None, "-", "start from a saved structural state (deadload.npz of an earlier run with relax = true) instead of the mesh's reference state"),
    },
    "barrier": {
        "n_posts": Key("int", 3, "-", "number of posts (paper: 3)", Range(2, 100)),
        "post_spacing": Key("float", 9.0, "m", "post spacing along x (paper: 9 m)", Range(0, 1e3, lo_open=True)),
        "post_height": Key("float", 8.0, "m", "post length (paper: 8 m)", Range(0, 1e3, lo_open=True)),
        "post_inclination_deg": Key("float", 30.0, "deg", "posts lean out of the face by this angle from vertical (assumed)", Range(0, 80, hi_open=True)),
        "post_foot_height": Key("float", 15.0, "m", "height of the post feet above the slope toe (assumed)", Range(0, 1e3, lo_open=True)),
        "slope_angle_deg": Key("float", 80.0, "deg", "slope face angle from horizontal, near-vertical (assumed)", Range(0, 90, lo_open=True)),
        "slope_height": Key("float", 35.0, "m", "modelled face height", Range(0, 1e4, lo_open=True)),
        "net_hanging_length": Key("float", 12.0, "m", "net length from the top rope down (assumed)", Range(0, 1e3, lo_open=True)),
        "mesh_size": Key("float", 0.5, "m", "net element size (the estimated node count is refused above 10^6 before meshing)", Range(1e-3, 1e3)),
        "retention_rise": Key("float", 4.0, "m", "retention anchors above the post heads (assumed)", Range(0, 1e3)),
        "retention_spread": Key("float", 3.0, "m", "retention anchors' offset along x from each post (assumed)", Range(0, 1e3, lo_open=True)),
        "lateral_offset": Key("float", 6.0, "m", "lateral anchors beyond the outer posts (assumed)", Range(0, 1e3, lo_open=True)),
        "top_anchor_offset": Key("float", 4.0, "m", "top-rope roller and anchors beyond the outer posts (assumed)", Range(0, 1e3, lo_open=True)),
        "roller": Key("bool", True, "-", "a deflection roller on the first side of the top rope (paper Fig. 3A)"),
        "slope_mesh_size": Key("float", 3.0, "m", "triangle size of the rigid slope wall (the estimated node count is refused above 10^6 before meshing)", Range(1e-2, 1e4)),
        "rope_elements": Key("int", 1, "-", "truss elements per retention and lateral rope (they spread the rope's mass along it, resolve its axial waves and let it sag between its ends; posts keep one element: a chain of truss elements has no bending stiffness, so a post of several folds in compression; see docs/outputs.md)", Range(1, 100))
    },
    "mesh": {
        "generator": Key("str", "rectangle", "-", "\"rectangle\" (structured flat net), \"barrier\" (the attenuator of [barrier], meshed by gmsh) or \"file\" (gmsh .msh with physical groups)",
                         choices=("rectangle", "barrier", "file")),
        "file": Key("str", None, "-", "gmsh .msh file (generator = \"file\"), relative to the scene file; a gmsh script (.geo, or any file not starting with $MeshFormat) is code: it runs only with --allow-code (docs/security.md)"),
        "size": Key("vec2", [4.0, 4.0], "m", "rectangle: side lengths along axis_u and axis_v", Range(*LENGTH, signed=True)),
        "divisions": Key("ints2", [16, 16], "-", "rectangle: squares along u and v (2 triangles each); at most 10^6 nodes in all (memory)", Range(1, 10**6, signed=True)),
        "origin": Key("vec3", [0.0, 0.0, 0.0], "m", "rectangle: position of its corner (u, v) = (0, 0)", POINT),
        "axis_u": Key("vec3", [1.0, 0.0, 0.0], "-", "rectangle: first in-plane direction", UNIT_VEC),
        "axis_v": Key("vec3", [0.0, 0.0, 1.0], "-", "rectangle: second in-plane direction (orthogonalised)", UNIT_VEC),
    },
}

ARRAYS = {
    "membrane": {
        "name": Key("str", None, "-", "component name (default: membrane<i>)"),
        "group": Key("str", "net", "-", "triangle group of [mesh]"),
        "thickness": Key("float", 8.6e-3, "m", "membrane thickness (SPIDER S4/130: 8.6e-3)", Range(1e-6, 10)),
        "density": Key("float", 581.4, "kg/m3", "density", DENS),
        "Ex": Key("float", 0.23e8, "Pa", "Young's modulus along the material x axis", MOD),
        "Ey": Key("float", 1.40e8, "Pa", "Young's modulus along the material y axis", MOD),
        "G": Key("float", 0.81e8, "Pa", "shear modulus", MOD),
        "nu_xy": Key("float", 0.30, "-", "Poisson ratio (read by poisson_convention)", Range(0, 10)),
        "poisson_convention": Key("str", "paper", "-", "\"paper\": nu_yx = nu_xy Ex/Ey (eq. 12); \"reference\": the reference code's nu_21 = nu_12 Ey/Ex",
                                  choices=("paper", "reference")),
        "direction": Key("vec3", [1.0, 0.0, 0.0], "-", "material x axis, projected on each element", UNIT_VEC),
        "prestress": Key("vec3", [0.0, 0.0, 0.0], "Pa", "2nd PK prestress (S11, S22, S12) in the material frame", Range(None, STRESS_MAX)),
        "law": Key("str", "munsch_reinhardt", "-", "membrane law by name (structure_fenicsx.material_laws: munsch_reinhardt, saint_venant_kirchhoff, neo_hookean, tension_only_orthotropic, or one registered by law_file); other than munsch_reinhardt, its parameters go in law_params and Ex..poisson_convention must not be given"),
        "law_params": Key("params", None, "SI", "the law's parameters, e.g. { mu = 2e6 } (units as the law documents)", Range(None, 1e15)),
        "law_file": Key("str", None, "-", "a Python file that registers user laws (material_laws.register), relative to the scene file; it is executed, so only with --allow-code (docs/security.md)"),
        "wrinkling": Key("bool", False, "-", "tension-field modification: the minor principal stress is never negative (a wire net carries no compression)"),
    },
    "truss": {
        "name": Key("str", None, "-", "component name (default: truss<i>)"),
        "group": Key("str", REQUIRED, "-", "line group of [mesh]"),
        "E": Key("float", None, "Pa", "Young's modulus of the default linear law (required unless law and law_params are given)", MOD),
        "A": Key("float", REQUIRED, "m2", "cross-section area", Range(1e-12, 1e2)),
        "density": Key("float", 7850.0, "kg/m3", "density", DENS),
        "prestress": Key("float", 0.0, "Pa", "2nd PK prestress", Range(-STRESS_MAX, STRESS_MAX)),
        "no_compression": Key("bool", False, "-", "a slack element carries no force (ropes)"),
        "law": Key("str", "linear", "-", "truss law by name (structure_fenicsx.material_laws: linear, bilinear, brake, or one registered by a membrane's law_file); other than linear, its parameters go in law_params and E must not be given. \"brake\": elastic-plastic energy absorber (law_params E, plateau_force [N], hardening [N], hardening_type; docs/loads-and-brakes.md)"),
        "law_params": Key("params", None, "SI", "the law's parameters, e.g. { E = 1e11, plateau_force = 5e4 } (units as the law documents)", Range(None, 1e15)),
        "unstretched_length": Key("float", None, "m", "rest length of the whole group (each element's rest length is its drawn length times unstretched_length / drawn length; a rope drawn straight with more length sags); default: as drawn", Range(*LENGTH)),
        "initial_strain": Key("float", 0.0, "-", "Green-Lagrange strain offset in the law, S = S_pre + S_law(eps + initial_strain): axial force E A initial_strain at the drawn geometry for the linear law", Range(-0.5, 10.0)),
    },
    "sliding_cable": {
        "name": Key("str", None, "-", "component name (default: cable<i>)"),
        "group": Key("str", None, "-", "line group of [mesh] forming one path (ordered from one end)"),
        "nodes": Key("ints", None, "-", "explicit ordered path of node ids (instead of group)", Range(0, None, signed=True)),
        "E": Key("float", 1.13e11, "Pa", "Young's modulus (paper top rope)", MOD),
        "A": Key("float", 1.645e-4, "m2", "cross-section area", Range(1e-12, 1e2)),
        "density": Key("float", 7850.0, "kg/m3", "density", DENS),
        "prestress": Key("float", 0.0, "Pa", "2nd PK prestress", Range(-STRESS_MAX, STRESS_MAX)),
        "friction": Key("float", 0.25, "-", "friction coefficient at every interior node", Range(0, 10)),
        "no_compression": Key("bool", True, "-", "a slack rope carries nothing"),
        "unstretched_length": Key("float", None, "m", "unstretched rope length (shared by the chains in proportion to their drawn lengths); default: the drawn path length", Range(*LENGTH)),
        "friction_rule": Key("str", "bisector", "-", "normal force of the friction law at a node: \"bisector\" (the resultant's component along the angle bisector; capstan limit exp(mu phi)) or \"resultant\" (the paper's literal |N_a e_a - N_b e_b|; limit exp(mu phi / sqrt(1 - mu^2)))",
                             choices=("bisector", "resultant")),
    },
    "component": {
        "kind": Key("str", REQUIRED, "-", "a structural component kind registered with structure_fenicsx.component.register_kind (built as factory(nodes, name=name, **params)); an unknown kind is an error listing the known ones; the built-in kinds with their own table (membrane, truss, brake, follower_pressure, sliding_cable) are refused here"),
        "name": Key("str", None, "-", "component name (default: <kind><i>)"),
        "group": Key("str", None, "-", "a node or cell group of [mesh]: the component's nodes are those of its cells, in increasing id"),
        "nodes": Key("ints", None, "-", "explicit node ids of [mesh], in the order the kind takes them (instead of group)", Range(0, None, signed=True)),
        "params": Key("params", None, "SI", "the kind's keyword arguments, e.g. { k = 400.0, rest_length = 1.0 } (units as the kind documents)", Range(None, 1e15)),
    },
    "pressure": {
        "group": Key("str", REQUIRED, "-", "triangle group of [mesh] (the triangles of a [[membrane]])"),
        "pressure": Key("float", REQUIRED, "Pa", "pressure: force per area along the normal (or along direction)", Range(None, STRESS_MAX)),
        "follower": Key("bool", False, "-", "true: along the CURRENT normal, per current area (assembled each step); false: a dead load along the reference normal or direction, per reference area"),
        "direction": Key("vec3", None, "-", "dead load only: a fixed direction instead of the reference normal", UNIT_VEC),
        "towards": Key("vec3", None, "-", "orient each triangle's normal to the side of this vector (default: the right-hand rule of the triangle's node order)", UNIT_VEC),
    },
    "line_load": {
        "group": Key("str", REQUIRED, "-", "line group of [mesh] (the elements of a [[truss]])"),
        "force": Key("vec3", REQUIRED, "N/m", "dead force per drawn length", Range(None, FORCE_MAX)),
    },
    "support": {
        **NODE_SELECT,
        "dofs": Key("str", "xyz", "-", "held directions, letters of xyz"),
    },
    "point_mass": {
        **NODE_SELECT,
        "mass": Key("float", None, "kg", "mass at each node", Range(0, MASS_MAX)),
        "total": Key("float", None, "kg", "total mass split equally over the nodes (instead of mass)", Range(0, MASS_MAX)),
    },
    "point_load": {
        **NODE_SELECT,
        "force": Key("vec3", REQUIRED, "N", "constant force on each node", Range(None, FORCE_MAX)),
    },
    "probe": {
        "name": Key("str", None, "-", "probe name in probes.csv (default: probe<i>); probes.csv has the displacement and velocity of its nodes at each output row (docs/outputs.md)"),
        **NODE_SELECT,
        "point": Key("vec3", None, "m", "the node nearest to this point of the reference mesh (instead of group or nodes)", POINT),
    },
    "rock": {
        "name": Key("str", None, "-", "rock name (default: rock<i>)"),
        "cluster": Key("str", None, "-", "cluster file (CSV of x, y, z, r), relative to the scene file or the project (its radii, mass and density are held to the ranges of radius, mass and density)"),
        "radius": Key("float", None, "m", "a single sphere of this radius (instead of cluster)", Range(*LENGTH)),
        "mass": Key("float", None, "kg", "measured mass (or give density)", Range(1e-6, MASS_MAX)),
        "density": Key("float", None, "kg/m3", "density (or give mass)", DENS),
        "position": Key("vec3", REQUIRED, "m", "initial centre of mass", POINT),
        "velocity": Key("vec3", [0.0, 0.0, 0.0], "m/s", "initial velocity (its length below checks.max_speed)", Range(None, 1e6)),
        "angular_velocity": Key("vec3", [0.0, 0.0, 0.0], "rad/s", "initial angular velocity, world frame", Range(None, 1e4)),
        "rotation_axis": Key("vec3", [0.0, 0.0, 1.0], "-", "initial orientation: the cluster file's geometry is rotated about its centre of mass by rotation_angle about this axis", UNIT_VEC),
        "rotation_angle": Key("float", 0.0, "deg", "initial orientation angle (e.g. the paper's alpha_DE)", Range(-1e6, 1e6)),
        **MATERIAL_KEYS,
    },
    "wall": {
        "name": Key("str", None, "-", "wall name (default: wall<i>)"),
        "type": Key("str", "plane", "-", "\"plane\" (infinite) or \"triangles\" (a triangle group of [mesh], rigid)",
                    choices=("plane", "triangles")),
        "point": Key("vec3", [0.0, 0.0, 0.0], "m", "plane: a point on it", POINT),
        "normal": Key("vec3", [0.0, 1.0, 0.0], "-", "plane: normal pointing to the free side", UNIT_VEC),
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
    if kind == "strs":
        return isinstance(v, list) and all(isinstance(c, str) for c in v)
    if kind == "float_or_str":
        return isinstance(v, str) or (isinstance(v, num) and not isinstance(v, bool))
    if kind == "params":
        return isinstance(v, dict) and all(isinstance(x, (int, float, str)) and not isinstance(x, bool) for x in v.values())
    raise AssertionError(kind)


KIND_TEXT = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
             "vec3": "a list of 3 numbers", "vec2": "a list of 2 numbers", "ints2": "a list of 2 integers",
             "ints": "a list of integers", "strs": "a list of strings", "float_or_str": "a number or \"auto\"",
             "params": "a table of numbers (or strings)"}


INT_LIMIT = 2 ** 62       # integers beyond int64 cannot reach numpy; no key needs more


def _control_char(text):
    return next((c for c in text if ord(c) < 32 or ord(c) == 127), None)


def _convert(kind, v):
    """The value as the code uses it (floats for float kinds), or an error text."""
    if kind in ("int", "ints", "ints2"):
        for c in (v if isinstance(v, list) else [v]):
            if abs(c) > INT_LIMIT:
                return None, f"{_show(c)} is out of range (at most {INT_LIMIT:.3g} in magnitude)"
        return v, None
    if kind in ("str", "strs"):
        for c in (v if isinstance(v, list) else [v]):
            bad = _control_char(c)
            if bad is not None:
                return None, f"must not contain control characters (got {ord(bad):#04x})"
        return v, None
    if kind == "params":
        out = {}
        for name, x in v.items():
            if isinstance(x, str):
                out[name] = x
                continue
            x, err = _convert("float", x)
            if err:
                return None, f"{name}: {err}"
            out[name] = x
        return out, None
    if kind in ("float", "vec3", "vec2") or (kind == "float_or_str" and not isinstance(v, str)):
        try:
            f = [float(c) for c in v] if isinstance(v, list) else float(v)
        except OverflowError:
            return None, f"must be finite (got {_show(v)})"
        for c in (f if isinstance(f, list) else [f]):
            if not math.isfinite(c):
                return None, f"must be finite (got {_show(v)})"
        return f, None
    return v, None


def _fill(where, schema, given, fname):
    if not isinstance(given, dict):
        raise SceneError(f"{fname}: {where}: must be a table (got {_show(given)})")
    for k in given:
        if k not in schema:
            close = [s for s in schema if s.lower() == k.lower() or s.startswith(k[:3])]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SceneError(f"{fname}: {where}.{_name(k)}: unknown key{hint}")
    out = {}
    for k, spec in schema.items():
        if k in given:
            v = given[k]
            if not _type_ok(spec.kind, v):
                raise SceneError(f"{fname}: {where}.{k}: must be {KIND_TEXT[spec.kind]} (got {_show(v)})")
            words = (spec.choices or ("auto",)) if spec.kind == "float_or_str" else ()
            if isinstance(v, str) and words and v not in words:     # a float_or_str key's words
                alts = " or ".join(f'"{w}"' for w in words)
                raise SceneError(f"{fname}: {where}.{k}: must be a number or {alts} (got {_show(v)})")
            if not (k == "contact_young" and v == math.inf):
                v, err = _convert(spec.kind, v)
                if err:
                    raise SceneError(f"{fname}: {where}.{k}: {err}")
            if spec.kind == "float_or_str" and not isinstance(v, str) and not v > 0:
                raise SceneError(f"{fname}: {where}.{k}: must be > 0 (got {v})")
            if spec.choices and v not in spec.choices and spec.kind != "float_or_str":
                raise SceneError(f"{fname}: {where}.{k}: must be one of {', '.join(spec.choices)} (got {_show(v)})")
            checked = v if spec.kind != "params" else [x for x in v.values() if not isinstance(x, str)]
            if spec.check is not None and not isinstance(v, str) and v != math.inf:
                err = spec.check(checked)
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


# component kinds built from their own tables, not from [[component]]
OWN_TABLE = {"membrane": "[[membrane]]", "truss": "[[truss]]", "brake": "[[truss]] with law = \"brake\"",
             "follower_pressure": "[[pressure]] with follower = true", "sliding_cable": "[[sliding_cable]]"}


def _cross_checks(sc, fname):
    def need_one(where, d, a, b):
        if (d.get(a) is None) == (d.get(b) is None):
            raise SceneError(f"{fname}: {where}: give exactly one of {a!r} and {b!r}")

    vmax = sc["checks"]["max_speed"]
    for i, r in enumerate(sc["rock"]):
        need_one(f"[[rock]] {i}", r, "cluster", "radius")
        need_one(f"[[rock]] {i}", r, "mass", "density")
        speed = math.sqrt(sum(c * c for c in r["velocity"]))
        if speed >= vmax:
            raise SceneError(f"{fname}: [[rock]] {i}.velocity: its length {speed:.4g} m/s is not below "
                             f"checks.max_speed = {vmax:g} m/s (the run would stop at once as a blow-up)")
    for sec in ("support", "point_mass", "point_load"):
        for i, s in enumerate(sc[sec]):
            need_one(f"[[{sec}]] {i}", s, "group", "nodes")
    for sec in ("sliding_cable", "component"):
        for i, s in enumerate(sc[sec]):
            need_one(f"[[{sec}]] {i}", s, "group", "nodes")
    for i, c in enumerate(sc["component"]):
        if c["kind"] in OWN_TABLE:
            raise SceneError(f"{fname}: [[component]] {i}.kind: {c['kind']!r} has its own table: use "
                             f"{OWN_TABLE[c['kind']]}")
    for i, p in enumerate(sc["probe"]):
        if sum(p.get(k) is not None for k in ("nodes", "group", "point")) != 1:
            raise SceneError(f"{fname}: [[probe]] {i}: give exactly one of 'nodes', 'group' and 'point'")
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
    structural = sc["membrane"] or sc["truss"] or sc["sliding_cable"] or sc["component"]
    if structural and sc["mesh"] is None:
        raise SceneError(f"{fname}: [mesh]: the scene declares structural components but no [mesh]")
    if sc["mesh"] is not None and sc["mesh"]["generator"] == "barrier" and sc["barrier"] is None:
        sc["barrier"] = _fill("[barrier]", TABLES["barrier"], {}, fname)
    if sc["barrier"] is not None and (sc["mesh"] is None or sc["mesh"]["generator"] != "barrier"):
        raise SceneError(f"{fname}: [barrier]: given, but [mesh].generator is not \"barrier\"")
    if sc["mesh"] is not None and sc["mesh"]["generator"] == "file" and not sc["mesh"]["file"]:
        raise SceneError(f"{fname}: [mesh].file: generator = \"file\" needs a file")
    if not structural and not sc["rock"]:
        raise SceneError(f"{fname}: the scene declares nothing to simulate (no rock, membrane, truss, sliding_cable "
                         f"or component)")
    names = set()
    for sec in ("membrane", "truss", "sliding_cable", "component"):
        for i, c in enumerate(sc[sec]):
            stem = {"sliding_cable": "cable", "component": c.get("kind")}.get(sec, sec)
            c["name"] = c["name"] or f"{stem}{i}"
            if c["name"] in names:
                raise SceneError(f"{fname}: [[{sec}]] {i}.name: {c['name']!r} is used twice")
            names.add(c["name"])
    for sec, stem in (("rock", "rock"), ("wall", "wall")):
        for i, c in enumerate(sc[sec]):
            c["name"] = c["name"] or f"{stem}{i}"


def apply_override(raw, assignment, fname="--set"):
    """Apply `KEY=VALUE` (VALUE in TOML syntax; KEY like time.end or rock.0.velocity)."""
    if "=" not in assignment:
        raise SceneError(f"{fname}: {_show(assignment)}: expected KEY=VALUE")
    key, text = assignment.split("=", 1)
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text            # a bare word: take it as a string
    except RecursionError:
        raise SceneError(f"{fname}: {key}: the value is nested too deeply") from None
    parts = key.strip().split(".")
    node = raw
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise SceneError(f"{fname}: {key}: {p!r} is not an index of the {len(node)} entries")
            node = node[int(p)]
        elif isinstance(node, dict):
            if p in ARRAYS and p not in node:
                raise SceneError(f"{fname}: {key}: the scene has no [[{p}]]")
            node = node.setdefault(p, {})
        else:
            break
        if not isinstance(node, (dict, list)):
            raise SceneError(f"{fname}: {key}: {'.'.join(parts[:i + 1])} is a value ({_show(node)}), "
                             f"not a table")
    last = parts[-1]
    if isinstance(node, list):
        raise SceneError(f"{fname}: {key}: needs an index, e.g. {key}.0.<key>")
    node[last] = value


def _line_of(data, pos):
    return data.count(b"\n", 0, pos) + 1


def read_raw(path, overrides=()):
    """The scene file's TOML as a dict with `--set` overrides applied (not validated)."""
    fname = str(path)
    if not os.path.exists(fname):
        raise SceneError(f"{fname}: scene file not found")
    try:
        with open(fname, "rb") as f:
            data = f.read()
    except OSError as e:
        raise SceneError(f"{fname}: cannot read the scene file: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"{fname}: line {_line_of(data, e.start)}: not valid UTF-8 "
                         f"(byte {data[e.start]:#04x}); TOML files are UTF-8") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{fname}: not valid TOML: {str(e).splitlines()[0]}") from None
    except RecursionError:
        raise SceneError(f"{fname}: not valid TOML for a scene: arrays or tables nested too deeply") from None
    for o in overrides:
        apply_override(raw, o, f"{fname}: --set")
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
            raise SceneError(f"{fname}: [{_name(k)}]: unknown section")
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
        if not isinstance(given, list):
            raise SceneError(f"{fname}: [[{sec}]]: must be an array of tables (got {_show(given)})")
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
            if not os.path.isfile(c):
                raise SceneError(f"{scene['_file']}: {where}: not a regular file: {rel}")
            if not os.access(c, os.R_OK):
                raise SceneError(f"{scene['_file']}: {where}: cannot read {rel}: permission denied")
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
                if isinstance(spec.check, Range):
                    doc += " " + spec.check.text
                lines.append(f"| `{k}` | {KIND_TEXT[spec.kind]} | {spec.unit} | {fmt_default(spec.default)} | {doc} |")
            lines.append("")
    return "\n".join(lines) + "\n"


def check_run_size(scene, dt, n_steps, subcycles, stable, reason, has_xdmf):
    """SceneError naming the key when a run would take more steps (checks.max_steps; DEM
    sub-steps included), output rows (checks.max_output_rows), XDMF frames or checkpoints
    (checks.max_frames) than the scene allows: a mistyped dt, end or interval is refused
    instead of running for days or filling the disk."""
    fname, t, out, ch = scene["_file"], scene["time"], scene["output"], scene["checks"]
    if t["dt"] != "auto":
        how = f"dt = {dt:.4g} s"
    elif math.isfinite(stable):
        how = f"dt = \"auto\" = {t['safety']:g} x the stable step {stable:.4g} s set by {reason}"
    else:
        how = f"dt = \"auto\" = the DEM's recommended step {dt:.4g} s"
    if n_steps > ch["max_steps"]:
        key = "time.dt" if t["dt"] != "auto" else "time.end"
        raise SceneError(f"{fname}: {key}: time.end = {t['end']:g} s at {how} needs {n_steps:.4g} steps, more "
                         f"than checks.max_steps = {ch['max_steps']:g}")
    sub = max(1, subcycles)
    if n_steps * sub > ch["max_steps"]:
        key = "coupling.subcycles" if scene["coupling"]["subcycles"] != "auto" else "time.end"
        raise SceneError(f"{fname}: {key}: {n_steps:.4g} steps x {sub} DEM sub-steps each is more than "
                         f"checks.max_steps = {ch['max_steps']:g} DEM steps (at {how})")
    every = max(1, round(out["interval"] / dt))
    rows = n_steps // every + 1
    if rows > ch["max_output_rows"]:
        raise SceneError(f"{fname}: output.interval: {out['interval']:g} s gives {rows:.4g} output rows up to "
                         f"time.end = {t['end']:g} s, more than checks.max_output_rows = {ch['max_output_rows']:g}")
    if has_xdmf and out["xdmf"]:
        frames = n_steps // (every * max(1, round(out["xdmf_interval"] / (every * dt)))) + 1
        if frames > ch["max_frames"]:
            raise SceneError(f"{fname}: output.xdmf_interval: {frames:.4g} XDMF frames up to time.end = {t['end']:g} s, "
                             f"more than checks.max_frames = {ch['max_frames']:g} (raise xdmf_interval or set "
                             f"output.xdmf = false)")
    if out["checkpoint_interval"] > 0:
        count = n_steps // max(1, round(out["checkpoint_interval"] / dt))
        if count > ch["max_frames"]:
            raise SceneError(f"{fname}: output.checkpoint_interval: {count:.4g} checkpoints up to time.end = "
                             f"{t['end']:g} s, more than checks.max_frames = {ch['max_frames']:g}")
