"""Stable time step of the net and the truss: safe (0.8x runs), refused above, and not wildly
low (1.2x, forced, does blow up)."""
import numpy as np
import pytest

from meshes.flat_net import rectangle
from structure_fenicsx.membrane import Membrane
from structure_fenicsx.structure import Structure, StableStepError
from structure_fenicsx.truss import Truss

NET = dict(thickness=8.6e-3, density=581.4, Ex=0.23e8, Ey=1.40e8, G=0.81e8, nu_xy=0.30, prestress=(5e4, 5e4, 0))


def net():
    X, cells, edge = rectangle(8, 8)
    s = Structure(X)
    s.add(Membrane(cells, **NET))
    s.fix(edge)
    return s


def rope():
    n = 20
    X = np.column_stack([np.linspace(0, 10, n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    s = Structure(X)
    s.add(Truss(np.column_stack([np.arange(n), np.arange(1, n + 1)]), E=1.1e11, A=1.16e-4, density=7850, prestress=1e7))
    s.fix([0, n])
    return s


def run(s, dt, steps=3000):
    rng = np.random.default_rng(7)
    s.state.u[:] = np.where(s.free, 1e-6 * rng.standard_normal(s.state.u.shape), 0.0)
    u0 = np.abs(s.state.u).max()
    with np.errstate(all="ignore"):
        for _ in range(steps):
            s.step(dt)
            if not np.isfinite(s.state.u).all() or np.abs(s.state.u).max() > 1e6 * u0:
                return np.inf
    return np.abs(s.state.u).max() / u0


@pytest.mark.parametrize("make", [net, rope])
def test_stable_step_is_safe_and_tight(make):
    s = make()
    s.finalize()
    dt, per = s.stable_dt()
    assert run(s, 0.8 * dt) < 10.0                    # bounded
    with pytest.raises(StableStepError, match="above the stable step"):
        s.check_dt(1.2 * dt)
    s.check_dt(0.8 * dt)
    s2 = make()
    s2.finalize()
    s2.check_dt(1.2 * dt, force=True)                 # forced: accepted ...
    assert run(s2, 1.2 * dt) == np.inf                # ... and it blows up
    s.destroy(); s2.destroy()


def test_damping_lowers_the_stable_step():
    s = rope()
    s.finalize()
    dt0 = s.stable_dt()[0]
    s.damping = 0.2 * 2.0 / dt0                       # xi = 0.1 at omega_max
    dt1 = s.stable_dt()[0]
    assert dt1 == pytest.approx(dt0 * (np.sqrt(1 + 0.01) - 0.1), rel=1e-12)
    s.destroy()


def test_truss_step_is_L_over_c():
    s = rope()
    s.finalize()
    c = np.sqrt((1.1e11 + 1e7) / 7850)
    assert s.stable_dt()[0] == pytest.approx(0.5 / c, rel=1e-12)
    s.destroy()
