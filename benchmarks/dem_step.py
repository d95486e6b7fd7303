"""DEM step cost: a 100-sphere cluster (meshes/clusters/t092.csv) on a 20 000-triangle moving
surface (10 m x 10 m, 100 x 100 squares, nodes waving vertically), two cases:

- resting: the rock sits on the surface (about 20 touching spheres);
- impact: the rock hits at the paper's T092 velocity (v_z = 10.01, v_y = -12.08 m/s,
  omega = 22 rad/s) with the paper's DEM set B (E_DE = 2e6 Pa, e = 0.6, mu = 0.4).

Timed per step: set_triangle_nodes + step (Verlet-list check / rebuild, narrow phase, forces,
node-force gathering) + triangle_node_forces; the structure's own node update is not timed.
As in the coupled run, set_triangle_nodes gets a bound on the nodes' step (the structure's
update kernel computes it at no extra cost; here from the surface's known motion), so the
Verlet check needs no pass over the 10 201 nodes; the cases without the bound are timed too.
dt = 5e-5 s (paper).  JIT compile time is measured apart (first calls in a fresh process; with a
warm numba cache it is the cache load time).  Prints medians over repeats and, as its last line,
one JSON object.

Run: .venv/bin/python benchmarks/dem_step.py
"""
import json
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

T0 = time.perf_counter()
from dem.cluster import Cluster                    # noqa: E402
from dem.hertz_mindlin import ContactMaterial      # noqa: E402
from dem.system import DemSystem                   # noqa: E402
from meshes.flat_net import rectangle_groups       # noqa: E402

DT = 5e-5
N_SQ = 100          # 100 x 100 squares -> 20 000 triangles
SIZE = 10.0


def surface():
    """The 10 m x 10 m surface in the x-z plane (the nets' triangulation, meshes.flat_net)."""
    nodes, groups = rectangle_groups((SIZE, SIZE), (N_SQ, N_SQ), origin=(-SIZE / 2, 0.0, -SIZE / 2))
    return nodes, groups["net"][1]


W = 2 * math.pi * 2.0       # the surface waves at 2 Hz, 2 cm


def build(case, api=(Cluster, ContactMaterial, DemSystem)):
    """(system, node positions, node velocities) of a case; api: the (Cluster,
    ContactMaterial, DemSystem) classes to build it with (benchmarks/dem_ab.py passes another
    revision's)."""
    Cluster, ContactMaterial, DemSystem = api
    cl = Cluster.from_file(os.path.join(HERE, "..", "meshes", "clusters", "t092.csv"))
    rock = ContactMaterial(2e6, 0.25, friction=0.4, restitution=0.6, name="T092")
    net = ContactMaterial(2e6, 0.25, name="surface")
    nodes, tris = surface()
    s = DemSystem()
    half = cl.positions[:, 1].min() - cl.radii.max()      # lowest sphere below the centre
    rmin = -half
    if case == "resting":
        s.add_rock(cl, rock, position=(0.0, rmin - 0.004, 0.0), orientation=(1, 0, 0, 0))
    else:
        s.add_rock(cl, rock, position=(0.0, rmin + 0.01, -0.2), velocity=(0, -12.08, 10.01),
                   angular_velocity=(22.0, 0, 0), orientation=(1, 0, 0, 0))
    vel = np.zeros_like(nodes)
    s.add_triangle_set(nodes, tris, net, velocities=vel)
    return s, nodes.copy(), vel


def timed_step(s, x, v, t, phase, hint=True):
    """Move the surface to time t (the structure's update, not timed) and time one DEM step
    with its node update and force gathering; returns the seconds."""
    x[:, 1] = 0.02 * np.sin(W * t + phase)
    v[:, 1] = 0.02 * W * np.cos(W * t + phase)
    t0 = time.perf_counter()
    # the node-move bound a coupling passes (the structure's update kernel computes its
    # largest node step at no extra pass); here from the surface's known motion
    s.set_triangle_nodes(x, v, max_move=0.02 * W * DT if hint else None)
    s.step(DT)
    s.triangle_node_forces()
    return time.perf_counter() - t0


def run(case, steps, repeats, hint=True):
    """Median us/step over repeats; each impact repeat restarts from first contact so every
    timed step is in the contact phase."""
    per_step = []
    contacts = []
    rebuilds = 0
    s = None
    for rep in range(repeats + 1):
        if s is None or case == "impact":
            s, x, v = build(case)
            t = 0.0
            phase = 0.7 * x[:, 0]
        r0 = s.triangle_sets[0].n_rebuilds
        acc = 0.0
        for k in range(steps):
            t += DT
            acc += timed_step(s, x, v, t, phase, hint)
            if rep > 0:
                contacts.append(s.triangle_sets[0].n_contacts)
        if rep > 0:                                        # the first repeat is warm-up
            per_step.append(acc / steps * 1e6)
            rebuilds += s.triangle_sets[0].n_rebuilds - r0
    ts = s.triangle_sets[0]
    return {"us": statistics.median(per_step), "all": per_step,
            "contacts": float(np.mean(contacts)), "max_contacts": int(max(contacts)),
            "rebuilds": rebuilds, "steps": steps * repeats,
            "pairs": int(ts.pairs[1].shape[0]), "rock_y": float(s.pos[0, 1]),
            "node_force_sum": float(np.abs(s.triangle_node_forces()).sum())}


def jit_time():
    """Seconds for the first step of both cases in a fresh process with an empty numba cache
    (the real compile time a fresh clone pays once)."""
    import subprocess
    import tempfile
    code = ("import time, sys; sys.path.insert(0, %r); t0 = time.perf_counter(); "
            "import dem_step as b\n"
            "for c in ('resting', 'impact'):\n"
            "    s, x, v = b.build(c); s.set_triangle_nodes(x, v); s.step(b.DT); "
            "s.triangle_node_forces()\n"
            "print(time.perf_counter() - t0)") % HERE
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def machine():
    """Cores and CPU model (benchmarks/_machine.py)."""
    sys.path.insert(0, HERE)
    from _machine import machine as shared
    return shared()


def main():
    jit_s = jit_time()
    # warm this process (numba cache now populated by the usual __pycache__ or compiled here)
    t0 = time.perf_counter()
    for case in ("resting", "impact"):
        s, x, v = build(case)
        s.set_triangle_nodes(x, v)
        s.step(DT)
    warm = time.perf_counter() - t0
    print(f"JIT compile (fresh cache, separate process) {jit_s:.1f} s; "
          f"first steps here {warm:.2f} s")
    res = {}
    for case, steps, hint in (("resting", 2000, True), ("impact", 1500, True),
                              ("resting", 2000, False), ("impact", 1500, False)):
        r = run(case, steps, repeats=5, hint=hint)
        res[case if hint else case + "_no_hint"] = r
        label = case if hint else case + " (no node-move bound: a pass over all nodes)"
        print(f"{label:8s}: {r['us']:7.1f} us/step (median of {len(r['all'])} repeats: "
              + ", ".join(f"{u:.1f}" for u in r["all"]) + f"); mean contacts {r['contacts']:.1f}"
              f" (max {r['max_contacts']}), pair-list rebuilds {r['rebuilds']} in "
              f"{r['steps']} steps, pairs {r['pairs']}")
    out = {"dem_step_us": round(max(res["resting"]["us"], res["impact"]["us"]), 2),
           "dem_step_resting_us": round(res["resting"]["us"], 2),
           "dem_step_impact_us": round(res["impact"]["us"], 2),
           "dem_step_resting_no_hint_us": round(res["resting_no_hint"]["us"], 2),
           "dem_step_impact_no_hint_us": round(res["impact_no_hint"]["us"], 2),
           "jit_s": round(jit_s, 2), "spheres": 100, "triangles": 2 * N_SQ * N_SQ,
           "nodes": (N_SQ + 1) ** 2, "dt": DT, "machine": machine(), "ranks": 1}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
