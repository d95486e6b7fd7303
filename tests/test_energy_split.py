"""Energy by component in energy.csv: the parts sum to the totals; rope friction = capstan work."""
import os

import numpy as np
import pytest

from coupling.outputs import ENERGY_COLUMNS, read_csv
from coupling.scene import load_scene
from coupling.simulation import Simulation
from structure_fenicsx.sliding_cable import SlidingCableComponent
from structure_fenicsx.structure import Structure

SCENE = """
[scene]
name = "split"
[time]
end = 0.12
[output]
interval = 0.002
xdmf = false
plots = {plots}
checkpoint_interval = 0.0
progress = false
[mesh]
generator = "rectangle"
size = [2.0, 2.0]
divisions = [8, 8]
origin = [-1.0, 0.0, -1.0]
[[membrane]]
name = "net"
group = "net"
prestress = [2.0e4, 2.0e4, 0.0]
[[sliding_cable]]
name = "edge_cable"
group = "line_u0"
friction = 0.3
unstretched_length = 1.999
[[truss]]
name = "brake"
group = "line_u1"
A = 1.0e-5
law = "brake"
law_params = {{ E = 1.0e11, plateau_force = 300.0 }}
no_compression = true
[[support]]
group = "edge_v0"
[[support]]
group = "edge_v1"
[structure]
damping = 2.0
[dem]
young = 1.0e6
friction = 0.4
[[rock]]
name = "sphere"
radius = 0.2
mass = 40.0
position = [0.1, 0.21, 0.05]
velocity = [0.5, -4.0, 0.0]
angular_velocity = [0.0, 0.0, 5.0]
"""

STRAIN = ("strain:", "strain_contacts")
DISSIP = ("dissipated_damping", "rope_friction:", "plastic_work:", "dissipated_contact_normal",
          "dissipated_contact_friction")


def _scene(tmp_path, plots=False):
    p = tmp_path / "split.toml"
    p.write_text(SCENE.format(plots="true" if plots else "false"))
    return load_scene(str(p))


def test_parts_sum_to_totals_to_round_off(tmp_path, monkeypatch):
    rows = []
    real_row, real_parts = Simulation._energy_row, Simulation._energy_parts

    def row(self, e_s, dem_e):
        cols, total = real_row(self, e_s, dem_e)
        rows.append([cols, real_parts(self, e_s, dem_e)])
        return cols, total

    monkeypatch.setattr(Simulation, "_energy_row", row)
    sim = Simulation(_scene(tmp_path, plots=True), out=str(tmp_path / "out"))
    names = sim.energy_part_names()
    assert names == ["strain:net", "strain:brake", "strain:edge_cable", "strain_contacts", "dissipated_damping",
                     "plastic_work:brake", "rope_friction:edge_cable", "dissipated_contact_normal",
                     "dissipated_contact_friction"]
    sim.run()
    strain_i = [i for i, n in enumerate(names) if n.startswith(STRAIN)]
    diss_i = [i for i, n in enumerate(names) if n.startswith(DISSIP)]
    assert len(strain_i) + len(diss_i) == len(names)
    last = None
    for cols, parts in rows:
        for total, idx in ((cols[2], strain_i), (cols[4], diss_i)):
            s = sum(parts[i] for i in idx)
            assert abs(s - total) <= 1e-12 * abs(total)
        last = dict(zip(names, parts))
    # every mechanism worked in this run (the test is not vacuous)
    for k in ("dissipated_damping", "rope_friction:edge_cable", "plastic_work:brake",
              "dissipated_contact_normal", "dissipated_contact_friction", "strain_contacts"):
        assert last[k] > 0, k
    # the CSV: the existing columns first, the parts after, summing to 10 significant digits
    e = read_csv(str(tmp_path / "out" / "energy.csv"))
    assert list(e)[:len(ENERGY_COLUMNS)] == ENERGY_COLUMNS and list(e)[len(ENERGY_COLUMNS):] == names
    for j in range(len(e["t"])):
        for total, pre in (("strain", STRAIN), ("dissipated", DISSIP)):
            s = sum(e[n][j] for n in names if n.startswith(pre))
            assert s == pytest.approx(e[total][j], rel=1e-9, abs=1e-9 * max(abs(x) for x in e[total]))
    assert os.path.exists(tmp_path / "out" / "energy_budget.png")
    sim.destroy()


def test_budget_stack_meets_the_supplied_energy():
    """energy_budget.png's series: with a closed balance (here a rock's kinetic energy and
    released potential energy ending as structure kinetic, strain and damping), the stacked
    parts equal the initial energy plus the energy supplied at every time."""
    from coupling.plots import budget_series
    e = {"t": [0.0, 1.0], "kinetic_rocks": [1.0, 0.0], "kinetic_structure": [0.0, 0.5],
         "strain": [0.0, 0.2], "gravity_potential": [0.0, -0.7], "dissipated": [0.0, 1.0],
         "external_work": [0.0, 0.0], "balance_error": [0.0, 0.0],
         "strain:net": [0.0, 0.2], "dissipated_damping": [0.0, 1.0]}
    t, parts, supplied = budget_series(e)
    stack = sum(v for _, v in parts)
    # stacked energy = initial energy + supplied (work + potential released) when balanced
    assert np.allclose(stack, stack[0] + supplied)


def capstan(mu=0.25, m_heavy=30.0, m_light=10.0, slip=0.4):
    """A rope over one fixed friction node, both ends hanging straight down (wrap angle pi),
    the ends carrying m_heavy and m_light (held sideways). The heavy side slips down.
    Returns (structure, cable, light-end rise [m], analytic T_light / (m_light g))."""
    X = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, -3.0, 0.0]])
    s = Structure(X)
    s.gravity = np.array([0.0, -9.81, 0.0])
    cab = s.add(SlidingCableComponent([0, 1, 2], E=1.0e10, A=1.0e-4, density=1.0, friction=mu,
                                      name="rope"))
    s.fix([1])
    s.fix([0, 2], "xz")
    s.add_point_mass([0, 2], [m_heavy, m_light])
    s.finalize()
    # start in the slipping motion: each side's unstretched rope set so that its tension is
    # the analytic one (EA lam (lam^2 - 1) / 2 = T), so no start-up transient biases the work
    r = (1 + mu) / (1 - mu)
    g = 9.81
    a = g * (m_heavy - r * m_light) / (m_heavy + r * m_light)
    T2 = m_light * (g + a)
    Lc = []
    for T, l in ((r * T2, 1.0), (T2, 3.0)):
        lam = 1.0 + T / 1.0e6
        for _ in range(50):                  # Newton on EA lam (lam^2 - 1) / 2 = T
            lam -= (1.0e6 * lam * (lam * lam - 1) / 2 - T) / (1.0e6 * (3 * lam * lam - 1) / 2)
        Lc.append(l / lam)
    cab.set_state({"Lc": np.array(Lc)})
    dt = 0.5 * s.stable_dt()[0]
    while s.displacement()[2, 1] < slip:
        s.step(dt)
    return s, cab, float(s.displacement()[2, 1])


def test_capstan_rope_friction_equals_analytic_work():
    """Bisector rule, wrap pi at one node: slipping, T_heavy = r T_light with
    r = (1 + mu) / (1 - mu); the system accelerates at a = g (m1 - r m2) / (m1 + r m2), so
    T_light = m2 (g + a) and the friction work is (r - 1) T_light times the slipped length."""
    mu, m1, m2, g = 0.25, 30.0, 10.0, 9.81
    s, cab, rise = capstan(mu, m1, m2)
    r = (1 + mu) / (1 - mu)
    a = g * (m1 - r * m2) / (m1 + r * m2)
    T2 = m2 * (g + a)
    slipped = float(cab.cable.slipped_material[0])        # rope passed towards the heavy side (node 0)
    W = (r - 1.0) * T2 * slipped
    e = s.energies()
    assert slipped == pytest.approx(rise, rel=2e-3)       # minus the rope's stretch change
    # the friction work up to the last return mapping (the state of the slip measured here)
    assert cab.dissipated() == pytest.approx(W, rel=2e-3)     # measured 1.7e-4
    # energies() reports t_n, the last step's start: without that step's friction work
    assert e["dissipated_by"]["rope"] == cab.dissipated_at_step_start()
    s.destroy()
