"""Material laws written in UFL, selected by name: a registry for the membrane and the truss.

A law is a strain-energy density psi [J/m3 = Pa] of the Green-Lagrange strain (or, for a law
without an energy, a 2nd Piola-Kirchhoff stress function S(E) [Pa]). The components derive the
stress with `ufl.diff` (S = dpsi/dE) and the internal force with `ufl.derivative` (virtual work
t S : dE), so a new law is a few lines of UFL and nothing else:

    from structure_fenicsx import material_laws as ml

    def psi(E, c):                    # E: 2x2 UFL strain in the material frame (e1, e2)
        C = ufl.Identity(2) + 2 * E   # right Cauchy-Green tensor of the surface
        return 0.5 * c["mu"] * (ufl.tr(C) + 1 / ufl.det(C) - 3)

    ml.register("my_neo_hookean", psi=psi, params=[ml.Parameter("mu", "Pa", lower=0.0)])
    Membrane(cells, thickness=1e-3, density=1e3, law="my_neo_hookean", law_params={"mu": 1e6})

Membrane laws ("membrane" kind) receive E, the 2x2 symmetric Green-Lagrange membrane strain
in the element's orthonormal material basis {e1, e2} (paper eq. 13-14; e1 = the projected
material direction), and `c`, a dict of UFL constants (one per parameter, or what the law's
`constants` function returns). Truss laws ("truss" kind) receive eps, the scalar axial
Green-Lagrange strain, and `c`. Stresses are 2nd Piola-Kirchhoff, energies per unit reference
volume. A component's prestress is added on top of every law (S = S_pre + S_law(E)).

Units are SI throughout: moduli and stresses [Pa], energies [J/m3], strains [-].

Built-in laws
-------------
membrane:
  munsch_reinhardt         orthotropic linear (paper eq. 11-12, Muensch & Reinhardt 1995):
                           Ex, Ey, G [Pa], nu_xy [-], nu_yx [-] (optional, checked against
                           eq. 12), poisson_convention "paper" | "reference".
                           psi = 1/2 {E}.C.{E}, {E} = {E11, E22, 2 E12}.
  saint_venant_kirchhoff   isotropic plane stress (St. Venant-Kirchhoff): E [Pa], nu [-] in
                           [0, 0.5). S = E/(1-nu^2) [(1-nu) E + nu tr(E) I].
  neo_hookean              incompressible neo-Hookean membrane (plane stress, thickness
                           stretch 1/sqrt(det C)): mu [Pa] (shear modulus; small-strain
                           Young's modulus 3 mu). psi = mu/2 (tr C + 1/det C - 3), C = I + 2E
                           (e.g. Holzapfel 2000, Nonlinear Solid Mechanics, sec. 6.5).
  tension_only_orthotropic two wire families along e1, e2 that carry tension only, plus a
                           shear stiffness: Ex, Ey [Pa], G [Pa] (>= 0).
                           psi = Ex/2 <E11>^2 + Ey/2 <E22>^2 + G/2 (2 E12)^2, <x> = max(x, 0).
truss:
  linear                   St. Venant-Kirchhoff bar: E [Pa]. psi = E/2 eps^2 (the default).
  bilinear                 stiffening rope (slack wires straighten, then the strand works):
                           E1 [Pa] up to eps_k [-] (> 0), E2 [Pa] beyond; C1 energy.
  brake                    elastic-plastic energy absorber (a rope brake), built as
                           structure_fenicsx.brake.Brake: E [Pa] (elastic slope EA/L),
                           plateau_force [N] (the sliding force), hardening [N] (>= 0, dN per
                           unit plastic strain, default 0), hardening_type "isotropic" |
                           "kinematic". Axial force N = E A (e - e_p), e the engineering
                           strain, |N - X| <= N_p + H alpha (return mapping per element).

User laws
---------
`register(name, kind=..., psi=... | stress=..., params=[Parameter(...)], check=...)` from any
Python code, or `load_file(path)`: executes a Python file in a namespace holding `register`,
`Parameter`, `ufl`, `np` and `voigt`, and returns the names it registered (the scene layer passes
a law name, a params dict and an optional file path). `load_file` runs arbitrary Python: it is
no sandbox. Scenes reach it only with the user's consent (`--allow-code`, coupling.scene_code);
calling it directly is that consent.
"""
import math
import os

import numpy as np
import ufl

KINDS = ("membrane", "truss")
_REQUIRED = object()


class Parameter:
    """A law parameter: name, SI unit, bounds (exclusive unless `*_inclusive`), default.

    `default=None` makes it optional (the law sees None); a missing parameter without a
    default is an error. `choices` makes it a string option instead of a number."""

    def __init__(self, name, unit, doc="", default=_REQUIRED, lower=None, upper=None,
                 lower_inclusive=False, upper_inclusive=False, choices=None, label=None):
        self.name, self.unit, self.doc = name, unit, doc
        self.label = label
        self.default = default
        self.lower, self.upper = lower, upper
        self.lower_inclusive, self.upper_inclusive = lower_inclusive, upper_inclusive
        self.choices = tuple(choices) if choices is not None else None

    @property
    def required(self):
        return self.default is _REQUIRED

    def check(self, value, law):
        where = f"material law {law!r}: parameter {self.name!r}" + (f" ({self.label})" if self.label else "")
        if value is None:
            if self.default is None:
                return None
            raise ValueError(f"{where} is required [{self.unit}]")
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f"{where} = {value!r} must be one of {self.choices}")
            return value
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where} = {value!r} must be a number [{self.unit}]") from None
        if not math.isfinite(x):
            raise ValueError(f"{where} = {x} must be finite [{self.unit}]")
        if self.lower is not None and (x < self.lower or (x == self.lower and not self.lower_inclusive)):
            op = ">=" if self.lower_inclusive else ">"
            raise ValueError(f"{where} = {x:g} must be {op} {self.lower:g} [{self.unit}]")
        if self.upper is not None and (x > self.upper or (x == self.upper and not self.upper_inclusive)):
            op = "<=" if self.upper_inclusive else "<"
            raise ValueError(f"{where} = {x:g} must be {op} {self.upper:g} [{self.unit}]")
        return x

    def __repr__(self):
        return f"Parameter({self.name!r}, {self.unit!r})"


class MaterialLaw:
    """A registered law. Build with `register`; use `resolve(params)` then the UFL hooks.

    psi(E, c) -> UFL energy density [Pa] or stress(E, c) -> UFL 2nd PK stress [Pa]
    (2x2 for membranes, scalar for trusses); constants(p) -> {name: float | array} of the
    values the UFL sees as `c` (default: the numeric parameters); check(p) raises ValueError
    for inconsistent combinations; tangent0(p) -> the small-strain Voigt stiffness (3x3 [Pa]
    for a membrane, a modulus [Pa] for a truss) for the stable step (default: d2 psi/dE2 at
    E = 0 and at a small tensile strain, whichever is stiffer, evaluated symbolically)."""

    def __init__(self, name, kind, params, psi=None, stress=None, constants=None, check=None,
                 tangent0=None, doc="", plastic=False):
        if kind not in KINDS:
            raise ValueError(f"material law {name!r}: kind must be one of {KINDS}, got {kind!r}")
        # an elastic-plastic truss law (the brake) has state: its force comes from a return
        # mapping per element (structure_fenicsx.brake), not from psi or S(E)
        self.plastic = bool(plastic)
        if self.plastic and (kind != "truss" or psi is not None or stress is not None or tangent0 is None):
            raise ValueError(f"material law {name!r}: a plastic law is a truss law with tangent0 and no psi/stress")
        if not self.plastic and (psi is None) == (stress is None):
            raise ValueError(f"material law {name!r}: give exactly one of psi (energy) or stress")
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise ValueError(f"material law {name!r}: repeated parameter names {names}")
        self.name, self.kind, self.params = name, kind, tuple(params)
        self.psi, self.stress = psi, stress
        self._constants, self._check, self._tangent0 = constants, check, tangent0
        self.doc = doc

    @property
    def has_energy(self):
        return self.psi is not None

    def resolve(self, params=None):
        """Validated parameters: defaults filled, unknown names refused (ValueError)."""
        params = dict(params or {})
        known = {p.name for p in self.params}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"material law {self.name!r}: unknown parameter(s) {unknown}; "
                             f"known: {sorted(known)}")
        out = {}
        for p in self.params:
            out[p.name] = p.check(params.get(p.name, None if p.required else p.default), self.name)
        if self._check is not None:
            self._check(out)
        return out

    def constants(self, p):
        """{name: float | ndarray} of the values the UFL sees (SI)."""
        if self._constants is not None:
            return self._constants(p)
        return {k: v for k, v in p.items() if isinstance(v, float)}

    # -- UFL --------------------------------------------------------------------------------
    def stress_ufl(self, strain, c):
        """(S, psi or None) for the strain: membrane Voigt {E11, E22, 2E12} (a ufl.variable)
        -> Voigt stress {S11, S22, S12}; truss: scalar variable -> scalar stress."""
        if self.kind == "membrane":
            E = tensor_from_voigt(strain)
            if self.psi is not None:
                psi = self.psi(E, c)
                return ufl.diff(psi, strain), psi
            S = self.stress(E, c)
            return ufl.as_vector([S[0, 0], S[1, 1], 0.5 * (S[0, 1] + S[1, 0])]), None
        if self.psi is not None:
            psi = self.psi(strain, c)
            return ufl.diff(psi, strain), psi
        return self.stress(strain, c), None

    # -- numbers (no mesh needed: UFL literals evaluate to floats) --------------------------
    def literal_constants(self, p):
        out = {}
        for k, v in self.constants(p).items():
            a = np.asarray(v, dtype=float)
            out[k] = ufl.as_ufl(float(a)) if a.ndim == 0 else ufl.as_tensor(a.tolist())
        return out

    def evaluate(self, p, strain, order=1):
        """Numeric stress (order 1) or tangent (order 2) of the law alone at one strain
        (Voigt 3-vector for a membrane, float for a truss), by evaluating the UFL."""
        from .compat import evaluate_literal
        c = self.literal_constants(p)
        if self.kind == "membrane":
            var = ufl.variable(ufl.as_vector([float(x) for x in strain]))
        else:
            var = ufl.variable(ufl.as_ufl(float(strain)))
        S, _ = self.stress_ufl(var, c)
        expr = S if order == 1 else ufl.diff(S, var)
        expr = evaluate_literal(expr)
        if self.kind == "truss":
            return float(expr)
        if order == 1:
            return np.array([float(expr[i]) for i in range(3)])
        return np.array([[float(expr[i, j]) for j in range(3)] for i in range(3)])

    def tangent0(self, p):
        """Small-strain stiffness for the stable step: Voigt 3x3 [Pa] (membrane) or [Pa]."""
        if self._tangent0 is not None:
            return self._tangent0(p)
        if self.kind == "membrane":
            Cs = [self.evaluate(p, e, order=2) for e in ((0, 0, 0), (1e-4, 1e-4, 0))]
            Cs = [0.5 * (C + C.T) for C in Cs]
            return max(Cs, key=lambda C: np.linalg.eigvalsh(C)[-1])
        return max(self.evaluate(p, e, order=2) for e in (0.0, 1e-4))

    def __repr__(self):
        return f"MaterialLaw({self.name!r}, kind={self.kind!r}, params={[p.name for p in self.params]})"


def tensor_from_voigt(v):
    """2x2 symmetric tensor from Voigt {a11, a22, 2 a12} (strain convention)."""
    return ufl.as_matrix([[v[0], 0.5 * v[2]], [0.5 * v[2], v[1]]])


def voigt(E):
    """Voigt strain {E11, E22, 2 E12} of a 2x2 UFL tensor."""
    return ufl.as_vector([E[0, 0], E[1, 1], E[0, 1] + E[1, 0]])


_REGISTRY = {k: {} for k in KINDS}


def register(name, psi=None, stress=None, params=(), kind="membrane", constants=None, check=None,
             tangent0=None, doc="", overwrite=False, plastic=False):
    """Register a law (see the module doc) and return it. Re-registering an existing name is
    an error unless `overwrite=True` (built-in names are never overwritten)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"material law name must be a non-empty string, got {name!r}")
    law = MaterialLaw(name, kind, params, psi=psi, stress=stress, constants=constants, check=check,
                      tangent0=tangent0, doc=doc, plastic=plastic)
    reg = _REGISTRY[kind]
    if name in reg and (not overwrite or name in _BUILTIN.get(kind, ())):
        raise ValueError(f"a {kind} material law named {name!r} is already registered")
    reg[name] = law
    return law


def get(name, kind="membrane"):
    """The registered law `name` of `kind` ("membrane" or "truss"); ValueError if unknown."""
    if isinstance(name, MaterialLaw):
        if name.kind != kind:
            raise ValueError(f"material law {name.name!r} is a {name.kind} law, not a {kind} law")
        return name
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    try:
        return _REGISTRY[kind][name]
    except KeyError:
        raise ValueError(f"unknown {kind} material law {name!r}; known: {names(kind)}") from None


def names(kind="membrane"):
    return sorted(_REGISTRY[kind])


def load_file(path):
    """Execute a Python file that calls `register(...)`; return the names it registered (the
    file runs with this process's rights: call it only for files you trust).

    The file runs in a fresh namespace with `register`, `Parameter`, `ufl`, `np`, `voigt`
    and `tensor_from_voigt` predefined (it may also import them itself)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"material law file {path!r} does not exist")
    before = {k: set(v) for k, v in _REGISTRY.items()}
    with open(path) as f:
        source = f.read()
    ns = dict(__name__="material_law_file", __file__=path, register=register, Parameter=Parameter,
              ufl=ufl, np=np, voigt=voigt, tensor_from_voigt=tensor_from_voigt)
    exec(compile(source, path, "exec"), ns)
    new = [n for k in KINDS for n in sorted(set(_REGISTRY[k]) - before[k])]
    if not new:
        raise ValueError(f"material law file {path!r} registered no law (call register(...))")
    return new


# -- built-in membrane laws ------------------------------------------------------------------
def _mr_constants(p):
    from .munsch_reinhardt import stiffness_matrix
    return {"C": stiffness_matrix(p["Ex"], p["Ey"], p["G"], p["nu_xy"], p["nu_yx"], p["poisson_convention"])}


def _mr_psi(E, c):
    e = voigt(E)
    return 0.5 * ufl.dot(e, c["C"] * e)


def _mr_check(p):
    _mr_constants(p)   # eq. 12 and positive definiteness, ValueError naming the parameter


def _svk_constants(p):
    E, nu = p["E"], p["nu"]
    return {"lmbda": E * nu / (1 - nu * nu), "mu": E / (2 * (1 + nu))}


def _svk_psi(E, c):
    return 0.5 * c["lmbda"] * ufl.tr(E) ** 2 + c["mu"] * ufl.inner(E, E)


def _svk_tangent(p):
    E, nu = p["E"], p["nu"]
    return E / (1 - nu * nu) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])


def _nh_psi(E, c):
    C = ufl.Identity(2) + 2 * E
    return 0.5 * c["mu"] * (ufl.tr(C) + 1 / ufl.det(C) - 3)


def _nh_tangent(p):
    mu = p["mu"]
    return mu * np.array([[4.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]])


def _pos(x):
    return ufl.conditional(ufl.gt(x, 0.0), x, 0.0)


def _to_psi(E, c):
    return (0.5 * c["Ex"] * _pos(E[0, 0]) ** 2 + 0.5 * c["Ey"] * _pos(E[1, 1]) ** 2
            + 0.5 * c["G"] * (2 * E[0, 1]) ** 2)


def _to_tangent(p):
    return np.diag([p["Ex"], p["Ey"], p["G"]])


_MOD = dict(unit="Pa", lower=0.0)
register("munsch_reinhardt", psi=_mr_psi, constants=_mr_constants, check=_mr_check,
         tangent0=lambda p: _mr_constants(p)["C"],
         params=[Parameter("Ex", doc="Young's modulus along e1", label="E_x", **_MOD),
                 Parameter("Ey", doc="Young's modulus along e2", label="E_y", **_MOD),
                 Parameter("G", doc="in-plane shear modulus", **_MOD),
                 Parameter("nu_xy", "-", "Poisson ratio (eq. 11)", lower=0.0, lower_inclusive=True),
                 Parameter("nu_yx", "-", "optional second ratio, checked against eq. 12", default=None),
                 Parameter("poisson_convention", "-", "'paper' or 'reference'", default="paper",
                           choices=("paper", "reference"))],
         doc="orthotropic linear law of the paper, eq. 11-12")
register("saint_venant_kirchhoff", psi=_svk_psi, constants=_svk_constants, tangent0=_svk_tangent,
         params=[Parameter("E", doc="Young's modulus", **_MOD),
                 Parameter("nu", "-", "Poisson ratio", lower=0.0, upper=0.5, lower_inclusive=True)],
         doc="isotropic plane-stress St. Venant-Kirchhoff")
register("neo_hookean", psi=_nh_psi, tangent0=_nh_tangent,
         params=[Parameter("mu", doc="shear modulus (small-strain Young's modulus 3 mu)", **_MOD)],
         doc="incompressible neo-Hookean membrane")
register("tension_only_orthotropic", psi=_to_psi, tangent0=_to_tangent,
         params=[Parameter("Ex", doc="tensile modulus of the wires along e1", **_MOD),
                 Parameter("Ey", doc="tensile modulus of the wires along e2", **_MOD),
                 Parameter("G", doc="shear modulus", unit="Pa", lower=0.0, lower_inclusive=True, default=0.0)],
         doc="two tension-only wire families along e1, e2 and a shear stiffness")


# -- built-in truss laws ---------------------------------------------------------------------
def _lin_psi(eps, c):
    return 0.5 * c["E"] * eps ** 2


def _bilin_psi(eps, c):
    k = c["eps_k"]
    lo = 0.5 * c["E1"] * eps ** 2
    hi = 0.5 * c["E1"] * k ** 2 + c["E1"] * k * (eps - k) + 0.5 * c["E2"] * (eps - k) ** 2
    return ufl.conditional(ufl.lt(eps, k), lo, hi)


register("linear", kind="truss", psi=_lin_psi, tangent0=lambda p: p["E"],
         params=[Parameter("E", doc="Young's modulus", **_MOD)], doc="St. Venant-Kirchhoff bar")
register("bilinear", kind="truss", psi=_bilin_psi, tangent0=lambda p: max(p["E1"], p["E2"]),
         params=[Parameter("E1", doc="modulus below the knee strain", **_MOD),
                 Parameter("E2", doc="modulus above the knee strain", **_MOD),
                 Parameter("eps_k", "-", "knee strain (Green-Lagrange)", lower=0.0)],
         doc="bilinear elastic rope (stiffening)")

register("brake", kind="truss", plastic=True, tangent0=lambda p: p["E"],
         params=[Parameter("E", doc="elastic modulus (unloading slope E A / L)", **_MOD),
                 Parameter("plateau_force", "N", "axial force at which the brake slides", lower=0.0),
                 Parameter("hardening", "N", "force increase per unit plastic strain", default=0.0,
                           lower=0.0, lower_inclusive=True),
                 Parameter("hardening_type", "-", "'isotropic' or 'kinematic'", default="isotropic",
                           choices=("isotropic", "kinematic"))],
         doc="elastic-plastic brake: elastic slope, force plateau, optional hardening")

_BUILTIN = {k: frozenset(v) for k, v in _REGISTRY.items()}
