"""Contact laws: the registry, the scene key, the linear spring-dashpot law against its
analytic contact (sphere on a plane, on a triangle wall, two spheres), and a toy law defined
here, registered through the public registry and run from a scene."""
import csv
import math

import numba
import numpy as np
import pytest

from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation
from dem import Cluster, ContactMaterial, DemSystem, contact_laws
from dem.contact_laws.coulomb_spring import coulomb_spring
from dem.contact_laws.linear_spring_dashpot import LinearSpringDashpot, damping_ratio

KN, E_R, R, M, V0 = 1.0e6, 0.5, 0.1, 10.0, 2.0     # N/m, -, m, kg, m/s


def analytic(ms):
    """(duration s, peak force N) of the linear spring-dashpot contact of effective mass ms
    at approach speed V0: delta = V0/wd exp(-a t) sin(wd t), a = xi w0; the force
    k delta + c delta' peaks where delta''' = 0, at t* = (3 acos(xi) - pi) / wd."""
    xi = damping_ratio(E_R)
    w0 = math.sqrt(KN / ms)
    wd = w0 * math.sqrt(1.0 - xi * xi)
    a = xi * w0
    t = (3.0 * math.acos(xi) - math.pi) / wd
    d = V0 / wd * math.exp(-a * t) * math.sin(wd * t)
    v = V0 / wd * math.exp(-a * t) * (wd * math.cos(wd * t) - a * math.sin(wd * t))
    return math.pi / wd, KN * d + 2.0 * xi * math.sqrt(ms * KN) * v


def bounce(kind, n_per_contact, phase=0.3):
    """(restitution, duration, peak force) of one normal impact at V0 with gravity off, the
    contact resolved by n_per_contact steps; kind: plane, triangles (a rigid triangle wall)
    or spheres (two equal rocks, head on, each at V0 / 2); the contact starts `phase` of a
    step after a step."""
    s = DemSystem(gravity=(0, 0, 0), law=LinearSpringDashpot(normal_stiffness=KN))
    rock = ContactMaterial(1e7, 0.25, friction=0.3, restitution=E_R)
    ms = M / 2 if kind == "spheres" else M
    T, _ = analytic(ms)
    dt = T / n_per_contact
    gap = (7.0 + phase) * V0 * dt
    if kind == "spheres":
        s.add_rock(Cluster.sphere(R, mass=M), rock, position=(0, R + gap / 2, 0),
                   velocity=(0, -V0 / 2, 0))
        s.add_rock(Cluster.sphere(R, mass=M), rock, position=(0, -R - gap / 2, 0),
                   velocity=(0, V0 / 2, 0))
    else:
        s.add_rock(Cluster.sphere(R, mass=M), rock, position=(0, R + gap, 0),
                   velocity=(0, -V0, 0))
        wall = ContactMaterial(math.inf, 0.25)
        if kind == "plane":
            s.add_plane((0, 0, 0), (0, 1, 0), wall)
        else:
            x = np.array([[-1.0, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]])
            s.add_triangle_wall(x, np.array([[0, 2, 1], [0, 3, 2]]), wall)

    def gap_now():
        p = s.positions
        return p[0, 1] - p[1, 1] - 2 * R if kind == "spheres" else p[0, 1] - R

    fmax, g_old, t_end = 0.0, gap_now(), None
    for _ in range(3 * n_per_contact):
        s.step(dt)
        g = gap_now()
        fmax = max(fmax, s.rock_force(0)[0][1])
        if t_end is None and g_old <= 0.0 < g:
            t_end = s.time - dt * g / (g - g_old)   # separation, interpolated in the step
        g_old = g
    v_rel = s.velocities[0, 1] - (s.velocities[1, 1] if kind == "spheres" else 0.0)
    return v_rel / V0, t_end - gap / V0, fmax


@pytest.mark.parametrize("kind", ["plane", "triangles", "spheres"])
def test_linear_law_matches_the_damped_oscillator(kind):
    """Restitution exactly e, duration pi/omega_d and the analytic peak force, up to the
    explicit step's first-order error (the dashpot sees the half-step velocity; the contact
    starts between two steps, and its first force, c V0 at any overlap, acts for a whole
    step): each relative error below 1.2 dt/T at 50 and at 200 steps per contact T/dt
    (measured over the start's phase in the step: |e| <= 0.75, duration -0.34, peak force
    -0.37..1.02 dt/T), and over three times smaller at 200 (the phase kept)."""
    T, F = analytic(M / 2 if kind == "spheres" else M)
    errs = []
    for n in (50, 200):
        e, t, f = bounce(kind, n)
        err = np.array([e / E_R - 1.0, t / T - 1.0, f / F - 1.0])
        assert np.all(np.abs(err) < 1.2 / n), (n, err)
        errs.append(np.abs(err))
    assert np.all(errs[1] < errs[0] / 3.0)


def test_linear_law_friction_caps_at_coulomb():
    """A rock sliding on a plane under gravity: the tangential spring saturates at mu F_n, so
    the sliding rock decelerates at mu g (kinetic friction) until it rolls."""
    s = DemSystem(law=LinearSpringDashpot(normal_stiffness=KN))
    s.add_rock(Cluster.sphere(R, mass=M), ContactMaterial(1e7, 0.25, friction=0.3, restitution=E_R),
               position=(0, R - M * 9.81 / KN, 0), velocity=(1.0, 0, 0))
    s.add_plane((0, 0, 0), (0, 1, 0), ContactMaterial(math.inf, 0.25))
    dt = 1e-4
    for _ in range(200):                      # settle the normal contact, start sliding
        s.step(dt)
    v0 = s.velocities[0, 0]
    for _ in range(100):
        s.step(dt)
    decel = (v0 - s.velocities[0, 0]) / (100 * dt)
    assert decel == pytest.approx(0.3 * 9.81, rel=0.02)


def test_registry_lists_and_refuses():
    assert {"hertz_mindlin", "linear_spring_dashpot"} <= set(contact_laws.names())
    with pytest.raises(ValueError, match="known: .*hertz_mindlin.*linear_spring_dashpot"):
        contact_laws.get("no_such_law")
    with pytest.raises(ValueError, match="normal_stiffness"):
        contact_laws.create("linear_spring_dashpot", {})
    with pytest.raises(ValueError, match="takes no parameters"):
        contact_laws.create("hertz_mindlin", {"k": 1.0})


def test_default_law_uses_the_module_kernels():
    """The default law's kernels are the modules' own (compiled once, cached on disk)."""
    from dem import system_step, walls
    k = DemSystem().law.kernels
    assert k.dem_step is system_step.dem_step and k.plane_contacts is walls.plane_contacts


def test_another_laws_kernels_have_code_names_of_their_own():
    """A law's kernel copies must not share the default kernels' code names (with them, a
    freshly installed process ran the default law's plane contact differently after a
    custom law's copies compiled in it: dem.contact_laws.kernels)."""
    default = DemSystem().law.kernels
    linear = LinearSpringDashpot(normal_stiffness=1e5).kernels
    names = [k.py_func.__code__.co_name for k in (*default, *linear)]
    assert len(set(names)) == len(names), names
    for d, c in zip(default, linear):
        assert c.py_func.__code__.co_qualname != d.py_func.__code__.co_qualname
        assert c.py_func.__code__.co_code == d.py_func.__code__.co_code     # the same formula


# ---- a toy law through the public registry: a frictionless linear spring, no dashpot
@numba.njit
def _toy_elastic(delta, R, par):
    return par[0] * delta


@numba.njit
def _toy_energy(fe, delta, R, par):
    return 0.5 * fe * delta


@numba.njit
def _toy_damped(fe, delta, rate, R, ms, par):
    return fe


@numba.njit
def _toy_has_dashpot(par):
    return False


@numba.njit
def _toy_patch(F, rate, R, ms, par):
    return 0.0


@numba.njit
def _toy_tangential(fn, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par, dt):
    return coulomb_spring(fn, 1.0, vt0, vt1, vt2, n0, n1, n2, xi, 0.0, dt)


@numba.njit
def _toy_force(delta, rate, vt0, vt1, vt2, n0, n1, n2, xi, R, ms, par, dt):
    fe = _toy_elastic(delta, R, par)
    f0, f1, f2, d_t, e_t = _toy_tangential(fe, delta, R, vt0, vt1, vt2, n0, n1, n2, xi, par, dt)
    return fe, f0, f1, f2, 0.0, d_t, _toy_energy(fe, delta, R, par) + e_t


class ToyLaw(contact_laws.ContactLaw):
    name = "toy"
    n_params = 1
    functions = contact_laws.LawFunctions(_toy_force, _toy_elastic, _toy_energy, _toy_damped,
                                          _toy_has_dashpot, _toy_patch, _toy_tangential)

    def __init__(self, stiffness=1e5):
        self.k = contact_laws.finite_positive(stiffness, "stiffness")

    def pair_params(self, m1, m2):
        return [self.k]

    def contact_duration(self, m1, m2, R, ms, speed):
        return math.pi * math.sqrt(ms / self.k)

    def peak_stiffness(self, m1, m2, R, ms, speed):
        return self.k


SCENE = """
[time]
end = 0.3
dt = 1.0e-4
[gravity]
vector = [0.0, 0.0, 0.0]
[output]
interval = 0.002
xdmf = false
plots = false
checkpoint_interval = 0.0
[dem]
law = "{law}"
law_params = {{ stiffness = 2.0e5 }}
[[rock]]
name = "ball"
radius = 0.1
mass = 5.0
position = [0.0, 0.2, 0.0]
velocity = [0.0, -1.0, 0.0]
[[wall]]
type = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
"""


def test_toy_law_registered_runs_a_scene(tmp_path):
    """[dem] law = "toy": the sphere bounces off the plane elastically (rebound speed = impact
    speed to 1e-4, the symplectic step conserves the spring's energy to O(dt^2)), and its
    deepest point is the spring's amplitude v sqrt(m/k) (22.4 mm; to 2 %: rocks.csv rows
    every 2 ms sample the 0.5 ms around the bottom, cos(2 pi 1 ms / 31 ms) = 0.98)."""
    contact_laws.register(ToyLaw)
    p = tmp_path / "s.toml"
    p.write_text(SCENE.format(law="toy"))
    sim = Simulation(load_scene(str(p)), out=str(tmp_path / "out"))
    try:
        summary = sim.run(progress=False)
    finally:
        sim.destroy()
    assert summary["stopped"] is None
    with open(tmp_path / "out" / "rocks.csv") as f:
        rows = list(csv.DictReader(f))
    vy = float(rows[-1]["vy"])
    assert vy == pytest.approx(1.0, rel=1e-4)
    ymin = min(float(r["y"]) for r in rows)
    assert 0.1 - ymin == pytest.approx(1.0 * math.sqrt(5.0 / 2.0e5), rel=0.02)


def test_unknown_law_is_one_scene_error(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENE.format(law="nope"))
    with pytest.raises(SceneError) as e:
        Simulation(load_scene(str(p)), out=None)
    msg = str(e.value)
    assert "\n" not in msg and "[dem].law" in msg and "hertz_mindlin" in msg, msg


def test_bad_law_params_is_one_scene_error(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENE.format(law="linear_spring_dashpot"))     # stiffness: not its parameter
    with pytest.raises(SceneError) as e:
        Simulation(load_scene(str(p)), out=None)
    msg = str(e.value)
    assert "\n" not in msg and "[dem].law_params" in msg and "stiffness" in msg, msg
