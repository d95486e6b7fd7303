"""Sphere-sphere contacts between spheres of DIFFERENT rocks (spheres of one rock are rigidly
glued and never interact).

Pairs come from a fresh cell list each step (dem.contact_search.find_sphere_pairs), called only
when two rocks' bounding spheres overlap.  Normal n from sphere j to sphere i; contact point
P = x_i - (r_i - delta/2) n, the same point for both, so the pair's forces and moments cancel.
The contact law (`contact_force`, the default law's; dem.contact_laws.kernels binds another) with
R* = r_i r_j/(r_i + r_j), m* = m_I m_J/(m_I + m_J) (rock masses), the pair parameters from the
two rocks' materials.  History keyed by (i, j), i < j, in per-sphere slices.
"""
import math

import numba

from .contact_laws.hertz_mindlin import force as contact_force
from .rigid_body import add_force_at, point_velocity


@numba.njit(cache=True)
def sphere_contacts(dt, off, partner, sph_x, sph_r, sph_rock, pos, vel, omega, mass, par,
                    force, torque, h_off, h_j, h_xi, nh_off, nh_j, nh_xi, acc):
    """Forces of all touching sphere pairs (i < j) listed in off/partner.

    par (n_rocks, n_rocks, n_params): the law's parameters of each rock pair.  Old history
    h_off (n_s+1), h_j partner ids, h_xi springs; new history written to nh_*.
    acc (3,): += normal dissipation, += friction dissipation, = elastic energy (J).
    Returns (n_contacts, largest approach speed of new contacts (m/s))."""
    nc = 0
    max_rate = 0.0
    e_el = 0.0
    nh_off[0] = 0
    for i in range(sph_x.shape[0]):
        I = sph_rock[i]
        for q in range(off[i], off[i + 1]):
            j = partner[q]
            J = sph_rock[j]
            dx = sph_x[i, 0] - sph_x[j, 0]
            dy = sph_x[i, 1] - sph_x[j, 1]
            dz = sph_x[i, 2] - sph_x[j, 2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            if dist <= 0.0:
                continue
            nx = dx / dist
            ny = dy / dist
            nz = dz / dist
            ri = sph_r[i]
            rj = sph_r[j]
            delta = ri + rj - dist
            a = ri - 0.5 * delta
            Px = sph_x[i, 0] - a * nx
            Py = sph_x[i, 1] - a * ny
            Pz = sph_x[i, 2] - a * nz
            ax = Px - pos[I, 0]; ay = Py - pos[I, 1]; az = Pz - pos[I, 2]
            bx = Px - pos[J, 0]; by = Py - pos[J, 1]; bz = Pz - pos[J, 2]
            uIx, uIy, uIz = point_velocity(vel, omega, I, ax, ay, az)
            uJx, uJy, uJz = point_velocity(vel, omega, J, bx, by, bz)
            vx = uIx - uJx
            vy = uIy - uJy
            vz = uIz - uJz
            vn = vx * nx + vy * ny + vz * nz
            found = False
            for o in range(h_off[i], h_off[i + 1]):
                if h_j[o] == j:
                    nh_xi[nc, 0] = h_xi[o, 0]
                    nh_xi[nc, 1] = h_xi[o, 1]
                    nh_xi[nc, 2] = h_xi[o, 2]
                    nh_xi[nc, 3] = h_xi[o, 3]
                    found = True
                    break
            if not found:
                nh_xi[nc, 0] = 0.0
                nh_xi[nc, 1] = 0.0
                nh_xi[nc, 2] = 0.0
                nh_xi[nc, 3] = 0.0
                if -vn > max_rate:
                    max_rate = -vn
            Rs = ri * rj / (ri + rj)
            ms = mass[I] * mass[J] / (mass[I] + mass[J])
            fn, f0, f1, f2, d_n, d_t, el = contact_force(
                delta, -vn, vx - vn * nx, vy - vn * ny, vz - vn * nz, nx, ny, nz, nh_xi[nc],
                Rs, ms, par[I, J], dt)
            acc[0] += d_n
            acc[1] += d_t
            e_el += el
            Fx = fn * nx + f0
            Fy = fn * ny + f1
            Fz = fn * nz + f2
            add_force_at(force, torque, I, ax, ay, az, Fx, Fy, Fz)
            add_force_at(force, torque, J, bx, by, bz, -Fx, -Fy, -Fz)
            nh_j[nc] = j
            nc += 1
        nh_off[i + 1] = nc
    acc[2] = e_el
    return nc, max_rate


@numba.njit(cache=True)
def rocks_may_touch(pos, bound_r):
    """True if the bounding spheres (radius bound_r (n,), m) of any two rocks overlap."""
    n = pos.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            d2 = (pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + \
                (pos[i, 2] - pos[j, 2]) ** 2
            rr = bound_r[i] + bound_r[j]
            if d2 < rr * rr:
                return True
    return False
