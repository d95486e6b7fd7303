"""Time integration of the rocks' rigid-body motion (arrays over all rocks).

Translation: velocity Verlet (kick-drift-kick), exact for a constant force, so free flight under
gravity follows the parabola to round-off.  Rotation: half kicks of the world angular momentum
L by the torque around the free-rotor splitting of dem.quaternion (Dullweber et al. 1997 /
NO_SQUISH), which conserves L exactly and the kinetic energy without drift when torque-free.

Contact forces are evaluated after the drift with the half-step velocities (v^{n+1/2},
omega^{n+1/2}), the usual choice for explicit DEM.

State layout (SI): pos (n,3) m, vel (n,3) m/s, quat (n,4) body->world, angmom (n,3) kg m^2/s
(world), mass (n,) kg, inertia (n,3) kg m^2 (principal), force (n,3) N, torque (n,3) N m
(world, about the centre of mass), rotm (n,3,3) and omega (n,3) rad/s (world) derived.
Spheres: sph_rock (m,) rock index, sph_body (m,3) body-frame centre offset, sph_x (m,3) world
centre.
"""
import numba
import numpy as np

from .quaternion import free_rotor_step, quat_to_matrix


@numba.njit(cache=True)
def kick_drift(dt, pos, vel, quat, angmom, mass, inertia, force, torque, gravity,
               rotm, omega, sph_rock, sph_body, sph_x):
    """Half kick with the current force/torque, full drift, then refresh the derived state
    (rotation matrices, world angular velocities, sphere centres) and reset the force to
    gravity and the torque to zero for the contact pass."""
    n = pos.shape[0]
    R = np.empty((3, 3))
    Lb = np.empty(3)
    for i in range(n):
        h = 0.5 * dt / mass[i]
        for a in range(3):
            vel[i, a] += h * force[i, a]
            angmom[i, a] += 0.5 * dt * torque[i, a]
            pos[i, a] += dt * vel[i, a]
        free_rotor_step(quat[i], angmom[i], inertia[i], dt, R, Lb)
        _derive(i, quat, angmom, inertia, rotm, omega)
        for a in range(3):
            force[i, a] = mass[i] * gravity[a]
            torque[i, a] = 0.0
    update_spheres(pos, rotm, sph_rock, sph_body, sph_x)


@numba.njit(cache=True)
def kick(dt, vel, angmom, mass, force, torque, quat, inertia, rotm, omega):
    """Second half kick with the new force/torque; refresh omega."""
    for i in range(vel.shape[0]):
        h = 0.5 * dt / mass[i]
        for a in range(3):
            vel[i, a] += h * force[i, a]
            angmom[i, a] += 0.5 * dt * torque[i, a]
        _derive(i, quat, angmom, inertia, rotm, omega)


@numba.njit(cache=True)
def _derive(i, quat, angmom, inertia, rotm, omega):
    # omega = R diag(1/I) R^T L
    quat_to_matrix(quat[i], rotm[i])
    R = rotm[i]
    L = angmom[i]
    for a in range(3):
        omega[i, a] = 0.0
    for b in range(3):
        lb = (R[0, b] * L[0] + R[1, b] * L[1] + R[2, b] * L[2]) / inertia[i, b]
        for a in range(3):
            omega[i, a] += R[a, b] * lb


@numba.njit(cache=True)
def derive_all(quat, angmom, inertia, rotm, omega):
    for i in range(quat.shape[0]):
        _derive(i, quat, angmom, inertia, rotm, omega)


@numba.njit(cache=True)
def update_spheres(pos, rotm, sph_rock, sph_body, sph_x):
    """World centres of all spheres: x_s = pos[rock] + R[rock] @ body offset."""
    for s in range(sph_rock.shape[0]):
        i = sph_rock[s]
        b = sph_body[s]
        for a in range(3):
            sph_x[s, a] = pos[i, a] + rotm[i, a, 0] * b[0] + rotm[i, a, 1] * b[1] \
                + rotm[i, a, 2] * b[2]


@numba.njit(cache=True)
def kinetic_energies(vel, angmom, omega, mass):
    """(translational, rotational) kinetic energy (J) of each rock, arrays (n,)."""
    n = vel.shape[0]
    et = np.empty(n)
    er = np.empty(n)
    for i in range(n):
        et[i] = 0.5 * mass[i] * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
        er[i] = 0.5 * (omega[i, 0] * angmom[i, 0] + omega[i, 1] * angmom[i, 1]
                       + omega[i, 2] * angmom[i, 2])
    return et, er


@numba.njit(cache=True)
def point_velocity(vel, omega, i, rx, ry, rz):
    """Velocity [m/s] of rock i's material point at r = (rx, ry, rz) from its centre [m]:
    v + omega x r."""
    return (vel[i, 0] + omega[i, 1] * rz - omega[i, 2] * ry,
            vel[i, 1] + omega[i, 2] * rx - omega[i, 0] * rz,
            vel[i, 2] + omega[i, 0] * ry - omega[i, 1] * rx)


@numba.njit(cache=True)
def add_force_at(force, torque, i, rx, ry, rz, Fx, Fy, Fz):
    """Add the force F [N] acting at r [m] from rock i's centre to its force and torque."""
    force[i, 0] += Fx
    force[i, 1] += Fy
    force[i, 2] += Fz
    torque[i, 0] += ry * Fz - rz * Fy
    torque[i, 1] += rz * Fx - rx * Fz
    torque[i, 2] += rx * Fy - ry * Fx


@numba.njit(cache=True)
def apply_impulses(rock, P, J, pos, vel, angmom, mass, quat, inertia, rotm, omega):
    """Impulse J[k] [N s] at the point P[k] [m] on rock[k]: v += J / m, L += (P - x) x J;
    omega re-derived for the rocks touched."""
    for k in range(rock.shape[0]):
        i = rock[k]
        rx = P[k, 0] - pos[i, 0]
        ry = P[k, 1] - pos[i, 1]
        rz = P[k, 2] - pos[i, 2]
        vel[i, 0] += J[k, 0] / mass[i]
        vel[i, 1] += J[k, 1] / mass[i]
        vel[i, 2] += J[k, 2] / mass[i]
        angmom[i, 0] += ry * J[k, 2] - rz * J[k, 1]
        angmom[i, 1] += rz * J[k, 0] - rx * J[k, 2]
        angmom[i, 2] += rx * J[k, 1] - ry * J[k, 0]
    for k in range(rock.shape[0]):
        _derive(rock[k], quat, angmom, inertia, rotm, omega)
