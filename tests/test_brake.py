"""Brake element: elastic-plastic truss law with a force plateau (structure_fenicsx.brake)."""
import numpy as np
import pytest

from structure_fenicsx.brake import Brake, return_map
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

E, A, L = 2.0e10, 1.0e-4, 2.0          # EA = 2e6 N, EA/L = 1e6 N/m
NP = 5.0e4                             # plateau force [N]: yields at 5 cm elongation


def one_element(**law):
    X = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0]])
    s = Structure(X)
    b = s.add(Brake(np.array([[0, 1]]), A=A, density=7850.0, name="brake",
                    law_params={"E": E, "plateau_force": NP, **law}))
    s.fix([0])
    s.finalize()
    return s, b


def pull_to(s, b, d):
    """Quasi-static: end node at elongation d [m], return mapping, axial force [N]."""
    s.state.u[3] = d
    b.after_step(0.0)
    return float(b.axial_force()[0])


def test_pull_plateau_dissipation_and_elastic_unloading():
    s, b = one_element()
    k = E * A / L
    path = np.linspace(0.0, 0.30, 301)
    N = [pull_to(s, b, d) for d in path]
    yielded = path > NP / k
    assert np.allclose(np.array(N)[~yielded], k * path[~yielded], rtol=1e-9)
    assert np.allclose(np.array(N)[yielded], NP, rtol=1e-9)          # the plateau
    dp = float(b.plastic_elongation()[0])
    assert dp == pytest.approx(0.30 - NP / k, rel=1e-9)
    assert b.dissipated() == pytest.approx(NP * dp, rel=0.01)
    # unloading: elastic, slope EA / L, no further plastic work
    w = b.dissipated()
    N1, N2 = pull_to(s, b, 0.29), pull_to(s, b, 0.27)
    assert (N1 - N2) / 0.02 == pytest.approx(k, rel=1e-6)
    assert b.dissipated() == w
    # strain energy: the elastic part only, E A L (e - e_p)^2 / 2
    b.pull_displacement()
    assert b.strain_energy() == pytest.approx(N2 ** 2 / (2 * k), rel=1e-9)
    s.destroy()


@pytest.mark.parametrize("kind", ["isotropic", "kinematic"])
def test_hardening(kind):
    H = 2.0e5                                  # N per unit plastic strain
    s, b = one_element(hardening=H, hardening_type=kind)
    k = E * A / L
    for d in np.linspace(0, 0.2, 201):
        N = pull_to(s, b, d)
    ep = float(b.plastic_elongation()[0]) / L
    assert N == pytest.approx(NP + H * ep, rel=1e-9)
    # reverse: elastic until the reversed yield force (isotropic: -(NP + H ep), kinematic: H ep - NP)
    rev = -(NP + H * ep) if kind == "isotropic" else H * ep - NP
    d_rev = 0.2 - (N - rev) / k
    assert pull_to(s, b, d_rev + 1e-6) == pytest.approx(rev + k * 1e-6, rel=1e-6)
    assert float(b.plastic_elongation()[0]) / L == pytest.approx(ep, rel=1e-12)
    assert pull_to(s, b, d_rev - 0.01) < rev            # flowing in compression, still hardening
    s.destroy()


def test_return_map_no_compression_slack_does_not_flow():
    e = np.array([-0.5, 0.2])
    ep, al, X = np.zeros(2), np.zeros(2), np.zeros(2)
    N, d = return_map(e, ep, al, X, 1.0, 0.1, 0.0, False, True)
    assert N[0] == 0.0 and d[0] == 0.0 and N[1] == pytest.approx(0.1)


def test_dynamic_pull_energy_balance():
    """A mass pulled by a constant load above the plateau through the explicit integrator:
    the plastic work is the plateau force times the plastic elongation, and kinetic + strain
    + plastic work = load work (balance to the scheme's O(dt^2): 2.7e-3 at half the stable
    step, 1.7e-4 at an eighth, measured)."""
    X = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0]])
    s = Structure(X)
    b = s.add(Brake(np.array([[0, 1]]), A=A, density=7850.0, law_params={"E": E, "plateau_force": NP}))
    s.fix([0])
    s.fix([1], "yz")
    s.add_point_mass([1], 50.0)
    s.add_point_load([1], (1.5 * NP, 0.0, 0.0))
    s.finalize()
    dt = 0.125 * s.stable_dt()[0]
    for _ in range(int(0.05 / dt)):
        s.step(dt)
    e = s.energies()
    dp = float(b.plastic_elongation()[0])
    assert dp > 0.05
    assert e["dissipated_by"]["brake"] == pytest.approx(NP * dp, rel=0.01)
    lhs = e["kinetic"] + e["strain"] + e["dissipated"]
    assert lhs == pytest.approx(e["external_work"], rel=1e-3)
    s.destroy()


def test_state_round_trip():
    s, b = one_element(hardening=1e5)
    for d in np.linspace(0, 0.2, 50):
        pull_to(s, b, d)
    st = b.get_state()
    assert set(st) == {"plastic_strain", "hardening_variable", "back_force", "plastic_work"}
    s2, b2 = one_element(hardening=1e5)
    b2.set_state(st)
    s2.state.u[:] = s.state.u
    assert b2.axial_force()[0] == b.axial_force()[0]
    assert b2.dissipated() == b.dissipated()
    s2.state.u[3] = 0.25
    s.state.u[3] = 0.25
    b.after_step(0.0); b2.after_step(0.0)
    assert np.array_equal(b2.plastic_elongation(), b.plastic_elongation())
    s.destroy(); s2.destroy()


def test_truss_refuses_plastic_law_and_brake_needs_one():
    with pytest.raises(ValueError, match="elastic-plastic"):
        Truss(np.array([[0, 1]]), A=A, density=7850.0, law="brake",
              law_params={"E": E, "plateau_force": NP})
    with pytest.raises(ValueError, match="needs an elastic-plastic law"):
        Brake(np.array([[0, 1]]), A=A, density=7850.0, law="linear", law_params={"E": E})


def test_sub_stepped_brakes_match_the_plain_step(tmp_path):
    """demos/brake_pressure.toml: the brake ropes' own step (1.4e-4 s) bound dt at 0.165 x the
    net's; sub-stepped (3 sub-steps, dt bound at 2x their step: 0.41 x the net's) the plastic
    work and the largest net displacement equal the plain run's at its own step to 0.2 %
    (0.07 % and 0.03 % measured), and the energy balance stays below 1e-3 (3.3e-4)."""
    import csv
    import json
    import os
    from coupling import cli
    demo = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "demos", "brake_pressure.toml")
    res = {}
    for mode in ("auto", "off"):
        out = tmp_path / mode
        assert cli.main(["run", demo, "--out", str(out), "--set", f'structure.sub_steps="{mode}"',
                         "--set", "output.plots=false"]) == 0
        s = json.load(open(out / "summary.json"))
        last = list(csv.DictReader(open(out / "energy.csv")))[-1]
        res[mode] = (float(last["plastic_work:brake_front"]), s["max_net_displacement"], s)
    sub, plain = res["auto"], res["off"]
    assert sub[2]["sub_steps"]["components"] == ["brake_front", "brake_back"]
    assert sub[2]["dt_over_net"] > 2 * plain[2]["dt_over_net"]
    assert plain[0] > 100.0                                 # the brakes yielded
    assert sub[0] == pytest.approx(plain[0], rel=2e-3)
    assert sub[1] == pytest.approx(plain[1], rel=2e-3)
    assert sub[2]["max_energy_balance_error"] < 1e-3
