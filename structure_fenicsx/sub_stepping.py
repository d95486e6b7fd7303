"""Sub-steps of stiff components inside a structure step (multi-rate central difference).

Why: the sliding top rope's chains are short and stiff (E A / l of a 0.5 m segment over a
shackle's ~1 kg), so its own stable step is several times below the net's (T092: 1.8e-4 s
against 6.8e-4 s) and, with one step for all nodes, it sets the step of the whole structure.
Scaling the rope's node masses up to the net's step would add ~3.7 t to a 2.7 t structure
(T092), so the rope's nodes get steps of their own instead. Trusses (a rope of several
elements) take part the same way (`FemComponent.substep_force`); the split below can resonate
for them beyond ~3x their own step (ropes along a net's edge), so a truss bounds the structure
step (`Truss.substep_max_ratio`, coupling.time_step_policy).

Scheme. The nodes a sub-stepped component acts on are the fast nodes F (the rope's path), all
others are slow. A structure step t_n -> t_n+1 of dt assembles f_int(u_n) of every component
as before; the slow dofs take the plain central-difference step (`Structure`). The fast dofs
take n sub-steps of h = dt / n,

    a_j       = M^-1 (r0 + n (r - r0) [j = 0] - f_s(u_j))
    w_j+1/2   = ((1 - alpha h/2) w_j-1/2 + h a_j) / (1 + alpha h/2),   u_j+1 = u_j + h w_j+1/2

with f_s the sub-stepped components' force, r = f_grav + f_load + f_ext - f_int(u_n) + f_s(u_n)
the force of everything else on the fast nodes (the slow components', the loads, the interface
force) at t_n, and r0 its value at the first sub-stepped step (the state at the run's start:
mostly the net's weight on the rope). r0 acts as a constant force over the sub-steps, the
change r - r0 as one impulse (r - r0) dt with the first sub-step's kick. After each sub-step
the components commit their internal variables (the rope's return mapping). The first step of
a run starts with a half sub-step from v_0.

Why this split: with r - r0 as an impulse this is the impulse form of multiple time stepping
(r-RESPA, Tuckerman, Berne & Martyna 1992) with the constant force r0 in the fast part: a
composition of symplectic maps, as the plain step is, so the energy error stays bounded.
Measured on T092's barrier after its dead load, 0.3 s after a 600 J velocity kick on the net:
- all of r held as a constant force over the sub-steps (not symplectic): balance error
  2.6e-4 with 2 sub-steps at 1.46e-4 s, a blow-up with 4 at 5.4e-4 s;
- all of r as an impulse: -4.4e-6 (the plain step's) and -5.8e-5, but a large static force
  balanced by the rope (a prestressed zig-zag rope on soft hangers, tests/test_sub_stepping.py)
  then kicks the rope's fast modes every step: unstable at 3.2x the rope's step;
- the split: the zig-zag rope's balance and error equal the plain step's at the sub-step (to
  5 %, the tests), and T092's kick -7.8e-5 after 1 s with 4 sub-steps at 5.4e-4 s (the plain
  step at 1.46e-4 s: -4.9e-6).

Momentum: the rest's force gives the fast nodes the impulse r dt over the step, as the slow
nodes get theirs, and f_s is internal to the sub-stepped components at every sub-step, so the
structure's momentum changes by the external impulses only, as in the plain step.
Stability: every sub-step is within the sub-stepped components' own stable step (n chosen by
the time-step policy), and the slow components' stiffness acting on the fast nodes is explicit
at dt, within the slow components' stable step.
Energy: the step's work sums take the fast dofs' step increments with the trapezoid rule in
displacement, as for the slow dofs; the kinetic energy at t_n takes the mean of the
half-sub-step velocities around t_n; a sub-stepped component reports its energy and
dissipation of t_n (the state at the step's start).
MPI: the fast nodes are few; one allreduce gathers their state to every rank, every rank
advances all of them identically and writes back the ones it owns.
"""
import numpy as np
from numba import njit


@njit(cache=True)
def substep(u, w, r0, dr, scale, f, inv_m, m_own, h, alpha, half, first, dis):
    """One central-difference sub-step of h [s] of the fast dofs, in place: u [m], w [m/s]
    (w_j-1/2 -> w_j+1/2; with half: w holds v_0 and this is the run's first half sub-step)
    under the force r0 + scale dr - f [N]: r0 + dr the rest's force, f the sub-stepped
    components' f_int at u_j; inv_m [1/kg] (0 on held dofs, whose w stays 0).
    Damping work of the sub-step, alpha m_own v_j (du_j-1 + du_j) / 2 (the trapezoid rule of
    `central_difference.cd_update`, m_own [kg] 0 at dofs another rank owns): added to dis[0];
    the part after the step's start (all of it but for the step's first sub-step, `first`:
    alpha m_own v_j du_j / 2) to dis[1] [J]."""
    c1 = 1.0 - 0.5 * alpha * h
    ic2 = 1.0 / (1.0 + 0.5 * alpha * h)
    for i in range(u.shape[0]):
        a = ((r0[i] + scale * dr[i]) - f[i]) * inv_m[i]
        wo = w[i]
        if half:
            wi = wo + 0.5 * h * (a - alpha * wo)
        else:
            wi = (wo * c1 + a * h) * ic2
        if inv_m[i] == 0.0:
            wi = 0.0
        w[i] = wi
        u[i] += h * wi
        if alpha > 0.0:
            fd = alpha * m_own[i] * (wo if half else 0.5 * (wo + wi))
            du_prev = 0.0 if half else h * wo
            inc = fd * 0.5 * (du_prev + h * wi)
            dis[0] += inc
            dis[1] += fd * 0.5 * h * wi if first else inc


@njit(cache=True)
def add_rows(index, values, out):
    """out[index[k]] += values[k] for (n, 3) rows (a node may repeat in index)."""
    for k in range(index.shape[0]):
        for j in range(3):
            out[index[k], j] += values[k, j]


@njit(cache=True)
def step_work(rows, du_prev, du, f_load, f_ext, dt, red):
    """Add to red[0:4] and red[6] what `central_difference.cd_update` sums, for the fast dofs
    `rows` (flat, three per node, those this rank owns) with the step increments du_prev, du
    [m] of the last and this step and f_load, f_ext [N] at those dofs (the damping sums come
    from the sub-steps, `substep`)."""
    for j in range(rows.shape[0] // 3):
        s2 = 0.0
        for k in range(3):
            q = 3 * j + k
            i = rows[q]
            hd = 0.5 * (du_prev[i] + du[i])
            vi = du[i] / dt
            red[0] += f_load[q] * hd
            red[1] += f_ext[q] * hd
            red[2] += f_load[q] * vi
            red[3] += f_ext[q] * vi
            s2 += du[i] * du[i]
        if s2 > red[6]:
            red[6] = s2


class SubStepping:
    """The sub-steps of some components in every step of a Structure (see the module).

    State: w, the fast dofs' half-sub-step velocity, and r0 (the same on every rank;
    `state_dict`).
    Attributes: components, n (sub-steps per step), nodes (the fast nodes' global ids),
    dofs (the owned fast dofs, flat local indices)."""

    def __init__(self, structure, components, n):
        st = structure.state
        self.structure, self.components, self.n = structure, list(components), int(n)
        ids = [np.asarray(c.substep_nodes(), dtype=np.int64) for c in self.components]
        self.nodes = np.unique(np.concatenate(ids))
        self.index = [np.searchsorted(self.nodes, i) for i in ids]
        self._committing = any(c.substep_commits for c in self.components)
        self._f_c = [np.empty((len(i), 3)) for i in ids]
        self._x_c = [np.empty((len(i), 3)) for i in ids]     # each component's node positions
        own, loc = st.owned_mask(self.nodes)
        k3 = np.arange(3)
        self.rows = (3 * np.nonzero(own)[0][:, None] + k3).ravel()     # into the fast arrays
        self.dofs = (3 * loc[:, None] + k3).ravel()                     # into the owned state
        self.X = np.ascontiguousarray(st.X[self.nodes], dtype=float).ravel()
        nf = 3 * len(self.nodes)
        self.w = np.zeros(nf)
        self.r0 = None
        self._gathered = np.zeros((4, nf))      # u_n, v (the last step's mean), r, inv_m
        self._u = np.zeros(nf)
        self._f = np.zeros(nf)
        self._du = np.zeros(nf)
        self._v_mid = np.zeros(nf)
        self._m_own = np.zeros(nf)
        self._dis = np.zeros(2)
        self._x = np.zeros(nf)
        self._dr = np.zeros(nf)
        self._du_prev = np.zeros(nf)
        self.comm = st.comm

    def gather(self):
        """Before the slow dofs' update: the fast dofs' u_n, last mean velocity, held force and
        inverse mass on every rank; the structure's v there set to 0 (its update then leaves
        them and their work sums alone)."""
        s, st = self.structure, self.structure.state
        g, d, r = self._gathered, self.dofs, self.rows
        g[:] = 0.0
        g[0, r] = st.u[d]
        g[1, r] = st.v[d]
        g[2, r] = ((s.f_grav[d] + s.f_load[d]) + st.f_ext[d]) - st.f_int[d]
        g[3, r] = s.inv_m[d]
        if self.comm.size > 1:
            self.comm.Allreduce(g.copy(), g)
        st.v[d] = 0.0

    def _positions(self, u):
        """Each component's node positions [m] at displacement u (kept arrays)."""
        x = np.add(self.X, u, out=self._x).reshape(-1, 3)
        for idx, xc in zip(self.index, self._x_c):
            np.take(x, idx, axis=0, out=xc)
        return self._x_c

    def _force(self, u):
        """The sub-stepped components' f_int [N] (flat, fast dofs) at displacement u."""
        f = self._f
        f[:] = 0.0
        f3 = f.reshape(-1, 3)
        for c, idx, xc, out in zip(self.components, self.index, self._positions(u), self._f_c):
            c.substep_force(xc, out)
            add_rows(idx, out, f3)
        return f

    def _commit(self, u, first):
        if not self._committing:
            return
        for c, xc in zip(self.components, self._positions(u)):
            if c.substep_commits:
                c.substep_commit(xc, first)

    def advance(self, dt, started, alpha, red):
        """The fast dofs' n sub-steps of this step (after `gather` and the slow update): writes
        u, v (the step's mean), the previous v and v_n at the owned fast dofs and adds their
        work sums to red (`step_work`, the damping's from `substep`)."""
        u0, v_prev, r, inv_m = self._gathered
        np.copyto(self._u, u0)
        r += self._force(self._u)
        if not started:
            np.copyto(self.w, v_prev)          # v_0
            v_prev = np.zeros_like(v_prev)
        np.copyto(self._v_mid, self.w)
        if self.r0 is None:
            self.r0 = r.copy()
        self._sub_steps(np.subtract(r, self.r0, out=self._dr), inv_m, dt / self.n, alpha, started)
        self._write_back(u0, v_prev, dt, red)

    def _sub_steps(self, dr, inv_m, h, alpha, started):
        """The n sub-steps from u_n: r0 held over them, the change dr as one impulse dr dt at
        t_n (with the first kick); v_mid becomes the velocity of t_n, _dis the damping work."""
        u, w = self._u, self.w
        self._m_own[self.rows] = self.structure.state.m[self.dofs]
        self._dis[:] = 0.0
        for j in range(self.n):
            if j:
                self._force(u)
            substep(u, w, self.r0, dr, float(self.n) if j == 0 else 0.0, self._f, inv_m, self._m_own, h, alpha,
                    j == 0 and not started, j == 0, self._dis)
            if j == 0 and started:
                self._v_mid += w
                self._v_mid *= 0.5
            self._commit(u, j == 0)

    def _write_back(self, u0, v_prev, dt, red):
        """The owned fast dofs' u, v (the step's mean), previous v and v_n into the structure,
        their work sums into red."""
        s, st = self.structure, self.structure.state
        d, rows = self.dofs, self.rows
        np.subtract(self._u, u0, out=self._du)
        st.u[d] = self._u[rows]
        st.v[d] = self._du[rows] / dt
        s._v_prev_half[d] = v_prev[rows]
        s._vn[d] = self._v_mid[rows]
        step_work(rows, np.multiply(v_prev, dt, out=self._du_prev), self._du, s.f_load[d], st.f_ext[d], dt, red)
        red[4] += self._dis[0]
        red[5] += self._dis[1] * 2.0 / dt     # Structure books red[5] dt / 2 as the tail

    def state_dict(self):
        return {"w": self.w.copy(), "r0": None if self.r0 is None else self.r0.copy()}

    def load_state_dict(self, d):
        self.w[:] = d["w"]
        self.r0 = None if d["r0"] is None else np.array(d["r0"], dtype=float)
