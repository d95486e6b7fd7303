"""Sphere-triangle contact: each physical contact once on shared edges and vertices, exact
force/moment transfer to the nodes of a moving triangle set, and a valid Verlet pair list."""
import math

import numpy as np
import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem

ROCK = ContactMaterial(1e7, 0.25, friction=0.4, restitution=0.6)
NET = ContactMaterial(1e7, 0.25)
H = 0.125  # grid spacing (binary exact, so "on the edge" is exact)


def grid_mesh(n=8, h=H, y=None):
    """Flat (x, z) grid of (2n)^2 squares, each split in two with alternating diagonals, so
    interior vertices are shared by 4 or 8 triangles; y(x, z) optional height function."""
    k = np.arange(-n, n + 1) * h
    X, Z = np.meshgrid(k, k, indexing="ij")
    Y = np.zeros_like(X) if y is None else y(X, Z)
    nodes = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    m = 2 * n + 1
    tris = []
    for i in range(2 * n):
        for j in range(2 * n):
            a, b, c, d = i * m + j, (i + 1) * m + j, (i + 1) * m + j + 1, i * m + j + 1
            if (i + j) % 2 == 0:
                tris += [[a, b, c], [a, c, d]]
            else:
                tris += [[a, b, d], [b, c, d]]
    return nodes, np.array(tris)


def single_triangle():
    return np.array([[-20.0, 0, -20.0], [20.0, 0, -20.0], [0.0, 0, 20.0]]), np.array([[0, 2, 1]])


def drop(nodes, tris, point, v=(0.0, -3.0, 0.0), w=(0.0, 0.0, 0.0), steps=2500, dt=2e-5):
    s = DemSystem(gravity=(0, -9.81, 0))
    r = 0.1
    s.add_rock(Cluster.sphere(r, density=2500.0), ROCK,
               position=(point[0], r + 1e-6, point[1]), velocity=v, angular_velocity=w)
    s.add_triangle_wall(nodes, tris, NET)
    F = np.empty((steps, 3))
    T = np.empty((steps, 3))
    for k in range(steps):
        s.step(dt)
        F[k], T[k] = s.rock_force(0)
    return s, F, T


@pytest.mark.parametrize("where,point", [
    ("shared axis edge", (0.0625, 0.0)),
    ("shared diagonal edge", (0.0625, 0.0625)),
    ("vertex of 8 triangles", (0.0, 0.0)),
    ("vertex of 4 triangles", (0.125, 0.0)),
    ("off-feature point", (0.0311, 0.0723)),
])
@pytest.mark.parametrize("oblique", [False, True])
def test_flat_mesh_equals_single_triangle(where, point, oblique):
    kw = dict(v=(1.5, -3.0, 0.7), w=(2.0, 0.0, -20.0)) if oblique else {}
    ref, F0, T0 = drop(*single_triangle(), point, **kw)
    s, F, T = drop(*grid_mesh(), point, **kw)
    scale = np.abs(F0).max()
    assert scale > 100.0                       # a real impact happened
    assert np.abs(F - F0).max() <= 1e-10 * scale
    assert np.abs(T - T0).max() <= 1e-10 * scale * 0.1
    assert np.allclose(s.velocities, ref.velocities, rtol=0, atol=1e-10)
    assert ref.velocities[0, 1] > 1.0          # it rebounded


def test_moving_triangles_forces_and_moments_balance():
    # a bumpy, moving surface hit by a spinning cluster; node forces must mirror the rock's
    nodes, tris = grid_mesh(n=6, h=0.1, y=lambda x, z: 0.05 * np.sin(3 * x) * np.cos(2 * z))
    rng = np.random.default_rng(1)
    vel = 0.5 * rng.standard_normal(nodes.shape)
    vel[:, 1] += 1.0
    cl = Cluster.from_spheres([[0, 0, 0], [0.15, 0.05, 0.0], [-0.1, 0.0, 0.12]],
                              [0.12, 0.1, 0.09], density=2500.0, resolution=60)
    s = DemSystem()
    s.add_rock(cl, ROCK, position=(0.05, 0.3, 0.02), velocity=(0.8, -4.0, -0.3),
               angular_velocity=(5.0, 3.0, -12.0))
    s.add_triangle_set(nodes, tris, NET, velocities=vel)
    x = nodes.copy()
    o = np.array([1.3, -2.1, 0.7])
    g = s.mass[0] * s.gravity if hasattr(s, "mass") else None
    dt = 2e-5
    worst_f = worst_m = 0.0
    fmax = 0.0
    multi = 0
    for k in range(3000):
        x = x + vel * dt
        s.set_triangle_nodes(x, vel)
        s.step(dt)
        f_nodes = s.triangle_node_forces()
        F, T = s.rock_force(0)
        Fc = F - s.mass[0] * s.gravity
        fmax = max(fmax, np.linalg.norm(Fc))
        # relative to the force, floored at 1e-6 of the peak so far: a contact whose dashpot
        # cancels its elastic force leaves round-off (1e-14 N) on both sides
        scale = max(np.linalg.norm(Fc), 1e-6 * fmax, 1e-30)
        if s.triangle_sets[0].n_contacts > 1:
            multi += 1
        worst_f = max(worst_f, np.linalg.norm(f_nodes.sum(axis=0) + Fc) / scale)
        m_nodes = np.cross(x - o, f_nodes).sum(axis=0)
        m_rock = T + np.cross(s.pos[0] - o, Fc)
        worst_m = max(worst_m, np.linalg.norm(m_nodes + m_rock) / (scale * 3.0))
    assert fmax > 100.0 and multi > 10
    assert worst_f < 1e-10, worst_f
    assert worst_m < 1e-10, worst_m


def test_verlet_pair_list_matches_rebuild_every_step():
    nodes, tris = grid_mesh(n=6, h=0.1, y=lambda x, z: 0.04 * np.cos(4 * x + z))
    vel = np.zeros_like(nodes)
    vel[:, 1] = 2.0 * np.cos(3 * nodes[:, 0])          # a waving surface
    cl = Cluster.from_spheres([[0, 0, 0], [0.15, 0.05, 0.0]], [0.1, 0.08], density=2500.0,
                              resolution=60)
    runs = []
    for skin in (None, 0.0):
        s = DemSystem()
        s.add_rock(cl, ROCK, position=(0.0, 0.25, 0.0), velocity=(2.0, -3.0, 1.0),
                   angular_velocity=(0, 10.0, 5.0))
        s.add_triangle_set(nodes, tris, NET, velocities=vel, skin=skin)
        x = nodes.copy()
        F = []
        for k in range(2500):
            x = x + vel * 2e-5
            s.set_triangle_nodes(x, vel)
            s.step(2e-5)
            F.append(s.rock_force(0)[0])
        runs.append((np.array(F), s.triangle_sets[0].n_rebuilds))
    (Fa, na), (Fb, nb) = runs
    assert nb == 2501 and na < nb / 5          # the skin really saves rebuilds
    assert np.abs(Fa - Fb).max() <= 1e-12 * np.abs(Fb).max()


def test_far_spheres_margin_keeps_every_contact():
    """Spheres with no triangle within r + 2 skin at a build may move 2 skin before the next
    (dem.contact_search.pair_list_valid).  A spinning dumbbell whose far sphere swings down
    onto the surface while the near one lifts off must see exactly the contacts of a run that
    rebuilds every step, with fewer builds than that run."""
    nodes, tris = grid_mesh(n=14, h=0.1)
    cl = Cluster.from_spheres([[0.0, 0.3, 0.0], [0.0, -0.3, 0.0]], [0.08, 0.08],
                              density=2500.0, resolution=40)
    runs = []
    for skin in (None, 0.0):
        s = DemSystem()
        s.add_rock(cl, ROCK, position=(0.0, 0.379, 0.0), velocity=(1.0, -1.0, 0.0),
                   angular_velocity=(0.0, 0.0, 60.0))
        s.add_triangle_wall(nodes, tris, NET, name="surface")
        if skin is not None:
            s.triangle_sets[0].skin = skin
        F = []
        for k in range(2500):
            s.step(2e-5)
            F.append(np.concatenate(s.rock_force(0)))
        runs.append((np.array(F), s.triangle_sets[0].n_rebuilds))
    (Fa, na), (Fb, nb) = runs
    hits = np.linalg.norm(Fb[:, :3] - cl.mass * np.array([0.0, -9.81, 0.0]), axis=1) > 1.0
    assert hits[:100].any() and hits[-1500:].any()        # contact early and late
    assert nb == 2501 and na < nb / 5
    assert np.abs(Fa - Fb).max() <= 1e-12 * np.abs(Fb).max()


def test_read_only_node_arrays_next_to_a_wall():
    """A read-only node array for the net beside a rigid wall (whose arrays are the set's
    own) steps like a writeable one: all sets go to the compiled step with one type."""
    nodes, tris = grid_mesh(n=4, h=0.125)
    F = []
    for writeable in (True, False):
        s = DemSystem()
        s.add_rock(Cluster.sphere(0.1, density=2500.0), ROCK, position=(0.01, 0.099, 0.02),
                   velocity=(0.0, -1.0, 0.0))
        s.add_triangle_set(nodes, tris, NET)
        s.add_triangle_wall(nodes + [0.0, -0.5, 0.0], tris, NET)
        x = nodes.copy()
        x.flags.writeable = writeable
        s.set_triangle_nodes(x)
        for _ in range(20):
            s.step(1e-5)
        F.append(s.rock_force(0)[0])
    assert np.abs(F[0][1]) > 1.0 and np.array_equal(F[0], F[1])


def test_step_calls_the_compiled_entry():
    """After its first step a system calls dem_step's compiled entry directly (not the
    dispatcher, which types the argument tuple anew on every call), also after a pair-list
    rebuild; if a Numba update removes the internals this relies on, the step still works
    through the dispatcher and this test says so."""
    from dem.system_step import dem_step
    nodes, tris = grid_mesh(n=4, h=0.125)
    s = DemSystem()
    s.add_rock(Cluster.sphere(0.1, density=2500.0), ROCK, position=(0.0, 0.2, 0.0),
               velocity=(0.0, -5.0, 0.0))
    s.add_triangle_set(nodes, tris, NET)
    for _ in range(3):
        s.step(1e-5)
    assert s._plan.fn is not dem_step
    builds = s.triangle_sets[0].n_rebuilds
    while s.triangle_sets[0].n_rebuilds == builds:
        s.step(1e-5)
    assert s._plan.fn is not dem_step


def test_fold_contact_is_continuous_from_flat_to_sharp():
    # the contact potential (dem.triangle_contact): a concave fold gives two face contacts
    # minus the saddle term on the fold edge, so a shallow fold acts like a flat surface and a
    # sharp V like two walls, with no angle threshold in between
    smooth = ContactMaterial(1e7, 0.25, friction=0.0, restitution=0.6)
    sphere = Cluster.sphere(0.1, density=2500.0)

    def peak(nodes, tris, y0, v):
        s = DemSystem(gravity=(0, 0, 0))
        s.add_rock(sphere, smooth, position=(0.3, y0, 0), velocity=(0, -v, 0))
        s.add_triangle_wall(nodes, tris, NET)
        fmax, saddles, nmax = 0.0, 0, 0
        for _ in range(2500):
            s.step(2e-5)
            fmax = max(fmax, np.linalg.norm(s.rock_force(0)[0]))
            saddles = max(saddles, s.triangle_sets[0].n_saddles)
            nmax = max(nmax, s.triangle_sets[0].n_contacts)
        assert abs(s.vel[0, 0]) < 1e-9 and abs(s.vel[0, 2]) < 1e-9 and s.vel[0, 1] > 1.0
        return fmax, saddles, nmax

    f_flat = peak(*single_triangle(), 0.1 + 1e-6, 3.0)[0]
    L = 5.0
    res = {}
    for deg in (1.0, 3.0, 45.0):
        a = math.radians(deg)
        nodes = np.array([[-L, 0, 0], [L, 0, 0], [0, L * math.sin(a), L * math.cos(a)],
                          [0, L * math.sin(a), -L * math.cos(a)]])
        res[deg] = peak(nodes, np.array([[0, 1, 2], [1, 0, 3]]), 0.1 / math.cos(a) + 1e-6, 3.0)
    for deg in (1.0, 3.0):
        assert res[deg][1] == 1                          # the fold edge is in reach
        assert res[deg][0] == pytest.approx(f_flat, rel=0.03)
    # 90-degree V: two separate contacts, no saddle; along each wall's normal the sphere moves
    # like a flat-wall impact at 3 cos 45 m/s (effective mass m / (2 cos^2 45) = m)
    assert res[45.0][1] == 0 and res[45.0][2] == 2
    f1 = peak(*single_triangle(), 0.1 + 1e-6, 3.0 * math.cos(math.radians(45)))[0]
    assert res[45.0][0] == pytest.approx(math.sqrt(2.0) * f1, rel=1e-4)


def test_funnel_contact_restitution_and_dissipation():
    """A sphere dropped into a shallow funnel (a mesh vertex pulled 5 mm down, the case whose
    per-term dashpots once fed a light net node): its contact has saddle terms, so it gets
    one dashpot for the whole surface, shared by its positive terms. It must rebound with the
    prescribed restitution like a flat impact (measured 0.60029 vs 0.59999), and the
    normal-dashpot dissipation must never decrease."""
    smooth = ContactMaterial(1e7, 0.25, friction=0.0, restitution=0.6)
    sphere = Cluster.sphere(0.1, density=2500.0)

    def drop_on(nodes, tris, y0):
        s = DemSystem(gravity=(0, 0, 0))
        s.add_rock(sphere, smooth, position=(0.0, y0, 0.0), velocity=(0, -3.0, 0))
        s.add_triangle_wall(nodes, tris, NET)
        ts = s.triangle_sets[0]
        last, saddles = 0.0, 0
        for _ in range(2500):
            s.step(2e-5)
            assert ts.dissipated_normal >= last - 1e-12
            last = ts.dissipated_normal
            saddles = max(saddles, ts.n_saddles)
        return s.vel[0, 1] / 3.0, saddles, last

    e_flat, _, _ = drop_on(*single_triangle(), 0.1 + 1e-6)
    nodes, tris = grid_mesh(n=4, h=0.125)
    centre = int(np.argmin(np.linalg.norm(nodes, axis=1)))
    nodes[centre, 1] = -0.005
    e_funnel, saddles, diss = drop_on(nodes, tris, 0.1 + 1e-6)
    assert saddles > 0 and diss > 0.0
    assert e_flat == pytest.approx(0.6, rel=0.01)
    assert e_funnel == pytest.approx(e_flat, rel=0.02), (e_funnel, e_flat)


def test_pocket_friction_like_one_contact():
    """A sphere landing obliquely and spinning (mu 0.4, e = 1) in a bowl of 1.5 cm triangles
    (7 saddle terms): the pocket's friction is one spring (dem.triangle_contact), so it books
    like a point contact. The incremental spring books negative dissipation in single steps
    while its stiffness grows with the overlap (the law's; 6.2e-4 J in a step on the flat
    mesh); subtracted saddle springs booked 60x that (3.8e-2 J), the one spring 4.4x (2.8e-3
    J). Bound: 10x the flat contact's. The rock's energy (kinetic + contact stored) never
    grows by more than the step's round-off of the Hertz contact (2.5e-5 measured)."""
    rough = ContactMaterial(1e7, 0.25, friction=0.4, restitution=1.0)
    sphere = Cluster.sphere(0.1, density=2500.0)

    def land_in(k):
        nodes, tris = grid_mesh(n=24, h=0.015)
        nodes[:, 1] = k * (nodes[:, 0] ** 2 + nodes[:, 2] ** 2)     # bowl, curvature 2k
        s = DemSystem(gravity=(0, 0, 0))
        s.add_rock(sphere, rough, position=(0.0, 0.1 + 1e-6, 0.0), velocity=(1.5, -3.0, 0.0),
                   angular_velocity=(0.0, 0.0, 20.0))
        s.add_triangle_wall(nodes, tris, NET)
        ts = s.triangle_sets[0]
        e0 = s.kinetic_energy()
        last, saddles, worst, rise = 0.0, 0, 0.0, 0.0
        for _ in range(1500):
            s.step(2e-5)
            worst = min(worst, ts.dissipated_friction - last)
            last = ts.dissipated_friction
            saddles = max(saddles, ts.n_saddles)
            rise = max(rise, (s.kinetic_energy() + ts.elastic_energy) / e0 - 1.0)
        return worst, saddles, last / e0, rise

    flat, _, _, _ = land_in(0.0)
    worst, saddles, lost, rise = land_in(3.0)
    assert saddles >= 4 and 0.1 < lost < 0.4, (saddles, lost)
    assert flat < 0.0 and worst >= 10.0 * flat, (worst, flat)
    assert rise < 1e-4, rise
