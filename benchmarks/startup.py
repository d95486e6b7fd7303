"""Start-up time: wall time from process start to the first step, with warm caches.

For demos/sphere_on_net.toml and demos/t092.toml (T092 with its dead load switched off, so the
figure is the start-up alone) a fresh `rockfall run` process is started with time.end = one
step and plots/XDMF off. startup_s = the process's wall time (measured here, from spawn to
exit) minus its step loop (summary.json wall_time_s) - what remains is interpreter start,
imports, scene and mesh loading, form and kernel cache loading, the set-up and the few
milliseconds of writing the summary. setup_s (summary.json) is the part from Simulation()
construction to the first step; import_s = startup_s - setup_s. One warm-up process first
(fills the caches), then the median of `--repeats`.

Run: .venv/bin/python benchmarks/startup.py [--repeats 5]
Last line: JSON with startup_s (sphere_on_net), setup_s, import_s, t092_startup_s, ranges.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks._machine import machine  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXE = os.path.join(os.path.dirname(sys.executable), "rockfall")
SCENES = {"sphere_on_net": ("demos/sphere_on_net.toml", []),
          "t092": ("demos/t092.toml", ["structure.relax=false"])}


def one(scene, sets):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "o")
        args = [EXE, "run", os.path.join(ROOT, scene), "--out", out, "--set", "time.end=1e-9",
                "--set", "output.plots=false", "--set", "output.xdmf=false"]
        for s in sets:
            args += ["--set", s]
        t = time.perf_counter()
        r = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t
        if r.returncode != 0:
            raise SystemExit(f"startup: {scene}: {r.stderr.strip().splitlines()[-1:]}")
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
    return wall - s["wall_time_s"], s.get("setup_s")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    res = {}
    for name, (scene, sets) in SCENES.items():
        one(scene, sets)                                   # warm-up: caches filled
        runs = [one(scene, sets) for _ in range(a.repeats)]
        st = [r[0] for r in runs]
        su = [r[1] for r in runs if r[1] is not None]
        res[name] = {"startup_s": statistics.median(st), "range": [min(st), max(st)],
                     "setup_s": statistics.median(su) if su else None}
        print(f"{name}: start-up {res[name]['startup_s']:.2f} s (range {min(st):.2f}-{max(st):.2f}), "
              f"of which Simulation() to first step {res[name]['setup_s']}")
    sn = res["sphere_on_net"]
    out = {"startup_s": round(sn["startup_s"], 3), "startup_range_s": [round(v, 3) for v in sn["range"]],
           "setup_s": round(sn["setup_s"], 3) if sn["setup_s"] is not None else None,
           "import_s": round(sn["startup_s"] - sn["setup_s"], 3) if sn["setup_s"] is not None else None,
           "t092_startup_s": round(res["t092"]["startup_s"], 3),
           "t092_startup_range_s": [round(v, 3) for v in res["t092"]["range"]],
           "t092_setup_s": round(res["t092"]["setup_s"], 3) if res["t092"]["setup_s"] is not None else None,
           "repeats": a.repeats, "machine": machine(), "ranks": 1}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
