"""The stable step of the net with the rock's contact stiffness, at one instant of the
sphere_on_net impact (n x n net, sphere at 4 m/s just above it, as benchmarks/net_dashpot.py).

The run goes to --t; then the contact's stiffness on the net's nodes is measured by central
differences of the DEM's node forces against each node position near the contact (the rock
held), and the largest eigenvalue of M^-1 K is computed for the net's tangent K (assembled at
that state), for the contact alone and for both: the stable central-difference step is
2 / sqrt(lambda_max). Frictionless and elastic by default (--restitution 1, --friction 0), so
the stiffness is the contact potential's.

Run: .venv/bin/python benchmarks/contact_stiffness.py [--n 128] [--young 1e6] [--t 0.115]
Prints one line and, last, one JSON line {"n", "t", "dt_used", "dt_net", "dt_contact",
"dt_coupled", "max_node_stiffness", "node_mass", "contact_force", "machine"}.
"""
import argparse
import json
import os
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from benchmarks._machine import machine  # noqa: E402


def run_to(a, out):
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sets = ["output.plots=false", "output.xdmf=false", "output.progress=false",
            "output.checkpoint_interval=0", f"mesh.divisions=[{a.n},{a.n}]",
            "rock.0.position=[0.1,0.32,0.05]", "rock.0.velocity=[0,-4,0]", f"time.end={a.t}",
            f"dem.restitution={a.restitution}", f"dem.friction={a.friction}", f"dem.young={a.young}"]
    sim = Simulation(load_scene(os.path.join(ROOT, "demos", "sphere_on_net.toml"), sets), out=out)
    summary = sim.run(progress=False, overwrite=True)
    return sim, summary


def contact_stiffness(sim, eps=1e-7):
    """K_c (3N, 3N) [N/m] in the structure's dofs, symmetrised, and the total contact force."""
    import scipy.sparse as sp
    dem = sim.dem
    ts = dem.triangle_sets[sim.net_set]
    gid = np.asarray(sim.interface.nodes)
    x0 = ts.x.copy()
    f0 = dem.forces_at(sim.net_set, x0)
    touched = np.nonzero(np.abs(f0).sum(1))[0]
    centre = x0[touched].mean(0)
    tri = np.asarray(sim.interface.triangles)
    h = np.linalg.norm(x0[tri[:, 1]] - x0[tri[:, 0]], axis=1).max()     # element size [m]
    reach = np.linalg.norm(x0[touched] - centre, axis=1).max() + 2.5 * h
    near = np.nonzero(np.linalg.norm(x0 - centre, axis=1) < reach)[0]
    rows, cols, vals = [], [], []
    for i in near:
        for a in range(3):
            xp, xm = x0.copy(), x0.copy()
            xp[i, a] += eps
            xm[i, a] -= eps
            df = (dem.forces_at(sim.net_set, xp) - dem.forces_at(sim.net_set, xm)) / (2 * eps)
            j, b = np.nonzero(df)
            rows += list(3 * gid[j] + b)
            cols += [3 * gid[i] + a] * len(j)
            vals += list(-df[j, b])
    dem.forces_at(sim.net_set, x0)
    n = 3 * sim.structure.state.N
    K = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    return 0.5 * (K + K.T), float(np.linalg.norm(f0.sum(0)))


def lam_max(K, m, free):
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh
    s = sp.diags(1.0 / np.sqrt(m[free]))
    return float(eigsh(s @ K[free][:, free] @ s, k=1, which="LA", return_eigenvectors=False, tol=1e-6)[0])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=128)
    p.add_argument("--young", type=float, default=1e6)
    p.add_argument("--t", type=float, default=0.115)
    p.add_argument("--restitution", type=float, default=1.0)
    p.add_argument("--friction", type=float, default=0.0)
    a = p.parse_args()
    import scipy.sparse as sp
    from structure_fenicsx.tangent import GlobalTangent
    sim, summary = run_to(a, tempfile.mkdtemp())
    s = sim.structure
    T = GlobalTangent(s)
    ip, ix, v = T.J.getValuesCSR()
    n = 3 * s.state.N
    K = sp.csr_matrix((v, ix, ip), shape=(n, n))
    T.destroy()
    Kc, force = contact_stiffness(sim)
    m, free = s.state.m.copy(), np.nonzero(s.free)[0]
    dt = {k: 2.0 / np.sqrt(lam_max(M, m, free)) for k, M in (("net", K), ("contact", Kc), ("coupled", K + Kc))}
    d = np.abs(Kc.diagonal())
    i = int(np.argmax(d))
    res = {"n": a.n, "t": a.t, "dt_used": summary["dt"], "dt_net": dt["net"], "dt_contact": dt["contact"],
           "dt_coupled": dt["coupled"], "max_node_stiffness": float(d[i]), "node_mass": float(m[i]),
           "contact_force": force, "machine": machine()}
    sim.destroy()
    print(f"{a.n} x {a.n} at t = {a.t} s: stable step net {dt['net']:.3g} s, contact alone {dt['contact']:.3g} s, "
          f"coupled {dt['coupled']:.3g} s; used {summary['dt']:.3g} s; largest node stiffness {d[i]:.3g} N/m "
          f"on {m[i] * 1e3:.3g} g, contact force {force:.3g} N")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
