"""Energy accounting of `Structure.energies` while a sliding cable slips through friction nodes.

A rope over a fixed quarter-circle of M + 1 friction nodes (mu = 0.25) is pulled at both ends
along the tangents, F_A = 1.6 kN against F_B = 1 kN (F_A / F_B above the capstan ratio ~1.48),
with mass-proportional damping alpha. The rope slips towards A and reaches a terminal velocity
at which the end tensions are constant (d'Alembert with the damping force alpha m v):

    N_A = F_A - m_A alpha v,   N_B = F_B + m_B alpha v,   N_A = R N_B,
    v = (F_A - R F_B) / (alpha (m_A + R m_B)),   R = prod_k (1 + mu s_k) / (1 - mu s_k)

(s_k = sin(theta_k / 2) at friction node k: the cable's bisector law; the chain tensions fall
by r_k at each node from A to B). The strain energy of a chain of current length l_c carrying
N_c is A L_c S_c^2 / (2E) with S_c = N_c / (A lam_c), lam_c = l_c / L_c from
N_c = E A (lam_c^2 - 1) lam_c / 2 (the cable's law; ~ N_c^2 l_c / (2 E A)).
"""
import math

import numpy as np
import pytest

from structure_fenicsx.sliding_cable import SlidingCableComponent
from structure_fenicsx.structure import Structure

E, A, RHO, MU = 1.13e11, 1.645e-4, 7850.0, 0.25
M, PHI, RADIUS, L_END = 8, math.pi / 2, 1.0, 1.0
F_A, F_B, M_END, ALPHA = 1600.0, 1000.0, 10.0, 20.0


def capstan_structure():
    """Path A, arc_0..arc_M (held), B; A moves along x, B along y only."""
    psi = np.linspace(0.0, PHI, M + 1)
    arc = np.stack([RADIUS * np.sin(psi), RADIUS * np.cos(psi), 0 * psi], axis=1)
    X = np.vstack([arc[0] - [L_END, 0, 0], arc, arc[-1] - [0, L_END, 0]])
    n = len(X)
    s = Structure(X)
    cab = s.add(SlidingCableComponent(list(range(n)), E=E, A=A, density=RHO, friction=MU))
    s.fix(list(range(1, n - 1)))
    s.fix([0], "yz")
    s.fix([n - 1], "xz")
    s.add_point_mass([0, n - 1], M_END)
    s.add_point_load([0], (-F_A, 0.0, 0.0))
    s.add_point_load([n - 1], (0.0, -F_B, 0.0))
    s.damping = ALPHA
    s.finalize()
    return s, cab


def chain_energy(N, l):
    """A L S^2 / (2E) of a chain of current length l [m] with tension N [N] (N > 0)."""
    lo, hi = 1.0, 1.1                      # N(lam) = E A (lam^2 - 1) lam / 2 is increasing
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if E * A * (mid * mid - 1) * mid / 2 < N else (lo, mid)
    lam = 0.5 * (lo + hi)
    S = N / (A * lam)
    return A * (l / lam) * S * S / (2 * E)


def analytic_strain_energy(s, x):
    """Terminal-velocity capstan tensions, chain by chain, and their elastic energy [J] at
    positions x (one segment per chain here)."""
    X = s.state.X
    d = np.diff(X, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    sk = np.sin(0.5 * np.arccos(np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)))
    r = (1 + MU * sk) / (1 - MU * sk)      # ratio N_c / N_c+1 at friction node c
    m3 = s.state.m.reshape(-1, 3)          # rope's lumped mass included
    mA, mB = m3[0, 0], m3[-1, 1]
    R = float(np.prod(r))
    v = (F_A - R * F_B) / (ALPHA * (mA + R * mB))
    NB = F_B + mB * ALPHA * v
    Nc = NB * np.concatenate([np.cumprod(r[::-1])[::-1], [1.0]])
    lc = np.linalg.norm(np.diff(x, axis=0), axis=1)
    return sum(chain_energy(N, l) for N, l in zip(Nc, lc)), v, Nc


@pytest.mark.parametrize("safety", [0.8, 0.4])
def test_slipping_capstan_strain_energy_and_balance(safety):
    s, cab = capstan_structure()
    dt = safety * s.stable_dt()[0]
    totals, works = [], []
    for k in range(int(1.0 / dt)):     # 1 s = 20 / alpha: transients decay as e^(-alpha t/2)
        s.step(dt)
        e = s.energies()
        totals.append(e["total"])
        works.append(e["external_work"])
    x_n = s.state.X + s.displacement() - dt * s.state.v.reshape(-1, 3)   # energies: t_n
    W_exact, v, Nc = analytic_strain_energy(s, x_n)
    # the rope really slips (~0.22 m through every node), at the terminal velocity, with the
    # capstan tensions; 2e-4: the elastic end-mass oscillation excited by the sudden loads has
    # decayed to e^(-alpha t / 2) ~ 5e-5 of the load
    assert np.all(np.abs(cab.cable.slipped_material) > 0.2)
    assert -s.state.v[0] == pytest.approx(v, rel=2e-4)
    cab.pull_displacement()                        # u_n+1 with its committed state
    assert cab.tension() == pytest.approx(Nc, rel=2e-4)
    # the strain energy reported for t_n is that of the rope's state at t_n (not the O(dt^2)
    # mix of u_n with the friction state of u_n+1: 3-7 x too large here); quadratic in the
    # tensions, so twice their tolerance, plus margin
    assert e["strain"] == pytest.approx(W_exact, rel=5e-4)
    # energy balance: kinetic + strain + damping and friction work - load work stays constant
    # (the friction work is booked with end-of-step tensions: an O(dt) error, 2-4e-4 here)
    err = np.abs(np.array(totals) - totals[0]).max()
    assert err <= 1e-3 * max(works)
    s.destroy()
