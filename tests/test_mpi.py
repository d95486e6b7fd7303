"""The same run on 1 and 2 MPI ranks gives the same nodal displacements (to 1e-10 relative)."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
MPIRUN = shutil.which("mpirun")


def run(nranks, out, mode="plain"):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [MPIRUN, "-n", str(nranks), sys.executable, os.path.join(HERE, "mpi", "net_with_ropes.py"), out, mode]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return np.load(out)


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed (install.sh installs openmpi-bin)")
@pytest.mark.parametrize("mode", ["plain", "sub", "sub_ropes"])
def test_two_ranks_equal_one_rank(tmp_path, mode):
    """"sub": the sliding top rope in sub-steps (structure_fenicsx.sub_stepping); "sub_ropes":
    the truss ropes too (their force summed over the ranks' cells at every sub-step)."""
    u1 = run(1, str(tmp_path / "u1.npy"), mode)
    u2 = run(2, str(tmp_path / "u2.npy"), mode)
    assert np.abs(u1).max() > 1e-3                    # it really moved
    assert np.abs(u2 - u1).max() <= 1e-10 * np.abs(u1).max()


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed (install.sh installs openmpi-bin)")
def test_sphere_on_net_two_ranks_equal_one_rank(tmp_path):
    """The coupled scene: DEM on every rank, interface gathered by one scatter."""
    import json
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    res = {}
    for n in (1, 2):
        out = tmp_path / f"r{n}"
        cmd = [MPIRUN, "-n", str(n), sys.executable, "-m", "coupling.cli", "run",
               os.path.join(HERE, "..", "demos", "sphere_on_net.toml"), "--out", str(out),
               "--set", "time.end=0.45", "--set", "output.plots=false", "--set", "output.xdmf=false"]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=os.path.join(HERE, ".."))
        assert r.returncode == 0, r.stdout + r.stderr
        res[n] = json.load(open(out / "summary.json"))
    assert res[2]["ranks"] == 2
    p1, p2 = (np.array(res[n]["final_positions"]["sphere"]) for n in (1, 2))
    assert res[1]["max_net_displacement"] > 0.1                  # the sphere deformed the net
    assert np.abs(p2 - p1).max() <= 1e-10 * np.abs(p1).max()
    assert abs(res[2]["max_net_displacement"] - res[1]["max_net_displacement"]) <= 1e-10 * res[1]["max_net_displacement"]
