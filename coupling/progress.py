"""The progress bar of a run on a terminal (tqdm on stderr, rank 0), updated every 50 steps."""
import sys

from .output_observer import OutputObserver


class ProgressBar(OutputObserver):
    name = "progress"

    def __init__(self, start):
        self.start = start

    def open(self, out, sim, saved=None):
        from tqdm import tqdm
        super().open(out, sim, saved)
        self.dt = sim.dt
        self.bar = tqdm(total=sim.n_steps, initial=self.start, unit="step", dynamic_ncols=True, file=sys.stderr)

    def after_step(self, step, t):
        if step % 50 == 49:
            self.bar.update(50)
            self.bar.set_postfix_str(f"t={t + self.dt:.4f}s")

    def end(self):
        self.bar.close()
