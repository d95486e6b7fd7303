"""A set of triangles the rocks can touch: the net surface (moving, nodes set every step by the
coupling) or a rigid triangle wall (static).

State (SI): x (n_nodes,3) node positions m, v (n_nodes,3) node velocities m/s, triangles
(n_tri,3) node ids, material (ContactMaterial of the surface: the paper treats the net as a
DEM wall with the rock's E_DE), node_force (n_nodes,3) N: the contact forces the rocks exert ON
the nodes in the last step (zero on untouched nodes).  Also the Verlet pair list, the contact
history (tangential springs per sphere-feature pair, double-buffered) and energy counters.
"""
import math

import numpy as np

from .contact_search import build_sphere_triangle_pairs, node_triangle_adjacency
from .contact_material import ContactMaterial
from .triangle_contact import (DASH_F, DASH_I, MAXC, STIFF_F, STIFF_I, buffer_cap,
                               cell_coefficients, new_dashpot_buffers, new_scratch)

# the set's integer state sti (int64) and float state stf (float64), shared with the compiled
# step (dem.system_step): one small array each instead of a dozen scalar arguments
I_TOUCHED = 0       # rows of node_force written in the last step (touched[parity][:n])
I_PARITY = 1        # which half of the double-buffered history / touched lists is current
I_HAS_PAIRS = 2     # 1 once a pair list is built
I_NODES_SET = 3     # 1 if set_nodes was called since the last step
I_MOVING = 4        # 1 for a moving set (the net), 0 for a rigid wall
I_CONTACTS = 5      # last step: sum of the terms' coefficients (separate contact patches)
I_TERMS = 6         # last step: all non-zero contact terms
I_SADDLES = 7       # last step: negative (saddle) terms
I_REBUILDS = 8      # pair-list builds so far
I_EXPORT = 9        # 1: the normal dashpots are exported, not applied (export_dashpots)
I_DASHPOTS = 10     # last step: exported dashpots
I_STIFFNESS = 11    # last step: exported node stiffness blocks
N_STI = 12
F_ACC = 0           # stf[0:4]: normal-dashpot and friction dissipation, elastic energy, work
F_SKIN = 4          # the skin the pair list was built with (m)
F_BOUND = 5         # summed max_move hints since the build (m; inf: no bound)
N_STF = 6


class _KernelData:
    """What the contact kernel needs besides the state, held in a plain object so that state
    snapshots (DemSystem.save_state copies array attributes) skip it: the connectivity with
    the edge / vertex coefficients, tc = [triangles | cell_coefficients] (n_tri, 12) int64,
    fixed with the mesh, and the work arrays of new_scratch (only the stamp counter survives a
    call, and stamps need only grow)."""

    def __init__(self, triangles, n_nodes):
        self.tc = np.ascontiguousarray(np.hstack([triangles, cell_coefficients(triangles, n_nodes)]))
        self.iw, self.fw = new_scratch(n_nodes, triangles.shape[0])


_NO_DASHPOTS = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0),
                np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0))


def _state(i, doc, kind=int):
    """A read-only property for entry i of the set's state: sti for kind int / bool, stf for
    kind float."""
    if kind is float:
        return property(lambda self: float(self._stf[i]), doc=doc)
    return property(lambda self: kind(self._sti[i]), doc=doc)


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
    the pair list (default: 0.3 x the largest sphere radius, set by the DemSystem).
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
        self.v = np.zeros_like(x) if velocities is None else \
            _as_nodes(velocities, x.shape[0], "velocities", name).copy()
        if skin is not None and not (isinstance(skin, (int, float, np.floating))
                                     and math.isfinite(skin) and skin >= 0):
            raise ValueError(f"{name}: skin {skin} must be a finite number >= 0 (m) or None")
        self.skin = skin
        # node_force (N, the forces ON the nodes in the last step) and _x_ref (m, the nodes
        # when the pair list was built) are the two halves of one block (views, see _bind)
        self._nodal = np.zeros((2,) + x.shape)
        self._nodal[1] = x
        # small state arrays (indices I_* / F_* above): counters of the last step (physical
        # contacts, i.e. the sum of the terms' coefficients: 1 per sphere on a flat or gently
        # folded surface; all terms; saddle terms, see dem.triangle_contact), pair-list
        # builds, and the cumulative energy counters the kernel updates (J)
        self._sti = np.zeros(N_STI, np.int64)
        self._sti[I_MOVING] = bool(moving)
        self._stf = np.zeros(N_STF)
        self._stf[F_BOUND] = np.inf
        self.par = np.zeros((0, 4))    # per rock [E*, G*, gamma, mu] (set_params)
        self._bind()
        self.reset_contacts(0)

    # counts every replacement of a kernel array in any set, so a caller holding argument
    # tuples (DemSystem's plan) checks one number per step instead of every set
    generation = 0

    def _replaced(self):
        """One of the arrays of kernel_args was replaced: drop the cached tuple."""
        self._args = None
        TriangleSet.generation += 1

    def _bind(self):
        """(Re)derive the views into the state blocks (after building or restoring them)."""
        self.node_force = self._nodal[0]
        self._x_ref = self._nodal[1]
        self._replaced()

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
            self._replaced()
        if v is not None and v is not self.v:
            self.v = _as_nodes(v, self.x.shape[0], "node velocities", self.name)
            self._replaced()
        stf = self._stf
        self._sti[I_NODES_SET] = 1
        if max_move is None or not (max_move >= 0.0):
            stf[F_BOUND] = np.inf
        else:
            stf[F_BOUND] += max_move

    @property
    def n_nodes(self):
        return self.x.shape[0]

    moving = _state(I_MOVING, "False for a rigid wall (nodes not expected to change).", bool)
    n_contacts = _state(I_CONTACTS, "Last step: separate contact patches (the sum of the "
                        "terms' coefficients).")
    n_terms = _state(I_TERMS, "Last step: all contact terms with a non-zero coefficient.")
    n_saddles = _state(I_SADDLES, "Last step: the saddle (negative-coefficient) terms.")
    n_rebuilds = _state(I_REBUILDS, "Pair-list builds so far.")

    @property
    def pairs(self):
        """The Verlet pair list (pair_off (n_spheres+1,), pair_tri): the triangles of sphere s
        are pair_tri[pair_off[s]:pair_off[s+1]] (empty before the first step).  _pairbuf
        holds [pair_off | far (n_spheres,) | pair_tri] (build_sphere_triangle_pairs)."""
        ns = self._ns
        return self._pairbuf[:ns + 1], self._pairbuf[2 * ns + 1:]

    def set_params(self, par):
        """[E*, G*, gamma, mu] of every rock against this set, (n_rocks, 4)."""
        self.par = np.array(par, dtype=np.float64, order="C")     # own copy: fixed type
        self._replaced()

    def reset_contacts(self, n_spheres):
        """Drop the pair list and the contact history (after spheres were added)."""
        self._ns = n_spheres
        self._sti[I_HAS_PAIRS] = 0
        self._sti[I_TOUCHED] = 0
        self._sti[I_PARITY] = 0
        self._sti[I_NODES_SET] = 1
        self._pairbuf = np.zeros(2 * n_spheres + 1, np.int64)
        self._s_ref = np.zeros((n_spheres, 3))
        # contact history, double-buffered (row I_PARITY: last step's, the other: this
        # step's): per sphere offsets, keys (kind, a, b, tri, coefficient), and the floats
        # [normal (3), tangential spring (3), its stored energy]; node rows touched
        self._hoff = np.zeros((2, n_spheres + 1), np.int64)
        self._hkey = np.zeros((2, 0, 5), np.int64)
        self._hf = np.zeros((2, 0, 7))
        self._touch = np.zeros((2, 0), np.int64)
        self._dsf, self._dsi = new_dashpot_buffers(0)
        self._sti[I_DASHPOTS] = 0
        # (n_rocks, 3) N: the exported dashpots' force on each rock during the current step,
        # given to the rocks as impulses by the caller (empty: none; for partner_forces)
        self.rock_dashpot_force = np.zeros((0, 3))
        self.node_force[:] = 0.0
        self._replaced()

    def rebuild(self, sph_x, sph_r, skin):
        """Build the Verlet pair list for spheres at sph_x (m), radii sph_r (m), skin (m), and
        grow the history buffers to what it can need (called by DemSystem.step)."""
        self._sti[I_REBUILDS] += 1
        off, tri, far = build_sphere_triangle_pairs(
            sph_x, sph_r, self.x, self.triangles, skin, self._x0, self._edge0, self._nt_off,
            self._nt_tri, self._stamp, self._sti[I_REBUILDS])
        self._pairbuf = np.concatenate([off, far, tri])
        np.copyto(self._x_ref, self.x)
        self._stf[F_BOUND] = 0.0
        self._stf[F_SKIN] = skin
        self._s_ref = sph_x.copy()
        self._sti[I_HAS_PAIRS] = 1
        # contact terms (features with a non-zero coefficient, dem.triangle_contact): at most
        # one per touching face and per edge and vertex owned by it (7 per pair); their node
        # entries: at most 3 per face, 2 per edge, 1 per vertex term (12 per pair <= 3 cap)
        cap = 7 * max(tri.shape[0], 4)
        if self._hkey.shape[1] < cap:
            # grow both history halves (keep the old contacts' content)
            k2 = np.zeros((2, cap, 5), np.int64)
            k2[:, :self._hkey.shape[1]] = self._hkey
            f2 = np.zeros((2, cap, 7))
            f2[:, :self._hf.shape[1]] = self._hf
            self._hkey, self._hf = k2, f2
        if buffer_cap(self._dsi) < cap:
            # exported dashpots: at most one per term, node stiffness blocks at most 3 per
            # term (their contents are rewritten every step)
            self._dsf, self._dsi = new_dashpot_buffers(cap)
            self._sti[I_DASHPOTS] = 0
            self._sti[I_STIFFNESS] = 0
        if self._touch.shape[1] < 3 * cap:
            t2 = np.zeros((2, 3 * cap), np.int64)
            t2[:, :self._touch.shape[1]] = self._touch
            self._touch = t2
        self._replaced()

    def kernel_args(self):
        """The arrays of this set the compiled step (dem.system_step) takes, as one tuple
        (kept until one of them is replaced)."""
        if self._args is None:
            k = self._kernel
            # the node arrays as read-only views (the kernel only reads them): every set's tuple
            # then has the same Numba types, whether or not a caller's array is writeable
            x = self.x.view()
            v = self.v.view()
            x.flags.writeable = False
            v.flags.writeable = False
            self._args = (x, v, k.tc, self._pairbuf, self._nodal, self._hoff,
                          self._hkey, self._hf, self._touch, k.iw, k.fw, self.par, self._sti,
                          self._stf, self._s_ref, self._dsf, self._dsi)
        return self._args

    def overflow_error(self):
        """The error for a contact pass that ran out of feature / buffer room."""
        return RuntimeError(f"{self.name}: more than {MAXC} touching features for one sphere "
                            "(or a contact buffer overflowed); the mesh is much finer than "
                            "the spheres")

    dissipated_normal = _state(F_ACC, "Energy dissipated by the normal dashpots of this "
                               "set's contacts so far (J).", float)
    dissipated_friction = _state(F_ACC + 1, "Energy dissipated by Coulomb slip on this set so "
                                 "far (J).", float)
    elastic_energy = _state(F_ACC + 2, "Energy stored in this set's contact springs after the "
                            "last step (J).", float)
    work_on_nodes = _state(F_ACC + 3, "Work done by the contact forces on the nodes so far, "
                           "sum node_force . v dt (J).", float)

    @property
    def export_dashpots(self):
        """True: the contacts' normal dashpots are not applied by the DEM step but listed
        (`dashpots`) for a caller that solves them itself and then books their energy
        (`book_dashpots`) and hands the rocks their share (DemSystem.apply_impulses)."""
        return bool(self._sti[I_EXPORT])

    @export_dashpots.setter
    def export_dashpots(self, on):
        self._sti[I_EXPORT] = bool(on)

    def dashpots(self):
        """The normal dashpots of the last step (with export_dashpots), copies:
        (rock (k,), P (k, 3) m, n (k, 3), c (k,) N s/m, fe (k,) N, first (k + 1,), nodes (e,),
        weights (e,)). Dashpot j acts on rock[j] at P[j] along the unit normal n[j] (towards
        the rock) with force c[j] x (approach rate), never pulling by more than fe[j] (the
        total normal force stays >= 0); the surface's velocity at P is sum w v over its node
        entries first[j]:first[j+1] (the rock gets +F n, node i -w_i F n)."""
        k = int(self._sti[I_DASHPOTS])
        if not k:
            return _NO_DASHPOTS
        cap = buffer_cap(self._dsi)
        dP = self._dsf[:cap * DASH_F].reshape(cap, DASH_F)[:k].copy()
        dI = self._dsi[:cap * DASH_I].reshape(cap, DASH_I)[:k]
        e = int(dI[k - 1, 2])
        first = np.zeros(k + 1, np.int64)
        first[1:] = dI[:, 2]
        # contiguous columns: a kernel taking them compiles once (numba types a strided view
        # as layout A, but a 1-row view as C)
        col = np.ascontiguousarray
        return (dI[:, 0].copy(), col(dP[:, 0:3]), col(dP[:, 3:6]), col(dP[:, 6]), col(dP[:, 7]), first,
                self._dsi[cap * DASH_I:cap * DASH_I + e].copy(), self._dsf[cap * DASH_F:cap * DASH_F + e].copy())

    def node_stiffness(self):
        """The contacts' node stiffness blocks of the last step (with export_dashpots), copies:
        (nodes (k,), rocks (k,), H (k, 3, 3) N/m), one per contact term and node of its
        feature (a node repeats): H is the term's d2U/dx_node2 (dem.contact_hessian), so the
        node's contact force changes by about -H dx when the node moves by dx, the rock held."""
        k = int(self._sti[I_STIFFNESS])
        cap = buffer_cap(self._dsi)
        a = cap * (DASH_F + 3)
        b = cap * (DASH_I + 3)
        ks = self._dsf[a:a + k * STIFF_F].reshape(k, STIFF_F)
        ki = self._dsi[b:b + k * STIFF_I].reshape(k, STIFF_I)
        H = np.empty((k, 3, 3))
        H[:, 0, 0], H[:, 1, 1], H[:, 2, 2] = ks[:, 0], ks[:, 1], ks[:, 2]
        H[:, 0, 1] = H[:, 1, 0] = ks[:, 3]
        H[:, 0, 2] = H[:, 2, 0] = ks[:, 4]
        H[:, 1, 2] = H[:, 2, 1] = ks[:, 5]
        return ki[:, 0].copy(), ki[:, 1].copy(), H

    def book_dashpots(self, dissipated, work_on_nodes):
        """Add the exported dashpots' dissipation and their work on the nodes [J]."""
        self._stf[F_ACC] += dissipated
        self._stf[F_ACC + 3] += work_on_nodes

    def touched_nodes(self):
        """Ids of the nodes that received a contact force in the last step (may repeat)."""
        return self._touch[self._sti[I_PARITY], :self._sti[I_TOUCHED]].copy()
