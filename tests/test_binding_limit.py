"""`rockfall check` and summary.json name the limit that sets the time step and the ratio of
the step used to the net's own stable step (the smallest membrane component's)."""
import json
import os
import re

from coupling import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NET = os.path.join(ROOT, "demos", "sphere_on_net.toml")


def test_check_names_the_binding_limit_and_the_ratio_to_the_net(capfd):
    capfd.readouterr()
    assert cli.main(["check", NET]) == 0
    out = capfd.readouterr().out
    limits = {k: float(v) for k, v in re.findall(r"stable step (\S+)\s+(\S+) s", out)}
    dt = float(re.search(r"^dt: (\S+) s", out, re.M).group(1))
    named = {k: v for k, v in limits.items() if k != "structure"}
    binding = min(named, key=named.get)
    m = re.search(r"binding limit: (\S+) \(dt / dt_net = (\S+), dt_net (\S+) s\)", out)
    assert m, out
    assert m.group(1) == binding
    assert float(m.group(3)) == limits["structure:net"]
    # printed to 4 and 3 significant digits: the ratio of the printed values to 2e-3
    assert abs(float(m.group(2)) - dt / limits["structure:net"]) <= 2e-3 * dt / limits["structure:net"]


def test_summary_reports_the_binding_limit(tmp_path, capfd):
    out = tmp_path / "o"
    assert cli.main(["run", NET, "--out", str(out), "--set", "time.end=0.002", "--set", "output.plots=false",
                     "--set", "output.xdmf=false"]) == 0
    s = json.loads((out / "summary.json").read_text())
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    sim = Simulation(load_scene(NET, ["time.end=0.002"]))
    try:
        named = {k: v for k, v in sim.limits.items() if k != "structure"}
        assert s["binding_limit"] == min(named, key=named.get)
        assert s["dt_net"] == sim.limits["structure:net"]
        assert s["dt_over_net"] == s["dt"] / s["dt_net"]
    finally:
        sim.destroy()
