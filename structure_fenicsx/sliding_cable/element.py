"""The sliding cable element: one rope over an ordered path of nodes, with stick/slip
friction at its nodes (see `SlidingCable`).

Only numpy and numba are imported, so the element can be tested without dolfinx.  It works
on plain ``(n, 3)`` arrays of the cable's *path* nodes; mapping to and from global nodes
(and MPI) is the business of `component.SlidingCableComponent`.
"""

from __future__ import annotations

import math

import numpy as np

from .chain import chain_lengths, chain_tensions, nodal_internal_force, segment_geometry
from .friction import BISECTOR, RESULTANT
from .return_mapping import ReturnMapStatus, return_map

__all__ = ["SlidingCable"]

_DUAL_DP = int(ReturnMapStatus.DUAL_DP)
_DUAL_DP_INEXACT = int(ReturnMapStatus.DUAL_DP_INEXACT)
_KEPT_STATE = int(ReturnMapStatus.KEPT_STATE)


class SlidingCable:
    r"""Sliding cable over an ordered path of nodes, with stick/slip friction at its nodes.

    Units SI: lengths m, forces N, stresses Pa, energy J, mass kg.

    **Elastic model** (Sautter et al. 2021, eq. 4-8).  The rope runs through the path nodes
    ``x_0 .. x_{n-1}`` (segments ``s = 0..n-2`` between ``x_s`` and ``x_{s+1}``, unit
    vectors ``e_s``, lengths ``l_s``).  The path is split into *chains* at the interior
    nodes that have friction (``mu > 0``); the rope slides freely through frictionless
    interior nodes, so a chain is a sliding cable of its own.  Chain ``c`` owns an
    unstretched length ``L_c`` (state variable, ``sum_c L_c = L`` always) and has current
    length ``l_c = sum_{s in c} l_s``, stretch ``lam_c = l_c/L_c``, Green-Lagrange strain
    ``eps_c = (l_c^2 - L_c^2)/(2 L_c^2)``, 2nd PK stress ``S_c = S_pre + E eps_c`` and
    axial force (uniform along the chain)

        N_c = A * S_c * l_c / L_c ,       strain energy  W_c = A L_c S_c^2 / (2E).

    With ``no_compression`` (default) a chain with ``S_c <= 0`` carries exactly zero force
    and energy.  With ``mu = 0`` everywhere there is one chain and this is exactly the
    paper's uniform-tension element computed from total lengths.

    **Sign convention.**  ``internal_force`` returns ``f_int = dW/dx`` (at fixed ``L_c``),
    so the equation of motion is ``M a = f_ext - f_int``:

        f_int[i] = N_{c(i-1)} e_{i-1} - N_{c(i)} e_i        (N_{c(-1)} = N_{c(n-1)} = 0),

    e.g. ``f_int[0] = -N e_0``: the restoring force ``-f_int`` pulls the end nodes into the
    rope.  For one chain ``f_int = N T`` with ``T`` of eq. 8.

    **Friction model.**  At friction node ``k`` (path node ``p``, between chain ``a`` ending
    with ``e_a = e_{p-1}`` and chain ``b`` starting with ``e_b = e_p``, turning angle
    ``theta``) the rope sticks (no material passes) while

        |N_a - N_b| <= F = mu * R_n ,      R_n = (N_a + N_b) sin(theta/2),

    ``R_n`` being the component of the rope's resultant ``N_a e_a - N_b e_b`` on the node
    along the angle bisector (the normal force; ``= |resultant|`` when ``N_a = N_b``).
    Above the limit, unstretched rope passes from the low-tension to the high-tension side
    until ``|N_a - N_b| = F`` (return mapping).  This is Coulomb friction of the paper's
    form ``Delta N = mu * F_bar`` with the normal force evaluated consistently, so that a
    wrap of angle ``phi`` over ``M`` nodes holds the ratio ``((1+mu s)/(1-mu s))^M``,
    ``s = sin(phi/2M)``, which tends to the capstan value ``exp(mu phi)``.
    ``friction_normal="resultant"`` uses the paper's literal ``F = mu |N_a e_a - N_b e_b|``
    instead (its capstan limit is ``exp(mu phi / sqrt(1-mu^2))``, 3 % above for mu=0.25).
    All nodes are mapped *simultaneously*: the per-node conditions form one small
    tridiagonal complementarity problem in the transfers, solved by an active-set Newton
    method to machine precision, so the result does not depend on the node order and the
    amount of rope is conserved exactly.  The return mapping is rate independent (``dt``
    is not used); it is backward-Euler in the slip (limit evaluated with the end-of-step
    tensions).

    **Energy.**  ``dissipated_energy`` accumulates the friction work
    ``sum_k |N_a - N_b| * (rope length slipped through node k)`` (end-of-step jump, which
    equals the limit F at slipping nodes; slipped length = unstretched transfer times the
    mean stretch of the two sides).  With it, kinetic + strain + dissipated energy balances
    the external work of a central-difference run (0.2 % in the tests).
    ``elastic_energy_released`` accumulates ``W(x, L_old) - W(x, L_new) >= 0`` of each
    return mapping for comparison; it exceeds the friction work by the elastic
    "overshoot" of the trial state, an O(dt) effect that the leapfrog work does not see.
    The strain energy depends on the friction state, and a state belongs to the positions
    it was mapped at: after ``update(x_{n+1})`` the energy of ``x_n`` is
    ``strain_energy(x_n, previous=True)`` and the friction work up to ``t_n`` is
    ``dissipated_energy - last_friction_work`` (what `Structure.energies` reports).

    **Use in an explicit central-difference step** (``u_n`` known)::

        f = f_ext - cable.internal_force(x_n)        # uses the committed friction state
        v_{n+1/2} = v_{n-1/2} + dt * f / m
        x_{n+1}   = x_n + dt * v_{n+1/2}
        cable.update(x_{n+1}, dt)                     # return mapping at x_{n+1}, commit

    ``internal_force`` is pure (the forces of the committed state: the elastic *trial*
    response if called at positions other than the last ``update``).  After
    ``update(x)``, ``internal_force(x)`` satisfies the friction law exactly.

    Parameters
    ----------
    X : (n, 3) reference coordinates of the ordered path nodes [m], n >= 2.
    E, A, rho : Young's modulus [Pa] > 0, cross-section [m^2] > 0, density [kg/m^3] >= 0.
    prestress : 2nd Piola-Kirchhoff prestress S_pre [Pa].
    mu : friction coefficient [-] >= 0 at every interior node; a scalar or an array of
        length n-2 (interior nodes 1..n-2).  End nodes are the rope's attachments.
    no_compression : a slack chain carries zero force.
    unstretched_length : L [m], default the reference path length.  Initially it is
        distributed over the chains in proportion to their reference lengths (uniform
        stretch, hence uniform tension: a state that satisfies the friction law).
    friction_normal : "bisector" (default) or "resultant" (see above).
    """

    def __init__(self, X, E, A, rho, prestress=0.0, mu=0.0, no_compression=True,
                 unstretched_length=None, name="cable", friction_normal="bisector",
                 tol=1e-10, max_iter=25, max_sweeps=20000):
        self.name = str(name)
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"{self.name}: X must have shape (n, 3), got {X.shape}")
        n = X.shape[0]
        if n < 2:
            raise ValueError(f"{self.name}: a cable needs at least two nodes, got {n}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{self.name}: X contains non-finite coordinates")
        for nm, v in (("E", E), ("A", A), ("rho", rho), ("prestress", prestress)):
            if not np.isscalar(v) or not np.isfinite(v):
                raise ValueError(f"{self.name}: {nm} must be a finite scalar, got {v!r}")
        if E <= 0:
            raise ValueError(f"{self.name}: Young's modulus E must be > 0, got {E}")
        if A <= 0:
            raise ValueError(f"{self.name}: cross-section A must be > 0, got {A}")
        if rho < 0:
            raise ValueError(f"{self.name}: density rho must be >= 0, got {rho}")
        seg = np.linalg.norm(np.diff(X, axis=0), axis=1)
        Lref = float(seg.sum())
        bad = np.nonzero(seg <= 1e-12 * max(Lref, 1e-300))[0]
        if bad.size:
            s = int(bad[0])
            raise ValueError(
                f"{self.name}: zero-length segment {s}: consecutive path nodes {s} and {s + 1} "
                f"are repeated/coincide (length {seg[s]:.3e} m)")
        mu_arr = np.asarray(mu, dtype=float)
        if mu_arr.ndim == 0:
            mu_arr = np.full(max(n - 2, 0), float(mu_arr))
        elif mu_arr.shape != (max(n - 2, 0),):
            raise ValueError(f"{self.name}: mu must be a scalar or have length n-2 = {n - 2} "
                             f"(interior nodes), got shape {mu_arr.shape}")
        if not np.all(np.isfinite(mu_arr)):
            raise ValueError(f"{self.name}: friction coefficient mu must be finite")
        if np.any(mu_arr < 0):
            raise ValueError(f"{self.name}: friction coefficient mu must be >= 0, got "
                             f"min {mu_arr.min()}")
        if unstretched_length is None:
            L = Lref
        else:
            L = float(unstretched_length)
            if not np.isfinite(L) or L <= 0:
                raise ValueError(f"{self.name}: unstretched_length must be > 0, got "
                                 f"{unstretched_length!r}")
        if friction_normal not in ("bisector", "resultant"):
            raise ValueError(f"{self.name}: friction_normal must be 'bisector' or "
                             f"'resultant', got {friction_normal!r}")

        self.n = n
        self.X = X.copy()
        self.E = float(E)
        self.A = float(A)
        self.rho = float(rho)
        self.prestress = float(prestress)
        self.no_compression = bool(no_compression)
        self.L = L
        self.mu = mu_arr
        self.friction_normal = friction_normal
        self._mode = BISECTOR if friction_normal == "bisector" else RESULTANT
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.max_sweeps = int(max_sweeps)
        self._warm = False

        # chains: split at interior nodes with mu > 0
        fnode = np.nonzero(mu_arr > 0)[0] + 1          # path node index of friction nodes
        seg_chain = np.zeros(n - 1, dtype=np.int64)
        for p in fnode:
            seg_chain[p:] += 1
        C = len(fnode) + 1
        self.n_chains = C
        self._fnode = fnode.astype(np.int64)
        self._fmu = mu_arr[fnode - 1].copy() if len(fnode) else np.zeros(0)
        self._seg_chain = seg_chain
        self.chain_first_seg = np.concatenate(([0], fnode)).astype(np.int64)
        lc_ref = np.bincount(seg_chain, weights=seg, minlength=C)
        self._Lc = L * lc_ref / Lref
        # scratch (reused every call: no allocation per step)
        self._d = np.zeros((n - 1, 3))
        self._ls = np.zeros(n - 1)
        self._lc = np.zeros(C)
        self._N = np.zeros(C)
        self._kap = np.zeros(C)
        m = C - 1
        self._L0 = np.zeros(C)
        self._delta = np.zeros(m)
        self._beta = np.zeros(m)
        self._u = np.zeros(C)
        self._phi = np.zeros(C)
        self._ta = np.zeros(m)
        self._tb = np.zeros(m)
        self._tc = np.zeros(m)
        self._td = np.zeros(m)
        self._state = np.zeros(m, dtype=np.int64)
        self._prop = np.zeros(m, dtype=np.int64)
        self._hh = np.zeros(m)
        self._P = np.zeros(C)
        self._vstar = np.zeros(C)
        self._slip = np.zeros(max(m, 0), dtype=np.int64)
        self._st0 = np.zeros(max(m, 0), dtype=np.int64)
        self.max_active_set = 30      # rounds of `solve_active_set` before the DP fallback
        self._dpw = np.zeros(1, dtype=np.int64)   # 1: _vstar holds the last step's DP maximisers
        # ghost tension g_c / L_c of the friction law (see log_tension): 1e-13 EA at the
        # reference distribution of the rope over the chains
        self._gch = 1e-13 * self.E * self.A * self._Lc.copy()
        self.n_full_pdas = 8
        self._slip_total = np.zeros(m)
        self.dissipated_energy = 0.0
        # the friction state before the last `update` and that update's friction work [J]:
        # the state valid at the positions the update started from (see `strain_energy`)
        self._Lc_prev = self._Lc.copy()
        self.last_friction_work = 0.0
        self.elastic_energy_released = 0.0
        # the last update's solver path (see `last_status`) and the counts of updates that
        # needed the DP (n_fallback), did not pass the KKT check (n_not_converged), kept the
        # previous state (n_kept_state)
        self.last_newton_iterations = 0
        self.last_active_set_rounds = 0
        self._last_status = int(ReturnMapStatus.NEWTON)
        self.n_not_converged = 0
        self.n_fallback = 0
        self.n_kept_state = 0

    # ---------------------------------------------------------------- state access
    @property
    def last_status(self):
        """The `ReturnMapStatus` of the last `update`: which solver gave its state."""
        return ReturnMapStatus(self._last_status)

    @property
    def chain_unstretched_lengths(self):
        """Unstretched rope length in each chain [m] (copy); sums to L."""
        return self._Lc.copy()

    @property
    def friction_nodes(self):
        """Path indices of the interior nodes with friction (chain boundaries)."""
        return self._fnode.copy()

    @property
    def slip_state(self):
        """Per friction node after the last update: 0 stick, +1/-1 slipped towards the
        lower/higher path index side (material moved into the chain before/after it)."""
        return self._state.copy()

    @property
    def slipped_material(self):
        """Cumulative signed unstretched rope length passed through each friction node [m]
        (positive: towards the lower path index)."""
        return self._slip_total.copy()

    def get_state(self):
        return {"Lc": self._Lc.copy(), "dissipated_energy": self.dissipated_energy,
                "elastic_energy_released": self.elastic_energy_released,
                "state": self._state.copy(),
                "slipped_material": self._slip_total.copy()}

    def set_state(self, state):
        Lc = np.asarray(state["Lc"], dtype=float)
        if Lc.shape != self._Lc.shape or np.any(Lc <= 0):
            raise ValueError(f"{self.name}: bad chain lengths in state")
        self._Lc[:] = Lc
        self._Lc_prev[:] = Lc
        self.last_friction_work = 0.0
        self.dissipated_energy = float(state.get("dissipated_energy", 0.0))
        self.elastic_energy_released = float(state.get("elastic_energy_released", 0.0))
        if "state" in state:
            self._state[:] = state["state"]
        if "slipped_material" in state:
            self._slip_total[:] = state["slipped_material"]

    def _check_x(self, x):
        if x.shape != (self.n, 3):
            raise ValueError(f"{self.name}: x must have shape ({self.n}, 3), got {x.shape}")
        if x.dtype != np.float64 or not x.flags.c_contiguous:
            x = np.ascontiguousarray(x, dtype=np.float64)
        return x

    # ---------------------------------------------------------------- physics
    def internal_force(self, x, out=None):
        """Internal force f_int (n, 3) [N] at positions x for the committed friction state;
        ``M a = f_ext - f_int``.  Pure; writes into ``out`` if given."""
        x = self._check_x(x)
        if out is None:
            out = np.empty((self.n, 3))
        nodal_internal_force(x, self._seg_chain, self._Lc, self.A, self.E, self.prestress,
                             self.no_compression, self._d, self._ls, self._lc, self._N,
                             self._kap, out)
        return out

    def update(self, x, dt=None, accumulate=False):
        """Return mapping of the friction state at positions x (all nodes simultaneously)
        and commit it.  Call once per time step after the positions are updated, before
        ``internal_force`` at those positions.  ``dt`` is unused (rate-independent law).
        ``accumulate``: a further sub-step of the same structure step (`Structure.sub_step`):
        the state "before the last update" stays the step's start state and
        ``last_friction_work`` sums the sub-steps' work.  Returns the friction work of this
        update [J]."""
        if self.n_chains == 1:
            return 0.0
        x = self._check_x(x)
        if not accumulate:
            self._Lc_prev[:] = self._Lc
            self.last_friction_work = 0.0
        diss, fw, nit, rounds, status = return_map(
            x, self._seg_chain, self._fnode, self._fmu, self._mode, self._Lc, self.A,
            self.E, self.prestress, self.no_compression, self.tol, self.max_iter,
            self._d, self._ls, self._lc, self._N, self._kap, self._L0, self._delta,
            self._beta, self._u, self._phi, self._ta, self._tb, self._tc, self._td,
            self._state, self._warm, self._gch,
            self._hh, self._prop, self.n_full_pdas, self._P, self._vstar, self._slip,
            self._dpw, self._st0, self.max_active_set)
        self._warm = True
        self.last_newton_iterations = nit
        self.last_active_set_rounds = rounds
        self._last_status = status
        if status >= _DUAL_DP:
            self.n_fallback += 1
        if status == _KEPT_STATE:
            self.n_kept_state += 1
        if status >= _DUAL_DP_INEXACT:
            self.n_not_converged += 1
        self._slip_total += self._delta
        self.dissipated_energy += fw
        self.elastic_energy_released += diss
        self.last_friction_work += fw
        return fw

    def _chain_state(self, x):
        x = self._check_x(x)
        segment_geometry(x, self._d, self._ls)
        chain_lengths(self._ls, self._seg_chain, self._lc)
        chain_tensions(self._lc, self._Lc, self.A, self.E, self.prestress,
                       self.no_compression, self._N, self._kap)
        return self._ls.copy(), self._lc.copy(), self._N.copy()

    def tension(self, x):
        """Axial force per segment [N], shape (n-1,); uniform within a chain."""
        _, _, N = self._chain_state(x)
        return N[self._seg_chain]

    def strain_energy(self, x, previous=False):
        """Elastic energy sum_c A L_c S_c^2/(2E) [J] (zero for slack chains) at positions x.

        The energy is a function of the positions AND the friction state L_c, and a state
        belongs to the positions it was mapped at.  Default: the committed state (valid at
        the positions of the last `update`).  ``previous=True``: the state before the last
        `update` (valid at the positions the update started from, x_n when the last update
        was at x_n+1).  Pairing x_n with the state of x_n+1 is wrong while the rope slips:
        the rope that passed a node during the step is then missing from (or added to) the
        chains at their old lengths, an error ~ EA (slip per step)^2 / L_c, i.e. O(dt^2)
        and far above the true energy of a lightly loaded, stiff rope."""
        Lc = self._Lc_prev if previous else self._Lc
        _, lc, _ = self._chain_state(x)
        lam = lc / Lc
        S = self.prestress + 0.5 * self.E * (lam * lam - 1.0)
        w = self.A * Lc * S * S / (2.0 * self.E)
        if self.no_compression:
            w = np.where(S > 0.0, w, 0.0)
        return float(w.sum())

    def segment_unstretched_lengths(self, x):
        """Unstretched rope in each segment [m] (uniform stretch inside a chain)."""
        ls, lc, _ = self._chain_state(x)
        c = self._seg_chain
        cnt = np.bincount(c, minlength=self.n_chains).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(lc[c] > 0.0, ls / lc[c], 1.0 / cnt[c])
        return self._Lc[c] * share

    def lumped_mass(self, x):
        """Rope mass rho*A*L along the current path: half of each segment's rope to each end
        node, shape (n,); the sum is rho*A*L (to round-off)."""
        Ls = self.segment_unstretched_lengths(x)
        ms = self.rho * self.A * Ls
        m = np.zeros(self.n)
        m[:-1] += 0.5 * ms
        m[1:] += 0.5 * ms
        return m

    def stable_dt(self, x, m_nodes=None, fixed=None):
        """Critical central-difference step 2/omega_max [s] (no safety factor).

        ``m_nodes``: (n,) global nodal masses at the path nodes (default: own lumped mass);
        ``fixed``: optional boolean mask of supported path nodes (treated as immovable).
        Bound: the friction nodes are taken as stuck (stiffest state), so each chain is a
        rank-one sliding cable with k_c = dN_c/dl_c (never below its value at lam = 1);
        the node masses are shared between the chains (and, for the geometric stiffness
        N/l_s, between the segments) meeting at a node in proportion to their stiffness,
        which makes max over chains of k_c T_c^T M_c^-1 T_c a rigorous upper bound on the
        material eigenvalue; the geometric bound is added (Weyl).  For one chain and no
        geometric part this is exactly omega^2 = k sum_i |T_i|^2 / m_i.
        """
        x = self._check_x(x)
        if m_nodes is None:
            m_nodes = self.lumped_mass(x)
        m_nodes = np.asarray(m_nodes, dtype=float)
        if m_nodes.shape != (self.n,) or np.any(~(m_nodes > 0)):
            raise ValueError(f"{self.name}: m_nodes must be (n,) positive masses")
        invm = 1.0 / m_nodes
        if fixed is not None:
            fixed = np.asarray(fixed, dtype=bool)
            invm = np.where(fixed, 0.0, invm)
        ls, lc, N = self._chain_state(x)
        d = self._d.copy()
        n, C = self.n, self.n_chains
        lam = np.maximum(lc / self._Lc, 1.0)
        Sk = np.maximum(self.prestress + 0.5 * self.E * (3 * lam * lam - 1.0), self.E)
        k = self.A * Sk / self._Lc
        c = self._seg_chain
        # |T_ci|^2 for the chain-local direction vectors
        # node i is interior to chain c(i-1)==c(i), or a boundary of two chains / an end.
        T2_left = np.zeros(n)   # contribution of chain c(i-1) at node i
        T2_right = np.zeros(n)  # contribution of chain c(i) at node i
        T2_right[0] = 1.0
        T2_left[n - 1] = 1.0
        if n > 2:
            same = c[:-1] == c[1:]                       # interior node of a chain
            Tin = d[:-1] - d[1:]
            T2in = np.einsum("ij,ij->i", Tin, Tin)
            T2_left[1:-1] = np.where(same, T2in, 1.0)
            T2_right[1:-1] = np.where(same, 0.0, 1.0)
        cl = np.empty(n, dtype=np.int64)
        cr = np.empty(n, dtype=np.int64)
        cl[1:] = c
        cl[0] = c[0]
        cr[:-1] = c
        cr[-1] = c[-1]
        wl = k[cl] * T2_left
        wr = k[cr] * T2_right
        wl[0] = 0.0
        wr[-1] = 0.0
        Wn = (wl + wr) * invm
        lamc = np.zeros(C)
        np.add.at(lamc, cl, np.where(wl > 0, Wn, 0.0))
        np.add.at(lamc, cr, np.where(wr > 0, Wn, 0.0))
        om2 = lamc.max()
        # geometric stiffness N_s/l_s
        Ns = np.maximum(N[c], 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            g_s = np.where(ls > 0, Ns / ls, 0.0)
        g = np.zeros(n)
        g[:-1] += g_s
        g[1:] += g_s
        g *= invm
        om2 += float(np.max(g[:-1] + g[1:]))
        if om2 <= 0:
            return math.inf
        return 2.0 / math.sqrt(om2)
