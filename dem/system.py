"""The DEM system: rocks (rigid sphere clusters), planes, triangle sets, and the time step.

Coupling protocol (staggered, one DEM step per call; t_n -> t_{n+1}):

    system.set_triangle_nodes(x, v)        # net nodes at t_{n+1} (m, m/s), shape (n_nodes, 3)
    system.step(dt)                        # rocks to t_{n+1}; contact forces at t_{n+1}
    f = system.triangle_node_forces()      # (n_nodes, 3) N, force ON the nodes at t_{n+1}

Inside `step` (one compiled call, dem.system_step): half kick of the rocks with the forces of
the previous step, drift to t_{n+1}, contact forces against the triangles at the positions just
set, second half kick.  So the
structure advanced with the DEM forces of t_n gives the nodes of t_{n+1}, which give the DEM
forces of t_{n+1}: a consistent central-difference staggering with no extra lag.
Signs: the rock receives +F at the contact point, node i receives -w_i F (w_i barycentric).

Units SI; world axes as in the paper: y vertical (gravity (0, -9.81, 0) by default).
"""
import copy
import math
import warnings

import numpy as np

from .cluster import Cluster
from .contact_search import find_sphere_pairs
from .contact_laws import ContactLaw, create
from .contact_material import ContactMaterial
from .quaternion import quat_from_matrix, quat_multiply
from .rigid_body import apply_impulses, derive_all, kick, kinetic_energies, update_spheres
from .sphere_contact import rocks_may_touch
from .system_step import (DONE, N_ROCK_ROWS, R_ANGMOM, R_FORCE, R_INERTIA, R_OMEGA, R_POS,
                          R_TORQUE, R_VEL, S_BODY, S_X, entry_point)
from .triangle_set import TriangleSet
from .walls import Plane

STEPS_PER_CONTACT_WARN = 20


# attribute -> (block, row): the rock and sphere arrays are views of two blocks
_ROCK_VIEWS = (("pos", R_POS), ("vel", R_VEL), ("angmom", R_ANGMOM), ("omega", R_OMEGA),
               ("force", R_FORCE), ("torque", R_TORQUE), ("inertia", R_INERTIA))
_SPHERE_VIEWS = (("sph_x", S_X), ("sph_body", S_BODY))


def _null_set():
    """Arguments of dem_step standing for 'no triangle set' (n_sets = 0), typed like
    TriangleSet.kernel_args."""
    ro = np.zeros((0, 3))
    ro.flags.writeable = False
    f2 = np.zeros((0, 3))
    i2 = np.zeros((0, 3), np.int64)
    i1 = np.zeros(1, np.int64)
    return (ro, ro, i2, i1, np.zeros((2, 0, 3)), np.zeros((2, 1), np.int64),
            np.zeros((2, 0, 5), np.int64), np.zeros((2, 0, 7)), np.zeros((2, 0), np.int64), i1,
            np.zeros((0, 21)), np.zeros((0, 4)), i1, np.zeros(1), f2, np.zeros(0), i1)


class _Plan:
    """The argument tuple of dem_step (the law's, after dt, drift, kick_after, first) for the
    current arrays, and the function to call with it (not state: snapshots skip it; rebuilt
    whenever an array in it is replaced)."""

    def __init__(self, s):
        self.step = s._kernels.dem_step
        set_args = [ts.kernel_args() for ts in s.triangle_sets]
        self.generation = TriangleSet.generation
        self.rate = np.zeros(1)
        sets = tuple(set_args) if set_args else (_null_set(),)
        self.args = (s._rb, s.quat, s.rotm, s.mass, s.gravity, s._sb, s.sph_r, s.sph_rock,
                     s.plane_p, s.plane_n, s.par_pl, s.plane_xi, s.plane_active, s._pl_acc,
                     sets, len(set_args), self.rate)
        # the compiled entry for these argument types (5-10 us to look up); the dispatcher
        # if there is none yet, and it would type a new argument tuple the slow way on
        # every call (measured: +14 % on the impact step when each plan made after a
        # pair-list rebuild started with two dispatcher calls)
        self.fn = entry_point(self.args, self.step)

    def call(self, dt, drift, kick_after, first):
        st = self.fn(dt, drift, kick_after, first, *self.args)
        if self.fn is self.step:    # compiled by this call: take its entry from now on
            self.fn = entry_point(self.args, self.step)
        return st


def _vec3(v, what):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be three finite numbers, got {v}")
    return a


class DemSystem:
    """All DEM state and the `step(dt)` that advances it.

    Rock state arrays (n_rocks rows, world frame, SI): positions (centre of mass, m),
    velocities (m/s), quaternions (w, x, y, z; principal body frame -> world), angular
    momenta (kg m^2/s), angular_velocities (rad/s); masses (kg), inertias (principal, kg m^2).
    """

    def __init__(self, gravity=(0.0, -9.81, 0.0), law=None):
        self._plan = None
        self.law = law
        self.gravity = gravity
        self.rocks = []            # (Cluster, ContactMaterial, name)
        self.planes = []
        self.triangle_sets = []
        self._rb = np.zeros((N_ROCK_ROWS, 0, 3))    # rock block (dem.system_step), views:
        self._bind()                                  # pos, vel, angmom, omega, force, ...
        self.quat = np.zeros((0, 4))
        self.mass = np.zeros(0)
        self.time = 0.0
        self.n_steps = 0
        self._dirty = True
        self._forces_valid = False
        self._checked = (None, -1.0)

    @property
    def gravity(self):
        """Gravitational acceleration (3,) m/s^2."""
        return self._gravity

    @gravity.setter
    def gravity(self, g):
        self._gravity = _vec3(g, "gravity")
        self._plan = None

    @property
    def law(self):
        """The contact law of every contact (a dem.contact_laws.ContactLaw; default
        Hertz-Mindlin).  Set it (an instance or a registered name) before the first step."""
        return self._law

    @law.setter
    def law(self, law):
        if law is None or isinstance(law, str):
            law = create() if law is None else create(law)
        if not isinstance(law, ContactLaw):
            raise ValueError(f"law must be a dem.contact_laws.ContactLaw or a name, got {law!r}")
        self._law = law
        self._kernels = law.kernels
        self._dirty = True
        self._plan = None

    def _bind(self):
        """(Re)derive the views pos, vel, ... (rock block) and sph_x, sph_body (sphere block)."""
        for name, row in _ROCK_VIEWS:
            self.__dict__[name] = self._rb[row]
        if "_sb" in self.__dict__:
            for name, row in _SPHERE_VIEWS:
                self.__dict__[name] = self._sb[row]
        self._plan = None

    # ------------------------------------------------------------------ building
    def add_rock(self, cluster, material, position=None, velocity=(0, 0, 0),
                 angular_velocity=(0, 0, 0), orientation=None, name=None):
        """Add a rock; returns its index.

        cluster: dem.cluster.Cluster; material: ContactMaterial with friction and restitution.
        position (m): world position of the centre of mass (default: the cluster's input-frame
        centre of mass, so the input geometry is reproduced).  orientation: quaternion (4,)
        applied to the input-frame geometry (default identity).  velocity (m/s) and
        angular_velocity (rad/s, world frame) of the centre of mass."""
        name = name or f"rock {len(self.rocks)}"
        if not isinstance(cluster, Cluster):
            raise ValueError(f"{name}: cluster must be a dem.cluster.Cluster")
        if not isinstance(material, ContactMaterial):
            raise ValueError(f"{name}: material must be a ContactMaterial")
        if material.friction is None or material.restitution is None:
            raise ValueError(f"{name}: rock material needs friction and restitution")
        if not math.isfinite(material.young):
            raise ValueError(f"{name}: a rock cannot be rigid (E = inf) in the Hertz law")
        q0 = quat_from_matrix(cluster.rotation)
        if orientation is not None:
            qo = np.asarray(orientation, dtype=float).reshape(-1)
            nq = np.linalg.norm(qo) if qo.shape == (4,) else 0.0
            if not (nq > 0 and math.isfinite(nq)):
                raise ValueError(f"{name}: orientation must be a non-zero quaternion (4,)")
            q0 = quat_multiply(qo / nq, q0)
        x = cluster.com if position is None else _vec3(position, f"{name}: position")
        v = _vec3(velocity, f"{name}: velocity")
        w = _vec3(angular_velocity, f"{name}: angular velocity")
        R = np.empty((3, 3))
        from .quaternion import quat_to_matrix
        quat_to_matrix(q0, R)
        L = R @ (cluster.inertia * (R.T @ w))
        self.rocks.append((cluster, material, name))
        row = np.zeros((N_ROCK_ROWS, 1, 3))
        row[R_POS, 0] = x
        row[R_VEL, 0] = v
        row[R_ANGMOM, 0] = L
        row[R_INERTIA, 0] = cluster.inertia
        self._rb = np.concatenate([self._rb, row], axis=1)
        self.quat = np.vstack([self.quat, q0])
        self.mass = np.append(self.mass, cluster.mass)
        self._bind()
        self._dirty = True
        return len(self.rocks) - 1

    def add_plane(self, point, normal, material, name=None):
        """Add an infinite rigid plane (point m, normal towards the free side); returns index."""
        self.planes.append(Plane(point, normal, material, name or f"plane {len(self.planes)}"))
        self._dirty = True
        return len(self.planes) - 1

    def add_triangle_set(self, nodes, triangles, material, velocities=None, moving=True,
                         name=None, skin=None):
        """Add a triangle set (the net: moving=True; a rigid wall: moving=False); returns its
        index for set_triangle_nodes / triangle_node_forces.  nodes (n,3) m, triangles (m,3)
        node ids, material: ContactMaterial of the surface, velocities (n,3) m/s, skin (m):
        Verlet skin (default 0.3 x largest sphere radius).  Contacts follow the continuous
        contact potential of dem.triangle_contact (each physical contact once)."""
        ts = TriangleSet(nodes, triangles, material, velocities=velocities, moving=moving,
                         name=name or f"triangle set {len(self.triangle_sets)}", skin=skin)
        self.triangle_sets.append(ts)
        self._dirty = True
        return len(self.triangle_sets) - 1

    def add_triangle_wall(self, nodes, triangles, material, name=None):
        """Add a rigid, static triangle-mesh wall; returns its triangle-set index."""
        return self.add_triangle_set(nodes, triangles, material, moving=False,
                                     name=name or f"triangle wall {len(self.triangle_sets)}")

    def set_triangle_material(self, material, set_id=0):
        """Change the contact material (E, nu, ...) of a triangle set."""
        if not isinstance(material, ContactMaterial):
            raise ValueError("material must be a ContactMaterial")
        ts = self.triangle_sets[set_id]
        ts.material = material
        if self._dirty:
            return
        # only the pair parameters change; contact history and pair list stay
        ts.set_params(np.array([self._pair_params(m, material) for _, m, _ in self.rocks]
                               ).reshape(len(self.rocks), self._law.n_params))

    def _pair_params(self, m1, m2):
        """The contact law's parameter row of a material pair."""
        return self._law.pair_params(m1, m2)

    def _pack(self):
        """Build the flat sphere arrays and the per-pair parameter tables."""
        if not self.rocks:
            raise ValueError("DEM system has no rocks")
        nr = len(self.rocks)
        self.sph_rock = np.concatenate([np.full(c.n_spheres, i, np.int64)
                                        for i, (c, _, _) in enumerate(self.rocks)])
        body = np.vstack([c.positions for c, _, _ in self.rocks])
        self._sb = np.zeros((2,) + body.shape)      # sphere block: world centres, body offsets
        self._sb[S_BODY] = body
        self._bind()
        self.sph_r = np.concatenate([c.radii for c, _, _ in self.rocks])
        self.bound_r = np.array([c.bounding_radius for c, _, _ in self.rocks])
        self.rotm = np.zeros((nr, 3, 3))
        self.force[:] = self.mass[:, None] * self.gravity[None, :]
        self.torque[:] = 0.0
        derive_all(self.quat, self.angmom, self.inertia, self.rotm, self.omega)
        update_spheres(self.pos, self.rotm, self.sph_rock, self.sph_body, self.sph_x)

        pair = self._pair_params
        mats = [m for _, m, _ in self.rocks]
        self.par_rr = np.array([[pair(a, b) for b in mats] for a in mats])
        npl = len(self.planes)
        self.plane_p = np.array([p.point for p in self.planes]).reshape(npl, 3)
        self.plane_n = np.array([p.normal for p in self.planes]).reshape(npl, 3)
        npar = self._law.n_params
        self.par_pl = np.array([[pair(m, p.material) for p in self.planes] for m in mats]
                               ).reshape(nr, npl, npar)
        ns = self.sph_r.shape[0]
        self.plane_xi = np.zeros((ns, npl, 4))
        self.plane_active = np.zeros((ns, npl), dtype=np.bool_)
        # cumulative counters updated in the kernels: normal / friction dissipation (J) and
        # the elastic energy of the last step (J)
        if not hasattr(self, "_pl_acc"):
            self._pl_acc = np.zeros(3)
            self._ss_acc = np.zeros(3)
        self._pl_acc[2] = 0.0
        self._ss_acc[2] = 0.0
        for ts in self.triangle_sets:
            ts.set_params(np.array([pair(m, ts.material) for m in mats]).reshape(nr, npar))
            ts.reset_contacts(ns)
        z = np.zeros(ns + 1, np.int64)
        self._ss_h = (z, np.zeros(0, np.int64), np.zeros((0, 4)))
        self._ss_elastic = 0.0
        self._skin = 0.3 * float(self.sph_r.max())
        self._dirty = False
        self._forces_valid = False
        self._plan = None

    # ------------------------------------------------------------------ stepping
    def set_triangle_nodes(self, x, v=None, set_id=0, max_move=None):
        """Node positions x (n_nodes,3) m and velocities v (n_nodes,3) m/s of a triangle set,
        for the time the next step(dt) ends at.  Arrays are referenced, not copied.
        max_move (m): optional bound on every node's displacement since the previous call
        (see TriangleSet.set_nodes)."""
        self.triangle_sets[set_id].set_nodes(x, v, max_move)

    def _run(self, dt, drift, kick_after):
        """dem_step, with the pair-list rebuilds it asks for, the sphere-sphere contacts and
        (for several rocks) the second half kick; returns the largest approach speed of the
        contacts that began (m/s)."""
        plan = self._plan
        if plan is None or plan.generation != TriangleSet.generation:
            plan = self._plan = _Plan(self)
        st = plan.call(dt, drift, kick_after, -1)
        while st >= 0:
            ts = self.triangle_sets[st]
            ts.rebuild(self.sph_x, self.sph_r, ts.skin if ts.skin is not None else self._skin)
            plan = self._plan = _Plan(self)
            st = plan.call(dt, drift, kick_after, st)
        if st <= -3:
            raise self.triangle_sets[-3 - st].overflow_error()
        rate = plan.rate[0]
        if st != DONE:
            rate = max(rate, self._sphere_sphere(dt))
            if kick_after:
                kick(dt, self.vel, self.angmom, self.mass, self.force, self.torque, self.quat,
                     self.inertia, self.rotm, self.omega)
        return rate

    def _sphere_sphere(self, dt):
        """Contacts between the spheres of different rocks (fresh cell list); returns the
        largest approach speed of the contacts that began (m/s)."""
        rate = 0.0
        self._ss_elastic = 0.0
        if len(self.rocks) > 1 and rocks_may_touch(self.pos, self.bound_r):
            off, partner = find_sphere_pairs(self.sph_x, self.sph_r, self.sph_rock)
            ho, hj, hx = self._ss_h
            n = partner.shape[0]
            no = np.zeros_like(ho)
            nj = np.zeros(n, np.int64)
            nx = np.zeros((n, 4))
            nc, rate = self._kernels.sphere_contacts(dt, off, partner, self.sph_x, self.sph_r, self.sph_rock,
                                       self.pos, self.vel, self.omega, self.mass, self.par_rr,
                                       self.force, self.torque, ho, hj, hx, no, nj, nx,
                                       self._ss_acc)
            self._ss_h = (no, nj[:nc], nx[:nc])
            self._ss_elastic = self._ss_acc[2]
        elif self._ss_h[1].shape[0]:
            ns = self.sph_r.shape[0]
            self._ss_h = (np.zeros(ns + 1, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)))
        return rate

    def initial_forces(self):
        """Compute the forces and torques at the current state if no step has (since rocks or
        surfaces were added), so the first half kick uses them; the first step calls it, a
        coupling may call it earlier to hand the initial contact forces to its structure.
        dt = 0: no time passes, so no spring increment and no dissipation is booked."""
        if self._dirty:
            self._pack()
        if not self._forces_valid:
            self.force[:] = self.mass[:, None] * self.gravity[None, :]
            self.torque[:] = 0.0
            self._run(0.0, False, False)
            self._forces_valid = True

    def forces_at(self, set_id, x):
        """The rocks' forces on the nodes of triangle set set_id (n_nodes, 3) [N, a copy] with
        its nodes moved to x (n_nodes, 3) [m], nothing else changed and no time passing (the
        contact pass at dt = 0, as initial_forces): a probe, e.g. for the contact's stiffness
        by finite differences. The set keeps x (copied into its node array)."""
        ts = self.triangle_sets[set_id]
        ts.x[:] = x
        ts.set_nodes(ts.x, ts.v)
        self._forces_valid = False
        self.initial_forces()
        return ts.node_force.copy()

    def step(self, dt):
        """Advance all rocks by dt (s): velocity Verlet + free-rotor splitting; contacts at the
        new positions.  Warns (warnings.warn) if dt resolves a contact by fewer than 20 steps."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"time step {dt} must be > 0")
        if self._dirty or not self._forces_valid:
            self.initial_forces()
        rate = self._run(float(dt), True, True)
        self.time += dt
        self.n_steps += 1
        if dt != self._checked[0] or rate > self._checked[1]:
            self._check_dt(dt, rate)

    def apply_impulses(self, rock, points, impulses):
        """Give rock[j] the impulse impulses[j] (N s, world) at the point points[j] (m): its
        momentum changes by it and its angular momentum about its centre by (P - x) x J, so
        the pair's moment about any point is P x J. For forces a caller computed outside the
        step (the coupling's implicit net dashpots): called before a step, once per step."""
        if len(rock):
            apply_impulses(np.asarray(rock, np.int64), np.ascontiguousarray(points, float),
                           np.ascontiguousarray(impulses, float), self.pos, self.vel, self.angmom,
                           self.mass, self.quat, self.inertia, self.rotm, self.omega)

    def _check_dt(self, dt, rate):
        from .time_step import shortest_contact_duration
        speed = max(rate, self._checked[1] if dt == self._checked[0] else 0.0)
        self._checked = (dt, speed)
        if speed <= 0:
            return
        tc, what = shortest_contact_duration(self, speed)
        if dt > tc / STEPS_PER_CONTACT_WARN:
            warnings.warn(f"DEM time step {dt:.3g} s resolves the {what} contact at "
                          f"{speed:.3g} m/s (duration {tc:.3g} s) by only {tc / dt:.1f} steps "
                          f"(< {STEPS_PER_CONTACT_WARN}); use dt <= {tc / 50:.3g} s",
                          stacklevel=2)

    # ------------------------------------------------------------------ save / restore
    # (strong coupling: repeat one step from the same state with other node positions)
    # configuration, not state, and what is re-derived after a restore: the views of the
    # rock / sphere blocks and the kernel argument tuples
    _SNAP_SKIP = frozenset(("rocks", "planes", "triangle_sets", "_plan")
                           + tuple(n for n, _ in _ROCK_VIEWS + _SPHERE_VIEWS))
    # the node arrays are the caller's references; node_force and _x_ref are views of _nodal
    _SNAP_SKIP_SET = frozenset(("x", "v", "node_force", "_x_ref", "_args"))

    @staticmethod
    def _is_state(value):
        """Arrays, scalars, strings, None and tuples/lists/dicts of those: copied by a snapshot.
        Anything else (materials, clusters, planes) is configuration a step does not change."""
        if value is None or isinstance(value, (np.ndarray, np.generic, bool, int, float, str)):
            return True
        if isinstance(value, (tuple, list)):
            return all(DemSystem._is_state(v) for v in value)
        if isinstance(value, dict):
            return all(DemSystem._is_state(v) for v in value.values())
        return False

    @staticmethod
    def _snap_attrs(obj, skip):
        return {k: copy.deepcopy(v) for k, v in obj.__dict__.items()
                if k not in skip and DemSystem._is_state(v)}

    @staticmethod
    def _restore_attrs(obj, saved, skip):
        fresh = copy.deepcopy(saved)   # copies again: a snapshot can be restored many times
        for k in [k for k, v in obj.__dict__.items()
                  if k not in skip and k not in fresh and DemSystem._is_state(v)]:
            delattr(obj, k)                   # created after the snapshot (e.g. by a first step)
        obj.__dict__.update(fresh)

    def save_state(self):
        """A snapshot of everything `step` changes: rock arrays, forces/torques, time, step
        count, the plane / sphere-pair contact histories and energy counters, and for every
        triangle set its pair list, double-buffered contact history, node_force and counters.
        Copied generically (every array / scalar / tuple-of-arrays attribute), so new state
        attributes are covered without listing them.  Not copied: the triangle sets' node
        position/velocity arrays (`set_triangle_nodes` references the caller's arrays; set
        them again after `restore_state`) and configuration objects (materials, clusters)."""
        return {"n_rocks": len(self.rocks), "n_planes": len(self.planes),
                "system": self._snap_attrs(self, self._SNAP_SKIP),
                "sets": [self._snap_attrs(ts, self._SNAP_SKIP_SET) for ts in self.triangle_sets]}

    def restore_state(self, snapshot):
        """Return to the state of `save_state` (same rocks, planes and triangle sets): a step
        after it reproduces the step after the snapshot bit for bit (given the same nodes)."""
        if (snapshot["n_rocks"], snapshot["n_planes"], len(snapshot["sets"])) != \
                (len(self.rocks), len(self.planes), len(self.triangle_sets)):
            raise ValueError("restore_state: rocks, planes or triangle sets were added after the snapshot")
        self._restore_attrs(self, snapshot["system"], self._SNAP_SKIP)
        self._bind()
        for ts, saved in zip(self.triangle_sets, snapshot["sets"]):
            self._restore_attrs(ts, saved, self._SNAP_SKIP_SET)
            ts._bind()

    # the names every stateful object of the coupling uses for the same pair
    state_dict = save_state
    load_state_dict = restore_state

    # ------------------------------------------------------------------ outputs
    def triangle_node_forces(self, set_id=0):
        """Forces (N) the rocks exert ON the nodes of a triangle set in the last step,
        (n_nodes, 3), zero on untouched nodes.  The array is reused: copy it to keep it."""
        return self.triangle_sets[set_id].node_force

    def triangle_touched_nodes(self, set_id=0):
        """Ids of the nodes of a triangle set that may carry a force after the last step (may
        repeat): triangle_node_forces is zero on every other node."""
        return self.triangle_sets[set_id].touched_nodes()

    def triangle_node_forces_sparse(self, set_id=0):
        """(node_ids (k,), forces (k,3) N) of the nodes with a non-zero force (unique ids)."""
        ids = np.unique(self.triangle_touched_nodes(set_id))
        return ids, self.triangle_sets[set_id].node_force[ids].copy()

    def partner_forces(self):
        """Contact forces (N) on each rock by partner after the last step, from what the step
        already left (no contact pass; for outputs, not called by the step):
        [(rock index, partner name, force (3,))], partners with a zero force left out.

        - a triangle set (the net, a triangle wall): minus the sum of its node forces
          (triangle_node_forces); with several rocks each touched node goes to the rock with
          the nearest sphere surface (exact unless two rocks touch the same triangles); plus
          the set's rock_dashpot_force (its exported dashpots, given as impulses);
        - the rest of the rock's contact force (its force minus m g and the sets' share)
          goes to its one other partner: the plane one of its spheres touches or the rock
          it touches (sphere-sphere contact list); with several such partners at once the
          sum is reported under their names joined by "+"."""
        if self._dirty:
            self._pack()
        nr = len(self.rocks)
        fc = self.force - self.mass[:, None] * self.gravity[None, :]
        rest = fc.copy()
        out = []
        for ts in self.triangle_sets:
            ids = np.unique(ts.touched_nodes())
            if not len(ids):
                continue
            f = ts.node_force[ids]
            if nr == 1:
                owner = np.zeros(len(ids), np.int64)
            else:
                d = np.linalg.norm(ts.x[ids][:, None, :] - self.sph_x[None, :, :], axis=2) - self.sph_r[None, :]
                owner = self.sph_rock[np.argmin(d, axis=1)]
            fd = ts.rock_dashpot_force
            for i in range(nr):
                F = -f[owner == i].sum(axis=0)
                if len(fd):
                    F = F + fd[i]       # the dashpots a caller solved (not in self.force)
                if np.any(F != 0.0):
                    out.append((i, ts.name, F))
                    rest[i] -= F
        others = [set() for _ in range(nr)]
        if len(self.planes):
            act = self.plane_active
            for p, pl in enumerate(self.planes):
                for i in np.unique(self.sph_rock[act[:, p]]):
                    others[i].add(pl.name)
        off, nj = self._ss_h[0], self._ss_h[1]
        if len(nj):
            si = np.repeat(np.arange(len(off) - 1), np.diff(off))
            for a, b in zip(self.sph_rock[si], self.sph_rock[nj]):
                others[a].add(self.rocks[b][2])
                others[b].add(self.rocks[a][2])
        for i in range(nr):
            if others[i]:
                out.append((i, "+".join(sorted(others[i])), rest[i].copy()))
        return out

    @property
    def positions(self):
        """Centres of mass (n_rocks, 3) m (copy)."""
        return self.pos.copy()

    @property
    def velocities(self):
        """Centre-of-mass velocities (n_rocks, 3) m/s (copy)."""
        return self.vel.copy()

    @property
    def angular_velocities(self):
        """Angular velocities in the world frame (n_rocks, 3) rad/s (copy)."""
        if self._dirty:
            self._pack()
        return self.omega.copy()

    @property
    def quaternions(self):
        """Orientations (n_rocks, 4), (w, x, y, z), principal body frame -> world (copy)."""
        return self.quat.copy()

    @property
    def angular_momenta(self):
        """Angular momenta about the centres of mass, world frame (n_rocks, 3) kg m^2/s."""
        return self.angmom.copy()

    def rock_state(self, i):
        """dict with position, velocity, angular_velocity (world), quaternion of rock i."""
        if self._dirty:
            self._pack()
        return {"name": self.rocks[i][2], "position": self.pos[i].copy(),
                "velocity": self.vel[i].copy(), "angular_velocity": self.omega[i].copy(),
                "quaternion": self.quat[i].copy()}

    def sphere_positions(self):
        """World centres (n_spheres, 3) m and radii (n_spheres,) m of all spheres."""
        if self._dirty:
            self._pack()
        return self.sph_x.copy(), self.sph_r.copy()

    def rock_force(self, i):
        """Total force (N, gravity included) and torque about the centre of mass (N m) on rock
        i at the end of the last step."""
        return self.force[i].copy(), self.torque[i].copy()

    def kinetic_energy(self):
        """Total kinetic energy of the rocks (J): translational + rotational."""
        if self._dirty:
            self._pack()
        et, er = kinetic_energies(self.vel, self.angmom, self.omega, self.mass)
        return float(et.sum() + er.sum())

    def kinetic_energies(self):
        """(translational (n,), rotational (n,)) kinetic energies of the rocks (J)."""
        if self._dirty:
            self._pack()
        return kinetic_energies(self.vel, self.angmom, self.omega, self.mass)

    def potential_energy(self):
        """Gravitational potential energy -sum m g.x (J), zero at the origin."""
        if self._dirty:
            self._pack()
        return float(-(self.mass * (self.pos @ self.gravity)).sum())

    @property
    def contact_elastic_energy(self):
        """Energy stored in the contact springs now (J)."""
        e = float(self._pl_acc[2]) + self._ss_elastic if hasattr(self, "_pl_acc") else 0.0
        return e + sum(ts.elastic_energy for ts in self.triangle_sets)

    @property
    def dissipated_normal(self):
        """Energy dissipated so far by the normal dashpots of all contacts (J)."""
        if not hasattr(self, "_pl_acc"):
            return 0.0
        return float(self._pl_acc[0] + self._ss_acc[0]) + \
            sum(ts.dissipated_normal for ts in self.triangle_sets)

    @property
    def dissipated_friction(self):
        """Energy dissipated so far by Coulomb slip of all contacts (J)."""
        if not hasattr(self, "_pl_acc"):
            return 0.0
        return float(self._pl_acc[1] + self._ss_acc[1]) + \
            sum(ts.dissipated_friction for ts in self.triangle_sets)

    @property
    def dissipated_energy(self):
        """Energy dissipated so far by normal dashpots and Coulomb slip, all contacts (J)."""
        return self.dissipated_normal + self.dissipated_friction

    @property
    def contact_work(self):
        """Work done so far by the contact forces ON the triangle-set nodes, sum f.v dt (J)
        (so, for a rigid-wall-only run, kinetic + potential + elastic + dissipated + this
        stays constant up to the integrator's O(dt^2) error)."""
        return sum(ts.work_on_nodes for ts in self.triangle_sets)

    def energy_balance(self):
        """dict of kinetic, potential, elastic, dissipated, work_on_triangles and their sum
        (J); the sum is conserved up to the integration error. Also dissipated_normal and
        dissipated_friction, whose sum is dissipated (normal dashpots, Coulomb slip).  Before
        the first step the contacts of the initial state are evaluated first (initial_forces),
        so a rock that starts overlapping a wall, a triangle set or another rock has its spring
        energy in the first balance (the first step would evaluate the same contacts anyway)."""
        if self.rocks and (self._dirty or not self._forces_valid):
            self.initial_forces()
        k = self.kinetic_energy()
        p = self.potential_energy()
        el = self.contact_elastic_energy
        dn = self.dissipated_normal
        df = self.dissipated_friction
        d = dn + df                                   # = dissipated_energy
        w = self.contact_work
        return {"kinetic": k, "potential": p, "elastic": el, "dissipated": d,
                "work_on_triangles": w, "total": k + p + el + d + w,
                "dissipated_normal": dn, "dissipated_friction": df}

    def recommended_time_step(self, impact_speed=None, steps_per_contact=50):
        """(dt s, reasons dict): see dem.time_step.recommended_time_step."""
        from .time_step import recommended_time_step
        return recommended_time_step(self, impact_speed, steps_per_contact)
