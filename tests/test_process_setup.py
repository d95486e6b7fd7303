"""The command line's process set-up (coupling/process_setup.py), each case in a fresh process."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _py(code, **env):
    e = {k: v for k, v in os.environ.items() if not k.startswith("OMPI_")}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env=e, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_light_pkg_resources_answers_versions_and_hands_the_rest_to_the_real_one():
    out = _py("from coupling import process_setup; process_setup.setup()\n"
              "import importlib.metadata as m, sys, ufl, ffcx\n"
              "print(ufl.__version__ == m.version('fenics-ufl'), ffcx.__version__ == m.version('fenics-ffcx'))\n"
              "print(type(sys.modules['pkg_resources']).__name__, 'working_set' in sys.modules['pkg_resources'].__dict__)\n"
              "import pkg_resources\n"
              "try:\n"
              "    pkg_resources.get_distribution('no-such-distribution-xyz')\n"
              "except pkg_resources.DistributionNotFound:\n"
              "    print('DistributionNotFound')\n"
              "print(sys.modules['pkg_resources'] is not pkg_resources, hasattr(sys.modules['pkg_resources'], 'working_set'))\n")
    # the versions from importlib.metadata; the stand-in until a name it does not hold is
    # asked for, then the real pkg_resources (its exception, its working set)
    assert out == ["True", "True", "module", "False", "DistributionNotFound", "True", "True"]


def test_single_rank_mpi_layer_only_where_nobody_chose_one():
    code = "from coupling import process_setup; process_setup.setup(); import os; print(os.environ.get('OMPI_MCA_pml', '-'))"
    assert _py(code) == ["ob1"]
    assert _py(code, OMPI_MCA_pml="ucx") == ["ucx"]                 # the user's choice
    assert _py(code, OMPI_COMM_WORLD_SIZE="2") == ["-"]             # started by mpirun
    threads = "from coupling import process_setup; process_setup.setup(); import os; print(os.environ['OMP_NUM_THREADS'])"
    assert _py(threads) == ["1"] and _py(threads, OMP_NUM_THREADS="3") == ["3"]
