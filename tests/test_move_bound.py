"""The node-move bound that spares the DEM's Verlet check a pass over the nodes: the
structure reports its largest node step exactly, and a DEM run given honest bounds is
bit-identical to one that checks every node (the pair lists are sorted, so rebuilding at
other steps cannot change a sum)."""
import numpy as np
from mpi4py import MPI

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem
from meshes.flat_net import rectangle, rectangle_groups
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure

ROCK = ContactMaterial(1e7, 0.25, friction=0.4, restitution=0.6)
NET = ContactMaterial(1e7, 0.25)


def _run(hint, steps=3000, dt=2e-5):
    nodes, groups = rectangle_groups((2.0, 2.0), (20, 20), origin=(-1.0, 0.0, -1.0))
    tris = groups["net"][1]
    s = DemSystem(gravity=(0, -9.81, 0))
    cl = Cluster.from_spheres([[0, 0, 0], [0.15, 0.05, 0.0], [-0.1, 0.0, 0.12]],
                              [0.12, 0.1, 0.09], density=2500.0, resolution=40)
    s.add_rock(cl, ROCK, position=(0.05, 0.25, 0.02), velocity=(0.8, -3.0, -0.3),
               angular_velocity=(5.0, 3.0, -12.0))
    x = nodes.copy()
    v = np.zeros_like(x)
    s.add_triangle_set(x, tris, NET, velocities=v)
    ts = s.triangle_sets[0]
    w = 2 * np.pi * 15.0                  # fast 3 cm waves: the bound forces rebuilds
    phase = 3.0 * nodes[:, 0]
    F = np.empty((steps, 3))
    for n in range(steps):
        t = (n + 1) * dt
        x_prev = x.copy()
        x[:, 1] = 0.03 * np.sin(w * t + phase)
        v[:, 1] = 0.03 * w * np.cos(w * t + phase)
        move = float(np.linalg.norm(x - x_prev, axis=1).max()) if hint else None
        s.set_triangle_nodes(x, v, max_move=move)
        s.step(dt)
        F[n] = s.rock_force(0)[0]
    return F, ts.n_rebuilds, s


def test_honest_bounds_give_bit_identical_results():
    F0, r0, s0 = _run(hint=False)
    F1, r1, s1 = _run(hint=True)
    assert np.abs(F0).max() > 100.0                    # a real impact on the moving surface
    assert r1 >= r0 and r1 > 1                         # the bound is conservative
    assert np.array_equal(F0, F1)
    assert np.array_equal(s0.pos, s1.pos) and np.array_equal(s0.vel, s1.vel)


def test_a_step_without_bound_after_bounded_rebuilds_checks_afresh():
    """The first step without a bound after bounded ones checks the nodes against the last
    build's.  Here the surface moves 0.5 m away (bounded steps, a rebuild with no pairs) and
    comes back unbounded to where it was at the first build: a check against that first
    build's nodes would see no motion and miss the contact."""
    nodes, groups = rectangle_groups((1.0, 1.0), (10, 10), origin=(-0.5, 0.0, -0.5))
    s = DemSystem(gravity=(0, 0, 0))
    s.add_rock(Cluster.sphere(0.1, density=2500.0), ROCK, position=(0.01, 0.099, 0.02))
    x = nodes.copy()
    s.add_triangle_set(x, groups["net"][1], NET)
    s.set_triangle_nodes(x)
    s.step(1e-5)                                      # first build, unbounded: contact
    assert s.triangle_sets[0].n_contacts == 1
    for k in range(5):                                # away, bounded: rebuilt, no pairs
        x[:, 1] -= 0.1
        s.set_triangle_nodes(x, max_move=0.1)
        s.step(1e-5)
    assert s.triangle_sets[0].n_contacts == 0 and s.triangle_sets[0].pairs[1].size == 0
    builds = s.triangle_sets[0].n_rebuilds
    x[:] = nodes                                      # back, no bound
    s.set_triangle_nodes(x)
    s.step(1e-5)
    assert s.triangle_sets[0].n_rebuilds == builds + 1
    assert s.triangle_sets[0].n_contacts == 1 and s.rock_force(0)[0][1] > 0.0


def test_structure_reports_its_largest_node_step():
    X, cells, edge = rectangle(6, 6, 1.0, 1.0)
    s = Structure(X, MPI.COMM_WORLD)
    s.add(Membrane(cells, 8.6e-3, 581.4, 0.23e8, 1.40e8, 0.81e8, 0.3, prestress=(1e4, 1e4, 0)))
    s.fix(edge)
    s.gravity = np.array([0.0, 0.0, -9.81])
    s.finalize()
    dt = 0.5 * s.stable_dt()[0]
    for _ in range(50):
        u0 = s.displacement().copy()
        s.step(dt)
        true = float(np.linalg.norm(s.displacement() - u0, axis=1).max())
        assert true > 0.0
        assert abs(s.max_node_step - true) <= 1e-9 * true
    s.destroy()
