"""A user membrane law for scenes (`law_file = "custom_law.py"`): an incompressible neo-Hookean
membrane, psi = mu/2 (tr C + 1/det C - 3) with C = I + 2E, E the Green-Lagrange strain in the
material frame [J/m3]. `register`, `Parameter` and `ufl` are provided by
structure_fenicsx.material_laws.load_file."""


def psi(E, c):
    C = ufl.Identity(2) + 2 * E
    return 0.5 * c["mu"] * (ufl.tr(C) + 1 / ufl.det(C) - 3)


register("user_neo_hookean", psi=psi, params=[Parameter("mu", "Pa", "shear modulus", lower=0.0)])
