"""Unit quaternions and the free-rotor rotation integrator.

Convention: q = (w, x, y, z), unit norm, rotates body-frame vectors into the world frame,
v_world = R(q) v_body.  Body frame = principal frame of the rock, so the inertia tensor is
diag(I1, I2, I3) there.

Rotation integrator: the symmetric splitting of the free rigid-body Hamiltonian
T = L1^2/(2 I1) + L2^2/(2 I2) + L3^2/(2 I3) into three exactly solvable rotations about the
body axes, composed as R1(h/2) R2(h/2) R3(h) R2(h/2) R1(h/2) (Dullweber, Leimkuhler &
McLachlan 1997, J. Chem. Phys. 107, 5840; in quaternion form the "NO_SQUISH" scheme of
Miller et al. 2002, J. Chem. Phys. 116, 8649).  Torques enter as half kicks of the world-frame
angular momentum around it (velocity-Verlet style), the symplectic family that Irazabal et al.
(2019, Comput. Part. Mech. 6, 545-559) recommend for non-spherical DEM particles.  Properties:
time-reversible and symplectic, the world angular momentum of a torque-free body is conserved to
round-off (each sub-step is a rotation about an axis that leaves L fixed), the kinetic energy
error stays bounded at O((omega dt)^2) with no secular drift, and the quaternion stays unit
(renormalised against round-off only).
"""
import math

import numba
import numpy as np


@numba.njit(cache=True)
def quat_to_matrix(q, R):
    """Write the 3x3 rotation matrix of unit quaternion q (4,) into R (3,3)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - w * z)
    R[0, 2] = 2.0 * (x * z + w * y)
    R[1, 0] = 2.0 * (x * y + w * z)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - w * x)
    R[2, 0] = 2.0 * (x * z - w * y)
    R[2, 1] = 2.0 * (y * z + w * x)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@numba.njit(cache=True)
def _mul_axis(q, k, angle):
    """q <- q * (rotation by angle about body axis k), in place."""
    c = math.cos(0.5 * angle)
    s = math.sin(0.5 * angle)
    w, x, y, z = q[0], q[1], q[2], q[3]
    if k == 0:
        q[0] = w * c - x * s
        q[1] = x * c + w * s
        q[2] = y * c + z * s
        q[3] = z * c - y * s
    elif k == 1:
        q[0] = w * c - y * s
        q[1] = x * c - z * s
        q[2] = y * c + w * s
        q[3] = z * c + x * s
    else:
        q[0] = w * c - z * s
        q[1] = x * c + y * s
        q[2] = y * c - x * s
        q[3] = z * c + w * s


@numba.njit(cache=True)
def _rotor_substep(q, Lb, inertia, k, h):
    """Exact flow of T_k = L_k^2/(2 I_k) for time h: the body turns about its axis k by
    L_k h / I_k; the body components of the (fixed) world angular momentum turn the other way."""
    a = Lb[k] / inertia[k] * h
    _mul_axis(q, k, a)
    c = math.cos(a)
    s = math.sin(a)
    i = (k + 1) % 3
    j = (k + 2) % 3
    li = Lb[i]
    lj = Lb[j]
    Lb[i] = c * li + s * lj
    Lb[j] = -s * li + c * lj


@numba.njit(cache=True)
def free_rotor_step(q, L, inertia, dt, R, Lb):
    """Advance the orientation q (4,) of a free rigid body by dt (s) at fixed world angular
    momentum L (3,) (kg m^2/s); inertia (3,) principal moments (kg m^2).
    R (3,3) and Lb (3,) are scratch arrays."""
    quat_to_matrix(q, R)
    for a in range(3):
        Lb[a] = R[0, a] * L[0] + R[1, a] * L[1] + R[2, a] * L[2]
    _rotor_substep(q, Lb, inertia, 0, 0.5 * dt)
    _rotor_substep(q, Lb, inertia, 1, 0.5 * dt)
    _rotor_substep(q, Lb, inertia, 2, dt)
    _rotor_substep(q, Lb, inertia, 1, 0.5 * dt)
    _rotor_substep(q, Lb, inertia, 0, 0.5 * dt)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for a in range(4):
        q[a] /= n


def quat_from_matrix(R):
    """Unit quaternion (w, x, y, z) of a proper rotation matrix R (3,3)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def quat_from_axis_angle(axis, angle):
    """Unit quaternion of a rotation by angle (rad) about axis (3,)."""
    a = np.asarray(axis, dtype=float)
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError("rotation axis must be non-zero")
    a = a / n
    return np.concatenate([[math.cos(0.5 * angle)], math.sin(0.5 * angle) * a])


def quat_multiply(a, b):
    """Hamilton product a*b of two quaternions (4,) (rotation b first, then a)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_matrix(q):
    """3x3 rotation matrix of quaternion q (4,) (NumPy helper)."""
    R = np.empty((3, 3))
    quat_to_matrix(np.asarray(q, dtype=float), R)
    return R
