"""A set of triangles the rocks can touch: the net surface (moving, nodes set every step by the
coupling) or a rigid triangle wall (static).

State (SI): x (n_nodes,3) node positions m, v (n_nodes,3) node velocities m/s, triangles
(n_tri,3) node ids, material (ContactMaterial of the surface: the paper treats the net as a
DEM wall with the rock's E_DE), node_force (n_nodes,3) N: the contact forces the rocks exert ON
the nodes in the last step (zero on untouched nodes).  Also the Verlet pair list, the contact
history (tangential springs per sphere-feature pair, double-buffered) and energy counters.
"""
import numpy as np

from .contact_search import (build_sphere_triangle_pairs, node_triangle_adjacency,
                             pair_list_valid)
from .hertz_mindlin import ContactMaterial
from .triangle_contact import MAXC, cell_coefficients, new_scratch, triangle_contacts


class _KernelData:
    """What the contact kernel needs besides the state, held in a plain object so that state
    snapshots (DemSystem.save_state copies array attributes) skip it: the edge / vertex
    coefficients (fixed with the connectivity) and the work arrays (nothing survives a call)."""

    def __init__(self, triangles, n_nodes):
        self.coef = cell_coefficients(triangles, n_nodes)
        self.arrays = new_scratch(n_nodes, triangles.shape[0])


def _as_nodes(a, n, what, name):
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != 3 or (n is not None and a.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(n, 3)"
        raise ValueError(f"{name}: {what} must have shape {want}, got {a.shape}")
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        a = np.ascontiguousarray(a, dtype=np.float64)
    return a


class TriangleSet:
    """Triangles with node positions/velocities, contact material and contact state.

    nodes (n,3) m, triangles (m,3) int node ids, material ContactMaterial, velocities (n,3)
    m/s (default 0).  moving=False marks a rigid wall (nodes are not expected to change; if
    set_nodes is called anyway the pair list is still kept valid).  skin (m): Verlet skin of
    the pair list (default: half the largest sphere radius, set by the DemSystem).
    The contact potential (dem.triangle_contact) treats a flat, slightly folded or curved
    surface as one contact continuously, with no angle threshold (a threshold switches
    contacts on and off at finite overlap and so creates energy on a deforming mesh).
    """

    def __init__(self, nodes, triangles, material, velocities=None, moving=True,
                 name="triangle set", skin=None):
        self.name = name
        if not isinstance(material, ContactMaterial):
            raise ValueError(f"{name}: material must be a ContactMaterial")
        self.material = material
        x = _as_nodes(nodes, None, "nodes", name).copy()
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: node positions must be finite")
        t = np.asarray(triangles)
        if t.ndim != 2 or t.shape[1] != 3 or t.shape[0] == 0:
            raise ValueError(f"{name}: triangles must have shape (m, 3), got {t.shape}")
        if not np.issubdtype(t.dtype, np.integer):
            if not np.all(t == np.round(t)):
                raise ValueError(f"{name}: triangle node ids must be integers")
        t = np.ascontiguousarray(t, dtype=np.int64)
        bad = np.nonzero((t < 0) | (t >= x.shape[0]))[0]
        if bad.size:
            raise ValueError(f"{name}: triangle {bad[0]} has a node id outside 0..{x.shape[0]-1}")
        area2 = np.linalg.norm(np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]]), axis=1)
        scale = np.maximum.reduce([np.linalg.norm(x[t[:, i]] - x[t[:, (i + 1) % 3]], axis=1)
                                   for i in range(3)])
        deg = np.nonzero(~(area2 > 1e-12 * scale ** 2))[0]
        if deg.size:
            raise ValueError(f"{name}: triangle {deg[0]} is degenerate (zero area)")
        self.triangles = t
        self.x = x
        # broad-phase helpers, fixed with the connectivity: node -> triangle adjacency, the
        # reference configuration and its longest edge (bounds every triangle's size later)
        self._nt_off, self._nt_tri = node_triangle_adjacency(t, x.shape[0])
        self._x0 = x.copy()
        self._edge0 = float(max(np.linalg.norm(x[t[:, i]] - x[t[:, (i + 1) % 3]], axis=1).max()
                                for i in range(3)))
        self._stamp = np.zeros(t.shape[0], dtype=np.int64)
        # inclusion-exclusion coefficients of the edges / vertices (see dem.triangle_contact)
        # and the kernel's work arrays
        self._kernel = _KernelData(t, x.shape[0])
        self._x_ref = x.copy()
        self._move_bound = np.inf      # summed max_move hints since the pair-list build (m)
        self.v = np.zeros_like(x) if velocities is None else \
            _as_nodes(velocities, x.shape[0], "velocities", name).copy()
        self.moving = bool(moving)
        self.skin = skin
        self.node_force = np.zeros_like(x)
        # last step: physical contacts (the sum of the terms' coefficients, i.e. separate
        # contact patches: 1 per sphere on a flat or gently folded surface), all contact terms,
        # and the saddle (negative-coefficient) terms among them (see dem.triangle_contact)
        self.n_contacts = 0
        self.n_terms = 0
        self.n_saddles = 0
        self.n_rebuilds = 0
        # cumulative energy counters, updated inside the contact kernel: normal-dashpot and
        # friction dissipation, elastic energy now, work done on the nodes (J)
        self._acc = np.zeros(4)
        self._pairs = None
        self.reset_contacts(0)

    # ---- state the coupling updates
    def set_nodes(self, x, v=None, max_move=None):
        """Take node positions x (n,3) m and velocities v (n,3) m/s.  C-contiguous float64
        arrays are referenced, not copied: update them in place or pass new ones, but do not
        change them during a step.  max_move (m): optional upper bound on how far any node
        moved since the previous call (a coupling gets it free from its structure update);
        while the bounds summed since the pair list was built stay below the skin left over
        by the spheres, the pair list is kept without a pass over the nodes."""
        if x is not self.x:
            self.x = _as_nodes(x, self.x.shape[0], "node positions", self.name)
        if v is not None and v is not self.v:
            self.v = _as_nodes(v, self.x.shape[0], "node velocities", self.name)
        self._nodes_set = True
        if max_move is None or not (max_move >= 0.0):
            self._move_bound = np.inf
        else:
            self._move_bound += max_move

    @property
    def n_nodes(self):
        return self.x.shape[0]

    def reset_contacts(self, n_spheres):
        """Drop the pair list and the contact history (after spheres were added)."""
        self._pairs = None
        self._ns = n_spheres
        z = np.zeros(n_spheres + 1, dtype=np.int64)
        self._h = (z, np.zeros((0, 5), np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
        self._nh = (z.copy(), np.zeros((0, 5), np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
        self._touched = np.zeros(0, np.int64)
        self._touched_new = np.zeros(0, np.int64)
        self._n_touched = 0
        self._nodes_set = True
        self.node_force[:] = 0.0

    def _rebuild(self, sph_x, sph_r, skin):
        self.n_rebuilds += 1
        off, tri = build_sphere_triangle_pairs(sph_x, sph_r, self.x, self.triangles, skin,
                                               self._x0, self._edge0, self._nt_off,
                                               self._nt_tri, self._stamp, self.n_rebuilds)
        self._pairs = (off, tri)
        np.copyto(self._x_ref, self.x)
        self._move_bound = 0.0
        self._s_ref = sph_x.copy()
        self._skin_used = skin
        # contact terms (features with a non-zero coefficient, dem.triangle_contact): at most
        # one per touching face and per edge and vertex owned by it (7 per pair); their node
        # entries: at most 3 per face, 2 per edge, 1 per vertex term (12 per pair <= 3 cap)
        cap = 7 * max(tri.shape[0], 4)
        ho, hk, hn, hx = self._h
        if hk.shape[0] < cap:
            # grow both history buffers (keep the old contacts' content)
            def grow(h):
                o, k, n, x = h
                k2 = np.zeros((cap, 5), np.int64); k2[:k.shape[0]] = k
                n2 = np.zeros((cap, 3)); n2[:n.shape[0]] = n
                x2 = np.zeros((cap, 4)); x2[:x.shape[0]] = x
                return o, k2, n2, x2
            self._h = grow(self._h)
            self._nh = grow(self._nh)
        if self._touched_new.shape[0] < 3 * cap:
            t2 = np.zeros(3 * cap, np.int64)
            t2[:self._n_touched] = self._touched[:self._n_touched]
            self._touched = t2
            self._touched_new = np.zeros(3 * cap, np.int64)

    def compute(self, dt, sph_x, sph_r, sph_rock, pos, vel, omega, mass, par, force, torque,
                skin):
        """One contact pass (called by DemSystem.step); returns the largest approach speed of
        contacts that began (m/s)."""
        if self._pairs is None:
            self._rebuild(sph_x, sph_r, skin)
        else:
            # pair list valid while sphere + node displacement since the build < skin; a
            # node-move bound from the caller spares the pass over the nodes
            check = self.moving or self._nodes_set
            if check and self._move_bound < np.inf:
                if not pair_list_valid(sph_x, self._s_ref, self.x, self._x_ref,
                                       self._skin_used - self._move_bound, False):
                    self._rebuild(sph_x, sph_r, skin)
            elif not pair_list_valid(sph_x, self._s_ref, self.x, self._x_ref, self._skin_used,
                                     check):
                self._rebuild(sph_x, sph_r, skin)
        self._nodes_set = False
        off, tri = self._pairs
        ho, hk, hn, hx = self._h
        no, nk, nn, nx = self._nh
        acc = self._acc
        nc, nt, rate, overflow, nneg, net = triangle_contacts(
            dt, self.x, self.v, self.triangles, self._kernel.coef, off, tri, sph_x,
            sph_r, sph_rock, pos, vel, omega, mass, par, force, torque, self.node_force,
            self._touched, self._n_touched, ho, hk, hn, hx, no, nk, nn, nx, self._touched_new,
            acc, *self._kernel.arrays)
        if overflow:
            raise RuntimeError(f"{self.name}: more than {MAXC} touching features for one sphere "
                               "(or a contact buffer overflowed); the mesh is much finer than "
                               "the spheres")
        self._h, self._nh = self._nh, self._h
        self._touched, self._touched_new = self._touched_new, self._touched
        self._n_touched = nt
        self.n_contacts = net
        self.n_terms = nc
        self.n_saddles = nneg
        return rate

    @property
    def dissipated_normal(self):
        """Energy dissipated by the normal dashpots of this set's contacts so far (J)."""
        return float(self._acc[0])

    @property
    def dissipated_friction(self):
        """Energy dissipated by Coulomb slip on this set so far (J)."""
        return float(self._acc[1])

    @property
    def elastic_energy(self):
        """Energy stored in this set's contact springs after the last step (J)."""
        return float(self._acc[2])

    @property
    def work_on_nodes(self):
        """Work done by the contact forces on the nodes so far, sum node_force . v dt (J)."""
        return float(self._acc[3])

    def touched_nodes(self):
        """Ids of the nodes that received a contact force in the last step (may repeat)."""
        return self._touched[:self._n_touched].copy()
