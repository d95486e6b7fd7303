"""The dead load of the coarse T092 barrier by the static solve (structure.dead_load)."""
import os

import numpy as np
import pytest

from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COARSE = ["barrier.mesh_size=1.0", "barrier.net_hanging_length=10.0", "time.end=0.01"]


def dead_load(method, extra=()):
    sc = load_scene(os.path.join(ROOT, "demos", "t092.toml"),
                    COARSE + [f'structure.dead_load="{method}"'] + list(extra))
    sim = Simulation(sc, out=None)
    info = sim.prepare_structure()
    return sim, info


def test_static_dead_load_of_the_frictionless_barrier_is_an_equilibrium():
    """Trusses without compression, the membrane and the sliding cable (frictionless here:
    no path dependence) from the unstressed mesh: the supports carry the weight to 1e-6, no
    free dof keeps more than 1e-6 of the largest nodal weight, the no-compression members
    carry no compression, and the state lies below the reference in potential energy."""
    sim, info = dead_load("static", ["sliding_cable.0.friction=0.0", "structure.static_tolerance=1e-8"])
    s = sim.structure
    assert info["method"] == "static"
    R, W = np.asarray(info["reaction_N"]), info["weight_N"]
    assert abs(np.linalg.norm(R) - W) <= 1e-6 * W
    f_max = np.abs(s.f_grav).max()
    assert info["residual_N"] <= 1e-6 * f_max
    for c in s.components:
        if getattr(c, "no_compression", False) and hasattr(c, "axial_force"):
            assert c.axial_force().min() >= -1e-9 * max(1.0, c.axial_force().max())
    assert np.isfinite(info["potential_energy_J"]) and info["potential_energy_J"] < 0.0
    sim.destroy()


def test_static_dead_load_with_friction():
    """With the rope's friction (mu = 0.25): the stick/slip state is brought to its fixed
    point (at least one friction update), and the supports carry the weight to 1e-6."""
    sim, info = dead_load("static")
    W = info["weight_N"]
    assert info["method"] == "static" and info["friction_iterations"] >= 1
    assert abs(np.linalg.norm(info["reaction_N"]) - W) <= 1e-6 * W
    sim.destroy()


def test_unknown_dead_load_method_is_a_scene_error():
    with pytest.raises(SceneError, match="dead_load"):
        load_scene(os.path.join(ROOT, "demos", "t092.toml"), ['structure.dead_load="newton"'])


def test_polished_dead_load_equals_the_tight_relaxation():
    """Where both find the same equilibrium: relaxation to 1e-5 then the static solve
    ("polish" from 1e-5) lands on the state a 1e-9 relaxation reaches: displacements equal
    to 1e-6 m (measured ~2e-11 m), reactions = weight to 1e-6 for both. Frictionless rope
    (the friction state would make the two paths differ at ~1e-6 m)."""
    fr = ["sliding_cable.0.friction=0.0"]
    a, ia = dead_load("polish", fr + ["structure.polish_from=1e-5"])
    b, ib = dead_load("relax", fr + ["structure.relax_tolerance=1e-9"])
    assert ia["method"] == "relax+static" and ib["method"] == "relax"
    assert 0.0 < ia["polish_shift_m"] < 1e-3
    Ua, Ub = a.structure.displacement(), b.structure.displacement()
    assert np.abs(Ua).max() > 0.01
    assert np.abs(Ua - Ub).max() <= 1e-6
    for info in (ia, ib):
        W = info["weight_N"]
        assert abs(np.linalg.norm(info["reaction_N"]) - W) <= 1e-6 * W
    a.destroy()
    b.destroy()


def test_default_dead_load_is_relaxation_then_static_solve():
    """The default ("polish" from 1e-3) with the rope's friction: the relaxation stops at
    1e-3 of the largest nodal load and the static solve closes the equilibrium (residual
    <= static_tolerance-sized, far below the relaxation's 1e-5 target), the supports carry
    the weight to 1e-6, and the state is the 1e-5 relaxation's equilibrium up to the
    friction state's path dependence (measured 0.13 mm apart, potential energy 4e-7
    relative; the T092 net's nearby equilibria lie centimetres apart)."""
    a, ia = dead_load("polish")
    b, ib = dead_load("relax")
    s = a.structure
    f_max = np.abs(np.where(s.free, s.f_grav + s.f_load, 0.0)).max()
    assert ia["method"] == "relax+static" and ib["method"] == "relax"
    assert ia["relax_residual_N"] <= 1e-3 * f_max and ia["relax_steps"] < ib["relax_steps"]
    assert ia["residual_N"] <= 1e-6 * f_max < ib["relax_residual_N"]
    W = ia["weight_N"]
    assert abs(np.linalg.norm(ia["reaction_N"]) - W) <= 1e-6 * W
    assert np.abs(s.displacement() - b.structure.displacement()).max() <= 1e-3
    assert abs(ia["potential_energy_J"] - ib["potential_energy_J"]) <= 1e-5 * abs(ib["potential_energy_J"])
    a.destroy()
    b.destroy()


def test_failed_polish_relaxes_on_as_if_not_tried(monkeypatch):
    """A static solve that fails within its budget (here forced: one iteration for the first
    equilibrium) puts the relaxed state back, and the same relaxation goes on: the same steps
    and the same dead load as `dead_load = "relax"`, bit for bit, with the reason recorded."""
    from coupling import static_dead_load
    monkeypatch.setattr(static_dead_load, "POLISH_FIRST", 1)
    a, ia = dead_load("polish")
    b, ib = dead_load("relax")
    assert ia["method"] == "relax" and "static polish failed" in ia["static_failure"]
    assert ia["relax_steps"] == ib["relax_steps"]
    assert np.array_equal(a.structure.displacement(), b.structure.displacement())
    a.destroy()
    b.destroy()
