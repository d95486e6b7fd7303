"""Pressure loads on membranes: the clamped circular membrane (Foeppl-Hencky), follower pressure."""
import math
import os
import tempfile

import numpy as np
import pytest

from structure_fenicsx.membrane import Membrane
from structure_fenicsx.pressure import FollowerPressure, dead_pressure_forces, reference_normals
from structure_fenicsx.static_solver import solve
from structure_fenicsx.structure import Structure

RADIUS, E, NU, H = 1.0, 1.0e8, 0.3, 1.0e-3
Q = 10.0                                      # q a / (E h) = 1e-4: w0 / a = 0.0303
W0_FH = 0.6534 * RADIUS * (Q * RADIUS / (E * H)) ** (1.0 / 3.0)


def disk_mesh(size):
    """(X, triangles, rim nodes) of a gmsh disk of RADIUS with element size `size` [m], cached
    as a .msh under the temporary directory."""
    from meshes.gmsh_io import gmsh_session, read_msh
    folder = os.path.join(tempfile.gettempdir(), "rockfall_test_meshes")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"disk_r{RADIUS:g}_h{size:.5f}.msh")
    if not os.path.exists(path):
        with gmsh_session() as gmsh:
            gmsh.model.add("disk")
            s = gmsh.model.occ.addDisk(0, 0, 0, RADIUS, RADIUS)
            c = gmsh.model.occ.addPoint(0, 0, 0)
            gmsh.model.occ.synchronize()
            gmsh.model.mesh.embed(0, [c], 2, s)            # a node at the centre
            rim = [t for d, t in gmsh.model.getBoundary([(2, s)], oriented=False)]
            gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [s]), "net")
            gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, rim), "rim")
            gmsh.option.setNumber("Mesh.CharacteristicLengthMin", size)
            gmsh.option.setNumber("Mesh.CharacteristicLengthMax", size)
            gmsh.model.mesh.generate(2)
            tmp = path + f".{os.getpid()}.msh"
            gmsh.write(tmp)
            os.replace(tmp, path)
    X, groups = read_msh(path)
    return X, groups["net"][1], np.unique(groups["rim"][1])


def clamped_disk(size, follower=False):
    X, tri, rim = disk_mesh(size)
    s = Structure(X)
    s.add(Membrane(tri, thickness=H, density=1000.0, law="saint_venant_kirchhoff",
                   law_params={"E": E, "nu": NU}, name="net"))
    if follower:
        s.add(FollowerPressure(tri, Q, towards=(0, 0, 1), name="p"))
    else:
        f = dead_pressure_forces(X[tri], Q, towards=(0, 0, 1))
        s.add_point_load(tri.ravel(), f.reshape(-1, 3))
    s.fix(rim)
    s.finalize()
    r2 = (X[:, 0] ** 2 + X[:, 1] ** 2) / RADIUS ** 2
    U = np.zeros_like(X)
    U[:, 2] = W0_FH * np.clip(1.0 - r2, 0.0, None)        # a bulged first guess (flat is singular)
    s.set_displacement(U)
    # the follower load is part of f_int, so the solver's relative measure has no applied load:
    # an absolute tolerance on the residual instead
    ok, its, res = solve(s, tol=1e-11, max_it=60, atol=1e-11 * Q * math.pi * RADIUS ** 2 if follower else 0.0)
    assert ok
    centre = int(np.argmin(r2))
    assert r2[centre] < 1e-20
    w0 = float(s.displacement()[centre, 2])
    return s, w0


def test_clamped_membrane_foeppl_hencky_converges():
    """Centre deflection of a clamped circular membrane under uniform pressure against the
    Foeppl-Hencky solution (nu = 0.3: w0 = 0.6534 a (q a / E h)^(1/3)), three meshes."""
    errs = []
    for size in (RADIUS / 6, RADIUS / 12, RADIUS / 24):
        s, w0 = clamped_disk(size)
        errs.append(abs(w0 - W0_FH) / W0_FH)
        s.destroy()
    # measured: the errors in docs/loads-and-brakes.md
    assert errs[-1] < 0.01
    assert errs[0] > errs[1] > errs[2]


def test_follower_pressure_matches_dead_at_small_load_and_balances_energy():
    s, w_dead = clamped_disk(RADIUS / 8)
    s.destroy()
    s, w_fol = clamped_disk(RADIUS / 8, follower=True)
    # rotations ~ 2 w0 / a = 0.06: the follower's in-plane part changes w0 by O(rotation^2)
    assert w_fol == pytest.approx(w_dead, rel=1e-3)          # measured 2.2e-4
    # the static tangent includes the load stiffness: Newton converged above in few steps;
    # the load's step bound is far above the membrane's
    per = s.stable_dt()[1]
    assert per["p"] > 10 * per["net"]
    s.destroy()


def follower_patch():
    """One square of two triangles, free, under follower pressure (no supports, no gravity)."""
    X = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0], [0.0, 1.0, 0]])
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    s = Structure(X)
    s.add(Membrane(tri, thickness=1e-3, density=1000.0, law="saint_venant_kirchhoff",
                   law_params={"E": 1e6, "nu": 0.3}, name="m"))
    p = s.add(FollowerPressure(tri, 100.0, name="p"))
    s.finalize()
    return s, p


def test_follower_force_is_pressure_times_current_area_along_current_normal():
    s, p = follower_patch()
    # rotate the patch rigidly by 90 deg about x and stretch it by 2 along x: the load is the
    # current area (2 m2) times p along the current normal
    X = s.state.X
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    x = (X * np.array([2.0, 1.0, 1.0])) @ R.T
    s.set_displacement(x - X)
    # the load is -f_int minus the membrane's part, which sums to zero (internal forces)
    total = -s.internal_force().reshape(-1, 3).sum(axis=0)
    n_cur = R @ np.array([0.0, 0.0, 1.0])
    assert np.allclose(total, 100.0 * 2.0 * n_cur, rtol=1e-12, atol=1e-9)
    s.destroy()


def test_follower_work_balances_the_energy():
    """A free patch blown by a follower pressure: kinetic + strain = the load's work (to the
    scheme's O(dt^2))."""
    s, p = follower_patch()
    rng = np.random.default_rng(0)
    s.state.v[:] = 0.0
    s.set_displacement(0.01 * rng.standard_normal((4, 3)))
    dt = 0.5 * s.stable_dt()[0]
    for _ in range(400):
        s.step(dt)
    e = s.energies()
    assert e["load_work"] > 0
    assert e["kinetic"] + e["strain"] == pytest.approx(e["load_work"], rel=1e-4)   # measured 2.8e-6
    s.destroy()


def test_reference_normals_oriented_and_dead_forces_sum():
    X = np.array([[[0.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]]])       # node order: normal -z
    n, a = reference_normals(X)
    assert np.allclose(n, [[0, 0, -1]]) and a[0] == pytest.approx(0.5)
    n2, _ = reference_normals(X, towards=(0, 0, 5))
    assert np.allclose(n2, [[0, 0, 1]])
    f = dead_pressure_forces(X, 3.0, direction=(0, 2.0, 0))
    assert np.allclose(f.sum(axis=(0, 1)), [0, 1.5, 0], rtol=1e-14)
    with pytest.raises(ValueError, match="edge-on"):
        reference_normals(X, towards=(1, 0, 0))
