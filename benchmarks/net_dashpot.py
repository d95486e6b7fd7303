"""The implicit net dashpot against the explicit one at its own (small) auto step, on an n x n
sphere_on_net (the sphere at 4 m/s just above the net, 0.3 s): wall time, step, and the rock's
trajectory (max |dy| over the bounce depth + rebound height), peak contact force (5 ms means
of the contact impulse) and rebound speed of the implicit run relative to the explicit one,
and both energy balances. tests/test_net_dashpot.py asserts the same on a 24 x 24 net.

Run: .venv/bin/python benchmarks/net_dashpot.py [--n 128] [--cases 0.6:1e6,0.3:1e6,0.6:1e8,0.3:1e8]
     [--reference-dt 5e-6] [--set KEY=VALUE ...]
     (the explicit run of 128 x 128 takes ~7 min for e = 0.6, E = 1e6 and hours for E = 1e8;
     --reference-dt DT compares with the implicit scheme at time.dt = DT instead, ~5 min a case
     at 5e-6 s; --set adds scene overrides to both runs, e.g. dem.friction=0.0)
Prints one line per case and, last, one JSON line {"n", "cases": [...], "machine"}.
"""
import argparse
import csv
import json
import os
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def impact(out, n, e, E, mode, extra=()):
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sets = ["output.plots=false", "output.xdmf=false", "output.progress=false", "output.checkpoint_interval=0",
            f"mesh.divisions=[{n},{n}]", "rock.0.position=[0.1,0.32,0.05]", "rock.0.velocity=[0,-4,0]",
            "time.end=0.3", f"dem.restitution={e}", f"dem.young={E}", f"coupling.net_dashpot={mode}",
            "output.contacts=true", "output.interval=0.005"] + list(extra)
    sim = Simulation(load_scene(SCENE, sets), out=out)
    t0 = time.perf_counter()
    try:
        s = sim.run(progress=False)
    finally:
        sim.destroy()
    wall = time.perf_counter() - t0
    rows = list(csv.DictReader(open(os.path.join(out, "rocks.csv"))))
    c = list(csv.DictReader(open(os.path.join(out, "contacts.csv"))))
    J = np.array([[float(r[k]) for k in ("Jx", "Jy", "Jz")] for r in c])
    tc = np.array([float(r["t"]) for r in c])
    return dict(t=np.array([float(r["t"]) for r in rows]), y=np.array([float(r["y"]) for r in rows]),
                F=float((np.linalg.norm(np.diff(J, axis=0), axis=1) / np.diff(tc)).max()),
                v=float(rows[-1]["vy"]), bal=s["max_energy_balance_error"], dt=s["dt"], wall=wall)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=128)
    p.add_argument("--cases", default="0.6:1e6")
    p.add_argument("--reference-dt", type=float, default=None,
                   help="reference: the implicit scheme at this time.dt [s] (default: the explicit one)")
    p.add_argument("--set", action="append", default=[], help="scene override for both runs")
    a = p.parse_args()
    out = []
    for case in a.cases.split(","):
        e, E = (float(x) for x in case.split(":"))
        d = tempfile.mkdtemp()
        i = impact(os.path.join(d, "imp"), a.n, e, E, "implicit", a.set)
        if a.reference_dt is None:
            x = impact(os.path.join(d, "exp"), a.n, e, E, "explicit", a.set)
        else:
            x = impact(os.path.join(d, "ref"), a.n, e, E, "implicit",
                       a.set + [f"time.dt={a.reference_dt!r}"])
        span = x["y"].max() - x["y"].min()
        ref = "explicit" if a.reference_dt is None else "reference"
        r = {"e": e, "E": E, "dt_implicit": i["dt"], f"dt_{ref}": x["dt"],
             "wall_implicit_s": round(i["wall"], 1), f"wall_{ref}_s": round(x["wall"], 1),
             "trajectory": float(np.abs(i["y"] - np.interp(i["t"], x["t"], x["y"])).max() / span),
             "peak_force": i["F"] / x["F"] - 1, "rebound": i["v"] / x["v"] - 1,
             "balance_implicit": i["bal"], f"balance_{ref}": x["bal"]}
        print(" ".join(f"{k} {v:.4g}" for k, v in r.items()), flush=True)
        out.append(r)
    from benchmarks._machine import machine
    print(json.dumps({"n": a.n, "cases": out, "machine": machine()}))


if __name__ == "__main__":
    main()
