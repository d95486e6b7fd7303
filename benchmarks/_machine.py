"""Shared by the benchmarks: machine facts for the JSON line, and the median timer."""
import os
import platform


def machine():
    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu": model, "python": platform.python_version()}


def median_ms(fn, steps, repeats):
    """Median over `repeats` of the mean time [ms] of `steps` calls of fn (ranks in step)."""
    import time
    import numpy as np
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    times = []
    for _ in range(repeats):
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        comm.Barrier()
        times.append((time.perf_counter() - t0) / steps * 1e3)
    return float(np.median(times))
