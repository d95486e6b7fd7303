"""The contact dashpots between rocks and the net, implicit in the net's node velocities.

Why: the normal dashpot c = 2 gamma sqrt(m_rock k) of a rock on the net acts on net nodes of
mass m ~ h^2 (h the mesh size). Applied explicitly (the DEM evaluates it with the nodes' last
velocities) it is stable only for dt < ~2 m / c, which shrinks like h^2 and, on fine nets,
sets the coupled step far below the net's own stable step (~h).

Scheme. The weak step is the structure's explicit step t_n -> t_n+1 with the contact force of
t_n, then the DEM's. The DEM exports each contact's dashpot instead of applying it
(TriangleSet.export_dashpots): a rock, a point P, a unit normal n (towards the rock), a
coefficient c [N s/m], its elastic normal force f_e [N] and node weights w_i (P = sum w_i x_i).
Its force on the rock is F n with F = c r, r = n . (u - v_r) the approach rate, u = sum w_i v_i
the net's velocity at P and v_r the rock's (centre + spin) at P at t_n; the nodes get -w_i F n.

In the structure step the central-difference update is affine in the node force:
v_n+1/2 = v0 + g f (Structure.predict: v0 with every other force, g = dt / m per dof). Taking
the dashpot at the END velocity (backward Euler in the node velocity, the rock's velocity
explicit) gives for the K dashpots of the step

    r_k = r0_k - sum_l B_kl F_l,    F_k = c_k r_k,    B_kl = sum_i w_ki w_li n_k . G_i n_l

with r0 the rate at v0 and G_i = diag(g) of node i, i.e. the symmetric positive definite system
(C^-1 + B) F = r0, with the clip F_k >= -f_e,k (a dashpot never pulls the contact into
tension), solved exactly by an active set (K: one per contact term with a dashpot, about a
hundred in a deep pocket of a fine net; B is summed over the nodes two dashpots share). The
node forces -w F n enter this step's f_ext; the rocks receive +F n dt at P as an impulse at
the start of their DEM step over the same interval, spread evenly over its sub-steps
(DemSystem.apply_impulses). Action =
reaction at the same point P in the same interval: the linear and angular momentum of rock +
net are conserved to round-off, as with the explicit dashpot.

Stability: for one node of mass m with contact stiffness k (plus the net's K) and the dashpot
implicit, central difference in step with the rock is stable for dt^2 (k + K) <= 4 m + 2 c dt
(the amplification matrix of v+ = (m v - dt k x)/(m + c dt), x+ = x + dt v+), so as m -> 0
the bound tends to a multiple of c / (k + K), independent of the node mass: the overdamped
light node follows the rock. The staggered scheme gives the net the rock's elastic force one
step late, which costs a factor 4 (measured, E_DE = 3e10, 8 x 8 net: unstable at dt k / c =
0.69, 3 % energy error at 0.46, 0.3 % at 0.29), so TimeStepPolicy bounds it by
dt^2 (k + K) <= 4 m + c dt / 2 ("contact-net node"), and by 50 steps per rock-net contact
("contact-net resolution"). Consistency: as m / (c dt) -> 0 the update tends to the
massless-node balance c r = (the node's other forces), the physical limit, so the dashpot's
dissipation c r^2 is right where the explicit dashpot would have to resolve the node's time
m / c.

Energy: the dissipation of step n, dt sum_k F_k n_k . (u_mid,k - v_r,k) with u_mid the
trapezoid (mean of the half-step velocities) the structure uses for its work, is added to the
net triangle set's normal-dashpot dissipation (energy.csv dissipated_contact_normal) and the
work on the nodes, -dt sum_k F_k n_k . u_mid,k, to its work_on_nodes.

Node stiffness. The elastic contact force on a node also stiffens with the node's position:
its diagonal block H = d2U/dx_node2 (dem.contact_hessian) is dominated on fine nets under deep
contacts by the terms' geometric part ~ F_e d / h^2 (d ~ the sphere radius), which grows as
h^-2 on nodes of mass ~ h^2, so it sets a stable step ~ h^2 (128 x 128 sphere_on_net, E_DE =
1e6: 8e6 N/m per node of 3.3 g, dt 3.5e-5 s against the net's 4.5e-5 s; it blew up at 0.8 x
the net's step; benchmarks/contact_stiffness.py). Each node therefore gets, on top of the
contact force of t_n, -BETA H (dx_n+1 - 2 dx_n + dx_n-1), dx the node's position
relative to the rock's material point, i.e. an added inertia BETA dt^2 H towards the rock
(Newmark's average acceleration for that part, BETA = 1/4): the node's update (m + BETA dt^2
H) a = f is stable for any H, and the term vanishes while the node follows the rock, so it
neither damps the contact nor drags a sliding one (a force on the relative velocity itself,
backward Euler, was stable too but took 10 % off the rebound of an elastic sphere there).
The rock takes the opposite force at the node (momentum to round-off); its work is booked
with the dashpots' (it nets to ~0 over a contact: -1.4 J of 850 J in that case). Measured
there (e = 1, mu = 0, 0.3 s): at the auto step (0.8 x the net's) against the same scheme
without it at 5e-6 s: trajectory 0.03 %, peak contact force -0.12 %, rebound speed -0.04 %.

Under MPI every rank solves the same small system: the nodes' v0, g and half-step velocities
are gathered by one allreduce (each dof has one owner, the others add zero).
"""
import math

import numba
import numpy as np


class NetDashpots:
    """The implicit net dashpots of a weakly coupled run. State: none between steps (the
    dashpots of a step are the DEM's exported list, part of the DEM's state; the impulses
    computed by a structure step are consumed by the DEM step that follows it)."""

    def __init__(self, sim):
        self.structure, self.dem, self.itf = sim.structure, sim.dem, sim.interface
        self.ts = sim.dem.triangle_sets[sim.net_set]
        self.ts.export_dashpots = True
        self.comm = self.structure.state.comm
        self._loc_of = self.itf._loc_of                      # (n, 3) owned flat dofs, -1 elsewhere
        self._slot = np.full(len(self.itf.nodes), -1, np.int64)
        self._pair_slot = np.full(0, -1, np.int64)     # (node, rock) -> pair (stiffness_system)
        self._impulses = None
        self._half = (0.0, 0.0)     # half the last step's work on the rocks, dissipation [J]

    def structure_step(self, dt):
        """The structure t_n -> t_n+1 with the dashpots and the contacts' node stiffness of t_n
        implicit (collective)."""
        s = self.structure
        rock, P, n, c, fe, first, nodes, w = self.ts.dashpots()
        k_nodes, k_rock, kH = self.ts.node_stiffness()
        if not len(rock) and not len(k_nodes):
            s.step(dt)
            self._impulses, self._half = None, (0.0, 0.0)
            return
        s.internal_force()
        uniq, inv = unique_nodes(np.concatenate((nodes, k_nodes)), self._slot)
        vp, v0, g = self._gather(s, dt, uniq)
        d = self.dem
        # the structure's first step is a half step (v_0 -> v_1/2): the nodes then take half
        # the impulse of a step, and so must the rocks
        h = dt if s.started else 0.5 * dt
        U, K, ne, nk = len(uniq), len(rock), len(nodes), len(k_nodes)
        v0s, G = np.empty((U, 3)), np.empty((U, 3, 3))
        pn, pr = np.empty(nk, np.int64), np.empty(nk, np.int64)
        Hp, tg, vr = np.empty((nk, 3, 3)), np.empty((nk, 3)), np.empty((nk, 3))
        if len(self._pair_slot) < U * len(d.mass):
            self._pair_slot = np.full(U * len(d.mass), -1, np.int64)
        M = stiffness_system(inv[ne:], k_rock, kH, self.ts.x[uniq], vp, v0, g, d.pos, d.vel,
                             d.force, d.omega, d.mass, h, s.started, v0s, G, pn, pr, Hp, tg, vr,
                             self._pair_slot)
        F = np.empty(K)
        f = np.zeros((U, 3))
        work_nodes = work_rock = 0.0
        if K:
            work_nodes, work_rock = implicit_dashpots(first, inv[:ne], w, n, c, fe, vp, v0s, G,
                                                      rock, P, d.pos, d.vel, d.omega, d.force,
                                                      d.mass, dt, h, F, f)
        fk, wn, wr = stiffness_forces(pn, Hp, tg, vr, M, v0s, G, f, vp, h, dt)
        work_nodes += wn
        work_rock += wr
        f_ext = s.state.f_ext
        dofs, rows = self._dofs, self._rows
        keep = f_ext[dofs]
        f_ext[dofs] += f.reshape(-1)[rows]
        s.advance(dt)
        f_ext[dofs] = keep                                 # bit for bit the DEM's force again
        dissipated = -(work_nodes + work_rock)
        self.ts.book_dashpots(dissipated, work_nodes)
        if M:
            self._impulses = (np.concatenate((rock, pr[:M])),
                              np.concatenate((P, self.ts.x[uniq[pn[:M]]])),
                              np.concatenate(((F * h)[:, None] * n, -h * fk)))
        else:
            self._impulses = (rock, P, (F * h)[:, None] * n)
        self._half = (0.5 * work_rock, 0.5 * dissipated)

    def energies_at_step_start(self, dem_e):
        """The DEM's energies of t_n (a dict of DemSystem.energy_balance, taken before this
        step) as the structure's are: its kinetic energy uses v_n, the mean of the half-step
        velocities, so it holds half of this step's dashpot work on the nodes; the rocks get
        half of theirs and the dissipation half of this step's (a copy; dem_e unchanged)."""
        k, d = self._half
        if not (k or d):
            return dem_e
        out = dict(dem_e)
        out["kinetic"] += k
        out["dissipated"] += d
        out["dissipated_normal"] += d
        return out

    def take_impulses(self):
        """(rock, P, J) of the last structure step for the DEM step that follows (once)."""
        imp, self._impulses = self._impulses, None
        return imp

    def _gather(self, s, dt, uniq):
        """(v_prev, v0, g), each (U, 3), at the interface nodes uniq on every rank; keeps
        _dofs (the owned flat dofs) and _rows (their entries in a flat (U, 3) array)."""
        loc = self._loc_of[uniq].reshape(-1)               # -1: not owned here
        rows = np.nonzero(loc >= 0)[0] if self.comm.size > 1 else np.arange(len(loc))
        self._dofs, self._rows = loc[rows], rows
        pred = s.predict(dt, self._dofs)
        if self.comm.size > 1:
            vals = np.zeros((3, len(loc)))
            vals[:, rows] = pred
            pred = self.comm.allreduce(vals)
        pred = pred.reshape(3, -1, 3)
        return pred[0], pred[1], pred[2]


BETA = 0.25     # Newmark's average acceleration: the stiffness as an added inertia BETA dt^2 H


@numba.njit(cache=True)
def _rock_velocity_at(pos, vel, force, omega, mass, i, P, h):
    """Rock i's velocity at the point P [m/s]: its centre's at the half step (t_n + h / 2,
    from the force of t_n) plus its spin's."""
    rx = P[0] - pos[i, 0]
    ry = P[1] - pos[i, 1]
    rz = P[2] - pos[i, 2]
    a = 0.5 * h / mass[i]
    ux = vel[i, 0] + a * force[i, 0] + omega[i, 1] * rz - omega[i, 2] * ry
    uy = vel[i, 1] + a * force[i, 1] + omega[i, 2] * rx - omega[i, 0] * rz
    uz = vel[i, 2] + a * force[i, 2] + omega[i, 0] * ry - omega[i, 1] * rx
    return ux, uy, uz


@numba.njit(cache=True)
def _merge_blocks(inv, rock, H, nr, pair_node, pair_rock, Hp, slot):
    """Sum the blocks H (k, 3, 3) of each (node inv[k], rock rock[k]) into Hp; returns the
    pair count (slot: node x nr + rock -> pair, all -1 on entry, left set)."""
    M = 0
    for k in range(inv.shape[0]):
        key = inv[k] * nr + rock[k]
        p = slot[key]
        if p < 0:
            p = M
            slot[key] = p
            pair_node[p] = inv[k]
            pair_rock[p] = rock[k]
            Hp[p, :, :] = 0.0
            M += 1
        for a in range(3):
            for b in range(3):
                Hp[p, a, b] += H[k, a, b]
    return M


@numba.njit(cache=True)
def stiffness_system(inv, rock, H, x, vp, v0, g, pos, vel, force, omega, mass, h, started,
                     v0s, G, pair_node, pair_rock, Hp, t, vr, slot):
    """The contacts' node stiffness of the step as an added inertia (module docstring).

    Entry k: node inv[k] (among the U nodes, at x (U, 3) [m]), rock rock[k], block H[k] (3, 3)
    [N/m] (TriangleSet.node_stiffness). The blocks of one node and rock are summed, their
    positive part kept and taken BETA times (Hp). The node gets f = -h Hp ((v - v_r) -
    (v_prev - v_r,prev)) on top of the contact force of t_n: v, v_prev its velocities of
    t_n+1/2 and t_n-1/2, v_r the rock's at the node (its change over the step taken as
    h F / m). Solved with the step: (I + h G Hp) v = v0 + h G Hp t, t = v_prev + (v_r -
    v_r,prev), so the step's velocity without the dashpots and its dv/df become v0s = A^-1 (v0
    + h G Hp t) and G = A^-1 diag(g) (symmetrised). Nothing on the structure's first (half)
    step. Out: v0s (U, 3), G (U, 3, 3), per pair its node, rock, Hp, t and v_r; slot (U x
    n_rocks,) all -1 on entry and on return. Returns the pair count."""
    U = v0.shape[0]
    for u in range(U):
        for a in range(3):
            v0s[u, a] = v0[u, a]
            for b in range(3):
                G[u, a, b] = 0.0
            G[u, a, a] = g[u, a]
    if not started or inv.shape[0] == 0:
        return 0
    nr = mass.shape[0]
    M = _merge_blocks(inv, rock, H, nr, pair_node, pair_rock, Hp, slot)
    Hs = np.zeros((U, 3, 3))
    rhs = np.zeros((U, 3))
    for p in range(M):
        u = pair_node[p]
        i = pair_rock[p]
        slot[u * nr + i] = -1
        _positive_part3(Hp[p])
        Hp[p] *= BETA
        vr[p, 0], vr[p, 1], vr[p, 2] = _rock_velocity_at(pos, vel, force, omega, mass, i, x[u], h)
        for a in range(3):
            # the relative displacement's second difference: (v - v_r) - (v_prev - v_r,prev)
            t[p, a] = vp[u, a] + h / mass[i] * force[i, a]
        for a in range(3):
            for b in range(3):
                Hs[u, a, b] += Hp[p, a, b]
                rhs[u, a] += Hp[p, a, b] * t[p, b]
    A = np.empty((3, 3))
    b0 = np.empty(3)
    for u in range(U):
        if Hs[u, 0, 0] == 0.0 and Hs[u, 1, 1] == 0.0 and Hs[u, 2, 2] == 0.0:
            continue
        for a in range(3):
            for b in range(3):
                A[a, b] = (1.0 if a == b else 0.0) + h * g[u, a] * Hs[u, a, b]
            b0[a] = v0[u, a] + h * g[u, a] * rhs[u, a]
        _inverse3(A, b0, G[u], v0s[u], g[u])
    return M


@numba.njit(cache=True)
def _positive_part3(S):
    """S (3, 3) symmetric := its positive semi-definite part (negative eigenvalues set to 0),
    by cyclic Jacobi rotations to round-off; unchanged where Gershgorin's bound shows it
    semi-definite."""
    low = 0.0
    for a in range(3):
        ga = S[a, a]
        for b in range(3):
            if b != a:
                ga -= abs(S[a, b])
        low = min(low, ga)
    if low >= 0.0:
        return
    V = np.eye(3)
    D = S.copy()
    for _ in range(50):
        off = abs(D[0, 1]) + abs(D[0, 2]) + abs(D[1, 2])
        if off <= 1e-15 * (abs(D[0, 0]) + abs(D[1, 1]) + abs(D[2, 2])):
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if D[p, q] == 0.0:
                continue
            th = 0.5 * (D[q, q] - D[p, p]) / D[p, q]
            t = (1.0 if th >= 0.0 else -1.0) / (abs(th) + math.sqrt(th * th + 1.0))
            c = 1.0 / math.sqrt(t * t + 1.0)
            sn = t * c
            for k in range(3):               # D := J^T D J, V := V J
                dkp = D[k, p]
                dkq = D[k, q]
                D[k, p] = c * dkp - sn * dkq
                D[k, q] = sn * dkp + c * dkq
            for k in range(3):
                dpk = D[p, k]
                dqk = D[q, k]
                D[p, k] = c * dpk - sn * dqk
                D[q, k] = sn * dpk + c * dqk
            for k in range(3):
                vkp = V[k, p]
                vkq = V[k, q]
                V[k, p] = c * vkp - sn * vkq
                V[k, q] = sn * vkp + c * vkq
    for a in range(3):
        for b in range(3):
            s = 0.0
            for k in range(3):
                if D[k, k] > 0.0:
                    s += V[a, k] * D[k, k] * V[b, k]
            S[a, b] = s


@numba.njit(cache=True)
def _inverse3(A, b, Gu, vu, gu):
    """vu := A^-1 b, Gu := sym(A^-1 diag(gu)) for a 3 x 3 A (cofactors)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    inv = np.empty((3, 3))
    inv[0, 0] = c00 / det
    inv[1, 0] = c01 / det
    inv[2, 0] = c02 / det
    inv[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) / det
    inv[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
    inv[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
    inv[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) / det
    inv[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
    inv[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
    for a in range(3):
        vu[a] = inv[a, 0] * b[0] + inv[a, 1] * b[1] + inv[a, 2] * b[2]
    for a in range(3):
        for b in range(3):
            Gu[a, b] = 0.5 * (inv[a, b] * gu[b] + inv[b, a] * gu[a])


@numba.njit(cache=True)
def stiffness_forces(pair_node, Hp, t, vr, M, v0s, G, f, vp, h, dt):
    """The added inertia's forces with the dashpots' f (U, 3) [N] on the nodes: the nodes'
    velocities v = v0s + G f, then per pair F = -h Hp (v - t), added to f. Returns (F (M, 3),
    work on the nodes (trapezoid velocity) [J], work on the rocks [J])."""
    U = v0s.shape[0]
    v = np.empty((U, 3))
    for u in range(U):
        for a in range(3):
            v[u, a] = v0s[u, a] + G[u, a, 0] * f[u, 0] + G[u, a, 1] * f[u, 1] + G[u, a, 2] * f[u, 2]
    F = np.zeros((M, 3))
    wn = 0.0
    wr = 0.0
    for p in range(M):
        u = pair_node[p]
        for a in range(3):
            s = 0.0
            for b in range(3):
                s += Hp[p, a, b] * (v[u, b] - t[p, b])
            F[p, a] = -h * s
        for a in range(3):
            wn += dt * F[p, a] * 0.5 * (vp[u, a] + v[u, a])
            wr -= h * F[p, a] * vr[p, a]
    for p in range(M):
        for a in range(3):
            f[pair_node[p], a] += F[p, a]
    return F, wn, wr


@numba.njit(cache=True)
def unique_nodes(nodes, slot):
    """(the distinct node ids of `nodes` in first-seen order, each entry's index among them);
    slot (n_interface_nodes,) all -1 on entry and on return."""
    uniq = np.empty(nodes.shape[0], np.int64)
    inv = np.empty(nodes.shape[0], np.int64)
    m = 0
    for e in range(nodes.shape[0]):
        i = nodes[e]
        if slot[i] < 0:
            slot[i] = m
            uniq[m] = i
            m += 1
        inv[e] = slot[i]
    for j in range(m):
        slot[uniq[j]] = -1
    return uniq[:m], inv


@numba.njit(cache=True)
def implicit_dashpots(first, inv, w, n, c, fe, vp, v0, G, rock, P, pos, vel, omega, force, mass,
                      dt, h, F, f):
    """The step's dashpot forces (module docstring). Dashpot k: node entries first[k]:first[k+1]
    (inv: the entry's node among the U nodes, w its weight), normal n[k], coefficient c[k]
    [N s/m], clip fe[k] [N], rock rock[k] at P[k]; vp, v0 (U, 3), G (U, 3, 3): the nodes'
    velocity before the step, the step's velocity without the dashpots and dv/df [m/(N s)]
    (diagonal but for the nodes with contact stiffness, `stiffness_system`); pos, vel, omega,
    force, mass: the rocks at t_n; h [s]: how long the rocks take F (dt, or dt / 2 on the
    structure's first step, as the nodes do). Out: F (K,) [N, on the rock along n], f (U, 3)
    [N, on the nodes]. Returns (work on the nodes, work on the rocks) [J] over the step."""
    K = c.shape[0]
    U = v0.shape[0]
    W = np.zeros((K, U))
    for k in range(K):
        for e in range(first[k], first[k + 1]):
            W[k, inv[e]] += w[e]
    vr = np.empty(K)                     # n . the rock's velocity at P, t_n+1/2, no dashpots
    r0 = np.empty(K)                     # approach rate at v0
    for k in range(K):
        ux, uy, uz = _rock_velocity_at(pos, vel, force, omega, mass, rock[k], P[k], h)
        vr[k] = n[k, 0] * ux + n[k, 1] * uy + n[k, 2] * uz
        s = 0.0
        for u in range(U):
            if W[k, u] != 0.0:
                s += W[k, u] * (n[k, 0] * v0[u, 0] + n[k, 1] * v0[u, 1] + n[k, 2] * v0[u, 2])
        r0[k] = s - vr[k]
    # A = C^-1 + B: B_kl = sum_u W_ku W_lu n_k . G_u n_l (the nodes at the half step)
    # + n_k . n_l dt / (2 m) for dashpots on the same rock (its centre at the half step)
    B = _node_coupling(first, inv, W, n, G)
    A = np.zeros((K, K))
    for k in range(K):
        A[k, k] = 1.0 / c[k]
        for l in range(K):
            b = B[k, l]
            if rock[k] == rock[l]:
                b += 0.5 * h / mass[rock[k]] * (n[k, 0] * n[l, 0] + n[k, 1] * n[l, 1] + n[k, 2] * n[l, 2])
            A[k, l] += b
    clipped_solve(A, r0, -fe, F)
    for u in range(U):
        for a in range(3):
            f[u, a] = 0.0
    work_r = 0.0
    for k in range(K):
        for u in range(U):
            wk = W[k, u]
            if wk == 0.0:
                continue
            for a in range(3):
                f[u, a] -= wk * F[k] * n[k, a]
        # the rock's mean velocity along n over the step, its own dashpots' half included
        dv = 0.0
        for l in range(K):
            if rock[l] == rock[k]:
                dv += F[l] * (n[k, 0] * n[l, 0] + n[k, 1] * n[l, 1] + n[k, 2] * n[l, 2])
        work_r += h * F[k] * (vr[k] + 0.5 * h * dv / mass[rock[k]])
    work_n = 0.0
    for u in range(U):
        for a in range(3):
            # the trapezoid velocity of the step, as the structure's work sums take it
            gf = G[u, a, 0] * f[u, 0] + G[u, a, 1] * f[u, 1] + G[u, a, 2] * f[u, 2]
            work_n += dt * f[u, a] * 0.5 * (vp[u, a] + v0[u, a] + gf)
    return work_n, work_r


@numba.njit(cache=True)
def _node_coupling(first, inv, W, n, G):
    """B (K, K): B_kl = sum_u W_ku W_lu n_k . G_u n_l, summed over the nodes u two dashpots
    share (in increasing u), by the node -> dashpot incidence: a pocket's hundred dashpots of
    three nodes each cost their shared nodes, not K^2 U."""
    K, U = W.shape
    start = np.zeros(U + 1, np.int64)
    last = np.full(U, -1, np.int64)
    for k in range(K):
        for e in range(first[k], first[k + 1]):
            u = inv[e]
            if last[u] != k:
                last[u] = k
                start[u + 1] += 1
    for u in range(U):
        start[u + 1] += start[u]
    of = np.empty(start[U], np.int64)
    fill = start[:U].copy()
    last[:] = -1
    for k in range(K):
        for e in range(first[k], first[k + 1]):
            u = inv[e]
            if last[u] != k:
                last[u] = k
                of[fill[u]] = k
                fill[u] += 1
    B = np.zeros((K, K))
    for u in range(U):
        for p in range(start[u], start[u + 1]):
            k = of[p]
            for q in range(start[u], start[u + 1]):
                l = of[q]
                B[k, l] += W[k, u] * W[l, u] * _quad(n[k], G[u], n[l])
    return B


@numba.njit(cache=True)
def _quad(a, G, b):
    """a . G b (in the operation order of the diagonal case when G is diagonal)."""
    s = 0.0
    for p in range(3):
        for q in range(3):
            if G[p, q] != 0.0:
                s += a[p] * G[p, q] * b[q]
    return s


@numba.njit(cache=True)
def clipped_solve(A, b, lo, x):
    """x minimising x.A x / 2 - b.x subject to x >= lo, A symmetric positive definite (the
    dashpot forces: A x = b where x > lo, A x >= b where x = lo): exact active set, at most
    4 K + 4 passes (then x is projected onto x >= lo)."""
    K = b.shape[0]
    free = np.ones(K, np.bool_)
    for _ in range(4 * K + 4):
        _solve_free(A, b, lo, free, x)
        changed = False
        for k in range(K):
            if free[k] and x[k] < lo[k]:
                free[k] = False
                changed = True
        if changed:
            continue
        for k in range(K):
            if not free[k]:
                gk = -b[k]
                for l in range(K):
                    gk += A[k, l] * x[l]
                if gk < 0.0:
                    free[k] = True
                    changed = True
        if not changed:
            return
    for k in range(K):
        x[k] = max(x[k], lo[k])


@numba.njit(cache=True)
def _solve_free(A, b, lo, free, x):
    """x = lo on the bound entries, A_ff x_f = b_f - A_fb lo_b on the free ones (Cholesky)."""
    K = b.shape[0]
    idx = np.nonzero(free)[0]
    m = idx.shape[0]
    for k in range(K):
        x[k] = lo[k]
    if m == 0:
        return
    L = np.zeros((m, m))
    y = np.empty(m)
    for p in range(m):
        s = b[idx[p]]
        for k in range(K):
            if not free[k]:
                s -= A[idx[p], k] * lo[k]
        y[p] = s
        for q in range(p + 1):
            t = A[idx[p], idx[q]]
            for r in range(q):
                t -= L[p, r] * L[q, r]
            L[p, q] = math.sqrt(t) if p == q else t / L[q, q]
    for p in range(m):                   # L z = y
        s = y[p]
        for r in range(p):
            s -= L[p, r] * y[r]
        y[p] = s / L[p, p]
    for p in range(m - 1, -1, -1):       # L^T x = z
        s = y[p]
        for r in range(p + 1, m):
            s -= L[r, p] * y[r]
        y[p] = s / L[p, p]
    for p in range(m):
        x[idx[p]] = y[p]
