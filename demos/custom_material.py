"""A user-defined membrane law in a few lines of UFL, run on the sphere-on-net scene.

Run: .venv/bin/python demos/custom_material.py [--mu 2e6] [--end 0.6]   (sphere on net, default)
     .venv/bin/python demos/custom_material.py --sag [--n 16] [--mu 2e6] [--static]
The law is an incompressible neo-Hookean membrane written here (not the built-in one) as a
strain-energy density of the Green-Lagrange strain E in the material frame; the membrane
derives stress (dpsi/dE) and nodal forces (ufl.derivative) from it. The scene: a 4 m square
net, edges pinned, prestressed, sagging under gravity and a point load at the centre, relaxed
to static equilibrium (kinetic damping, or Newton with `--static`); prints the sag and the
support reactions, which must equal the weight plus the load.
By default the script runs `demos/sphere_on_net.toml` with this law in place of the built-in
Münsch-Reinhardt net (`run_sphere_on_net`), through the same scene machinery as `rockfall run`
(a scene can also name a law file itself: see `demos/custom_material.toml`).
"""
import argparse
import logging
import os
import sys

import numpy as np
import ufl

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from meshes.flat_net import rectangle, node_at  # noqa: E402
from structure_fenicsx import material_laws  # noqa: E402
from structure_fenicsx.dynamic_relaxation import relax  # noqa: E402
from structure_fenicsx.membrane import Membrane  # noqa: E402
from structure_fenicsx.static_solver import solve as static_solve  # noqa: E402
from structure_fenicsx.structure import Structure  # noqa: E402

logging.getLogger().setLevel(logging.WARNING)


# --- the new law: 4 lines of UFL ----------------------------------------------------------
def psi(E, c):
    """Incompressible neo-Hookean membrane: mu/2 (tr C + 1/det C - 3), C = I + 2E [J/m3]."""
    C = ufl.Identity(2) + 2 * E
    return 0.5 * c["mu"] * (ufl.tr(C) + 1 / ufl.det(C) - 3)


if "demo_neo_hookean" not in material_laws.names():
    material_laws.register("demo_neo_hookean", psi=psi,
                           params=[material_laws.Parameter("mu", "Pa", "shear modulus", lower=0.0)])


def run(n=16, mu=2e6, thickness=2e-3, density=1100.0, size=4.0, load=50.0, prestress=2e4,
        static=False, tol=1e-8, law="demo_neo_hookean", law_params=None, wrinkling=False):
    """Relax the pinned net; returns a dict (sag [m], reactions [N], weight + load [N], ...)."""
    X, cells, edge = rectangle(n, n, size, size)
    s = Structure(X)
    s.add(Membrane(cells, thickness=thickness, density=density, law=law,
                   law_params=law_params if law_params is not None else {"mu": mu},
                   prestress=(prestress, prestress, 0.0), wrinkling=wrinkling, name="net"))
    s.fix(edge)
    s.gravity = np.array([0.0, 0.0, -9.81])
    centre = node_at(X, (size / 2, size / 2, 0))
    s.add_point_load([centre], (0.0, 0.0, -load))
    s.finalize()
    dt = 0.8 * s.stable_dt()[0]
    if static:
        ok, steps, res = static_solve(s, tol=tol)
    else:
        ok, steps, res = relax(s, dt, tol=tol)
    U = s.displacement()
    R = s.reactions()
    weight = s.total_mass() * 9.81
    s.destroy()
    return dict(converged=ok, steps=steps, residual_N=res, sag_m=float(-U[centre, 2]),
                reaction_z_N=float(R[2]), weight_plus_load_N=weight + load, dt=dt)


def run_sphere_on_net(mu=2e6, end=0.6, divisions=16, out=None, extra=()):
    """The sphere-on-net scene with the law above; returns the run summary."""
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    scene = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sphere_on_net.toml")
    sets = [f"time.end={end}", f"mesh.divisions=[{divisions},{divisions}]", "membrane.0.law=\"demo_neo_hookean\"",
            f"membrane.0.law_params={{ mu = {mu} }}", "output.plots=false"] + list(extra)
    sim = Simulation(load_scene(scene, sets), out=out or os.path.join("out", "custom_material"))
    try:
        return sim.run(progress=False, overwrite=True)     # the demo's own folder: a rerun replaces it
    finally:
        sim.destroy()


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sag", action="store_true", help="the static sagging-net check instead of the sphere")
    p.add_argument("--n", type=int, default=16, help="squares per side (2 n^2 triangles)")
    p.add_argument("--mu", type=float, default=2e6, help="shear modulus [Pa]")
    p.add_argument("--end", type=float, default=0.6, help="simulated time of the sphere-on-net run [s]")
    p.add_argument("--static", action="store_true", help="Newton (SNES) instead of dynamic relaxation")
    a = p.parse_args()
    if not a.sag:
        summ = run_sphere_on_net(a.mu, a.end, a.n)
        for k in ("wall_time_s", "steps", "max_energy_balance_error", "final_positions", "max_net_displacement"):
            print(f"{k:>26s}: {summ[k]}")
        sys.exit(0)
    r = run(a.n, a.mu, static=a.static)
    for k, v in r.items():
        print(f"{k:>20s}: {v:.6g}" if isinstance(v, float) else f"{k:>20s}: {v}")
    print(f"{'reaction error':>20s}: {abs(r['reaction_z_N'] - r['weight_plus_load_N']) / r['weight_plus_load_N']:.2e}")
    sys.exit(0 if r["converged"] else 1)
