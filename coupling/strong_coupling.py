"""Strong (iterative) DEM-FEM coupling: the contact force of the END of the step, implicitly.

With explicit central difference u_n+1 depends only on the forces of t_n, so a Gauss-Seidel
loop around the weak scheme (coupling.simulation) converges in one pass and changes nothing.
Strong coupling here means the net's update uses the interface force of t_n+1, found as the
fixed point

    v_n+1/2(F) = v0 + g F,   u_n+1(F) = u_n + dt v_n+1/2(F)        (affine: structure.begin_step)
    F = F_DEM(rocks advanced t_n -> t_n+1, net nodes at u_n+1(F), v_n+1/2(F))

so the contact spring between a rock and the light net nodes is integrated implicitly on the
net side. For one node of mass m on a contact spring k this is x_n+1 (1 + h^2) = 2 x_n - x_n-1
with h^2 = k dt^2/m (subcycled DEM: ~ k dt^2/2m on x_n+1, the rest on x_n), stable for every
dt, while the weak scheme needs h < 2 (`TimeStepPolicy.contact_node_dt`). The structure's own
limit (membrane waves) is unchanged: only the contact mode becomes implicit.

Each iteration costs one DEM step (nsub sub-steps) from a saved DEM state plus vector updates:
f_int(u_n) is assembled once per step. Update F_k+1 = F_k + omega_k r_k with r_k = F~(F_k) - F_k
and Aitken's dynamic relaxation (Kuettler & Wall 2008) omega_k = -omega_k-1 r_k-1.(r_k - r_k-1)
/ |r_k - r_k-1|^2, clipped to [omega_min, omega_max]; the first omega of a step is the last of
the previous step (clipped to [omega_min, omega_start_max]). F_0 is extrapolated from the last
two steps, 2 F_n - F_n-1 (`extrapolate=False`: F_n; saves ~10-30 % of the iterations). Stop when |r_k| <= tolerance * max(|F~(F_k)|, force_floor).

Commit: the structure takes F~(F_k), the force the rocks actually received in the last DEM
evaluation, whose state is kept (no extra DEM step). So action = reaction holds exactly (the
net gets each impulse one step earlier than the rock, as in any backward treatment) and the
nodes the DEM saw differ from the committed ones by dt g |r_k| (<= tolerance-level).

The rock side is unchanged (velocity Verlet with its forces of t_n for the drift), so the
rock-contact mode keeps the DEM's own step limit (`DemSystem.recommended_time_step`, handled
by the sub-cycles).
"""
import math
import time

import numpy as np


class StrongCoupling:
    """One strongly coupled step of `sim` (a coupling.simulation.Simulation with rocks and a
    membrane interface) per `step(dt)`; returns (iterations, residual).

    Counters for the run summary: `steps`, `total_iterations`, `max_iterations_used`,
    `max_residual` (relative, over all steps), `not_converged` (steps that hit
    max_iterations), `history` (list of (iterations, residual) when keep_history)."""

    def __init__(self, sim, max_iterations=20, tolerance=1e-8, omega0=0.5, omega_min=1e-4,
                 omega_max=1.0, omega_start_max=1.0, force_floor=None, keep_history=False,
                 extrapolate=True):
        if sim.interface is None or sim.dem is None or sim.structure is None:
            raise ValueError("strong coupling needs rocks and a membrane (a DEM-FEM interface)")
        if int(max_iterations) < 1 or not (tolerance > 0):
            raise ValueError("strong coupling: max_iterations >= 1 and tolerance > 0 required")
        self.sim = sim
        self.extrapolate = extrapolate
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.omega0 = float(omega0)
        self.omega_min, self.omega_max = float(omega_min), float(omega_max)
        self.omega_start_max = float(omega_start_max)
        if force_floor is None:
            # forces below this are "zero contact": tolerance x the rocks' weight (or 1 N)
            g = float(np.linalg.norm(sim.dem.gravity))
            w = sum(cl.mass for cl, _, _ in sim.dem.rocks) * g
            force_floor = w if w > 0 else 1.0
        self.force_floor = float(force_floor)
        itf = sim.interface
        n = len(itf.nodes)
        self._F = np.zeros((n, 3))          # converged interface force of the last step
        self._zero = np.zeros((n, 3))
        self._F_prev = np.zeros((n, 3))
        self._f_avg = np.zeros((n, 3))
        self._x_old = np.zeros((n, 3))
        self._x_new = np.zeros((n, 3))
        self._v_new = np.zeros((n, 3))
        self._omega = self.omega0
        self._maps = None                   # PETSc views of the structure's (v0, g) + scatter
        self.keep_history = keep_history
        self.history = []
        self.steps = 0
        self.total_iterations = 0
        self.max_iterations_used = 0
        self.max_residual = 0.0
        self.not_converged = 0
        self.dem_time = 0.0                 # wall time in DEM evaluations and restores [s]

    # -- the structure's affine map at the interface nodes (collective) -------------------
    def _gather_map(self, v0, g):
        from petsc4py import PETSc
        from structure_fenicsx.nodal_state import NodeScatter
        st = self.sim.structure.state
        if self._maps is None or self._maps[0] is not v0 or self._maps[1] is not g:
            self._destroy_maps()
            n = len(self.sim.interface.nodes)
            loc = [np.zeros(3 * n), np.zeros(3 * n)]
            size = (3 * st.n_owned, 3 * st.N)
            self._maps = (v0, g,
                          PETSc.Vec().createWithArray(v0, size=size, bsize=3, comm=st.comm),
                          PETSc.Vec().createWithArray(g, size=size, bsize=3, comm=st.comm),
                          NodeScatter(st, self.sim.interface.nodes), loc,
                          [NodeScatter.wrap(a) for a in loc])
        _, _, gv0, gg, sc, loc, lvec = self._maps
        sc.gather(gv0, lvec[0])
        sc.gather(gg, lvec[1])
        return loc[0].reshape(-1, 3), loc[1].reshape(-1, 3)

    def _destroy_maps(self):
        if self._maps is not None:
            for obj in (self._maps[2], self._maps[3], self._maps[4], *self._maps[6]):
                obj.destroy()
            self._maps = None

    # -- one DEM evaluation F~(F): the weak scheme's DEM advance without push -----------
    def _dem_eval(self, dt, nsub):
        f = self.sim._dem_path.forces(self._x_old, self._x_new, self._v_new, dt, nsub, self._f_avg)
        # F~ in its own array, summed from +0 (so without negative zeros)
        np.add(f, 0.0, out=self._f_avg)
        return self._f_avg

    def step(self, dt):
        """Advance structure and DEM from t_n to t_n+1 (collective); returns (iterations,
        relative residual |F~ - F| / max(|F~|, force_floor) of the last iteration)."""
        sim = self.sim
        s, dem, itf = sim.structure, sim.dem, sim.interface
        nsub = max(1, int(sim.subcycles))
        x_n, _ = itf.pull()
        self._x_old[:] = x_n
        itf.push(self._zero)                 # f_ext without the interface part: v0 excludes F
        v0, g = s.begin_step(dt)
        v0_i, g_i = self._gather_map(v0, g)
        t0 = time.perf_counter()
        snap = dem.save_state()
        F = self._F.copy()
        if self.extrapolate and self.steps > 1:
            F += self._F - self._F_prev
        omega = min(max(self._omega, self.omega_min), self.omega_start_max)
        r_prev = None
        it = 0
        rel = math.inf
        while True:
            it += 1
            if it > 1:
                dem.restore_state(snap)
            np.multiply(g_i, F, out=self._v_new)
            self._v_new += v0_i
            np.multiply(self._v_new, dt, out=self._x_new)
            self._x_new += self._x_old
            Ft = self._dem_eval(dt, nsub)
            r = Ft - F
            rn = float(np.linalg.norm(r))
            rel = rn / max(float(np.linalg.norm(Ft)), self.force_floor)
            if not math.isfinite(rel):
                break
            if rel <= self.tolerance or it >= self.max_iterations:
                break
            if r_prev is not None:
                dr = r - r_prev
                dd = float(np.vdot(dr, dr))
                if dd > 0.0:
                    omega = -omega * float(np.vdot(r_prev, dr)) / dd
                omega = min(max(omega, self.omega_min), self.omega_max)
            F += omega * r
            r_prev = r
        self.dem_time += time.perf_counter() - t0
        self._omega = omega
        # commit: the net takes the force the rocks received (action = reaction)
        self._F_prev[:] = self._F
        self._F[:] = Ft
        itf.push(Ft)
        s.finish_step(dt)
        self.steps += 1
        self.total_iterations += it
        self.max_iterations_used = max(self.max_iterations_used, it)
        self.max_residual = max(self.max_residual, rel) if math.isfinite(rel) else math.inf
        if not (rel <= self.tolerance):
            self.not_converged += 1
        if self.keep_history:
            self.history.append((it, rel))
        return it, rel

    # -- checkpoint -----------------------------------------------------------------------
    STATE = ("_F", "_F_prev", "_omega", "steps", "total_iterations", "max_iterations_used",
             "max_residual", "not_converged", "dem_time")

    def state_dict(self):
        """The last two interface forces, the Aitken factor and the counters (copies)."""
        return {k: (np.array(getattr(self, k)) if isinstance(getattr(self, k), np.ndarray) else getattr(self, k))
                for k in self.STATE}

    def load_state_dict(self, d):
        """Arrays are written in place (the same shapes); scalars set."""
        for k, v in d.items():
            cur = getattr(self, k)
            if isinstance(cur, np.ndarray):
                cur[...] = v
            else:
                setattr(self, k, v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v)

    def summary(self):
        """Counters for the run summary (plain numbers)."""
        return {"scheme": "strong", "steps": self.steps, "total_iterations": self.total_iterations,
                "mean_iterations": self.total_iterations / self.steps if self.steps else 0.0,
                "max_iterations_used": self.max_iterations_used,
                "max_residual": self.max_residual, "not_converged_steps": self.not_converged,
                "tolerance": self.tolerance, "max_iterations": self.max_iterations}

    def destroy(self):
        self._destroy_maps()
