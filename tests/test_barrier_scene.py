"""A small version of the attenuator barrier: the dead-load state (paper Fig. 8)."""
import os

import numpy as np

from coupling.scene import load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_dead_load_equilibrium_of_a_coarse_barrier(tmp_path):
    sc = load_scene(os.path.join(ROOT, "demos", "t092.toml"),
                    ["barrier.mesh_size=1.0", "barrier.net_hanging_length=10.0", "time.end=0.01"])
    sim = Simulation(sc, out=str(tmp_path))
    info = sim.prepare_structure()
    s = sim.structure
    # converged below the stated tolerance: residual <= tol x the largest applied nodal force
    from structure_fenicsx.dynamic_relaxation import residual_max
    f_max = np.abs(np.where(s.free, s.f_grav + s.f_load, 0.0)).max()
    assert residual_max(s) <= sc["structure"]["relax_tolerance"] * f_max
    # the supports carry the whole weight: net, posts, ropes, foot weights
    R = np.array(info["reaction_N"])
    W = s.total_mass() * 9.81
    assert abs(R[1] - W) <= 1e-3 * W and np.hypot(R[0], R[2]) <= 1e-3 * W
    assert s.total_mass() > 358.0 + 581.4 * 8.6e-3 * 18 * 10 * 0.99
    # every rope carries tension >= 0; the retention ropes hold the posts (> 0)
    comps = {c.name: c for c in s.components}
    for name in ("retention_ropes", "lateral_ropes"):
        assert np.all(comps[name].axial_force() >= 0.0)
    assert comps["retention_ropes"].axial_force().sum() > 1e3     # they hold the post heads back
    assert np.all(comps["posts"].axial_force() < 0.0)          # the posts are in compression
    # the sliding top rope: one tension per segment, taut, and the jump at every interior node
    # within its friction limit mu (N_a + N_b) sin(theta/2) (bisector rule, see sliding_cable)
    rope = comps["top_rope"]
    rope.pull_displacement()
    N = rope.tension()
    assert N.shape == (len(rope.path) - 1,) and np.all(N > 0)
    x = rope.x
    d = np.diff(x, axis=0)
    e = d / np.linalg.norm(d, axis=1)[:, None]
    cos_t = np.clip(np.einsum("ij,ij->i", e[:-1], e[1:]), -1, 1)
    sin_half = np.sqrt(0.5 * (1 - cos_t))
    limit = 0.25 * (N[:-1] + N[1:]) * sin_half
    assert np.all(np.abs(N[:-1] - N[1:]) <= limit + 1e-6 * N.max())
    assert os.path.exists(tmp_path / "deadload.npz")
    sim.destroy()


def test_mass_scaled_relaxation_reaches_the_same_kind_of_equilibrium(tmp_path):
    """structure.relax_mass_scaling and relax_masses: fewer steps with the member masses, fewer
    again with the tangent's (the net's pendulum swing no longer sets the count: measured
    26 150 / 14 000 / 3 600 steps), the true masses restored afterwards, and an equilibrium to
    the same tolerance with the supports carrying the weight."""
    sets = ["barrier.mesh_size=1.0", "barrier.net_hanging_length=10.0", "time.end=0.01",
            'structure.dead_load="relax"']
    runs = {}
    modes = {"false": ["structure.relax_mass_scaling=false"],
             "members": ["structure.relax_masses=members"], "tangent": []}
    for flag, extra in modes.items():
        sc = load_scene(os.path.join(ROOT, "demos", "t092.toml"), sets + extra)
        sim = Simulation(sc, out=str(tmp_path / flag))
        m0 = sim.structure.state.m.copy()
        info = sim.prepare_structure()
        s = sim.structure
        from structure_fenicsx.dynamic_relaxation import residual_max
        f_max = np.abs(np.where(s.free, s.f_grav + s.f_load, 0.0)).max()
        assert residual_max(s) <= sc["structure"]["relax_tolerance"] * f_max
        assert np.array_equal(s.state.m, m0)                      # true masses back
        W = s.total_mass() * 9.81
        assert abs(info["reaction_N"][1] - W) <= 1e-3 * W
        assert info["relax_masses"] == {"false": "true"}.get(flag, flag)
        runs[flag] = info["relax_steps"]
        sim.destroy()
    assert runs["members"] < 0.6 * runs["false"], runs
    assert runs["tangent"] < 0.5 * runs["members"], runs
