"""The CFC filter (coupling/signal_filter.py) against its analytic zero-phase magnitude
|H(f)| = 1 / (1 + (tan(pi f T) / tan(pi f_d T))^4), f_d = 2.0775 CFC, and the run's filtered
force files."""
import json
import os

import numpy as np
from scipy.integrate import quad

from coupling.outputs import read_csv
from coupling.scene import load_scene
from coupling.signal_filter import cfc_filter, magnitude, minus_3db
from coupling.simulation import Simulation

DT = 1.0e-4                     # 10 kHz sampling
CFC = 60.0


def _fit(y, t, f):
    """Least-squares (a, b) of y = a sin(2 pi f t) + b cos(2 pi f t)."""
    M = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    return np.linalg.lstsq(M, y, rcond=None)[0]


def test_sines_attenuated_as_the_analytic_magnitude_with_zero_phase():
    """Sines in the pass band, at the -3 dB frequency and in the stop band: the filtered
    amplitude away from the ends is |H(f)| x the input's (1e-4 relative, 1e-7 of the input in
    the stop band) and no cosine part appears (zero phase shift, 1e-5 rad)."""
    t = np.arange(20000) * DT                      # 2 s
    mid = slice(5000, 15000)
    assert abs(minus_3db(CFC, DT) - 100.0) < 0.5   # CFC 60: -3 dB at 100 Hz (J211 table)
    assert abs(magnitude(minus_3db(CFC, DT), CFC, DT) - 2 ** -0.5) < 1e-12
    for f in (10.0, 40.0, 100.0, 300.0, 1000.0):
        x = 2.0 * np.sin(2 * np.pi * f * t)
        a, b = _fit(cfc_filter(x, DT, CFC)[mid], t[mid], f)
        H = magnitude(f, CFC, DT)
        assert abs(a / 2.0 - H) <= max(1e-4 * H, 1e-7), f
        assert abs(b) <= 1e-5 * 2.0, f
    assert magnitude(1000.0, CFC, DT) < 1e-3 and magnitude(10.0, CFC, DT) > 0.9999


def test_spike_peak_is_the_band_average_of_the_magnitude():
    """A one-sample spike S on a slow sine: the filtered signal minus the filtered sine is
    symmetric about the spike (zero phase) and peaks there at S T (2 int_0^{1/2T} |H| df)
    (Parseval: the forward-backward filter's impulse response at lag 0 is sum h_k^2)."""
    n, i0, S = 4001, 2000, 5.0e4
    t = np.arange(n) * DT
    base = 1.0e3 * np.sin(2 * np.pi * 5.0 * t)
    x = base.copy()
    x[i0] += S
    y = cfc_filter(x, DT, CFC) - cfc_filter(base, DT, CFC)
    expect = S * DT * 2.0 * quad(lambda f: magnitude(f, CFC, DT), 0.0, 0.5 / DT, limit=200, epsabs=0, epsrel=1e-12)[0]
    assert int(np.argmax(y)) == i0
    assert abs(y[i0] - expect) <= 1e-9 * S
    assert np.abs(y[i0 - 300:i0] - y[i0 + 300:i0:-1]).max() <= 1e-9 * S
    assert y[i0] < 0.05 * S                        # a lab's CFC 60 removes a one-sample spike


def test_run_writes_filtered_reactions(tmp_path):
    """A run sampled at 1 kHz: reactions_filtered.csv = the filter of reactions.csv column by
    column, the summary reports raw and filtered peaks; at 100 Hz sampling CFC 60 is refused
    and says why."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    base = ["mesh.divisions=[6,6]", "time.end=0.1", "output.plots=false", "output.xdmf=false",
            "output.progress=false", "point_load.0.nodes=[24]"]
    scene = os.path.join(root, "demos", "net_sag.toml")
    sim = Simulation(load_scene(scene, base + ["output.interval=0.001"]), out=str(tmp_path / "a"))
    try:
        s = sim.run(progress=False)
        every_dt = sim._output_every * sim.dt
    finally:
        sim.destroy()
    raw = read_csv(tmp_path / "a" / "reactions.csv")
    filt = read_csv(tmp_path / "a" / "reactions_filtered.csv")
    assert list(raw) == list(filt) and raw["t"] == filt["t"]
    assert s["force_filter"]["applied"] and abs(s["force_filter"]["sample_rate_hz"] - 1 / every_dt) < 1e-9
    y = cfc_filter(np.array(raw["boundary.Fy"]), every_dt, CFC)
    assert np.abs(np.array(filt["boundary.Fy"]) - y).max() <= 1e-9 * np.abs(y).max()
    mag = np.linalg.norm(np.array([raw[f"boundary.F{a}"] for a in "xyz"]), axis=0)
    assert abs(s["peak_reactions"]["boundary"] - mag.max()) <= 1e-9 * mag.max()
    assert 0 < s["peak_reactions_filtered"]["boundary"] < s["peak_reactions"]["boundary"]
    sim = Simulation(load_scene(scene, base + ["output.interval=0.01"]), out=str(tmp_path / "b"))
    try:
        s = sim.run(progress=False)
    finally:
        sim.destroy()
    assert not s["force_filter"]["applied"] and "Nyquist" in s["force_filter"]["reason"]
    assert not os.path.exists(tmp_path / "b" / "reactions_filtered.csv")
    assert json.load(open(tmp_path / "b" / "summary.json"))["force_filter"]["applied"] is False
