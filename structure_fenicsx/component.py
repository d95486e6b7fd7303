"""The structural component interface: what `Structure` asks of a membrane, truss, cable...

A component owns some nodes of the structure's global nodal state (`nodal_state.NodalState`)
and contributes mass and internal force to it. Derive from `Component`, implement the required
methods, override the optional ones whose default does not fit, and add it with
`Structure.add(component)`. `FemComponent` implements the required part for elements given as
UFL forms on a dolfinx mesh (membrane, truss, pressure).

Required (all collective unless said otherwise; SI units):

    name                       unique str (output columns, checkpoint keys, messages)
    node_ids()                 global ids of the nodes it uses (1-d int array)
    attach(state)              build everything against the global `NodalState` (once)
    add_mass()                 state.m += its lumped mass [kg] (once, after attach)
    pull_displacement()        copy the global displacement state.u into its own storage
    add_internal_force()       state.f_int += its internal force at state.u [N] (every step)
    stable_dt()                its stable explicit step [s] (inf if it sets none)
    strain_energy()            stored energy [J] at the displacement last pulled
    destroy()                  free PETSc objects

Optional, each with a default that means "has not this capability". A flag declares a
capability, and the methods it names exist exactly when it is set (`Structure.add` checks):

    is_load = False            True: a load, not a body (its force enters f_int with the sign
                               of a load, it has no strain energy column; `load_work()` [J]
                               is its work so far, added to the external work)
    dissipation_kind = None    not None: it dissipates, the energy.csv column prefix
                               ("rope_friction", "plastic_work"); it defines `dissipated()`
                               [J] so far; `reset_dissipation()` clears it (a run's start)
    after_step(dt)             called after every step with the new displacement in state.u
                               (commit internal variables: friction, plasticity). Only
                               components that override it are called (no per-step call
                               otherwise). If it advances a state that the energy of t_n
                               depends on, override `strain_energy_at_step_start()` and
                               `dissipated_at_step_start()` (defaults: the plain values)
    reports_axial_force=False  True: it defines `axial_force()`, one axial force per element
                               [N], and `max_axial_force()`, the largest (the forces.csv
                               column); both collective
    has_mesh = False           True: `mesh` (dolfinx) and `u` (its displacement Function)
                               are written to structure.xdmf
    cell_name = None           "triangle", "interval", ... of its cells (a membrane is a
                               "triangle" component: its stable step is the net's)
    count(), count_unit        its size for `rockfall check` (default: its nodes)
    sub_steps = False          True: it may be advanced in sub-steps inside a structure step
                               when its own stable step is the shortest (`Structure.sub_step`,
                               structure_fenicsx.sub_stepping). It defines `substep_nodes()`,
                               the global node ids its force acts on (repeats allowed), in
                               the order of `substep_force(x, out)`: its internal force
                               (n, 3) [N] at those nodes' positions x (n, 3) [m] (pure, the
                               same on every rank), and `substep_commit(x, first)`: commit
                               its internal variables at x after a sub-step (first: the
                               step's first sub-step; its `after_step` is then not called);
                               `substep_commits = False`: it has none (no call);
                               `substep_max_ratio`: the structure step over its own stable
                               step up to which its sub-steps are stable (None: no bound)
    tangent(state)             for the implicit static solver: an object with `assemble()`
                               -> the PETSc tangent matrix in global dofs (3 node + k) at the
                               current displacement, and `destroy()`; None (default): the
                               static solve refuses the structure
    static_history()           None (default), or (values, scale): internal variables that
                               `after_step(0.0)` maps by a return mapping at fixed
                               displacement (the cable's chain lengths) and a scale [m] of
                               them; `set_static_history(values)` sets them. The static
                               solver iterates them to a fixed point with the equilibrium
    get_state(), set_state(d)  its physical internal state as named numpy arrays (plastic
                               strain, friction state; default none): saved with
                               `Structure.save_state`, snapshotted by the relaxation
    state_dict(),              its complete restart state for a checkpoint: {"state":
    load_state_dict(d)         get_state()} by default ({} without state); add other keys
                               for solver data a bit-for-bit restart needs (warm starts)

Kinds: `register_kind(name, factory)` makes a component kind known by name (e.g. for a scene
builder); `kind(name)` returns its factory and refuses an unknown name listing the known ones.
A kind built from a scene's `[[component]]` entry is called as

    factory(nodes, name=name, **params)

nodes: the entry's global node ids (1-d int64 array, in the order given, or the sorted nodes
of its group), name: the entry's name, params: its `params` table (floats and strings). The
factory returns a Component named `name`; it raises ValueError or TypeError for parameters
it refuses (the scene reports the message as the entry's params error). The built-in kinds
(membrane, truss, brake, follower_pressure, sliding_cable) take their own scene tables.
"""
import numpy as np


class Component:
    """Base class of structural components: the contract is the module docstring."""

    name = None

    # -- required ---------------------------------------------------------------------------
    def node_ids(self):
        raise NotImplementedError(f"{type(self).__name__}.node_ids")

    def attach(self, state):
        raise NotImplementedError(f"{type(self).__name__}.attach")

    def add_mass(self):
        raise NotImplementedError(f"{type(self).__name__}.add_mass")

    def pull_displacement(self):
        raise NotImplementedError(f"{type(self).__name__}.pull_displacement")

    def add_internal_force(self):
        raise NotImplementedError(f"{type(self).__name__}.add_internal_force")

    def stable_dt(self):
        raise NotImplementedError(f"{type(self).__name__}.stable_dt")

    def strain_energy(self):
        raise NotImplementedError(f"{type(self).__name__}.strain_energy")

    def destroy(self):
        pass

    # -- loads and dissipation --------------------------------------------------------------
    is_load = False
    dissipation_kind = None

    def load_work(self):
        """Work of this load so far [J] (is_load components)."""
        return 0.0

    def reset_dissipation(self):
        pass

    def strain_energy_at_step_start(self):
        """strain_energy() with the internal state of the last step's start t_n."""
        return self.strain_energy()

    def dissipated_at_step_start(self):
        """dissipated() up to the last step's start t_n."""
        return self.dissipated()

    # -- per-step hook ------------------------------------------------------------------------
    def after_step(self, dt):
        pass

    @property
    def has_after_step(self):
        """True when the class overrides `after_step` (Structure calls only those)."""
        return type(self).after_step is not Component.after_step

    # -- outputs ------------------------------------------------------------------------------
    reports_axial_force = False
    has_mesh = False
    cell_name = None
    count_unit = "nodes"

    def count(self):
        """Its size in `count_unit` (rockfall check)."""
        return len(self.node_ids())

    sub_steps = False
    substep_commits = True
    substep_max_ratio = None

    # -- static solver ------------------------------------------------------------------------
    def tangent(self, state):
        return None

    def static_history(self):
        return None

    def set_static_history(self, values):
        raise NotImplementedError(f"{self.name}: has no static history variables")

    # -- state --------------------------------------------------------------------------------
    def get_state(self):
        return {}

    def set_state(self, state):
        pass

    def state_dict(self):
        """{"state": a copy of get_state()} or {} when it has no state."""
        st = self.get_state()
        if not st:
            return {}
        return {"state": {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in st.items()}}

    def load_state_dict(self, d):
        if "state" in d:
            self.set_state(d["state"])


REQUIRED = ("node_ids", "attach", "add_mass", "pull_displacement", "add_internal_force", "stable_dt",
            "strain_energy", "destroy")
# the methods a capability flag promises: (flag, value meaning "absent", methods)
FLAGGED = (("dissipation_kind", None, ("dissipated",)),
           ("reports_axial_force", False, ("axial_force", "max_axial_force")),
           ("sub_steps", False, ("substep_nodes", "substep_force", "substep_commit")))


def check(component):
    """TypeError unless `component` is a Component that defines the required methods and the
    methods its flags promise."""
    if not isinstance(component, Component):
        raise TypeError(f"{getattr(component, 'name', component)!r} is not a structure_fenicsx.component."
                        f"Component (a component derives from it and defines {', '.join(REQUIRED)})")
    cls = type(component)
    missing = [m for m in REQUIRED if getattr(cls, m) is getattr(Component, m) and m != "destroy"]
    for flag, absent, methods in FLAGGED:
        if getattr(cls, flag) != absent:
            missing += [m for m in methods if not callable(getattr(cls, m, None))]
    if missing:
        raise TypeError(f"component {component.name!r} ({cls.__name__}) does not define {', '.join(missing)}")

_KINDS = {}


def register_kind(name, factory):
    """Make a component kind known by name; factory(...) builds one (a class or a function)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"component kind name {name!r} must be an identifier")
    _KINDS[name] = factory
    return factory


def kind(name):
    """The factory of a registered component kind; ValueError listing the known kinds."""
    if name not in _KINDS:
        raise ValueError(f"unknown component kind {name!r} (known: {', '.join(kind_names())})")
    f = _KINDS[name]
    return f() if isinstance(f, _Lazy) else f


def kind_names():
    return sorted(_KINDS)


class _Lazy:
    """A kind registered by module and class name, imported on first use (keeps dolfinx and
    the cable kernels unloaded until a scene needs them)."""

    def __init__(self, module, attr):
        self.module, self.attr = module, attr

    def __call__(self):
        import importlib
        return getattr(importlib.import_module(self.module, __package__), self.attr)


for _name, _mod, _cls in (("membrane", ".membrane", "Membrane"), ("truss", ".truss", "Truss"),
                          ("brake", ".brake", "Brake"), ("follower_pressure", ".pressure", "FollowerPressure"),
                          ("sliding_cable", ".sliding_cable", "SlidingCableComponent")):
    _KINDS[_name] = _Lazy(_mod, _cls)
