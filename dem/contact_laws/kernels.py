"""The contact kernels of a contact law.

Each kernel exists once (dem.walls.plane_contacts, dem.sphere_contact.sphere_contacts,
dem.triangle_contact.triangle_contacts, and dem.system_step.dem_step that calls two of them)
and calls the law's functions by the module-level names it imports from the default law
(`contact_force`, `elastic_force`, ...).  Those module-level kernels are the default law's:
compiled once and cached on disk.

Another law gets copies: the same Python code with those names bound to the law's functions
(a new globals mapping), compiled at first use and not cached on disk (the cache is keyed by
the code, which the copies share with the default kernels).  Numba inlines the law's
functions into each copy just as it does into the originals.  Each copy's code object gets a
name of its own (`<kernel>__law<k>`): with the code's own name, on a fresh clone after
install.sh, `pytest tests/test_contact_laws.py tests/test_contacts.py` failed the default law's
sphere dropped on a plane (it passes alone, and with the renamed copies; the mechanism inside
Numba was not found).
"""
import itertools
import types
from typing import NamedTuple

import numba


class Kernels(NamedTuple):
    """The compiled kernels of one law."""
    plane_contacts: object
    sphere_contacts: object
    triangle_contacts: object
    dem_step: object


_BUILT = {}     # LawFunctions -> Kernels
_COPIES = itertools.count(1)


def _rebind(dispatcher, **names):
    """A new (uncached) Numba function with the code of `dispatcher` and its module globals,
    `names` replaced, under a name of its own (module docstring)."""
    f = dispatcher.py_func
    g = dict(f.__globals__)
    g.update(names)
    name = f"{f.__name__}__law{next(_COPIES)}"
    code = f.__code__.replace(co_name=name, co_qualname=name)
    copy = types.FunctionType(code, g, name, f.__defaults__, f.__closure__)
    copy.__doc__ = f.__doc__
    return numba.njit(copy)


def default_kernels():
    from .. import sphere_contact, system_step, triangle_contact, walls
    return Kernels(walls.plane_contacts, sphere_contact.sphere_contacts,
                   triangle_contact.triangle_contacts, system_step.dem_step)


def kernels_for(functions):
    """The Kernels compiled with `functions` (a LawFunctions); built once per process."""
    k = _BUILT.get(functions)
    if k is not None:
        return k
    from .hertz_mindlin import HertzMindlin
    if functions is HertzMindlin.functions:
        k = default_kernels()
    else:
        from .. import sphere_contact, system_step, triangle_contact, walls
        f = functions
        plane = _rebind(walls.plane_contacts, contact_force=f.force)
        spheres = _rebind(sphere_contact.sphere_contacts, contact_force=f.force)
        tri = _rebind(triangle_contact.triangle_contacts, elastic_force=f.elastic_force,
                      elastic_energy=f.elastic_energy, damped_normal=f.damped_normal,
                      has_dashpot=f.has_dashpot, patch_dashpot=f.patch_dashpot,
                      tangential_force=f.tangential_force)
        step = _rebind(system_step.dem_step, plane_contacts=plane, triangle_contacts=tri)
        k = Kernels(plane, spheres, tri, step)
    _BUILT[functions] = k
    return k
