"""Support reactions per group (Structure.group_reactions, reactions.csv): at rest they carry
the weight and the loads; a V-shaped rope's anchors carry the analytic rope force; 2 MPI ranks
give the 1-rank values."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

from coupling.outputs import read_csv
from coupling.scene import load_scene
from coupling.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NET = os.path.join(ROOT, "demos", "net_sag.toml")
MPIRUN = shutil.which("mpirun")
# a net hung from two opposite edges (two support groups) with a point load, relaxed to rest
HANG = ["mesh.divisions=[8,8]", "support.0.group=\"edge_u0\"", "point_load.0.nodes=[40]",
        "structure.relax=true", "structure.relax_tolerance=1e-10", "time.end=0.02",
        "output.plots=false", "output.xdmf=false", "output.progress=false"]


def _hang_scene(tmp_path):
    """net_sag with a second [[support]] (edge_u1) appended to the TOML."""
    text = open(NET).read() + '\n[[support]]\ngroup = "edge_u1"\n'
    p = tmp_path / "hang.toml"
    p.write_text(text)
    return str(p)


def _groups_sum(cols):
    names = [c[:-3] for c in list(cols)[1::3] if c[:-3].count(".") == 0]
    return names, np.array([[cols[f"{n}.F{a}"][0] for a in "xyz"] for n in names]).sum(axis=0)


def test_hanging_net_reactions_sum_to_weight(tmp_path):
    """Sum of the reactions of all support groups = weight + point load (1e-6 relative) in the
    first output row after the dead-load relaxation; the summary's peak of each group is at
    least its first-row resultant."""
    path = _hang_scene(tmp_path)
    sim = Simulation(load_scene(path, HANG), out=str(tmp_path / "run"))
    try:
        summary = sim.run(progress=False)
        W = sim.structure.total_mass() * 9.81 + 2000.0
    finally:
        sim.destroy()
    cols = read_csv(tmp_path / "run" / "reactions.csv")
    names, R = _groups_sum(cols)
    assert names == ["edge_u0", "edge_u1"]
    assert abs(R[1] - W) <= 1e-6 * W
    assert np.hypot(R[0], R[2]) <= 1e-6 * W
    for n in names:
        first = np.linalg.norm([cols[f"{n}.F{a}"][0] for a in "xyz"])
        assert first > 0.3 * W                        # both edges carry a share
        # reactions.csv holds 10 significant digits: its rows round by up to 5e-10 relative
        assert summary["peak_reactions"][n] >= first * (1 - 5e-10)


def _v_rope(a=2.0, P=3.0e4, E=1.1e11, A=1.16e-4):
    """Rope A(-a,0,0) - C(0,0,0) - B(a,0,0), two elements, anchors held, load -P z at C."""
    from mpi4py import MPI
    from structure_fenicsx.structure import Structure
    from structure_fenicsx.truss import Truss
    X = np.array([[-a, 0.0, 0.0], [0.0, 0.0, 0.0], [a, 0.0, 0.0]])
    s = Structure(X, MPI.COMM_SELF)
    s.add(Truss(np.array([[0, 1], [1, 2]]), E=E, A=A, density=1.0, no_compression=True, name="rope"))
    s.fix([0])
    s.fix([2])
    s.add_point_load([1], [0.0, 0.0, -P])
    s.finalize()
    return s


def test_anchored_rope_anchor_force_is_analytic():
    """A V-shaped rope under a central load P: each anchor's reaction is the rope force N along
    the rope, N from the Green-strain bar (N = E A eps l / L, eps = (l^2 - L^2) / 2 L^2) and the
    joint's equilibrium 2 N w / l = P solved for the sag w (to 1e-9 relative)."""
    from structure_fenicsx.static_solver import solve
    a, P, E, A = 2.0, 3.0e4, 1.1e11, 1.16e-4
    s = _v_rope(a, P, E, A)
    s.set_displacement(np.array([[0, 0, 0], [0, 0, -0.05], [0, 0, 0]]))   # a taut start
    ok, _, _ = solve(s, tol=1e-13)
    assert ok

    def N_of(w):
        l = np.hypot(a, w)
        return E * A * (l * l - a * a) / (2 * a * a) * l / a

    w = brentq(lambda w: 2 * N_of(w) * w / np.hypot(a, w) - P, 1e-6, 1.0, xtol=1e-15)
    l, N = np.hypot(a, w), N_of(w)
    R = s.group_reactions([(np.array([0]), "xyz"), (np.array([2]), "xyz"), (np.array([0, 2]), "z")])
    expect_A = N / l * np.array([-a, 0.0, w])          # the support pulls the rope away from C
    assert np.abs(R[0] - expect_A).max() <= 1e-9 * N
    assert np.abs(R[1] - expect_A * [-1, 1, 1]).max() <= 1e-9 * N
    assert abs(R[2, 2] - P) <= 1e-9 * P and R[2, 0] == 0.0     # only the listed direction
    s.destroy()


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed (install.sh installs openmpi-bin)")
def test_reactions_two_ranks_equal_one_rank(tmp_path):
    """reactions.csv of the hanging net on 2 MPI ranks = 1 rank (1e-9 of the weight), and its
    group sum = weight + load."""
    path = _hang_scene(tmp_path)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    res = {}
    for n in (1, 2):
        out = tmp_path / f"r{n}"
        cmd = [MPIRUN, "-n", str(n), sys.executable, "-m", "coupling.cli", "run", path, "--out", str(out)]
        for o in HANG:
            cmd += ["--set", o]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert r.returncode == 0, r.stdout + r.stderr
        res[n] = read_csv(out / "reactions.csv")
        assert json.load(open(out / "summary.json"))["ranks"] == n
    _, R1 = _groups_sum(res[1])
    _, R2 = _groups_sum(res[2])
    W = abs(R1[1])
    assert W > 2000.0
    for c in res[1]:
        if c != "t":
            assert np.abs(np.subtract(res[2][c], res[1][c])).max() <= 1e-9 * W, c
    assert np.abs(R2 - R1).max() <= 1e-9 * W
