"""What the command line sets in its own process before numpy, MPI, UFL and FFCx load.

The `rockfall` process is the command line's own, so it may set up its environment; the
library (`structure_fenicsx`, `dem`, `coupling` imported from Python) changes nothing.

- BLAS/OpenMP thread pools are pinned to one thread (OMP_NUM_THREADS, OPENBLAS_NUM_THREADS,
  MKL_NUM_THREADS, unless the user set them): a threaded BLAS reduction changes the last
  digits of results with the thread count.
- A process not started by mpirun (one rank, no peers) gets Open MPI's ob1 point-to-point
  layer unless the user chose one (OMPI_MCA_pml): the default selection probes UCX first,
  ~0.2 s of MPI_Init.
- UFL 2022 and FFCx 0.5 read their own versions with pkg_resources.get_distribution when
  imported, and importing pkg_resources scans every installed distribution (0.1-0.2 s). A
  stand-in answers get_distribution(name).version from importlib.metadata (~0.03 s) and
  hands every other name, and a distribution it does not find, to the real pkg_resources,
  imported then.
"""
import importlib
import importlib.metadata
import os
import sys
import types


def pin_threads():
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def quick_single_rank_mpi():
    if "OMPI_COMM_WORLD_SIZE" not in os.environ:
        os.environ.setdefault("OMPI_MCA_pml", "ob1")


class _Distribution:
    def __init__(self, name, version):
        self.project_name, self.key, self.version = name, name.lower(), version


def _real_pkg_resources(stand_in):
    if sys.modules.get("pkg_resources") is stand_in:
        del sys.modules["pkg_resources"]
    return importlib.import_module("pkg_resources")


def light_pkg_resources():
    if "pkg_resources" in sys.modules:
        return
    stand_in = types.ModuleType("pkg_resources", "stand-in of coupling.process_setup")

    def get_distribution(name):
        try:
            return _Distribution(name, importlib.metadata.version(name))
        except (importlib.metadata.PackageNotFoundError, TypeError, ValueError):
            return _real_pkg_resources(stand_in).get_distribution(name)

    stand_in.get_distribution = get_distribution
    stand_in.__getattr__ = lambda attr: getattr(_real_pkg_resources(stand_in), attr)
    sys.modules["pkg_resources"] = stand_in


def setup():
    pin_threads()
    quick_single_rank_mpi()
    light_pkg_resources()
