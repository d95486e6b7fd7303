"""Newton (SNES) static solve with the UFL tangent: equals dynamic relaxation, closes the
equilibrium, matches an analytic bar, refuses components without a tangent."""
import os
import runpy

import numpy as np
import pytest

from meshes.flat_net import rectangle, node_at
from structure_fenicsx import static_solver
from structure_fenicsx.dynamic_relaxation import relax
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

HERE = os.path.dirname(os.path.abspath(__file__))
NET = dict(thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30)


def sagging_net(n=8, **kw):
    X, cells, edge = rectangle(n, n, 4.0, 4.0)
    s = Structure(X)
    s.add(Membrane(cells, **NET, direction=(1.0, 0.0, 0.0), prestress=(1e4, 1e4, 0.0), **kw))
    s.fix(edge)
    s.gravity = np.array([0.0, 0.0, -9.81])
    s.finalize()
    return s


def test_snes_equals_dynamic_relaxation_on_sagging_net():
    s1 = sagging_net()
    ok, its, res = static_solver.solve(s1, tol=1e-10, max_it=50)
    assert ok and its < 50
    U1 = s1.displacement()
    W = s1.total_mass() * 9.81
    R = s1.reactions()
    assert abs(R[2] - W) <= 1e-8 * W and np.abs(R[:2]).max() <= 1e-8 * W
    s2 = sagging_net()
    ok2, steps, _ = relax(s2, 0.8 * s2.stable_dt()[0], tol=1e-10, max_steps=20000)
    assert ok2
    U2 = s2.displacement()
    assert 0.05 < -U1[:, 2].min() < 0.2                    # a real sag (7.6 cm)
    assert np.abs(U1 - U2).max() <= 1e-6 * np.abs(U1).max()
    s1.destroy(); s2.destroy()


def test_newton_that_runs_out_falls_back_to_the_regularised_solve():
    """Newton cut to 3 iterations per line search does not converge on the sagging net
    (9-13 iterations needed); without a budget the regularised solve then takes over (22
    iterations measured) and reaches the same equilibrium as the full Newton solve (1e-8
    relative)."""
    s1, s2 = sagging_net(), sagging_net()
    ok, _, _ = static_solver.solve(s1, tol=1e-10, max_it=50)
    solver = static_solver.StaticSolver(s2)
    try:
        ok2, its, _ = solver.solve(tol=1e-10, max_it=3)
        assert ok and ok2 and solver.calls[0][0] == "regularised" and solver.calls[0][1] >= 1
    finally:
        solver.destroy()
    U1, U2 = s1.displacement(), s2.displacement()
    assert np.abs(U1 - U2).max() <= 1e-8 * np.abs(U1).max()
    s1.destroy(); s2.destroy()


def test_snes_wrinkling_net_with_slack_ropes_equilibrium():
    """Corner-pinned net with wrinkling, hung from tension-only ropes (unstressed at rest: zero
    tangent there) and a point load: converges; reactions = weight + load; ropes in tension."""
    X, cells, _ = rectangle(8, 6, 3.0, 2.5)
    mids = [node_at(X, p) for p in ((1.5, 0, 0), (1.5, 2.5, 0), (0, 1.25, 0), (3.0, 1.25, 0))]
    Xall = np.vstack([X, X[mids] + np.array([0.0, 0.0, 1.0])])    # anchors above: the ropes hold
    ropes = np.array([[mids[i], len(X) + i] for i in range(4)])
    corners = [node_at(X, p) for p in ((0, 0, 0), (3, 0, 0), (0, 2.5, 0), (3, 2.5, 0))]
    s = Structure(Xall)
    net = s.add(Membrane(cells, **NET, direction=(1, 0.2, 0), prestress=(2e4, 1e4, 0), wrinkling=True))
    rope = s.add(Truss(ropes, E=1.1e11, A=1.16e-4, density=7850, no_compression=True, name="ropes"))
    s.fix(corners)
    s.fix(np.arange(len(X), len(Xall)))
    s.gravity = np.array([0.0, 0.0, -9.81])
    s.add_point_load([node_at(X, (1.2, 1.0, 0))], (0.0, 0.0, -300.0))
    s.finalize()
    ok, its, res = static_solver.solve(s, tol=1e-10, max_it=300)
    assert ok                                   # measured: about 105 iterations (hard: stiff slack ropes)
    total = s.total_mass() * 9.81 + 300.0
    assert abs(s.reactions()[2] - total) <= 1e-8 * total
    assert (rope.axial_force() > 0).all()
    net.pull_displacement()
    S, _ = net.stress_tensor()
    w = np.linalg.eigvalsh(S[:, :2, :2])
    assert w[:, 0].min() >= -1e-10 * w[:, 1].max()
    s.destroy()


def test_single_bar_analytic():
    """A bar pulled by F: E A (l^2 - L^2)/(2 L^2) l / L = F (Green-Lagrange bar), to 1e-12."""
    L, F, E, A = 2.0, 3e5, 2.1e11, 1e-4
    X = np.array([[0.0, 0.0, 0.0], [L, 0.0, 0.0]])
    s = Structure(X)
    s.add(Truss(np.array([[0, 1]]), E=E, A=A, density=7850.0))
    s.fix([0])
    s.fix([1], "yz")
    s.add_point_load([1], (F, 0.0, 0.0))
    s.finalize()
    ok, its, _ = static_solver.solve(s, tol=1e-13)
    l = L + s.displacement()[1, 0]
    assert ok and its <= 8                                   # Newton: a handful of iterations
    assert E * A * (l ** 2 - L ** 2) / (2 * L ** 2) * l / L == pytest.approx(F, rel=1e-12)
    s.destroy()


def test_refuses_component_without_tangent():
    s = sagging_net(n=2)

    class Custom:
        name = "cable"
    s.components.append(Custom())
    with pytest.raises(NotImplementedError, match="cable"):
        static_solver.solve(s)
    s.components.pop()
    s.destroy()


def test_custom_material_demo():
    """The demo's user law: equilibrium (reactions = weight + load) and a softer law sags more;
    dynamic relaxation and Newton agree."""
    demo = runpy.run_path(os.path.join(HERE, "..", "demos", "custom_material.py"))
    soft = demo["run"](n=6, mu=1e6)
    stiff = demo["run"](n=6, mu=4e6)
    newton = demo["run"](n=6, mu=1e6, static=True)
    for r in (soft, stiff, newton):
        assert r["converged"]
        assert abs(r["reaction_z_N"] - r["weight_plus_load_N"]) <= 1e-3 * r["weight_plus_load_N"]
    assert soft["sag_m"] > 1.2 * stiff["sag_m"] > 0.05
    assert newton["sag_m"] == pytest.approx(soft["sag_m"], rel=1e-4)


def test_custom_material_demo_on_the_sphere_on_net_scene(tmp_path):
    """The demo's law runs the coupled scene; a net 25x softer than the SPIDER data (neo-Hookean
    mu = 2e6 Pa, small-strain E = 6e6 Pa) deflects more under the same sphere than the
    built-in Münsch-Reinhardt net."""
    import runpy
    demo = runpy.run_path(os.path.join(HERE, "..", "demos", "custom_material.py"))
    soft = demo["run_sphere_on_net"](mu=2e6, end=0.35, divisions=8, out=str(tmp_path / "soft"),
                                     extra=["output.xdmf=false"])
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sc = load_scene(os.path.join(HERE, "..", "demos", "sphere_on_net.toml"),
                    ["time.end=0.35", "mesh.divisions=[8,8]", "output.plots=false", "output.xdmf=false"])
    sim = Simulation(sc, out=str(tmp_path / "mr"))
    stiff = sim.run(progress=False)
    sim.destroy()
    assert soft["steps"] > 100 and soft["stopped"] is None
    assert soft["max_net_displacement"] > 1.2 * stiff["max_net_displacement"]


def test_scene_law_file_and_errors(tmp_path):
    from coupling.scene import SceneError, load_scene
    from coupling.simulation import Simulation
    path = os.path.join(HERE, "..", "demos", "custom_material.toml")
    sim = Simulation(load_scene(path, ["time.end=0.01", "mesh.divisions=[4,4]"]), out=None, allow_code=True)
    assert sim.structure.components[0].law.name == "user_neo_hookean"
    sim.destroy()
    with pytest.raises(SceneError, match="law_params when law"):
        Simulation(load_scene(path, ["membrane.0.Ex=1e6"]), out=None, allow_code=True)
    with pytest.raises(SceneError, match="unknown membrane law 'nope'"):
        Simulation(load_scene(path, ["membrane.0.law=\"nope\""]), out=None, allow_code=True)
