"""The rocks' outputs of a run: rocks.csv and the rocks' blow-up check.

rocks.csv: t, rock, centre of mass x, y, z [m], velocity [m/s], angular velocity [rad/s]
(world frame), one row per rock at each output time (before that step) and at the end.
"""
import numpy as np

from .output_observer import OutputObserver


def write_rocks(table, dem, t):
    w = dem.angular_velocities
    for i, (_, _, name) in enumerate(dem.rocks):
        table.row([t, name] + dem.pos[i].tolist() + dem.vel[i].tolist() + w[i].tolist())


class RockRows(OutputObserver):
    name = "rock_rows"

    def __init__(self, table, every):
        self.table, self.every = table, every

    def before_step(self, step, t):
        if step % self.every == 0:
            write_rocks(self.table, self.sim.dem, t)

    def close(self, summary):
        if summary["stopped"] is None:
            write_rocks(self.table, self.sim.dem, summary["simulated_s"])


class RockChecks(OutputObserver):
    """At each output step, after the rocks' half: a non-finite rock state or a rock faster
    than checks.max_speed stops the run (simulation.RunStopped, a blow-up)."""
    name = "rock_checks"

    def __init__(self, every):
        self.every = every

    def after_step(self, step, t):
        if step % self.every == 0:
            check_rocks(self.sim, step, t)


def check_rocks(sim, step, t):
    from .run_stopped import RunStopped
    dem = sim.dem
    vmax = sim.scene["checks"]["max_speed"]
    for i, (_, _, name) in enumerate(dem.rocks):
        if not (np.isfinite(dem.pos[i]).all() and np.isfinite(dem.vel[i]).all()):
            raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): rock {name!r} has a non-finite state")
        sp = float(np.linalg.norm(dem.vel[i]))
        if sp > vmax:
            raise RunStopped(f"blow-up at step {step} (t = {t:.6g} s): rock {name!r} moves at {sp:.3g} m/s "
                             f"> checks.max_speed = {vmax:g} m/s")
