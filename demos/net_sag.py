"""A square orthotropic net, edges pinned, sagging under gravity and a point load.

Run: .venv/bin/python demos/net_sag.py [--n 24] [--out out/net_sag]
The net has the paper's SPIDER data (t = 8.6 mm, Ex = 0.23e8, Ey = 1.40e8, G = 0.81e8 Pa,
nu_xy = 0.3, rho = 581.4 kg/m3), 4 m x 4 m, the stiff direction y along the mesh's y axis, a
small prestress, and 2 kN at the centre. It relaxes to static equilibrium (kinetic damping),
then writes the displacement to XDMF and prints the sag and the support reactions, which must
equal the net's weight plus the load.
"""
import argparse
import logging
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from meshes.flat_net import rectangle, node_at  # noqa: E402
from structure_fenicsx.dynamic_relaxation import relax  # noqa: E402
from structure_fenicsx.membrane import Membrane  # noqa: E402
from structure_fenicsx.output import XdmfWriter  # noqa: E402
from structure_fenicsx.structure import Structure  # noqa: E402

logging.getLogger().setLevel(logging.WARNING)


def run(n=24, size=4.0, load=2000.0, out=None, tol=1e-7):
    X, cells, edge = rectangle(n, n, size, size)
    s = Structure(X)
    s.add(Membrane(cells, thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.3,
                   direction=(1.0, 0.0, 0.0), prestress=(1e4, 1e4, 0.0), name="net"))
    s.fix(edge)
    s.gravity = np.array([0.0, 0.0, -9.81])
    centre = node_at(X, (size / 2, size / 2, 0))
    s.add_point_load([centre], (0.0, 0.0, -load))
    s.finalize()
    dt = 0.8 * s.stable_dt()[0]
    ok, steps, res = relax(s, dt, tol=tol)
    U = s.displacement()
    R = s.reactions()
    weight = s.total_mass() * 9.81
    result = dict(converged=ok, steps=steps, residual_N=res, sag_m=-U[centre, 2],
                  reaction_z_N=R[2], weight_plus_load_N=weight + load, dt=dt)
    if out:
        os.makedirs(out, exist_ok=True)
        w = XdmfWriter(s, os.path.join(out, "structure.xdmf"))
        w.write(0.0)
        w.close()
    s.destroy()
    return result


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=24, help="squares per side (2 n^2 triangles)")
    p.add_argument("--out", default="out/net_sag", help="output folder for structure.xdmf")
    a = p.parse_args()
    r = run(a.n, out=a.out)
    for k, v in r.items():
        print(f"{k:>20s}: {v:.6g}" if isinstance(v, float) else f"{k:>20s}: {v}")
    print(f"{'reaction error':>20s}: {abs(r['reaction_z_N'] - r['weight_plus_load_N']) / r['weight_plus_load_N']:.2e}")
    sys.exit(0 if r["converged"] else 1)
