"""Rocks that start in contact: a shallow overlap is booked as contact energy in the first
energy row (against a plane, a rigid triangle wall, the net and another rock alike), so the
run's energy balance holds from its first row; a deep one (more than
checks.max_initial_overlap of the sphere radius) is refused as a scene error."""
import csv
import math

import pytest

from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation

E, NU, R, M = 1.0e6, 0.25, 0.3, 100.0
DELTA = 0.01          # initial overlap [m], 1/30 of the radius
HEAD = f"""
[time]
end = 0.05
[output]
interval = 0.001
xdmf = false
plots = false
checkpoint_interval = 0.0
[dem]
young = {E}
poisson = {NU}
"""
ROCK = """
[[rock]]
name = "{name}"
radius = {r}
mass = {m}
position = {pos}
"""
SCENES = {
    # rigid plane: E* = E / (1 - nu^2), R* = R
    "plane": (HEAD + ROCK.format(name="a", r=R, m=M, pos=f"[0.0, {R - DELTA}, 0.0]") +
              '[[wall]]\ntype = "plane"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n', E / (1 - NU ** 2), R),
    # rigid triangle wall (the same contact law as a plane)
    "triangle wall": (HEAD + ROCK.format(name="a", r=R, m=M, pos=f"[0.1, {R - DELTA}, 0.05]") +
                      '[mesh]\ngenerator = "rectangle"\nsize = [2.0, 2.0]\ndivisions = [2, 2]\n'
                      'origin = [-1.0, 0.0, -1.0]\n[[wall]]\ntype = "triangles"\ngroup = "net"\n',
                      E / (1 - NU ** 2), R),
    # the net (rigid for the contact law, structure.contact_young = inf)
    "net": (HEAD + ROCK.format(name="a", r=R, m=M, pos=f"[0.1, {R - DELTA}, 0.05]") +
            '[mesh]\ngenerator = "rectangle"\nsize = [4.0, 4.0]\ndivisions = [8, 8]\norigin = [-2.0, 0.0, -2.0]\n'
            '[[membrane]]\ngroup = "net"\nprestress = [2.0e4, 2.0e4, 0.0]\n[[support]]\ngroup = "boundary"\n'
            '[gravity]\nvector = [0.0, 0.0, 0.0]\n', E / (1 - NU ** 2), R),
    # two equal rocks in free space: E* = E / (2 (1 - nu^2)), R* = R / 2
    "rock": (HEAD.replace("[dem]", "[gravity]\nvector = [0.0, 0.0, 0.0]\n[dem]") +
             ROCK.format(name="a", r=R, m=M, pos="[0.0, 0.0, 0.0]") +
             ROCK.format(name="b", r=R, m=M, pos=f"[{2 * R - DELTA}, 0.0, 0.0]"), E / (2 * (1 - NU ** 2)), R / 2),
}


def run_scene(tmp_path, text, sets=()):
    p = tmp_path / "s.toml"
    p.write_text(text)
    sim = Simulation(load_scene(str(p), sets), out=str(tmp_path / "out"))
    try:
        summary = sim.run(progress=False)
    finally:
        sim.destroy()
    with open(tmp_path / "out" / "energy.csv") as f:
        rows = list(csv.DictReader(f))
    return summary, rows


@pytest.mark.parametrize("what", list(SCENES))
def test_shallow_initial_overlap_is_booked_as_contact_energy(tmp_path, what):
    """First energy row: strain = the Hertz energy 8/15 E* sqrt(R*) delta^(5/2) of the initial
    overlap (to 1e-6: the row is printed with 10 digits); the run then keeps its balance
    within 2 % of the energy in motion (measured: 0.02 % on the rigid walls, 0.4 % between
    the rocks, 1.1 % on the light, deformable net, where the weak coupling's step error shows),
    far from the +100 % at the first step that stopped the runs without a net when the
    initial contact energy was missing from the first row."""
    text, e_star, r_star = SCENES[what]
    summary, rows = run_scene(tmp_path, text)
    hertz = 8.0 / 15.0 * e_star * math.sqrt(r_star) * DELTA ** 2.5
    assert float(rows[0]["strain"]) == pytest.approx(hertz, rel=1e-6)
    assert summary["stopped"] is None
    assert summary["max_energy_balance_error"] < 0.02
    assert max(abs(float(r["balance_error"])) for r in rows) < 0.02


@pytest.mark.parametrize("what", list(SCENES))
def test_deep_initial_overlap_is_refused_at_the_threshold(tmp_path, what):
    """0.4 R deep passes, 0.6 R deep is refused naming [[rock]] 0.position; raising
    checks.max_initial_overlap to 0.7 accepts it."""
    text, _, _ = SCENES[what]

    def at(depth):
        t = text.replace(f"{R - DELTA}", f"{R - depth}") if what != "rock" else \
            text.replace(f"{2 * R - DELTA}", f"{2 * R - depth}")
        p = tmp_path / f"s{depth}.toml"
        p.write_text(t)
        return str(p)

    def build(path, sets=()):
        sim = Simulation(load_scene(path, sets), out=None)
        sim.destroy()

    build(at(0.4 * R))
    with pytest.raises(SceneError, match=r"\[\[rock\]\] 0\.position: the rock starts 0\.18 m inside .*0\.60 of its "
                                         r"sphere radius"):
        build(at(0.6 * R))
    build(at(0.6 * R), ["checks.max_initial_overlap=0.7"])
