"""Each compiled kernel is compiled for one signature in a run: a second signature (an int where
a float was passed before, a strided view where a contiguous array was) costs a compilation of
1-3 s the first time a run reaches it, after the caches were warmed by install.sh. (Scenes
may differ in types, e.g. their contact laws' parameter tuples: one signature per scene.)

Run in a fresh process: other tests compile other signatures of the same kernels."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CODE = r"""
import sys, tempfile
from numba.core.dispatcher import Dispatcher
from coupling.scene import load_scene
from coupling.simulation import Simulation

def kernels():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.split(".")[0] in ("coupling", "dem", "structure_fenicsx"):
            for k, v in list(vars(mod).items()):
                if isinstance(v, Dispatcher) and getattr(v, "__module__", "") == name:
                    out[name + "." + k] = len(v.signatures)
    return out

for scene, sets in [("demos/t092.toml", ["barrier.mesh_size=1.0", "time.end=0.4"]),
                    ("demos/sphere_on_net.toml", ["time.end=0.1"])]:
    before = kernels()
    sc = load_scene(scene, sets + ["output.plots=false", "output.xdmf=false"])
    sim = Simulation(sc, out=tempfile.mkdtemp())
    sim.run(progress=False, overwrite=True)
    sim.destroy()
    after = kernels()
    for k, n in after.items():
        if n - before.get(k, 0) > 1:
            print("MULTI", scene, k, n - before.get(k, 0))
    print("KERNELS", scene, sum(1 for k, n in after.items() if n > before.get(k, 0)))
"""


def test_each_kernel_compiles_one_signature_in_a_run():
    r = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, cwd=ROOT,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    compiled = [int(ln.split()[2]) for ln in lines if ln.startswith("KERNELS")]
    assert len(compiled) == 2 and compiled[0] > 10     # the first scene compiled its kernels
    assert [ln for ln in lines if ln.startswith("MULTI")] == []
