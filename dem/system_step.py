"""The DEM step in one compiled call: the rocks' half kick and drift, the planes, every triangle
set (Verlet check and contact pass) and the second half kick.

Why one call: a Numba call costs about 60 ns per array argument (type check and a MemInfo for
each), and the step used four calls with 67 array arguments plus the Python around them, about
8 us of the 34 us an impact step took.  Here the rock state travels as one block, each triangle
set as one tuple of 17 arrays (TriangleSet.kernel_args), and the loop over the sets is compiled.

Layout of the rock block rb (7, n_rocks, 3), rows (SI, world frame): position of the centre of
mass (m), velocity (m/s), angular momentum (kg m^2/s), angular velocity (rad/s), force (N),
torque (N m), principal inertia (kg m^2).  Sphere block sb (2, n_spheres, 3): world centres
(m), body-frame offsets (m).  DemSystem keeps its pos, vel, ... attributes as views of them.

A pair list that is stale (or not built) cannot be rebuilt in here (it allocates and returns
new arrays): the call returns that set's index, the caller rebuilds it and calls again with
first = that index, which carries on with that set (its check skipped: the list is fresh).
"""
import math

import numba

from .compat import compiled_entry
from .contact_search import pair_list_valid
from .rigid_body import kick, kick_drift
from .triangle_contact import scratch_views, triangle_contacts
from .triangle_set import (F_ACC, F_BOUND, F_SKIN, I_CONTACTS, I_DASHPOTS, I_EXPORT,
                           I_HAS_PAIRS, I_MOVING, I_NODES_SET, I_PARITY, I_SADDLES, I_STIFFNESS,
                           I_TERMS, I_TOUCHED)
from .walls import plane_contacts

R_POS, R_VEL, R_ANGMOM, R_OMEGA, R_FORCE, R_TORQUE, R_INERTIA = range(7)
N_ROCK_ROWS = 7
S_X, S_BODY = 0, 1

DONE = -1           # step finished, second half kick included
NEEDS_CALLER = -2   # contacts done; sphere-sphere contacts and the kick are the caller's
# <= -3: set (-3 - code) overflowed its contact buffers


@numba.njit(cache=True)
def dem_step(dt, drift, kick_after, first, rb, quat, rotm, mass, gravity, sb, sph_r, sph_rock,
             plane_p, plane_n, par_pl, plane_xi, plane_active, pl_acc, sets, n_sets, rate):
    """One DEM step (or its remainder) for all rocks, planes and the first n_sets entries of
    sets (a tuple of TriangleSet.kernel_args tuples).

    dt (s).  first = -1: a new step: the half kick and drift if drift, then the planes, then
    the sets from 0; first = k >= 0: carry on with set k, whose pair list was just rebuilt.
    kick_after: finish with the second half kick (only done here for a single rock; with
    several the caller adds the sphere-sphere contacts first).  rate (1,): the largest
    approach speed of contacts that began (m/s), reset when first = -1.
    Returns k >= 0 (set k needs a pair-list rebuild), DONE, NEEDS_CALLER, or -3 - k (set k
    overflowed)."""
    pos = rb[R_POS]
    vel = rb[R_VEL]
    angmom = rb[R_ANGMOM]
    omega = rb[R_OMEGA]
    force = rb[R_FORCE]
    torque = rb[R_TORQUE]
    inertia = rb[R_INERTIA]
    sph_x = sb[S_X]
    ns = sph_x.shape[0]
    k0 = first
    if first < 0:
        if drift:
            kick_drift(dt, pos, vel, quat, angmom, mass, inertia, force, torque, gravity,
                       rotm, omega, sph_rock, sb[S_BODY], sph_x)
        rate[0] = 0.0
        if plane_p.shape[0] > 0:
            rate[0] = plane_contacts(dt, plane_p, plane_n, sph_x, sph_r, sph_rock, pos, vel,
                                     omega, mass, par_pl, force, torque, plane_xi,
                                     plane_active, pl_acc)
        k0 = 0
    for k in range(k0, n_sets):
        X, V, tc, pairs, nodal, hoff, hkey, hf, touch, iw, fw, par, sti, stf, s_ref, dsf, dsi = sets[k]
        x_ref = nodal[1]
        if k != first:
            # pair list valid while sphere + node displacement since the build < skin; the
            # node-move bound summed by set_nodes spares the pass over the nodes
            if sti[I_HAS_PAIRS] == 0:
                return k
            check = sti[I_MOVING] != 0 or sti[I_NODES_SET] != 0
            bound = stf[F_BOUND]
            far = pairs[ns + 1:2 * ns + 1]
            if check and bound < math.inf:
                ok = pair_list_valid(sph_x, s_ref, far, X, x_ref, stf[F_SKIN], bound, False)
            else:
                ok = pair_list_valid(sph_x, s_ref, far, X, x_ref, stf[F_SKIN], 0.0, check)
            if not ok:
                return k
        sti[I_NODES_SET] = 0
        p = sti[I_PARITY]
        q = 1 - p
        iscr, nscr, tstamp, fentry = scratch_views(iw, X.shape[0], tc.shape[0])
        nc, nt, r, overflow, nneg, net, nd, nks = triangle_contacts(
            dt, X, V, tc, pairs[:ns + 1], pairs[2 * ns + 1:], sph_x, sph_r,
            sph_rock, pos, vel, omega, mass, par, force, torque, nodal[0], touch[p],
            sti[I_TOUCHED], hoff[p], hkey[p], hf[p, :, 0:3], hf[p, :, 3:7], hoff[q], hkey[q],
            hf[q, :, 0:3], hf[q, :, 3:7], touch[q], stf[F_ACC:F_ACC + 4], iscr, fw, nscr,
            tstamp, fentry, sti[I_EXPORT] != 0, dsf, dsi)
        if overflow:
            return -3 - k
        sti[I_PARITY] = q
        sti[I_TOUCHED] = nt
        sti[I_TERMS] = nc
        sti[I_SADDLES] = nneg
        sti[I_CONTACTS] = net
        sti[I_DASHPOTS] = nd
        sti[I_STIFFNESS] = nks
        if r > rate[0]:
            rate[0] = r
    if kick_after and mass.shape[0] == 1:
        kick(dt, vel, angmom, mass, force, torque, quat, inertia, rotm, omega)
        return DONE
    return NEEDS_CALLER


_HEAD = (numba.float64, numba.boolean, numba.boolean, numba.int64)


def entry_point(args, step=dem_step):
    """The compiled entry of `step` (dem_step, or a contact law's copy of it) for exactly the
    Numba types of args (the arguments after dt, drift, kick_after, first, which callers pass
    as float, bool, bool, int), or `step` itself if there is none (dem.compat.compiled_entry).

    The dispatcher types every argument on every call, about 0.8 us here, most of it for the
    tuple of set tuples (Numba 0.56 fingerprints long tuples unreliably and falls back to its
    slow typeof)."""
    return compiled_entry(step, _HEAD, args)
