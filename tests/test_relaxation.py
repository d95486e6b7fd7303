"""Dynamic relaxation under a stiffening law: a stable step as the tangent grows, a named stop
at the first non-finite residual.

A 1 m x 1 m orthotropic (Muensch-Reinhardt) membrane, stiff direction along x, is pulled in x
by dead loads on its right edge (left edge held in x, one corner in y, all nodes in z). The
law is linear in the Green-Lagrange strain, so the equilibrium is the homogeneous uniaxial
state S11 = Ex E11, S22 = 0:

    P11 = lam1 Ex (lam1^2 - 1) / 2   (1st Piola-Kirchhoff traction of the dead load),
    lam2^2 = 1 - 2 nu_yx E11,        E11 = (lam1^2 - 1) / 2,

which linear triangles represent exactly (consistent edge loads: half at the corners). At
lam1 = 1.4 the uniaxial tangent Ex (3 lam1^2 - 1)/2 is 2.4x the reference one, and the
dynamic overshoot of the suddenly applied load goes further: the step from the reference
state at the default safety 0.8 blows up within 50 steps.
"""
import re

import numpy as np
import pytest

from meshes.flat_net import rectangle
from structure_fenicsx.dynamic_relaxation import RelaxationDiverged, relax
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure

EX, EY, G, NU, T, RHO = 1.4e8, 0.23e8, 0.81e8, 0.05, 8.6e-3, 581.4
NU_YX = NU * EX / EY          # eq. 12, the paper's convention


def pulled_membrane(lam1, n=4):
    X, cells, _ = rectangle(n, n, 1.0, 1.0)
    s = Structure(X)
    s.add(Membrane(cells, thickness=T, density=RHO, Ex=EX, Ey=EY, G=G, nu_xy=NU))
    left = np.nonzero(X[:, 0] < 1e-9)[0]
    right = np.nonzero(X[:, 0] > 1 - 1e-9)[0]
    s.fix(left, "x")
    s.fix([0], "y")
    s.fix(np.arange(len(X)), "z")
    F = lam1 * EX * (lam1 ** 2 - 1) / 2 * T * 1.0            # P11 x reference edge area
    corner = (X[right, 1] < 1e-9) | (X[right, 1] > 1 - 1e-9)
    for i, w in zip(right, np.where(corner, 0.5, 1.0) / n):
        s.add_point_load([i], (F * w, 0.0, 0.0))
    s.finalize()
    return s, X


def test_stiffening_membrane_relaxes_to_the_uniaxial_state():
    lam1 = 1.4
    s, X = pulled_membrane(lam1)
    dt = 0.8 * s.stable_dt()[0]                    # the default time.safety
    ok, steps, res = relax(s, dt, tol=1e-8, max_steps=40000)
    assert ok and np.isfinite(res)
    assert s.relax_backoffs >= 1 and s.relax_dt < dt   # the step was unstable and was lowered
    lam2 = np.sqrt(1 - 2 * NU_YX * (lam1 ** 2 - 1) / 2)
    U = s.displacement()
    # tol 1e-8 of the largest nodal load: the residual strain is ~1e-8 (x a modest condition
    # number of the 4 x 4 mesh), far below 1e-6
    assert U[:, 0] == pytest.approx((lam1 - 1) * X[:, 0], abs=1e-6)
    assert U[:, 1] == pytest.approx((lam2 - 1) * X[:, 1], abs=1e-6)
    s.destroy()


def test_unstable_relaxation_stops_at_the_first_nonfinite_residual_naming_the_node():
    s, X = pulled_membrane(1.4)
    dt = 0.8 * s.stable_dt()[0]
    with pytest.raises(RelaxationDiverged) as err:
        relax(s, dt, tol=1e-8, max_steps=40000, adapt=False)   # no step control: blows up
    msg = str(err.value)
    m = re.search(r"non-finite residual force at step (\d+): node (\d+), ([xyz]) direction "
                  r"\(used by membrane\)", msg)
    assert m, msg
    step, node, comp = int(m.group(1)), int(m.group(2)), "xyz".index(m.group(3))
    assert step % 50 == 0 and step <= 1000          # at a residual check, long before the end
    assert 0 <= node < len(X) and s.free[3 * node + comp]    # a free dof of the mesh
    s.destroy()


def test_a_stable_relaxation_is_not_touched_by_the_step_control():
    """Small stretch (tangent +3 %): the same steps and state with and without the control."""
    runs = []
    for adapt in (True, False):
        s, X = pulled_membrane(1.01)
        dt = 0.8 * s.stable_dt()[0]
        ok, steps, res = relax(s, dt, tol=1e-8, max_steps=40000, adapt=adapt)
        assert ok
        runs.append((steps, res, s.displacement()))
        s.destroy()
    assert runs[0][0] == runs[1][0] and runs[0][1] == runs[1][1]
    assert np.array_equal(runs[0][2], runs[1][2])


def test_dead_load_reactions_are_reported_against_the_total_applied_load(capsys):
    """net_sag relaxed: weight + the 2 kN point load, as vectors; the supports' total differs
    from it by the sum of the residual forces on the free dofs, at most n_free x residual."""
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sim = Simulation(load_scene("demos/net_sag.toml", ["structure.relax=true"]), out=None)
    info = sim.prepare_structure()
    s = sim.structure
    n_free = int(s.free.sum())
    W = info["weight_N"]
    assert W > 0
    assert info["applied_load_N"] == pytest.approx([0.0, -(W + 2000.0), 0.0], rel=1e-12, abs=1e-9)
    R = np.array(info["reaction_N"])
    assert info["reaction_imbalance_N"] == pytest.approx(np.linalg.norm(R + info["applied_load_N"]))
    assert info["reaction_imbalance_N"] <= n_free * info["relax_residual_N"]
    line = capsys.readouterr().out
    assert "applied load (weight + point loads)" in line and "vs weight" not in line
    sim.destroy()


def _relaxed_net_sag(masses, tol=1e-10):
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sc = load_scene("demos/net_sag.toml", ["mesh.divisions=[8, 8]", "point_load.0.nodes=[40]",
                                           "structure.damping=0.0", "structure.relax=true",
                                           f"structure.relax_tolerance={tol}",
                                           f"structure.relax_masses={masses}"])
    sim = Simulation(sc, out=None)
    m0 = sim.structure.state.m.copy()
    info = sim.prepare_structure()
    return sim, info, m0


def test_tangent_masses_reach_the_unique_equilibrium_of_a_prestressed_net():
    """The equilibrium does not depend on the relaxation's masses: the pinned prestressed net
    under gravity and a point load (one equilibrium) relaxed with its true masses and with
    the tangent's masses, both to 1e-10 of the largest nodal load. The sag is 0.22 m; the
    two states agree to 1e-9 m (measured 1.9e-11 m), and the true masses are restored."""
    U = {}
    for masses in ("members", "tangent"):
        sim, info, m0 = _relaxed_net_sag(masses)
        assert info["relax_masses"] == ("true" if masses == "members" else "tangent")
        assert np.array_equal(sim.structure.state.m, m0)
        U[masses] = sim.structure.displacement()
        sim.destroy()
    assert np.abs(U["members"]).max() > 0.2
    assert np.abs(U["members"] - U["tangent"]).max() <= 1e-9


def test_tangent_masses_bound_the_highest_frequency_by_gershgorin():
    """m_i = _MARGIN (dt / 2 safety)^2 sum_j |K_ij| puts every eigenvalue of M^-1 K below
    (2 safety / dt)^2 / _MARGIN (Gershgorin), checked by the dense eigenvalues of the net's
    tangent at its sagged equilibrium (free dofs)."""
    from structure_fenicsx import dynamic_relaxation as dr
    sim, info, m0 = _relaxed_net_sag("tangent", tol=1e-6)
    s = sim.structure
    dt, safety = 1e-3, 0.8
    tm = dr._TangentMasses(s, s.state.m.copy(), dt, safety, switch_at=np.inf)
    tm.update(0)
    K = tm.K.J.convert("dense").getDenseArray()
    free = s.free
    m = s.state.m[free]
    A = K[np.ix_(free, free)] / np.sqrt(np.outer(m, m))        # M^-1/2 K M^-1/2
    lam = np.linalg.eigvalsh(0.5 * (A + A.T))
    bound = (2 * safety / dt) ** 2 / dr._MARGIN
    assert lam.max() <= bound * (1 + 1e-12)
    assert lam.max() >= 0.5 * bound             # and tight: the top mode is at 0.93 of it
    tm.destroy()
    sim.destroy()


def test_tangent_masses_are_given_up_when_they_overrun_their_budget():
    """The switch below `switch_at`; the masses from before the switch come back (at rest,
    named in structure.relax_masses) once the steps since the switch exceed _BUDGET_X x the
    steps to it, not before."""
    from structure_fenicsx import dynamic_relaxation as dr
    sim, info, m0 = _relaxed_net_sag("tangent", tol=1e-6)
    s = sim.structure
    s.relax_masses = "members"
    tm = dr._TangentMasses(s, s.state.m.copy(), 1e-3, 0.8, switch_at=1.0)
    m_before = s.state.m.copy()
    assert not tm.at_check(50, 2.0) and not tm.active               # above the switch
    assert tm.at_check(100, 0.9) and tm.active                      # the switch
    assert not np.array_equal(s.state.m, m_before)
    end = 100 + dr._BUDGET_X * 100
    assert not tm.at_check(end, 0.5) and tm.active                  # at the budget
    s.state.v[:] = 1.0
    assert tm.at_check(end + 50, 0.5) and not tm.active and tm.given_up
    assert np.array_equal(s.state.m, m_before) and not s.state.v.any()
    assert s.relax_masses == f"members (the tangent's over budget at step {end + 50})"
    assert not tm.at_check(10 ** 6, 1e-3)                          # no second switch
    tm.destroy()
    # with max_steps: also at most _BUDGET_SHARE x max_steps on these masses
    tm = dr._TangentMasses(s, s.state.m.copy(), 1e-3, 0.8, switch_at=1.0, max_steps=2000)
    assert tm.at_check(100, 0.9)
    share = 100 + int(dr._BUDGET_SHARE * 2000)
    assert share < 100 + dr._BUDGET_X * 100
    assert not tm.at_check(share, 0.5) and tm.at_check(share + 50, 0.5) and tm.given_up
    tm.destroy()
    sim.destroy()


def test_tangent_masses_are_given_up_after_repeated_back_offs():
    """Back-offs of the step on the tangent's masses: the third brings the masses from before
    the switch back (at rest) and says so; back-offs before the switch do not count."""
    from structure_fenicsx import dynamic_relaxation as dr
    sim, info, m0 = _relaxed_net_sag("tangent", tol=1e-6)
    s = sim.structure
    s.relax_masses = "members"
    tm = dr._TangentMasses(s, s.state.m.copy(), 1e-3, 0.8, switch_at=1.0)
    m_before = s.state.m.copy()
    tm.backed_off(10)                                             # before the switch
    assert tm.at_check(100, 0.9) and tm.active
    for k in range(1, dr._TANGENT_BACKOFFS):
        tm.backed_off(100 + k)
        assert tm.active
    tm.backed_off(200)
    assert not tm.active and tm.given_up and np.array_equal(s.state.m, m_before)
    assert s.relax_masses == f"members (the tangent's unstable {dr._TANGENT_BACKOFFS} times, at step 200)"
    tm.destroy()
    sim.destroy()
