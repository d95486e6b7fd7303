"""Contact laws of the DEM and their registry.

A contact law is one object (a `ContactLaw` subclass, one module) that owns
- its pair parameters: `pair_params(m1, m2)`, the row of `n_params` floats the kernels read
  for a pair of ContactMaterials (rock-plane, rock-rock, rock-triangle set);
- its time-step estimates: `contact_duration`, `peak_stiffness` (dem.time_step) and
  `node_contact_dt` (the coupling's sphere-on-light-net-node limit);
- its compiled force functions, `functions` (a LawFunctions of Numba functions), called by
  the one copy of each contact kernel: planes (dem.walls), sphere pairs (dem.sphere_contact),
  triangle sets (dem.triangle_contact).

The default law's kernels are the modules' own (compiled once, cached on disk); any other law
gets copies of them bound to its functions at first use (dem.contact_laws.kernels).

Registry: `register(law_class)` (by its `name`), `get(name)` (the class), `names()`,
`create(name, params)` (an instance; ValueError naming the known laws or the bad parameter).
A scene selects one with `[dem] law = "..."` and `[dem] law_params = { ... }`.
"""
import math
from typing import NamedTuple

DEFAULT = "hertz_mindlin"


class LawFunctions(NamedTuple):
    """The Numba (njit) functions of a law; `par` is the pair's parameter row (n_params,),
    R the effective radius R* (m), ms the effective mass m* (kg), all SI.

    force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, ms, par, dt)
        one point contact (planes, sphere pairs): delta overlap (m, > 0), rate d(delta)/dt
        (m/s, > 0 approaching), vt* tangential relative velocity and n* unit normal of the
        body the force acts on, xi (4,) tangential history (updated in place).  Returns
        (F_n along n, Ft0, Ft1, Ft2, dissipated normal, dissipated friction, stored energy)
        (N, J).
    The triangle kernel sums several terms per sphere and gives a concave patch one
    friction spring and one dashpot shared by its terms, so it needs the law in pieces:
    elastic_force(delta, R, par) -> F_e (N), the conservative normal force;
    elastic_energy(fe, delta, R, par) -> its potential (J) at that overlap;
    damped_normal(fe, delta, rate, R, ms, par) -> the normal force with the dashpot (N);
    has_dashpot(par) -> bool;
    patch_dashpot(F, rate, R, ms, par) -> the dashpot force (N) of the contact whose elastic
        force is F, at approach rate `rate` (the kernel clips it so it never pulls); linear
        in rate (patch_dashpot(F, 1, ...) is the coefficient the coupling's implicit net
        dashpot takes);
    tangential_force(fn, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par, dt)
        -> (Ft0, Ft1, Ft2, dissipated friction, stored tangential energy), as in `force`.
    A new law is best written so that `force` is composed of the pieces (then the point and
    surface contacts agree exactly).
    """
    force: object
    elastic_force: object
    elastic_energy: object
    damped_normal: object
    has_dashpot: object
    patch_dashpot: object
    tangential_force: object


class ContactLaw:
    """Base class of a contact law (see the module docstring).  Subclasses set `name`,
    `n_params`, `functions`, and implement `pair_params` and `contact_duration`;
    `peak_stiffness` and `node_contact_dt` have defaults only where stated."""
    name = ""
    n_params = 0
    functions: LawFunctions = None

    def __init__(self, **params):
        if params:
            raise ValueError(f"contact law {self.name!r} takes no parameters "
                             f"(got {', '.join(sorted(params))})")

    def pair_params(self, m1, m2):
        """The parameter row (list of n_params floats) of a pair of ContactMaterials."""
        raise NotImplementedError

    def contact_duration(self, m1, m2, R, ms, speed):
        """Duration (s) of an elastic contact of the pair at approach speed (m/s), for the
        time-step advice and the steps-per-contact warning."""
        raise NotImplementedError

    def peak_stiffness(self, m1, m2, R, ms, speed):
        """Largest normal contact stiffness dF_n/d(delta) (N/m) of that contact."""
        raise NotImplementedError

    def node_contact_dt(self, rock, net, R, m_rock, m_node, speed, overlap):
        """Explicit stability step (s) of the contact spring between a rock (ContactMaterial
        `rock`, mass m_rock kg, largest sphere radius R m) and a net node of mass m_node (kg)
        with the net's material `net`: omega^2 = k_max (1/m_rock + 1/m_node) with k_max the
        stiffness at the larger of the impact's peak overlap (speed m/s) and `overlap` (m);
        the law's dashpot shortens it to (2/omega)(sqrt(1 + xi^2) - xi)."""
        raise NotImplementedError

    def node_contact_spring(self, rock, net, R, m_rock, speed, overlap):
        """(k, c): the largest normal stiffness k (N/m) of that contact (as in node_contact_dt)
        and the dashpot coefficient c (N s/m) there, for the coupling's implicit net dashpot
        (coupling.net_dashpot) to bound its step; None (the default) if the law cannot tell,
        and then the explicit node_contact_dt is used."""
        return None

    @property
    def kernels(self):
        """The contact kernels compiled with this law's functions (dem.contact_laws.kernels)."""
        from .kernels import kernels_for
        return kernels_for(self.functions)


_LAWS = {}


def register(law_class):
    """Make a ContactLaw subclass selectable by its name; returns it (usable as a decorator)."""
    if not (isinstance(law_class, type) and issubclass(law_class, ContactLaw)):
        raise TypeError(f"{law_class!r} is not a ContactLaw subclass")
    if not law_class.name or not isinstance(law_class.functions, LawFunctions):
        raise ValueError(f"{law_class.__name__}: a contact law needs a name and its LawFunctions")
    _LAWS[law_class.name] = law_class
    return law_class


def names():
    """Names of the registered laws, sorted."""
    return sorted(_LAWS)


def get(name):
    """The law class registered as `name` (ValueError listing the known ones)."""
    if name not in _LAWS:
        raise ValueError(f"unknown contact law {name!r} (known: {', '.join(names())})")
    return _LAWS[name]


def create(name=DEFAULT, params=None):
    """An instance of law `name` with keyword parameters `params` (a dict or None)."""
    cls = get(name)
    try:
        return cls(**dict(params or {}))
    except TypeError as e:
        raise ValueError(f"contact law {name!r}: {e}") from None


def finite_positive(value, what):
    """value as a float if finite and > 0, else ValueError naming `what`."""
    v = float(value)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{what} must be a finite number > 0 (got {value!r})")
    return v


from .hertz_mindlin import HertzMindlin  # noqa: E402
from .linear_spring_dashpot import LinearSpringDashpot  # noqa: E402

register(HertzMindlin)
register(LinearSpringDashpot)
