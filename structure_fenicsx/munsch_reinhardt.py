"""Münsch-Reinhardt orthotropic plane-stress law (paper eq. 11-12).

In Voigt notation {S11, S22, S12} = C {E11, E22, 2 E12} with

    C = 1/(1 - nu_xy nu_yx) [[E_x,        nu_xy E_x, 0                   ],
                             [nu_yx E_y,  E_y,       0                   ],
                             [0,          0,         (1 - nu_xy nu_yx) G ]]

and the symmetry condition (eq. 12) nu_xy / E_y = nu_yx / E_x, i.e. nu_yx = nu_xy E_x / E_y.

Poisson convention (see shared notes): the paper reads the given ratio as nu_xy in the
position above ("paper"). The reference code (Kratos' LinearElasticOrthotropic2DLaw) reads the
given ratio nu as nu_12 with nu_21 = nu_12 E_y/E_x in the engineering convention, which in the
symbols of eq. 11 means nu_yx = nu and nu_xy = nu E_y / E_x ("reference"). Both conventions give
a symmetric matrix; for the paper's net data they differ by about 2x.
"""
import numpy as np

CONVENTIONS = ("paper", "reference")


def poisson_pair(Ex, Ey, nu_xy, nu_yx=None, convention="paper"):
    """(nu_xy, nu_yx) in the symbols of eq. 11 after applying eq. 12 and the convention."""
    if convention not in CONVENTIONS:
        raise ValueError(f"poisson_convention must be one of {CONVENTIONS}, got {convention!r}")
    if nu_yx is not None:
        # both given: they must satisfy eq. 12 to round-off
        lhs, rhs = nu_xy / Ey, nu_yx / Ex
        if abs(lhs - rhs) > 1e-12 * max(abs(lhs), abs(rhs), 1e-300):
            raise ValueError(f"Poisson ratios violate eq. 12 (nu_xy/E_y = {lhs:.6g} != nu_yx/E_x = {rhs:.6g})")
        return float(nu_xy), float(nu_yx)
    if convention == "paper":
        return float(nu_xy), float(nu_xy * Ex / Ey)
    return float(nu_xy * Ey / Ex), float(nu_xy)


def stiffness_matrix(Ex, Ey, G, nu_xy, nu_yx=None, convention="paper"):
    """3x3 Voigt stiffness [Pa] of eq. 11; raises ValueError for non-physical data."""
    for key, val in (("E_x", Ex), ("E_y", Ey), ("G", G)):
        if not np.isfinite(val) or val <= 0:
            raise ValueError(f"{key} = {val} must be a positive modulus [Pa]")
    if not np.isfinite(nu_xy) or nu_xy < 0:
        raise ValueError(f"nu_xy = {nu_xy} must be >= 0")
    nxy, nyx = poisson_pair(Ex, Ey, nu_xy, nu_yx, convention)
    d = 1.0 - nxy * nyx
    if d <= 0:
        raise ValueError(f"nu_xy * nu_yx = {nxy * nyx:.4g} must be < 1 for a positive definite law")
    C = np.array([[Ex, nxy * Ex, 0.0],
                  [nyx * Ey, Ey, 0.0],
                  [0.0, 0.0, d * G]]) / d
    return C
