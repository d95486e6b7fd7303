"""A structural component written against the declared interface (structure_fenicsx.component):
a linear spring between two nodes, registered as a kind, runs in a Structure with its energy
booked, and from a scene's [[component]] table through Simulation; the interface refuses what
does not satisfy it, the scene what it cannot build (one line naming the key)."""
import numpy as np
import pytest

from coupling.outputs import read_csv
from coupling.scene import SceneError, load_scene
from coupling.simulation import Simulation
from structure_fenicsx import component
from structure_fenicsx.component import Component
from structure_fenicsx.nodal_state import NodeScatter
from structure_fenicsx.structure import Structure


class LinearSpring(Component):
    """A massless spring between global nodes a and b: stiffness k [N/m], rest length L0 [m];
    force k (l - L0) along the current axis, energy k (l - L0)^2 / 2. Every rank gathers the
    two nodes and evaluates it; rank 0 alone adds the force."""
    count_unit = "springs"

    def __init__(self, nodes, k, rest_length, name="spring"):
        """nodes: the global ids (a, b); the scene-built kind's signature (component.py)."""
        self.name = name
        self.nodes = np.array(nodes, dtype=np.int64)
        if self.nodes.shape != (2,):
            raise ValueError(f"a linear spring joins 2 nodes (got {len(self.nodes)})")
        if not k > 0 or not rest_length > 0:
            raise ValueError(f"k and rest_length must be > 0 (got {k:g} N/m, {rest_length:g} m)")
        self.k, self.L0 = float(k), float(rest_length)

    def node_ids(self):
        return np.unique(self.nodes)

    def count(self):
        return 1

    def attach(self, state):
        self.state = state
        self.X = state.X[self.nodes]
        self._u = np.zeros(6)
        self._f = np.zeros(6)
        self._root = state.comm.rank == 0
        self._all = NodeScatter(state, self.nodes)
        self._add = NodeScatter(state, self.nodes if self._root else np.zeros(0, np.int64))
        self._u_vec = NodeScatter.wrap(self._u)
        self._f_vec = NodeScatter.wrap(self._f if self._root else np.zeros(0))

    def add_mass(self):
        pass                                    # massless

    def pull_displacement(self):
        self._all.gather(self.state.vec("u"), self._u_vec)

    def _axis_and_stretch(self):
        d = (self.X[1] - self.X[0]) + (self._u[3:] - self._u[:3])
        length = np.linalg.norm(d)
        return d / length, length - self.L0

    def add_internal_force(self):
        self.pull_displacement()
        if self._root:
            e, s = self._axis_and_stretch()
            self._f[:3] = -self.k * s * e
            self._f[3:] = self.k * s * e
        self._add.add(self._f_vec, self.state.vec("f_int"))

    def strain_energy(self):
        return 0.5 * self.k * self._axis_and_stretch()[1] ** 2

    def stable_dt(self):
        """2 / omega of the two end masses on the spring (a held end: infinite mass)."""
        m, fixed = np.zeros(6), np.zeros(6)
        for arr, name in ((m, "m"), (fixed, "fixed")):
            v = NodeScatter.wrap(arr)
            self._all.gather(self.state.vec(name), v)
            v.destroy()
        inv = np.where((fixed[::3] > 0) | (m[::3] <= 0), 0.0, 1.0 / np.where(m[::3] > 0, m[::3], 1.0))
        w2 = self.k * inv.sum()
        return 2.0 / np.sqrt(w2) if w2 > 0 else np.inf

    def destroy(self):
        for o in (self._u_vec, self._f_vec, self._all, self._add):
            o.destroy()


component.register_kind("linear_spring", LinearSpring)

K, M, L0, AMP = 400.0, 2.5, 1.0, 0.01       # N/m, kg, m, m: omega = 12.65 rad/s, T = 0.497 s


def oscillator(dt_fraction, damping=0.0):
    """Node 0 held, node 1 a point mass on the spring, started at rest stretched by AMP."""
    s = Structure(np.array([[0.0, 0.0, 0.0], [L0, 0.0, 0.0]]))
    spring = s.add(component.kind("linear_spring")([0, 1], k=K, rest_length=L0))
    s.fix([0])
    s.add_point_mass([1], M)
    s.damping = damping
    s.finalize()
    s.set_displacement(np.array([[0.0, 0.0, 0.0], [AMP, 0.0, 0.0]]))
    limit, per = s.stable_dt()
    assert per["spring"] == pytest.approx(2.0 * np.sqrt(M / K), rel=1e-14)
    return s, spring, dt_fraction * limit


def test_spring_oscillates_with_its_period_and_books_its_energy():
    s, spring, dt = oscillator(0.005)                   # omega dt = 0.01
    T = 2.0 * np.pi * np.sqrt(M / K)
    n = int(round(5.2 * T / dt))
    x, e = np.empty(n), []
    for i in range(n):
        s.step(dt)
        e.append(s.energies())
        x[i] = s.state.u[3]
    E0 = 0.5 * K * AMP ** 2
    wdt = np.sqrt(K / M) * dt
    # the strain column of energy.csv is the spring's: strain_by books it by name
    strain = np.array([r["strain_by"]["spring"] for r in e])
    assert np.allclose(strain, [r["strain"] for r in e], rtol=0, atol=0)
    # central difference conserves a nearby quadratic form: the kinetic (with v_n) + strain
    # energy of t_n departs from it by at most (omega dt)^2 / 4 of E0 (2.5e-5 here)
    total = np.array([r["kinetic"] + r["strain"] for r in e])
    assert np.array_equal(total, [r["total"] for r in e])          # nothing else in the balance
    assert np.abs(total - E0).max() <= 1.01 * wdt ** 2 / 4 * E0
    assert strain.max() == pytest.approx(E0, rel=1e-4)
    # the period from the upward zero crossings (linear interpolation): 2 pi sqrt(m/k) to
    # (omega dt)^2 / 24 = 4e-6, the scheme's own period shortening; and the scheme's period
    # 2 pi / w, sin(w dt / 2) = omega dt / 2, to the interpolation's round-off
    t = dt * np.arange(1, n + 1)
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    tc = t[up] - x[up] * dt / (x[up + 1] - x[up])
    assert len(tc) == 5
    assert np.diff(tc).mean() == pytest.approx(T, rel=1e-5)
    w_cd = 2.0 / dt * np.arcsin(wdt / 2.0)
    assert np.diff(tc).mean() == pytest.approx(2.0 * np.pi / w_cd, rel=1e-7)
    s.destroy()


def test_damped_spring_energy_balance():
    """With mass-proportional damping the spring's energy goes to `dissipated`: the total
    (kinetic + strain + dissipated) stays E0 to the trapezoid rule's O(dt^2)."""
    s, spring, dt = oscillator(0.005, damping=2.0)
    E0 = 0.5 * K * AMP ** 2
    for _ in range(6000):
        s.step(dt)
        e = s.energies()
        assert abs(e["total"] - E0) <= 1e-4 * E0
    assert e["dissipated_by"]["damping"] > 0.99 * E0     # exp(-alpha t) = 1e-4 of it is left
    assert e["strain_by"]["spring"] < 1e-3 * E0
    s.destroy()


def test_state_dict_round_trip_is_bit_for_bit():
    """Structure.state_dict / load_state_dict (the checkpoint's tree) restart a run exactly."""
    a, _, dt = oscillator(0.4, damping=1.0)
    for _ in range(37):
        a.step(dt)
    tree = a.state_dict()
    assert set(tree) == {"N", "node", "scalars", "small", "components"}
    assert tree["components"] == {}                      # the spring has no internal state
    for _ in range(50):
        a.step(dt)
    b, _, _ = oscillator(0.4, damping=1.0)
    b.load_state_dict(tree)
    for _ in range(50):
        b.step(dt)
    assert np.array_equal(a.state.u, b.state.u) and np.array_equal(a.state.v, b.state.v)
    assert a.energies() == b.energies()
    a.destroy()
    b.destroy()


def test_interface_flags_and_defaults():
    s, spring, _ = oscillator(0.5)
    assert not spring.has_after_step and not spring.is_load and spring.dissipation_kind is None
    assert spring.tangent(s.state) is None and spring.static_history() is None
    assert spring.get_state() == {} and spring.state_dict() == {}
    assert (spring.count(), spring.count_unit) == (1, "springs")
    s.destroy()


def test_unknown_kind_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown component kind 'beam' \(known: .*linear_spring.*membrane.*truss"):
        component.kind("beam")


def test_structure_refuses_what_is_not_a_component():
    s = Structure(np.zeros((2, 3)))

    class NotAComponent:
        name = "plain"
    with pytest.raises(TypeError, match="'plain' is not a structure_fenicsx.component.Component"):
        s.add(NotAComponent())

    class Incomplete(Component):
        name = "half"
        dissipation_kind = "friction"

        def node_ids(self):
            return np.array([0])
    with pytest.raises(TypeError, match="'half' .* does not define attach, add_mass, pull_displacement, "
                                        "add_internal_force, stable_dt, strain_energy, dissipated"):
        s.add(Incomplete())
    s.destroy()


# -- the same kind from a scene --------------------------------------------------------------
# node 0 held, node 1 (1 m along x: the 1 x 1 rectangle's second node) a point mass M on the
# spring, pulled from rest at the rest length by a constant force F along the spring: it
# oscillates about x_e = F / K with amplitude A = F / K. Nodes 2 and 3 no component uses are
# held. dt = 1 ms: omega dt = 0.0126.
F, DT = 4.0, 1.0e-3                  # N, s: A = 0.01 m
SCENE = f"""
[time]
end = {5.2 * 2.0 * np.pi * np.sqrt(M / K)!r}
dt = {DT!r}
[gravity]
vector = [0.0, 0.0, 0.0]
[output]
interval = {DT!r}
plots = false
xdmf = false
progress = false
checkpoint_interval = 0.0
[mesh]
generator = "rectangle"
size = [{L0!r}, 1.0]
divisions = [1, 1]
[[component]]
kind = "linear_spring"
name = "spring"
nodes = [0, 1]
params = {{ k = {K!r}, rest_length = {L0!r} }}
[[support]]
nodes = [0]
[[point_mass]]
nodes = [1]
mass = {M!r}
[[point_load]]
nodes = [1]
force = [{F!r}, 0.0, 0.0]
[[probe]]
nodes = [1]
"""


def test_spring_from_a_scene_oscillates_and_books_its_energy(tmp_path):
    p = tmp_path / "spring.toml"
    p.write_text(SCENE)
    sim = Simulation(load_scene(str(p)), out=str(tmp_path / "out"))
    try:
        (spring,) = sim.structure.components
        assert isinstance(spring, LinearSpring) and spring.name == "spring" and spring.k == K
        summary = sim.run(progress=False)
    finally:
        sim.destroy()
    e = read_csv(tmp_path / "out" / "energy.csv")
    pr = read_csv(tmp_path / "out" / "probes.csv")
    t, x = np.array(pr["t"]), np.array(pr["ux"])
    assert np.array_equal(t, e["t"]) and np.abs(np.array([pr["uy"], pr["uz"]])).max() == 0.0
    # the strain:spring column is the spring's energy k (l - L0)^2 / 2, l - L0 = ux (the motion
    # stays on the axis): equal to the CSV's 10 significant digits (3 roundings of 5e-10) and
    # the round-off of l - L0 (a few ulps of L0) near x = 0
    strain, ref = np.array(e["strain:spring"]), 0.5 * K * x ** 2
    assert np.all(np.abs(strain - ref) <= 2e-9 * ref + K * np.abs(x) * 4 * np.finfo(float).eps * L0)
    assert np.array_equal(strain, e["strain"])
    # the load's work F x is booked exactly (the trapezoid rule of a constant force), to the
    # CSV's digits of the largest work 2 F A
    assert np.abs(np.array(e["external_work"]) - F * x).max() <= 1e-9 * F * 2 * F / K
    # energy balance: about x_e the scheme's energy with v_n (the mean half-step velocity) is
    # E_A (1 - sin^2(w t) (omega dt)^2 / 4), E_A = K A^2 / 2. energy.csv divides the deficit by
    # the energy in motion so far, kinetic + strain + work = 2 F x = 4 E_A (1 - cos w t) while
    # w t <= pi: (omega dt)^2 / 16 (1 + cos w t), largest at the first step, (omega dt)^2 / 8 to
    # a relative O((omega dt)^2) = 1.6e-4
    wdt = np.sqrt(K / M) * DT
    assert summary["max_energy_balance_error"] == pytest.approx(wdt ** 2 / 8, rel=1e-3)
    assert abs(e["balance_error"][1]) == pytest.approx(wdt ** 2 / 8, rel=1e-3)
    # the period from the upward crossings of x_e: 2 pi sqrt(m/k) to the scheme's period
    # shortening (omega dt)^2 / 24 (6.7e-6), and the scheme's own 2 pi / w, sin(w dt / 2) =
    # omega dt / 2, to the linear interpolation and the CSV's digits (1e-7)
    T = 2.0 * np.pi * np.sqrt(M / K)
    y = x - F / K
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    tc = t[up] - y[up] * (t[up + 1] - t[up]) / (y[up + 1] - y[up])
    assert len(tc) == 5
    period = (tc[-1] - tc[0]) / 4
    assert abs(period - T) <= 1.1 * wdt ** 2 / 24 * T
    assert period == pytest.approx(2.0 * np.pi / (2.0 / DT * np.arcsin(wdt / 2.0)), rel=1e-7)
    assert np.max(x) == pytest.approx(2 * F / K, rel=1e-4)


@pytest.mark.parametrize("entry,match", [
    ('kind = "beam"\nnodes = [0, 1]\n',
     r"\[\[component\]\] 0\.kind: unknown component kind 'beam' \(known: .*linear_spring.*sliding_cable"),
    ('kind = "linear_spring"\nnodes = [0, 1]\nparams = { k = 400.0, rest_lenght = 1.0 }\n',
     r"\[\[component\]\] 0\.params: .*unexpected keyword argument 'rest_lenght'$"),
    ('kind = "linear_spring"\nnodes = [0, 1]\nparams = { k = -400.0, rest_length = 1.0 }\n',
     r"\[\[component\]\] 0\.params: k and rest_length must be > 0 \(got -400 N/m, 1 m\)$"),
    ('kind = "linear_spring"\nnodes = [0, 1, 2]\nparams = { k = 400.0, rest_length = 1.0 }\n',
     r"\[\[component\]\] 0\.params: a linear spring joins 2 nodes \(got 3\)$"),
    ('kind = "linear_spring"\nnodes = [0, 9]\nparams = { k = 400.0, rest_length = 1.0 }\n',
     r"\[\[component\]\] 0\.nodes: node 9 does not exist \(the mesh has 4 nodes\)$"),
    ('kind = "truss"\nnodes = [0, 1]\n', r"\[\[component\]\] 0\.kind: 'truss' has its own table: use \[\[truss\]\]$"),
    ('kind = "brake"\nnodes = [0, 1]\n', r"0\.kind: 'brake' has its own table: use \[\[truss\]\] with law = \"brake\"$"),
    ('kind = "linear_spring"\ngroup = "edge_u0"\nnodes = [0, 1]\n', r"\[\[component\]\] 0: give exactly one of 'group' and 'nodes'$"),
])
def test_bad_component_entries_give_one_line(tmp_path, entry, match):
    head = SCENE.split("[[component]]")[0]
    p = tmp_path / "bad.toml"
    p.write_text(head + "[[component]]\n" + entry + "[[support]]\nnodes = [0]\n[[point_mass]]\nnodes = [1]\nmass = 1.0\n")
    with pytest.raises(SceneError, match=match) as err:
        sim = Simulation(load_scene(str(p)), out=None)
        sim.destroy()
    assert str(err.value).startswith(f"{p}: ") and "\n" not in str(err.value)
