"""The structure demo reaches static equilibrium: support reactions = net weight + load."""
import os
import runpy

HERE = os.path.dirname(os.path.abspath(__file__))


def test_net_sag_demo_equilibrium(tmp_path):
    demo = runpy.run_path(os.path.join(HERE, "..", "demos", "net_sag.py"))
    r = demo["run"](n=8, out=str(tmp_path))
    assert r["converged"]
    assert abs(r["reaction_z_N"] - r["weight_plus_load_N"]) <= 1e-3 * r["weight_plus_load_N"]
    assert 0.05 < r["sag_m"] < 1.0          # a visible sag of a 4 m net under 2 kN
    assert (tmp_path / "structure.xdmf").exists() and (tmp_path / "structure.h5").exists()
