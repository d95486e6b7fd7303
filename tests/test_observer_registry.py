"""An output as an extension: a toy observer defined here, registered through the public
registry (coupling.output_observer.register) and enabled for a run by name, writes one file
every N steps in the output folder. Its files are as many as the steps run allow, each holds
its step, time and the rock's state, which equal the rocks.csv row of that time (the observer
sees the state the run's own outputs record); across a stop and --restart the files are those
of the uninterrupted run (its state goes through the checkpoint). An unknown name is one
SceneError line naming the registered ones."""
import csv
import filecmp
import os

import pytest

from coupling.output_observer import OutputObserver, register
from coupling.scene import SceneError, load_scene
from coupling.simulation import RunStopped, Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")
SETS = ["time.end=0.12", "output.plots=false", "output.xdmf=false", "output.progress=false",
        "mesh.divisions=[10,10]", "output.interval=0.002", "output.checkpoint_interval=0.05"]


class ToySnapshots(OutputObserver):
    """Every `every` steps (the output row interval, so its times are rows of rocks.csv):
    toy/snap_<k>.txt with the step count, the time and the rock's centre height [m]."""
    name = "toy"

    def open(self, out, sim, saved=None):
        self.count = 0
        super().open(out, sim, saved)          # load_state_dict(saved) on a restart
        self.every = sim._output_every
        self.folder = os.path.join(out, "toy")
        if sim.rank == 0:
            os.makedirs(self.folder, exist_ok=True)

    def after_step(self, step, t):
        if (step + 1) % self.every:
            return
        self.count += 1
        if self.sim.rank == 0:
            dem = self.sim.dem
            with open(os.path.join(self.folder, f"snap_{self.count:04d}.txt"), "w") as f:
                f.write(f"{step + 1} {(step + 1) * self.sim.dt!r} {float(dem.pos[0][1])!r}\n")

    def state_dict(self):
        return {"count": self.count}

    def load_state_dict(self, d):
        self.count = d["count"]

    def close(self, summary):
        summary["toy_snapshots"] = self.count


register("toy", ToySnapshots)


def _run(out, **kw):
    sim = Simulation(load_scene(SCENE, SETS), out=str(out))
    try:
        return sim, sim.run(progress=False, observers=["toy"], **kw)
    finally:
        sim.destroy()


def _rows(out):
    with open(out / "rocks.csv") as f:
        return {float(r["t"]): float(r["y"]) for r in csv.DictReader(f)}


def test_toy_observer_writes_every_n_steps(tmp_path):
    out = tmp_path / "run"
    sim, summary = _run(out)
    n = summary["steps"]
    every = sim._output_every
    files = sorted(os.listdir(out / "toy"))
    assert n > 20 * every and len(files) == n // every == summary["toy_snapshots"]
    rows = _rows(out)
    for k, name in enumerate(files, start=1):
        step, t, y = (open(out / "toy" / name).read().split())
        assert int(step) == k * every
        assert float(t) == int(step) * summary["dt"]
        # the rocks.csv row of that time, written before the next step: the same state (the
        # CSV keeps 10 significant digits)
        assert f"{float(y):.10g}" == f"{rows[min(rows, key=lambda r: abs(r - float(t)))]:.10g}"
    assert rows[0.0] > rows[max(rows)]                  # the rock moved: the test is not vacuous


def test_toy_observer_state_survives_a_restart(tmp_path):
    ref = tmp_path / "ref"
    _run(ref)
    out = tmp_path / "run"
    with pytest.raises(RunStopped, match="--restart"):
        _run(out, stop_after=0.06)
    _, s = _run(out, restart=str(out))
    assert s["restarts"] == 1
    names = sorted(os.listdir(ref / "toy"))
    assert names == sorted(os.listdir(out / "toy"))
    for name in names:
        assert filecmp.cmp(ref / "toy" / name, out / "toy" / name, shallow=False), name


def test_unknown_observer_is_one_line_naming_the_known_ones(tmp_path):
    sim = Simulation(load_scene(SCENE, SETS), out=str(tmp_path / "bad"))
    try:
        with pytest.raises(SceneError) as e:
            sim.run(progress=False, observers=["no_such_observer"])
    finally:
        sim.destroy()
    msg = str(e.value)
    assert "\n" not in msg and "no_such_observer" in msg and "toy" in msg and "observers" in msg


def test_register_refuses_what_is_not_an_observer():
    with pytest.raises(TypeError):
        register("not_an_observer", dict)
