"""A/B of the DEM step against another revision, interleaved in one process.

The machine's speed drifts by 10-20 % between runs minutes apart, more than most single
changes; runs of two versions that alternate in one process see the same drift, so their
ratio is the figure to judge a change by.  The other revision's `dem/` package is taken from
git (`git archive REV dem`) into a temporary folder as the package `dem_ref`; both run
benchmarks/dem_step.py's impact case (the 100-sphere T092 cluster hitting a 20 000-triangle
waving surface, dt = 5e-5 s), `--pairs` times each, alternating.

Run: .venv/bin/python benchmarks/dem_ab.py REV [--pairs 8] [--steps 1500]
Prints the medians, the per-pair ratios this/REV and, last, one JSON line with
ref_us, this_us, ratio (median of the per-pair ratios), pairs, rev, bit_identical (the final
rock positions of the two versions equal).
"""
import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)
from dem_step import DT, build, timed_step  # noqa: E402


def load(package):
    """(Cluster, ContactMaterial, DemSystem) of a dem package by name."""
    return (importlib.import_module(package + ".cluster").Cluster,
            importlib.import_module(package + ".hertz_mindlin").ContactMaterial,
            importlib.import_module(package + ".system").DemSystem)


def run(api, steps):
    """us per timed step of dem_step.py's impact case and the final rock position."""
    s, x, v = build("impact", api)
    phase = 0.7 * x[:, 0]
    acc = sum(timed_step(s, x, v, (k + 1) * DT, phase) for k in range(steps))
    return acc / steps * 1e6, s.pos[0].copy()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("rev", help="git revision to compare with (e.g. a1fb0a1)")
    p.add_argument("--pairs", type=int, default=8)
    p.add_argument("--steps", type=int, default=1500)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            tar = subprocess.run(["git", "-C", ROOT, "archive", a.rev, "dem"], check=True,
                                 capture_output=True).stdout
        except subprocess.CalledProcessError as e:
            sys.exit(f"dem_ab.py: git archive {a.rev} failed: {e.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
        os.rename(os.path.join(tmp, "dem"), os.path.join(tmp, "dem_ref"))
        sys.path.insert(0, tmp)
        apis = {"ref": load("dem_ref"), "this": load("dem")}
        for api in apis.values():
            run(api, 200)                                   # JIT warm-up
        res = {k: [] for k in apis}
        pos = {}
        for _ in range(a.pairs):
            for k, api in apis.items():
                us, pos[k] = run(api, a.steps)
                res[k].append(us)
    ratios = [b / r for r, b in zip(res["ref"], res["this"])]
    same = bool(np.array_equal(pos["ref"], pos["this"]))
    for k, name in (("ref", a.rev), ("this", "this tree")):
        print(f"{name:>10s}: median {statistics.median(res[k]):6.2f} us/step  "
              + " ".join(f"{u:.1f}" for u in res[k]))
    print(f"ratio this/{a.rev}: median {statistics.median(ratios):.3f}  per pair "
          + " ".join(f"{r:.3f}" for r in ratios))
    print(f"final rock position equal bit for bit: {same}")
    print(json.dumps({"ref_us": round(statistics.median(res["ref"]), 2),
                      "this_us": round(statistics.median(res["this"]), 2),
                      "ratio": round(statistics.median(ratios), 3), "pairs": a.pairs,
                      "rev": a.rev, "bit_identical": same}))


if __name__ == "__main__":
    main()
