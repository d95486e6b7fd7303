"""Force channels filtered as an impact test lab reports them: SAE J211-1 / ISO 6487 channel
frequency class (CFC) filtering, applied after the run to the written CSV files.

The filter (J211-1's digital CFC filter): a 2nd-order Butterworth low-pass, made digital by the
bilinear transform with its corner pre-warped, of design corner f_d = 2.0775 CFC [Hz], run
forwards and then backwards over the samples (scipy.signal.filtfilt: a zero-phase, 4-pole
filter; odd extension of 9 samples at each end against start-up transients). Its magnitude at
frequency f for sample period T is exactly

    |H(f)| = 1 / (1 + (tan(pi f T) / tan(pi f_d T))^4)

(the single pass's squared magnitude), so the -3 dB frequency is 1.667 CFC (CFC 60: 100 Hz)
and the phase is zero at every frequency. The default class is CFC 60, the class J211 gives
for restraint-belt and structural load channels. A channel sampled too slowly for its class
(f_d at or above the Nyquist frequency 1/(2T)) is not filtered: summary.json says so; lower
[output].interval (CFC 60 needs T < 1/(4.155 CFC) = 4.0 ms, and J211 asks for a sampling
rate well above the class).

forces_filtered.csv / reactions_filtered.csv have the columns of forces.csv / reactions.csv,
each force column filtered; summary.json gains `peak_forces_filtered` (largest filtered axial
force per component), `peak_reactions_filtered` (largest filtered resultant per support
group) and `force_filter` (class, corner, -3 dB frequency, sample rate, applied or why not).
"""
import math
import os

import numpy as np

from .output_observer import OutputObserver

DESIGN_FACTOR = 2.0775      # J211-1: design corner of each pass = 2.0775 CFC [Hz]
PAD = 9                     # samples of odd extension at each end (3 x filter order + 3)


def design(cfc, dt):
    """(b, a) of one pass of the CFC filter for sample period dt [s]; ValueError if the
    design corner is not below the Nyquist frequency."""
    fd = DESIGN_FACTOR * cfc
    if not fd < 0.5 / dt:
        raise ValueError(f"CFC {cfc:g} needs a design corner of {fd:.4g} Hz, at or above the Nyquist "
                         f"frequency {0.5 / dt:.4g} Hz of the {dt:.4g} s sampling")
    from scipy.signal import butter         # imported only where the filter applies (~0.5 s)
    return butter(2, fd, btype="low", fs=1.0 / dt)


def magnitude(f, cfc, dt):
    """The analytic zero-phase magnitude |H(f)| of `cfc_filter` (module doc)."""
    fd = DESIGN_FACTOR * cfc
    r = np.tan(np.pi * np.asarray(f, float) * dt) / math.tan(math.pi * fd * dt)
    return 1.0 / (1.0 + r ** 4)


def minus_3db(cfc, dt):
    """The frequency [Hz] where |H| = 1/sqrt(2)."""
    fd = DESIGN_FACTOR * cfc
    return math.atan((math.sqrt(2.0) - 1.0) ** 0.25 * math.tan(math.pi * fd * dt)) / (math.pi * dt)


def cfc_filter(x, dt, cfc=60.0):
    """x (n,) or (n, k) samples at period dt [s], filtered along axis 0 (zero phase)."""
    from scipy.signal import filtfilt
    b, a = design(cfc, dt)
    x = np.asarray(x, float)
    if len(x) < 2:
        return x.copy()
    return filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(PAD, len(x) - 1))


def filter_table(src, dst, dt, cfc, force_cols):
    """Write dst with src's columns, the force columns filtered; returns {column: filtered
    values} of the force columns."""
    from .outputs import read_csv
    cols = read_csv(src)
    head = list(cols)
    n = len(cols[head[0]])
    out = {}
    if n:
        data = np.array([cols[c] for c in force_cols], float).T
        filt = cfc_filter(data, dt, cfc)
        out = {c: filt[:, k] for k, c in enumerate(force_cols)}
    import csv
    from .atomic_files import atomic_write
    with atomic_write(dst, "w") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        for r in range(n):
            w.writerow([v if isinstance(v, str) else f"{v:.10g}"
                        for v in (out[c][r] if c in out else cols[c][r] for c in head)])
    return out


class FilteredForces(OutputObserver):
    name = "force_filter"

    @staticmethod
    def enabled(sim):
        return sim.structure is not None and sim.scene["output"]["force_filter_cfc"] > 0

    def close(self, summary):
        cfc = self.sim.scene["output"]["force_filter_cfc"]
        dt = self.sim._output_every * self.sim.dt
        info = {"class": f"CFC {cfc:g}", "design_corner_hz": DESIGN_FACTOR * cfc,
                "minus_3db_hz": None, "sample_rate_hz": 1.0 / dt, "applied": False, "reason": None}
        summary["force_filter"] = info
        summary["peak_forces_filtered"] = None          # set below when the filter applies
        if self.sim.scene["support"] and self.sim.scene["output"]["reactions"] != "none":
            summary["peak_reactions_filtered"] = None
        try:
            design(cfc, dt)
        except ValueError as e:
            info["reason"] = f"{e}; lower output.interval"
            return
        info["minus_3db_hz"] = minus_3db(cfc, dt)
        info["applied"] = True
        summary["peak_forces_filtered"] = {}
        if "peak_reactions_filtered" in summary:
            summary["peak_reactions_filtered"] = {}
        if self.sim.rank != 0:
            return
        src = os.path.join(self.out, "forces.csv")
        if os.path.exists(src):
            with open(src) as f:
                head = f.readline().strip().split(",")
            if len(head) > 1:
                filt = filter_table(src, os.path.join(self.out, "forces_filtered.csv"), dt, cfc, head[1:])
                summary["peak_forces_filtered"] = {c: float(v.max()) if len(v) else 0.0 for c, v in filt.items()}
        src = os.path.join(self.out, "reactions.csv")
        if os.path.exists(src):
            with open(src) as f:
                head = f.readline().strip().split(",")
            filt = filter_table(src, os.path.join(self.out, "reactions_filtered.csv"), dt, cfc, head[1:])
            peaks = {}
            for c in head[1::3]:
                g = c[:-3]
                if filt:
                    mag = np.linalg.norm(np.stack([filt[g + ".F" + a] for a in "xyz"], axis=1), axis=1)
                    peaks[g] = float(mag.max())
                else:
                    peaks[g] = 0.0
            summary["peak_reactions_filtered"] = peaks
