"""Time per step of the sliding cable alone: one return mapping (`SlidingCable.update`) and one
`internal_force` of an n-node rope with friction at every interior node.

The case: a 20 m rope of n nodes (E 113 GPa, A 164.5 mm2, 0.5 % shorter than its path, mu at
every interior node), driven by a prescribed motion: a dent 0.3 m deep travelling along it at
`speed` m/s with time step `dt`, like a rock rolling along the rope, plus random node noise,
so that nodes stick and slip.

Run: .venv/bin/python benchmarks/cable_step.py [--n 200] [--steps 400] [--repeats 7]
Prints the median and, last, one JSON line with cable_step_ms, n, steps, repeats, machine.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks._machine import machine  # noqa: E402
from structure_fenicsx.sliding_cable import SlidingCable  # noqa: E402


def benchmark(n=200, steps=400, repeats=7, mu=0.25, seed=0, dt=5e-5, speed=15.0,
              noise=1e-7, cable_class=SlidingCable):
    """Median wall time [ms] of one ``update`` + ``internal_force`` of the module's case
    (dent speed [m/s], time step dt [s], node noise [m]); ``cable_class``: the element to
    time (another revision's `SlidingCable` for an A/B)."""
    rng = np.random.default_rng(seed)
    span = 20.0
    s = np.linspace(0.0, 1.0, n)
    X = np.zeros((n, 3))
    X[:, 0] = span * s
    X[:, 1] = -0.5 * np.sin(np.pi * s)
    L0 = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    cab = cable_class(X, E=1.13e11, A=1.645e-4, rho=7850.0, mu=mu,
                       unstretched_length=0.995 * L0)
    xs = []
    for t in range(steps):
        x = X.copy()
        c = 0.3 + speed * dt * t / span
        x[:, 1] += -0.3 * np.exp(-((s - c) / 0.05) ** 2)
        x[1:-1] += noise * rng.standard_normal((n - 2, 3))
        xs.append(np.ascontiguousarray(x))
    out = np.empty((n, 3))
    cab.update(xs[0], dt)           # JIT warm-up and initial slip
    cab.internal_force(xs[0], out)
    times = []
    for _ in range(repeats):
        st = cab.get_state()
        t0 = time.perf_counter()
        for x in xs:
            cab.update(x, dt)
            cab.internal_force(x, out)
        times.append((time.perf_counter() - t0) / steps * 1e3)
        cab.set_state(st)
    return float(np.median(times))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=200, help="path nodes")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--repeats", type=int, default=7)
    a = p.parse_args()
    ms = benchmark(a.n, steps=a.steps, repeats=a.repeats)
    print(f"sliding cable step ({a.n} nodes, update + internal_force): {ms:.4f} ms "
          f"(median of {a.repeats} x {a.steps})")
    print(json.dumps({"cable_step_ms": round(ms, 4), "n": a.n, "steps": a.steps,
                      "repeats": a.repeats, "machine": machine()}))


if __name__ == "__main__":
    main()
