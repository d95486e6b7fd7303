"""Command-line entry point `rockfall`.

Scene files, `check`, `sweep` and `convergence` arrive with the coupling/scene issue; until then
`rockfall run` with no scene runs the embedded default, which today is the structure demo
`demos/net_sag.py` (it becomes the T092 attenuator scene when that lands).
"""
import argparse
import os
import runpy
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None):
    p = argparse.ArgumentParser(prog="rockfall", description="DEM-FEM rockfall barrier simulator")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene (no scene: the embedded default)")
    r.add_argument("scene", nargs="?", help="scene file (TOML); not supported yet")
    r.add_argument("--out", default="out/default", help="output folder")
    a = p.parse_args(argv)
    if a.cmd == "run":
        if a.scene is not None:
            print(f"rockfall: error: scene files are not supported yet ({a.scene}); "
                  "run without a scene for the embedded default", file=sys.stderr)
            return 2
        sys.argv = ["net_sag.py", "--out", a.out]
        try:
            runpy.run_path(os.path.join(ROOT, "demos", "net_sag.py"), run_name="__main__")
        except SystemExit as e:
            return int(e.code or 0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
