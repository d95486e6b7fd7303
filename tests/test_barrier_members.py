"""Barrier members of several truss elements (BarrierGeometry.post_elements, rope_elements;
scenes reach rope_elements only): a post of n truss elements carries the same static axial
force as one element, and its first axial eigenfrequency is the lumped-mass chain's,
converging to the continuous bar's pi c / (2 L) as n grows."""
import math

import numpy as np
import pytest
from mpi4py import MPI

from meshes.barrier import BarrierGeometry, build_barrier
from meshes.gmsh_io import read_msh

E, A, RHO = 2.1e11, 2.01e-3, 7850.0


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("barrier")
    out = {}
    for n in (1, 2, 4, 8):
        g = BarrierGeometry(mesh_size=3.0, post_elements=n, rope_elements=n)
        out[n] = (g, read_msh(build_barrier(g, str(d / f"b{n}.msh"))))
    return out


def _posts(mesh, prestress=0.0):
    """A structure of the barrier's posts alone, feet held (zero gravity); (s, feet, heads, axes)."""
    from structure_fenicsx.structure import Structure
    from structure_fenicsx.truss import Truss
    X, groups = mesh
    cells = groups["posts"][1]
    feet, heads = groups["post_feet"][1], groups["post_heads"][1]
    s = Structure(X, MPI.COMM_SELF)
    s.add(Truss(cells, E=E, A=A, density=RHO, prestress=prestress, name="posts"))
    s.fix(feet)
    # pair each foot with its head (same x)
    heads = np.array([heads[np.argmin(np.abs(X[heads, 0] - X[f, 0]))] for f in feet])
    axes = X[heads] - X[feet]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    return s, feet, heads, axes


def test_member_count_and_static_axial_force(meshes):
    """n elements per post (and per retention / lateral rope); a head pull P along the post:
    every element of every post carries N = P (statics of a bar fixed at its foot), as with
    one element, to 1e-9."""
    P = 2.0e5
    N = {}
    for n in (1, 2, 4):
        g, mesh = meshes[n]
        groups = mesh[1]
        assert len(groups["posts"][1]) == n * g.n_posts
        assert len(groups["retention_ropes"][1]) == 2 * n * g.n_posts
        assert len(groups["lateral_ropes"][1]) == 2 * n
        from structure_fenicsx.static_solver import solve
        s, feet, heads, axes = _posts(mesh, prestress=1.0e6)      # prestress: lateral stiffness of inner nodes
        s.add_point_load(heads, P * axes)
        s.finalize()
        ok, _, _ = solve(s, tol=1e-12)
        assert ok
        c = s.components[0]
        c.pull_displacement()
        N[n] = np.asarray(c.axial_force())
        s.destroy()
        assert len(N[n]) == n * g.n_posts
        assert np.abs(N[n] - P).max() <= 1e-9 * P, n
    assert abs(N[4].mean() - N[1].mean()) <= 1e-9 * P


def _first_axial_omega(mesh, n, L):
    """Free vibration from the first mode shape of the fixed-free lumped chain (amplitude
    1e-7 L): the angular frequency from the head's zero crossings over ~12 periods, and the
    step dt used."""
    s, feet, heads, axes = _posts(mesh)
    s.finalize()
    X = mesh[0]
    U = np.zeros_like(X)
    for f, ax in zip(feet, axes):
        on = np.nonzero(np.isclose(np.linalg.norm(np.cross(X - X[f], ax), axis=1), 0.0, atol=1e-9)
                        & ((X - X[f]) @ ax > 1e-9) & ((X - X[f]) @ ax < L + 1e-9))[0]
        sdist = (X[on] - X[f]) @ ax
        U[on] = 1e-7 * L * np.sin(0.5 * np.pi * sdist / L)[:, None] * ax[None, :]
    s.set_displacement(U)
    dt = 0.05 * s.stable_dt()[0]
    omega_c = 0.5 * math.pi * math.sqrt(E / RHO) / L
    steps = int(12 * 2 * math.pi / omega_c / dt)
    h = heads[0]
    hist = np.empty(steps)
    for k in range(steps):
        s.step(dt)
        hist[k] = s.state.u.reshape(-1, 3)[h] @ axes[0]
    s.destroy()
    # hist[k] is u at t = (k + 1) dt; zero crossings by linear interpolation
    t = (np.arange(steps) + 1) * dt
    i = np.nonzero(np.sign(hist[:-1]) != np.sign(hist[1:]))[0]
    tc = t[i] - hist[i] * dt / (hist[i + 1] - hist[i])
    period = 2.0 * (tc[-1] - tc[0]) / (len(tc) - 1)
    return 2 * math.pi / period, dt


def test_axial_eigenfrequency_converges(meshes):
    g = meshes[1][0]
    L = g.post_height
    c = math.sqrt(E / RHO)
    omega_cont = 0.5 * math.pi * c / L
    err = []
    for n in (1, 2, 4, 8):
        w, dt = _first_axial_omega(meshes[n][1], n, L)
        chain = 2.0 * c * n / L * math.sin(math.pi / (4 * n))    # lumped chain, fixed-free
        chain_cd = 2.0 / dt * math.asin(0.5 * chain * dt)          # its central-difference period
        assert abs(w - chain_cd) <= 1e-5 * chain_cd, n
        err.append(omega_cont - w)
    assert err[0] > err[1] > err[2] > err[3] > 0                  # from below, monotone
    assert err[3] <= 2e-3 * omega_cont
    assert 3.0 < err[2] / err[3] < 5.0                            # second order in 1/n
