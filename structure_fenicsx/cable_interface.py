"""The `Component` interface of the sliding cable (TRANSITIONAL: to be merged into the class).

`SlidingCableComponent` (sliding_cable.py) predates `component.Component`. Until it derives
from it, `Structure.add` gives an added cable these members by `adopt` (its class becomes a
subclass of itself and of `SlidingCableInterface`, so its own methods come first and it stays
an instance of SlidingCableComponent). Merging: paste the body of `SlidingCableInterface` into
SlidingCableComponent, make it derive from Component, and delete this file and the one call
of `adopt` in `Structure.add`.
"""
import numpy as np

from .component import Component


def kernel_state(obj):
    """numpy arrays and scalars of an object's __dict__ (the kernel's warm-start state)."""
    out = {}
    for k, v in obj.__dict__.items():
        if isinstance(v, np.ndarray) or isinstance(v, (bool, int, float, np.generic)):
            out[k] = v.copy() if isinstance(v, np.ndarray) else v
    return out


def load_kernel_state(obj, d):
    """Restore `kernel_state` arrays in place (other objects may reference them), the rest by
    assignment."""
    for k, v in d.items():
        cur = obj.__dict__.get(k)
        if isinstance(cur, np.ndarray) and isinstance(v, np.ndarray) and cur.shape == v.shape:
            cur[...] = v
        else:
            setattr(obj, k, v.copy() if isinstance(v, np.ndarray) else v)


class SlidingCableInterface(Component):
    """What SlidingCableComponent gains (it already has the required methods, after_step,
    dissipation_kind, dissipated(_at_step_start), strain_energy_at_step_start,
    reset_dissipation, get_state/set_state, tension and max_axial_force)."""

    reports_axial_force = True
    count_unit = "path nodes"

    def count(self):
        return len(self.path)

    def axial_force(self):
        """Axial force per segment [N] at the current displacement (same on every rank)."""
        self.pull_displacement()
        return self.tension()

    def tangent(self, state):
        from .sliding_cable_tangent import CableTangentMatrix
        return CableTangentMatrix(self, state)

    def static_history(self):
        """(chain unstretched lengths [m], rope length [m]) with friction between chains, else None."""
        if self.cable.n_chains <= 1:
            return None
        return self.cable.chain_unstretched_lengths, self.cable.L

    def set_static_history(self, values):
        state = self.cable.get_state()
        state["Lc"] = values
        self.cable.set_state(state)

    def state_dict(self):
        """{"state": the friction state, "kernel": the kernel's warm-start arrays (so a restart
        repeats the return mapping bit for bit)}."""
        d = super().state_dict()
        d["kernel"] = kernel_state(self.cable)
        return d

    def load_state_dict(self, d):
        super().load_state_dict(d)
        if "kernel" in d:
            load_kernel_state(self.cable, d["kernel"])


_ADOPTED = {}


def adopt(component):
    """Give a SlidingCableComponent made before the interface its Component members (module
    doc); anything else that is not a Component: TypeError naming what a component needs."""
    from .component import check
    from .sliding_cable import SlidingCableComponent
    cls = type(component)
    if not isinstance(component, SlidingCableComponent):
        check(component)                # raises: not a Component
    if cls not in _ADOPTED:
        _ADOPTED[cls] = type(cls.__name__, (cls, SlidingCableInterface),
                             {"__module__": cls.__module__, "__doc__": cls.__doc__})
    component.__class__ = _ADOPTED[cls]
    return component
