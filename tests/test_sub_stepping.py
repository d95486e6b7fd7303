"""Sub-steps of the sliding cable and of trusses inside a structure step
(structure_fenicsx.sub_stepping).

A prestressed zig-zag rope (the stiff, light part) carried by soft hangers (the slow part) at
its interior nodes: the rope's own stable step is ~6x below the hangers' (their own mass). The
rope is a sliding cable or a chain of truss elements (the same axial force at the start).
"""
import math
import os
import re

import numpy as np
import pytest

from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation
from structure_fenicsx.sliding_cable import SlidingCable, SlidingCableComponent
from structure_fenicsx.structure import Structure
from structure_fenicsx.truss import Truss

N_SEG = 8           # rope segments of 0.5 m
M_NODE = 5.0        # kg at each interior rope node


def rope_on_hangers(supports=True, gravity=False, friction=0.0, kind="cable"):
    """Rope nodes 0..N_SEG along x (ends 0 and N_SEG held, prestressed to 33 kN, held in its
    zig-zag by constant point loads; without supports no loads either), a soft hanger from each interior
    node to a node 1 m below (held), a point mass at each interior node; a velocity kick.
    kind "cable": a sliding cable; "truss": N_SEG truss elements (no compression)."""
    n = N_SEG + 1
    # a zig-zag path (0.15 m up and down): the rope turns at every node, so friction holds it
    top = np.column_stack([0.5 * np.arange(n), 0.15 * (-1.0) ** np.arange(n), np.zeros(n)])
    low = top[1:-1] - [0.0, 1.0, 0.0]
    s = Structure(np.vstack([top, low]))
    inner = np.arange(1, n - 1)
    rope = dict(E=1.13e11, A=1.645e-4, density=7850.0, friction=friction, prestress=2e8)
    if kind == "cable":
        s.add(SlidingCableComponent(np.arange(n), name="rope", **rope))
    else:
        s.add(Truss(np.column_stack([np.arange(n - 1), np.arange(1, n)]), E=rope["E"], A=rope["A"],
                    density=rope["density"], prestress=rope["prestress"], no_compression=True, name="rope"))
    if supports:
        # point loads that hold the prestressed zig-zag in equilibrium at the start
        rope["rho"], rope["mu"] = rope.pop("density"), rope.pop("friction")
        s.add_point_load(inner, SlidingCable(top, **rope).internal_force(top)[1:-1])
    s.add(Truss(np.column_stack([inner, n + np.arange(len(inner))]), E=2e6, A=1e-4, density=100.0,
                name="hangers"))
    s.add_point_mass(inner, M_NODE)
    if supports:
        s.fix([0, n - 1])
        s.fix(n + np.arange(len(inner)))
    if gravity:
        s.gravity = np.array([0.0, -9.81, 0.0])
    s.finalize()
    rng = np.random.default_rng(3)
    v3 = s.state.v.reshape(-1, 3)
    v3[inner] = rng.normal(0.0, 1.0, (len(inner), 3)) * [0.1, 0.2, 0.1]
    if not supports:
        v3[n:] = rng.normal(0.0, 0.05, (len(inner), 3))
    s.state.v[:] *= s.free
    return s


def limits(s):
    dt, per = s.stable_dt()
    return per["rope"], per["hangers"]


def run(s, dt, steps, n=1):
    if n > 1:
        s.sub_step([c for c in s.components if c.name == "rope"], n)
    e0 = None
    worst = 0.0
    for _ in range(steps):
        s.step(dt)
        e = s.energies()
        if e0 is None:
            e0, scale = e["total"], e["kinetic"] + e["strain"]
        worst = max(worst, abs(e["total"] - e0) / scale)
    return worst


KINDS = pytest.mark.parametrize("kind", ["cable", "truss"])


@KINDS
def test_rope_is_the_fast_part(kind):
    s = rope_on_hangers(kind=kind)
    rope, hangers = limits(s)
    assert hangers > 4 * rope


@KINDS
def test_sub_steps_stable_where_one_step_is_not(kind):
    """At 3.2x the rope's stable step (4 sub-steps of 0.8 of it) over 0.3 s the sub-stepped
    run keeps the energy balance of the plain step at the sub-step (cable: equal to 5 %, 3e-3
    measured); the plain step at that dt blows up. The truss chain's own step counts its own
    mass only (the plain step holds to ~3x of it with the 5 kg point masses): at 6.4x in 8
    sub-steps, not above the plain step's balance by more than 5 % (0.021 against 0.022
    measured: the scale, the start's kinetic energy, lacks the cable's 116 J of prestress
    energy)."""
    rope, hangers = limits(rope_on_hangers(kind=kind))
    mult, n = (3.2, 4) if kind == "cable" else (6.4, 8)
    dt = mult * rope
    assert dt < 0.8 * hangers
    steps = int(0.3 / dt)
    worst = run(rope_on_hangers(kind=kind), dt, steps, n=n)
    plain = run(rope_on_hangers(kind=kind), dt / n, n * steps)
    if kind == "cable":
        assert worst == pytest.approx(plain, rel=0.05)
        assert worst < 5e-3
    else:
        assert worst <= 1.05 * plain
        assert worst < 0.03
    s = rope_on_hangers(kind=kind)
    with np.errstate(all="ignore"):
        for _ in range(100):
            s.step(dt)
    assert not np.all(np.abs(s.state.u) < 1.0)


@KINDS
def test_sub_steps_converge_as_the_plain_step_at_the_sub_step(kind):
    """The state after T = 0.05 s against a fine plain run: the sub-stepped run's error is the
    plain step's at the sub-step (to 5 %: the rope sets it) at every dt, and falls with dt
    (cable: 7.6e-3, 4.3e-3, 1.8e-3 measured at 3.2, 1.6, 0.8x the rope's stable step; truss
    chain: 3.7e-2 at 3.2x)."""
    rope, _ = limits(rope_on_hangers(kind=kind))
    T = 0.05
    k = int(np.ceil(T / (3.2 * rope)))       # steps of at most 3.2x the rope's limit

    def final(dt, n):
        s = rope_on_hangers(kind=kind)
        run(s, dt, int(round(T / dt)), n)
        return s.state.u.copy()

    ref = final(T / (256 * k), 1)
    amp = np.abs(ref).max()
    err = []
    for f in (1, 2, 4):
        e = np.abs(final(T / (f * k), 4) - ref).max() / amp
        plain = np.abs(final(T / (4 * f * k), 1) - ref).max() / amp
        assert e == pytest.approx(plain, rel=0.05)
        err.append(e)
    assert err[0] < (1e-2 if kind == "cable" else 5e-2)
    assert err[0] > err[1] > err[2]


@pytest.mark.parametrize("alpha", [2.0, 20.0])
def test_sub_steps_book_the_damping_as_the_plain_step(alpha):
    """Mass-proportional damping alpha [1/s]: the sub-steps' damping work (booked per sub-step)
    equals the plain step's at the sub-step to 0.5 % (measured 0.1 % and 2e-6), with the same
    motion; booked with the step's mean velocity instead it was 14 % low."""
    rope, _ = limits(rope_on_hangers())
    dt = 3.2 * rope
    out = []
    for n, step, count in ((4, dt, 300), (1, dt / 4, 1200)):
        s = rope_on_hangers()
        s.damping = alpha
        run(s, step, count, n)
        out.append((s.energies()["dissipated"], s.state.u.copy()))
    assert out[0][0] > 0.5
    assert out[0][0] == pytest.approx(out[1][0], rel=5e-3)
    assert np.abs(out[0][1] - out[1][1]).max() < 1e-3 * np.abs(out[1][1]).max()


@KINDS
def test_sub_steps_conserve_momentum(kind):
    """No supports, loads or gravity: the hangers' (slow) and the rope's (fast) forces are internal,
    so the linear momentum stays that of the start to round-off, sub-stepped or not."""
    s = rope_on_hangers(supports=False, gravity=False, kind=kind)
    rope, _ = limits(s)
    m3 = s.state.m.reshape(-1, 3)

    p0 = (m3 * s.state.v.reshape(-1, 3)).sum(axis=0)
    s.sub_step([s.components[0]], 4)
    for _ in range(300):
        s.step(3.2 * rope)
    # the step's mean velocity (u_n+1 - u_n) / dt at the fast nodes: the momentum of the step
    p = (m3 * s.state.v.reshape(-1, 3)).sum(axis=0)
    scale = (m3 * np.abs(s.state.v.reshape(-1, 3))).sum()
    assert np.abs(p - p0).max() < 1e-12 * scale + 1e-12


@KINDS
def test_sub_steps_restart_bit_for_bit(kind):
    """state_dict after 50 sub-stepped steps, loaded into a new structure: the next 50 steps
    equal the uninterrupted run's bit for bit."""
    rope, _ = limits(rope_on_hangers(kind=kind))
    dt = 3.2 * rope
    a = rope_on_hangers(kind=kind)
    a.sub_step([a.components[0]], 4)
    for _ in range(50):
        a.step(dt)
    d = a.state_dict()
    b = rope_on_hangers(kind=kind)
    b.sub_step([b.components[0]], 4)
    b.load_state_dict(d)
    for _ in range(50):
        a.step(dt)
        b.step(dt)
    assert np.array_equal(a.state.u, b.state.u)
    assert np.array_equal(a.state.v, b.state.v)
    assert a.energies()["total"] == b.energies()["total"]


# -- the time-step policy on the scenes (structure.sub_steps) ------------------------------------
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T092 = os.path.join(ROOT, "demos", "t092.toml")
NET = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def built(path, sets):
    sim = Simulation(load_scene(path, ["time.end=0.01"] + sets), out=None)
    sim.destroy()
    return sim


def test_t092_sub_steps_the_top_rope_and_steps_with_the_net():
    """T092: the top rope's own step (1.8e-4 s) no longer sets dt: dt = 0.8 x the net's, the rope
    takes ceil(dt / (0.8 x its step)) sub-steps; the rope's limit is still reported."""
    sim = built(T092, [])
    p = sim.policy
    rope = sim.limits["structure:top_rope"]
    assert p.sub_stepped == ["top_rope"]
    assert sim.binding_limit == "structure:net"
    assert sim.dt == pytest.approx(0.8 * sim.limits["structure:net"], rel=1e-12)
    assert p.sub_steps == math.ceil(sim.dt / (0.8 * rope))
    assert sim.dt / p.sub_steps <= 0.8 * rope
    assert sim.time_step_report()["sub_steps"] == {"components": ["top_rope"], "n": p.sub_steps,
                                                   "dt": sim.dt / p.sub_steps}
    off = built(T092, ["structure.sub_steps=off"])
    assert off.policy.sub_stepped == [] and off.binding_limit == "structure:top_rope"
    assert off.dt == pytest.approx(0.8 * rope, rel=1e-12)


def test_t092_ropes_of_several_elements_are_sub_stepped():
    """barrier.rope_elements = 4: the retention and lateral ropes' own steps (5.2e-4, 5.3e-4 s)
    fall below the net's (6.8e-4 s); they take the top rope's sub-steps and dt stays 0.8 x the
    net's (with structure.sub_steps = "off": 0.8 x the top rope's)."""
    sim = built(T092, ["barrier.rope_elements=4"])
    p = sim.policy
    net = sim.limits["structure:net"]
    assert sim.limits["structure:retention_ropes"] < net and sim.limits["structure:lateral_ropes"] < net
    assert sorted(p.sub_stepped) == ["lateral_ropes", "retention_ropes", "top_rope"]
    assert sim.binding_limit == "structure:net"
    assert sim.dt == pytest.approx(0.8 * net, rel=1e-12)
    fastest = min(sim.limits[f"structure:{k}"] for k in p.sub_stepped)
    assert p.sub_steps == math.ceil(sim.dt / (0.8 * fastest))


def test_a_sub_stepped_truss_bounds_dt_at_its_cap(tmp_path):
    """Ropes along a net's edge (tests/test_extreme.py's rope net: every rope node a net node)
    blew up at 3x their own step whatever the sub-step count: they are sub-stepped with dt
    bound by "sub-steps:<rope>" = 2.5 x their step (x time.safety); a given dt above it is refused."""
    from test_extreme import ROPE_NET
    path = tmp_path / "rope_net.toml"
    path.write_text(ROPE_NET)
    sim = built(str(path), [])
    rope = sim.limits["structure:rope_u0"]
    assert sim.policy.sub_stepped == ["rope_u0", "rope_u1", "rope_v0", "rope_v1"]
    assert sim.limits["sub-steps:rope_u0"] == pytest.approx(2.5 * rope, rel=1e-12)
    assert sim.binding_limit.startswith("sub-steps:rope_")
    assert sim.dt == pytest.approx(0.8 * 2.5 * rope, rel=1e-12)
    with pytest.raises(SceneError, match="sub-steps:rope_"):
        built(str(path), [f"time.dt={2.6 * rope}"])


@pytest.mark.parametrize("path, sets, words", [
    (NET, ["structure.sub_steps=3"], "no component that can be sub-stepped"),
    (T092, ["structure.sub_steps=2", "coupling.scheme=\"strong\""], "strong scheme"),
    (T092, ["structure.sub_steps=2"], "above the stable step"),
    (T092, ["structure.sub_steps=1"], "integer >= 2"),
    (T092, ["structure.sub_steps=2.5"], "integer >= 2"),
    (T092, ["structure.sub_steps=\"on\""], "must be a number or \"auto\" or \"off\""),
])
def test_sub_steps_that_do_not_apply_are_refused(path, sets, words):
    with pytest.raises(SceneError) as e:
        built(path, sets)
    msg = str(e.value)
    assert "sub_steps" in msg and words in msg and "\n" not in msg


def test_a_given_count_below_the_rope_limit_runs_when_forced():
    sim = built(T092, ["structure.sub_steps=2", "time.force_dt=true"])
    assert sim.policy.sub_steps == 2


def test_check_prints_the_sub_steps(capfd):
    """`rockfall check` keeps its lines (the rope's own limit among them) and adds one naming
    the sub-stepped components, their count and the sub-step."""
    from coupling import cli
    capfd.readouterr()
    assert cli.main(["check", T092]) == 0
    out = capfd.readouterr().out
    rope = float(re.search(r"stable step structure:top_rope\s+(\S+) s", out).group(1))
    net = float(re.search(r"stable step structure:net\s+(\S+) s", out).group(1))
    dt = float(re.search(r"^dt: (\S+) s", out, re.M).group(1))
    m = re.search(r"sub-stepped: top_rope, (\d+) sub-steps of (\S+) s per step", out)
    assert m, out
    assert int(m.group(1)) == math.ceil(dt / (0.8 * rope) * (1 - 1e-3))
    assert float(m.group(2)) == pytest.approx(dt / int(m.group(1)), rel=1e-3)
    assert dt == pytest.approx(0.8 * net, rel=1e-3)
    assert "binding limit: structure:net" in out
