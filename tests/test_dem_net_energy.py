"""Energy conservation of the sphere - triangle-set contact on a DEFORMING net.

With restitution 1 and no friction the contact force must be minus the gradient of a
potential that is a continuous function of the rock position and the node positions; then the
only energy error left is the integrator's, which falls like dt^2.  The feature-ownership rules
used before (dominance, 10-degree coplanar faces) switched contacts on and off at finite
overlap while the net formed a pocket around the sphere: +24 / +105 / +86 J of 800 J at
dt = 2.7e-4 / 1e-4 / 3e-5 s in the coupled test below, and the same kind of error in the pure
DEM mass-spring toy (49 / 6 / 51 J).
"""
import os

import numpy as np
import pytest

from dem.cluster import Cluster
from dem.hertz_mindlin import ContactMaterial
from dem.system import DemSystem
from meshes.flat_net import rectangle_groups

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
E_ROCK = 0.5 * 100.0 * 4.0 ** 2          # 800 J: 100 kg at 4 m/s


def grid(n=16, size=4.0):
    """The demo net's triangulation: (n x n) squares of a size x size square in the x-z plane."""
    nodes, groups = rectangle_groups((size, size), (n, n), origin=(-size / 2, 0.0, -size / 2))
    return nodes, groups["net"][1]


# ---------------------------------------------------------------- coupled (structure + DEM)
def coupled_energy_error(dt, t_end=0.3):
    """The sphere_on_net demo with gravity off, e = 1, mu = 0, E_DE = 1e7: largest |net
    (kinetic + strain) + rock (kinetic) + contact elastic - initial| over the run (J)."""
    pytest.importorskip("dolfinx")
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    import tempfile
    sc = load_scene(SCENE, [f"time.end={t_end}", "dem.restitution=1.0", "dem.friction=0.0",
                            "output.plots=false", "output.xdmf=false", "gravity.vector=[0,0,0]",
                            "rock.0.position=[0.1,0.35,0.05]", "rock.0.velocity=[0,-4,0]",
                            "dem.young=1e7", f"time.dt={dt}", "coupling.subcycles=1"])
    with tempfile.TemporaryDirectory() as out:
        sim = Simulation(sc, out=out)
        try:
            s, dem, itf = sim.structure, sim.dem, sim.interface
            x_old, v_old = [a.copy() for a in itf.pull()]
            f_avg = np.zeros((len(itf.nodes), 3))
            E0 = dem.energy_balance()
            worst = 0.0
            work = 0.0
            for step in range(sim.n_steps):
                s.step(sim.dt)
                if step % 5 == 0:
                    e = s.energies()
                    d = dem.energy_balance()
                    struct = e["kinetic"] + e["strain"] + e["gravity_potential"] + e["dissipated"]
                    rock = d["kinetic"] + d["potential"] + d["elastic"] - E0["kinetic"] - \
                        E0["potential"]
                    worst = max(worst, abs(struct + rock))
                    work = max(work, abs(e["interface_work"]))
                sim._dem_advance(x_old, v_old, f_avg, sim.dt, 1)
        finally:
            sim.destroy()
    assert work > 50.0            # the net really took energy from the rock
    return worst


def test_coupled_sphere_on_net_conserves_energy():
    err = {dt: coupled_energy_error(dt) for dt in (2.7e-4, 1e-4)}
    # measured with the continuous contact potential: 0.09 J and 0.01 J (0.0012 % of 800 J)
    assert err[2.7e-4] <= 0.01 * E_ROCK, err
    assert err[1e-4] <= 0.01 * E_ROCK, err
    # the integrator's error: second order in dt (ratio 7.3 expected, 9.6 measured)
    assert err[1e-4] < err[2.7e-4] / 3.0, err


# ---------------------------------------------------------------- pure DEM: mass-spring net
def spring_net_energy_error(dt, t_end=0.3, T0=3000.0, k=2e5, m_node=0.5, v0=4.0):
    """A pinned, prestressed mass-spring net (springs on the triangle edges, tension
    T0 + k (L - L0)) with the demo's triangulation, leapfrogged in NumPy with the coupling's
    staggering (nodes to t_n+1 with the contact forces of t_n, then the DEM step); a 0.3 m,
    100 kg sphere hits it at v0 and the net forms a pocket around it (overlaps of cm against
    0.25 m triangles, several faces / edges / vertices in reach at once).
    Returns (largest |energy - initial| (J) at the integer times, most saddle terms at once)."""
    X0, tris = grid()
    e = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]),
                          axis=1), axis=0)
    L0 = np.linalg.norm(X0[e[:, 1]] - X0[e[:, 0]], axis=1)
    fixed = (np.abs(X0[:, 0]) > 1.999) | (np.abs(X0[:, 2]) > 1.999)

    def internal(x):
        d = x[e[:, 1]] - x[e[:, 0]]
        L = np.linalg.norm(d, axis=1)
        T = T0 + k * (L - L0)
        f = np.zeros_like(x)
        np.add.at(f, e[:, 0], (T / L)[:, None] * d)
        np.add.at(f, e[:, 1], -(T / L)[:, None] * d)
        f[fixed] = 0.0
        return f, float(np.sum(T0 * (L - L0) + 0.5 * k * (L - L0) ** 2))

    s = DemSystem(gravity=(0, 0, 0))
    s.add_rock(Cluster.sphere(0.3, mass=100.0),
               ContactMaterial(1e7, 0.25, friction=0.0, restitution=1.0),
               position=(0.1, 0.301, 0.05), velocity=(0.0, -v0, 0.0))
    s.add_triangle_set(X0, tris, ContactMaterial(1e7, 0.25))
    ts = s.triangle_sets[0]
    x = X0.copy()
    v = np.zeros_like(x)
    fc = np.zeros_like(x)
    E0 = 0.5 * 100.0 * v0 ** 2
    worst = 0.0
    saddles = 0
    for n in range(int(round(t_end / dt))):
        fi, P = internal(x)
        v_new = v + dt * (fi + fc) / m_node
        v_new[fixed] = 0.0
        if n > 0:     # energy at t_n: the net's kinetic energy from the mean half-step velocity
            vm = 0.5 * (v + v_new)
            E = 0.5 * m_node * np.sum(vm ** 2) + P + s.kinetic_energy() + ts.elastic_energy
            worst = max(worst, abs(E - E0))
        v = v_new
        x = x + dt * v
        s.set_triangle_nodes(x, v)
        s.step(dt)
        fc = ts.node_force.copy()
        saddles = max(saddles, getattr(ts, "n_saddles", 0))
    assert s.vel[0, 1] > 0.5 * v0          # it rebounded (most energy back in the rock)
    return worst, saddles


def test_spring_net_pocket_conserves_energy():
    # measured: 0.035 / 0.0059 / 0.0005 J at 2.7e-4 / 1e-4 / 3e-5 s (the leapfrog's O(dt^2)
    # shadow-energy oscillation); the old rules: 49 / 6 / 51 J.  Tolerances: 0.02 % of 800 J,
    # about 5x the measured error at the coarsest step, and second-order convergence.
    runs = {dt: spring_net_energy_error(dt) for dt in (2.7e-4, 1e-4)}
    err = {dt: r[0] for dt, r in runs.items()}
    assert err[2.7e-4] <= 2e-4 * E_ROCK, err
    assert err[1e-4] <= 2e-4 * E_ROCK, err
    assert err[1e-4] < err[2.7e-4] / 3.0, err
    assert runs[1e-4][1] > 0        # the pocket had saddle terms (several features in reach)


# ---------------------------------------------------------------- the potential itself
def contact_state(c, X, tris):
    """(U (J), force on the rock (3,), forces on the nodes (n,3)) for a resting sphere at c."""
    s = DemSystem(gravity=(0, 0, 0))
    s.add_rock(Cluster.sphere(0.3, mass=100.0),
               ContactMaterial(1e7, 0.25, friction=0.0, restitution=1.0), position=c)
    s.add_triangle_set(X, tris, ContactMaterial(1e7, 0.25))
    s.step(1e-12)                           # moves the rock by ~1e-20 m
    return s.triangle_sets[0].elastic_energy, s.rock_force(0)[0], s.triangle_node_forces().copy()


def crumpled_pocket(seed, depth=0.12, amp=0.03):
    X, tris = grid()
    rng = np.random.default_rng(seed)
    r2 = X[:, 0] ** 2 + X[:, 2] ** 2
    X[:, 1] = -depth * np.exp(-r2 / (2 * 0.35 ** 2)) + amp * rng.standard_normal(len(X)) * (r2 < 1)
    return X, tris


def test_force_is_the_gradient_of_a_continuous_potential():
    """Along a path in (rock position, node positions) through a crumpled pocket, the work of
    the contact forces equals minus the change of the contact energy step by step (a
    potential that jumps when a feature is dropped or re-admitted fails this at once), and
    the forces are its gradient (central differences)."""
    Xa, tris = crumpled_pocket(1)
    Xb, _ = crumpled_pocket(2)
    ca = np.array([-0.25, 0.2, -0.15])
    cb = np.array([0.3, 0.17, 0.2])
    n = 600
    U = np.empty(n + 1)
    W = 0.0
    worst = 0.0
    prev = None
    umax = 0.0
    for i in range(n + 1):
        a = i / n
        c = (1 - a) * ca + a * cb
        X = (1 - a) * Xa + a * Xb
        U[i], F, f = contact_state(c, X, tris)
        umax = max(umax, U[i])
        if prev is not None:
            c0, X0, F0, f0 = prev
            dW = 0.5 * (F + F0) @ (c - c0) + np.sum(0.5 * (f + f0) * (X - X0))
            W += dW
            worst = max(worst, abs(U[i] - U[i - 1] + dW))
        prev = (c, X, F, f)
    assert umax > 5.0                          # a real contact, overlaps of a few cm
    print("largest step mismatch", worst, "J; largest contact energy", umax, "J")
    assert worst <= 1e-4 * umax, (worst, umax)   # trapezoid error only (no jumps)
    assert abs(U[-1] - U[0] + W) <= 1e-3 * umax
    # central differences at a point of the path with several contact terms
    c = 0.5 * (ca + cb)
    X = 0.5 * (Xa + Xb)
    U0, F, f = contact_state(c, X, tris)
    h = 1e-6
    g = np.array([(contact_state(c + h * e, X, tris)[0] - contact_state(c - h * e, X, tris)[0])
                  / (2 * h) for e in np.eye(3)])
    assert np.allclose(-g, F, rtol=0, atol=1e-5 * np.abs(F).max())
    for node in np.argsort(-np.linalg.norm(f, axis=1))[:4]:
        for k in range(3):
            Xp = X.copy()
            Xm = X.copy()
            Xp[node, k] += h
            Xm[node, k] -= h
            gk = (contact_state(c, Xp, tris)[0] - contact_state(c, Xm, tris)[0]) / (2 * h)
            assert abs(-gk - f[node, k]) <= 1e-5 * np.abs(F).max()
