"""The same run on 1 and 2 MPI ranks gives the same nodal displacements (to 1e-10 relative)."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
MPIRUN = shutil.which("mpirun")


def run(nranks, out):
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    cmd = [MPIRUN, "-n", str(nranks), sys.executable, os.path.join(HERE, "mpi", "net_with_ropes.py"), out]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return np.load(out)


@pytest.mark.skipif(MPIRUN is None, reason="mpirun not installed (install.sh installs openmpi-bin)")
def test_two_ranks_equal_one_rank(tmp_path):
    u1 = run(1, str(tmp_path / "u1.npy"))
    u2 = run(2, str(tmp_path / "u2.npy"))
    assert np.abs(u1).max() > 1e-3                    # it really moved
    assert np.abs(u2 - u1).max() <= 1e-10 * np.abs(u1).max()
