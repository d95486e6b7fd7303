"""Extensions from a scene: `[extensions] files` loads a user's Python file that registers a
component kind and an observer, and the scene names them (`[[component]] kind`, `[output]
observers`), through the CLI with --allow-code and nothing else. The file runs once, before
the model is built; the observer writes one file every N steps (N the output row interval),
as many as the steps allow; the spring it registers moves the node (the oscillator of
tests/test_component_interface.py). Without --allow-code the scene is refused with one line;
`rockfall check` never runs the file (which would leave a marker file) and does not fail on
the names only it registers; a file that raises is one line; a changed extension or another
observer list refuses a restart (their states are in the checkpoint)."""
import os
import textwrap

import numpy as np

from coupling import cli
from coupling.outputs import read_csv

K, M, L0, F, DT = 400.0, 2.5, 1.0, 4.0, 1.0e-3     # N/m, kg, m, N, s
STEPS, EVERY = 60, 4                               # steps run, steps per output row

EXTENSION = '''
"""A toy extension: a linear spring between two nodes and an observer writing a file every
output row (both registered by name)."""
import os

import numpy as np

from coupling.output_observer import OutputObserver, register
from structure_fenicsx.component import Component, register_kind
from structure_fenicsx.nodal_state import NodeScatter

open(os.path.join(os.path.dirname(__file__), "ran_{tag}.marker"), "a").close()


class Spring(Component):
    """Massless spring k [N/m], rest length L0 [m], between global nodes a and b."""
    count_unit = "springs"

    def __init__(self, nodes, k, rest_length, name="spring"):
        self.name, self.nodes = name, np.array(nodes, dtype=np.int64)
        self.k, self.L0 = float(k), float(rest_length)

    def node_ids(self):
        return np.unique(self.nodes)

    def count(self):
        return 1

    def attach(self, state):
        self.state, self.X = state, state.X[self.nodes]
        self._u, self._f = np.zeros(6), np.zeros(6)
        self._root = state.comm.rank == 0
        self._all = NodeScatter(state, self.nodes)
        self._add = NodeScatter(state, self.nodes if self._root else np.zeros(0, np.int64))
        self._u_vec = NodeScatter.wrap(self._u)
        self._f_vec = NodeScatter.wrap(self._f if self._root else np.zeros(0))

    def add_mass(self):
        pass

    def _axis_and_stretch(self):
        d = (self.X[1] - self.X[0]) + (self._u[3:] - self._u[:3])
        return d / np.linalg.norm(d), np.linalg.norm(d) - self.L0

    def pull_displacement(self):
        self._all.gather(self.state.vec("u"), self._u_vec)

    def add_internal_force(self):
        self.pull_displacement()
        if self._root:
            e, s = self._axis_and_stretch()
            self._f[:3], self._f[3:] = -self.k * s * e, self.k * s * e
        self._add.add(self._f_vec, self.state.vec("f_int"))

    def strain_energy(self):
        return 0.5 * self.k * self._axis_and_stretch()[1] ** 2

    def stable_dt(self):
        return np.inf

    def destroy(self):
        for o in (self._u_vec, self._f_vec, self._all, self._add):
            o.destroy()


class Snapshots(OutputObserver):
    """After every `every` steps: snap_<k>.txt in the output folder with the step count."""
    name = "{tag}_snapshots"

    def open(self, out, sim, saved=None):
        self.count = 0
        super().open(out, sim, saved)
        self.every = sim._output_every

    def after_step(self, step, t):
        if (step + 1) % self.every == 0:
            self.count += 1
            if self.sim.rank == 0:
                with open(os.path.join(self.out, f"snap_{{self.count:04d}}.txt"), "w") as f:
                    f.write(f"{{step + 1}}\\n")

    def state_dict(self):
        return {{"count": self.count}}

    def load_state_dict(self, d):
        self.count = d["count"]

    def close(self, summary):
        summary["snapshot_observers"] = summary.get("snapshot_observers", 0) + 1


register_kind("{tag}_spring", Spring)
register("{tag}_snapshots", Snapshots)
'''

SCENE = f"""
[time]
end = {STEPS * DT!r}
dt = {DT!r}
[gravity]
vector = [0.0, 0.0, 0.0]
[output]
interval = {EVERY * DT!r}
plots = false
xdmf = false
progress = false
checkpoint_interval = 0.0
observers = ["{{tag}}_snapshots"]
[extensions]
files = ["{{tag}}_ext.py"]
[mesh]
generator = "rectangle"
size = [{L0!r}, 1.0]
divisions = [1, 1]
[[component]]
kind = "{{tag}}_spring"
name = "spring"
nodes = [0, 1]
params = {{ k = {K!r}, rest_length = {L0!r} }}
[[support]]
nodes = [0, 2, 3]
[[point_mass]]
nodes = [1]
mass = {M!r}
[[point_load]]
nodes = [1]
force = [{F!r}, 0.0, 0.0]
[[probe]]
nodes = [1]
"""


def write(tmp_path, tag, extension=None, scene=None):
    """The scene `tag`.toml and its extension `tag`_ext.py in tmp_path; the scene's path."""
    (tmp_path / f"{tag}_ext.py").write_text(extension if extension is not None else EXTENSION.format(tag=tag))
    path = tmp_path / f"{tag}.toml"
    path.write_text((scene or SCENE).replace("{tag}", tag))
    return str(path)


def rockfall(capfd, *argv):
    capfd.readouterr()
    code = cli.main([str(a) for a in argv])
    out, err = capfd.readouterr()
    return code, out, err


def one_error_line(code, err, *needles):
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, (code, err)
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def test_run_with_allow_code_loads_the_extension(tmp_path, capfd):
    scene = write(tmp_path, "exta")
    out = tmp_path / "out"
    code, _, err = rockfall(capfd, "run", scene, "--out", out, "--allow-code")
    assert code == 0, err
    assert (tmp_path / "ran_exta.marker").exists()
    snaps = sorted(n for n in os.listdir(out) if n.startswith("snap_"))
    assert len(snaps) == STEPS // EVERY
    assert [int((out / n).read_text()) for n in snaps] == [EVERY * k for k in range(1, STEPS // EVERY + 1)]
    # the registered spring is the structure: the node, pulled by F from the rest length, moves
    # towards F / K (its first quarter period is 124 ms; 60 ms in, between 0 and 2 F / K) and
    # its energy is the spring's k ux^2 / 2 (to the CSV's 10 digits)
    pr, e = read_csv(out / "probes.csv"), read_csv(out / "energy.csv")
    ux = np.array(pr["ux"])
    assert 0.0 < ux[-1] < 2 * F / K and np.all(np.diff(ux) >= 0)
    assert np.allclose(e["strain:spring"], 0.5 * K * ux ** 2, rtol=1e-8, atol=1e-12)


def test_refused_without_allow_code_and_not_run(tmp_path, capfd):
    scene = write(tmp_path, "extb")
    code, _, err = rockfall(capfd, "run", scene, "--out", tmp_path / "out")
    line = one_error_line(code, err, f"{scene}: [extensions].files: extb_ext.py runs code", "--allow-code")
    assert line.startswith("rockfall: error: ")
    assert not (tmp_path / "ran_extb.marker").exists()
    code, _, err = rockfall(capfd, "static", scene, "--out", tmp_path / "static")
    one_error_line(code, err, "[extensions].files", "--allow-code")
    assert not (tmp_path / "ran_extb.marker").exists()


def test_check_does_not_run_the_file_nor_fail_on_its_names(tmp_path, capfd):
    scene = write(tmp_path, "extc")
    code, out, err = rockfall(capfd, "check", scene)
    assert code == 0, err
    assert not (tmp_path / "ran_extc.marker").exists()
    assert f"not run by check: [extensions].files: {os.path.realpath(tmp_path / 'extc_ext.py')}" in out
    skipped = [x for x in out.splitlines() if x.startswith("not checked:")]
    assert len(skipped) == 1
    assert "[[component]] 0.kind 'extc_spring'" in skipped[0] and "[output].observers 'extc_snapshots'" in skipped[0]


def test_check_without_extensions_refuses_an_unknown_observer(tmp_path, capfd):
    text = SCENE.replace('[extensions]\nfiles = ["{tag}_ext.py"]\n', "")
    assert "[extensions]" not in text
    scene = write(tmp_path, "extd", scene=text)
    code, _, err = rockfall(capfd, "check", scene)
    one_error_line(code, err, f"{scene}: [output].observers: unknown observer 'extd_snapshots' (known: ")


def test_a_file_that_raises_is_one_line(tmp_path, capfd):
    scene = write(tmp_path, "exte", extension="import math\nraise RuntimeError('no spring today\\nsecond line')\n")
    code, _, err = rockfall(capfd, "run", scene, "--out", tmp_path / "out", "--allow-code")
    one_error_line(code, err, f"{scene}: [extensions].files: exte_ext.py: RuntimeError: no spring today")
    assert "second line" not in err


def test_a_missing_file_is_one_line_for_check_and_run(tmp_path, capfd):
    scene = write(tmp_path, "extf")
    os.remove(tmp_path / "extf_ext.py")
    for argv in (("check", scene), ("run", scene, "--out", tmp_path / "out", "--allow-code")):
        code, _, err = rockfall(capfd, *argv)
        one_error_line(code, err, f"{scene}: [extensions].files: file not found: extf_ext.py")


def test_restart_refused_when_the_extension_or_the_observers_change(tmp_path, capfd):
    scene = write(tmp_path, "extg", scene=SCENE.replace("checkpoint_interval = 0.0", "checkpoint_interval = 0.02"))
    out = tmp_path / "out"
    code, _, err = rockfall(capfd, "run", scene, "--out", out, "--allow-code")
    assert code == 0, err
    longer = ("--set", "time.end=0.1")
    with open(tmp_path / "extg_ext.py", "a") as f:
        f.write("\n# edited\n")
    code, _, err = rockfall(capfd, "run", scene, "--restart", out, "--allow-code", *longer)
    one_error_line(code, err, "belongs to another scene", "file:extensions.files.0 differ")
    with open(tmp_path / "extg_ext.py") as f:
        text = f.read()
    (tmp_path / "extg_ext.py").write_text(text.replace("\n# edited\n", ""))
    code, _, err = rockfall(capfd, "run", scene, "--restart", out, "--allow-code", *longer,
                            "--set", "output.observers=[]")
    one_error_line(code, err, "belongs to another scene", "output.observers differ")
    # unchanged: the restart continues, and the observer's count goes on from its checkpoint
    code, _, err = rockfall(capfd, "run", scene, "--restart", out, "--allow-code", *longer)
    assert code == 0, err
    snaps = sorted(n for n in os.listdir(out) if n.startswith("snap_"))
    assert [int((out / n).read_text()) for n in snaps] == [EVERY * k for k in range(1, 100 // EVERY + 1)]


def test_scene_and_call_observer_enabled_once(tmp_path):
    """A name in both the scene's [output] observers and run(observers=...) runs once."""
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    scene = write(tmp_path, "exth")
    sim = Simulation(load_scene(scene), out=str(tmp_path / "out"), allow_code=True)
    try:
        summary = sim.run(progress=False, observers=["exth_snapshots", "exth_snapshots"])
    finally:
        sim.destroy()
    assert summary["snapshot_observers"] == 1
    assert len([n for n in os.listdir(tmp_path / "out") if n.startswith("snap_")]) == STEPS // EVERY


def test_check_stands_in_the_default_law_for_an_extension_law(tmp_path, capfd):
    """A contact law only an extension registers: check builds the rocks with the default law
    (the file is not run) and prints no stable step or dt (they depend on the law)."""
    text = """
[time]
end = 0.01
[extensions]
files = ["{tag}_ext.py"]
[dem]
law = "{tag}_law"
law_params = { normal_stiffness = 1e6 }
[[rock]]
radius = 0.1
density = 2000.0
position = [0.0, 1.0, 0.0]
[[wall]]
"""
    scene = write(tmp_path, "exti", scene=text)
    code, out, err = rockfall(capfd, "check", scene)
    assert code == 0, err
    assert not (tmp_path / "ran_exti.marker").exists()
    skipped = [x for x in out.splitlines() if x.startswith("not checked:")]
    assert len(skipped) == 1 and "[dem].law 'exti_law'" in skipped[0] and "default contact law" in skipped[0]
    assert "Rock" in out and "not computed" in out
    assert not any(x.startswith("dt:") or "stable step " in x for x in out.splitlines())
