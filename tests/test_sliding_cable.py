"""Analytic checks of structure_fenicsx.sliding_cable (issue 4)."""
import math

import numpy as np
import pytest

from structure_fenicsx.sliding_cable import ReturnMapStatus, SlidingCable
from cable_helpers import integrate

E_R, A_R, RHO = 1.13e11, 1.645e-4, 7850.0


def tension_formula(l, L, E, A, spre=0.0):
    eps = (l * l - L * L) / (2 * L * L)
    return max(0.0, (spre + E * eps)) * A * l / L


# ----------------------------------------------------------------- elastic basics
def test_frictionless_uniform_tension_and_eq8_forces():
    rng = np.random.default_rng(1)
    X = np.cumsum(rng.uniform(0.2, 1.0, (7, 3)), axis=0)
    x = X + 0.05 * rng.standard_normal(X.shape)
    L = 0.98 * np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    cab = SlidingCable(X, E_R, A_R, RHO, prestress=1e7, unstretched_length=L)
    d = np.diff(x, axis=0)
    ls = np.linalg.norm(d, axis=1)
    e = d / ls[:, None]
    N = tension_formula(ls.sum(), L, E_R, A_R, 1e7)
    assert np.allclose(cab.tension(x), N, rtol=1e-13)
    T = np.zeros_like(x)
    T[0] = -e[0]
    T[1:-1] = e[:-1] - e[1:]
    T[-1] = e[-1]
    f = cab.internal_force(x)
    assert np.allclose(f, N * T, rtol=1e-12, atol=1e-9 * N)
    assert np.allclose(f[0], -N * e[0])            # sign convention
    # mu = 0 given explicitly per node is the same single-chain element
    cab2 = SlidingCable(X, E_R, A_R, RHO, prestress=1e7, unstretched_length=L,
                        mu=np.zeros(5))
    cab2.update(x, 1e-5)
    assert np.array_equal(cab2.internal_force(x), f)


def test_force_is_energy_gradient_with_friction_chains():
    rng = np.random.default_rng(2)
    X = np.cumsum(rng.uniform(0.2, 1.0, (6, 3)), axis=0)
    cab = SlidingCable(X, E_R, A_R, RHO, mu=[0.3, 0.0, 0.2, 0.1],
                       unstretched_length=0.99 * np.linalg.norm(np.diff(X, axis=0),
                                                                 axis=1).sum())
    x = X + 0.01 * rng.standard_normal(X.shape)
    cab.update(x, 1e-5)
    f = cab.internal_force(x)
    h = 1e-7
    g = np.zeros_like(x)
    for i in range(x.shape[0]):
        for k in range(3):
            xp = x.copy(); xp[i, k] += h
            xm = x.copy(); xm[i, k] -= h
            g[i, k] = (cab.strain_energy(xp) - cab.strain_energy(xm)) / (2 * h)
    assert np.allclose(f, g, rtol=1e-5, atol=1e-5 * np.abs(f).max())


def test_slack_rope_carries_exactly_zero_force():
    X = np.array([[0, 0, 0], [1, 0.2, 0], [2, 0, 0.1], [3, 0, 0]], float)
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    for mu in (0.0, 0.3):
        cab = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=1.01 * L)
        x = X * 0.999
        cab.update(x, 1e-5)
        assert np.all(cab.tension(x) == 0.0)
        assert np.all(cab.internal_force(x) == 0.0)
        assert cab.strain_energy(x) == 0.0
    cab = SlidingCable(X, E_R, A_R, RHO, no_compression=False, unstretched_length=1.01 * L)
    assert np.all(cab.tension(X) < 0.0)


def test_lumped_mass_along_current_path():
    X = np.array([[0, 0, 0], [1, 0, 0], [4, 0, 0]], float)
    cab = SlidingCable(X, E_R, A_R, RHO, unstretched_length=3.5)
    x = np.array([[0, 0, 0], [2, -1, 0], [4, 0, 0]], float)
    m = cab.lumped_mass(x)
    assert m.sum() == pytest.approx(RHO * A_R * 3.5, rel=1e-14)
    assert m[0] == pytest.approx(m[2], rel=1e-14)      # material follows the current path
    cabf = SlidingCable(X, E_R, A_R, RHO, mu=0.2, unstretched_length=3.5)
    assert cabf.lumped_mass(x).sum() == pytest.approx(RHO * A_R * 3.5, rel=1e-14)


@pytest.mark.parametrize("kw,word", [
    (dict(X=[[0, 0, 0]]), "at least two"),
    (dict(X=[[0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]]), "zero-length segment 1"),
    (dict(mu=-0.1), "mu"),
    (dict(E=0.0), "E"),
    (dict(A=-1.0), "A"),
    (dict(rho=-1.0), "rho"),
    (dict(X=[[0, 0], [1, 0]]), "shape"),
    (dict(mu=[0.1, 0.2, 0.3]), "length n-2"),
    (dict(unstretched_length=0.0), "unstretched_length"),
])
def test_bad_input_raises_named_valueerror(kw, word):
    args = dict(X=[[0, 0, 0], [1, 0, 0], [2, 1, 0]], E=E_R, A=A_R, rho=RHO)
    args.update(kw)
    with pytest.raises(ValueError, match=word):
        SlidingCable(**args)


# ----------------------------------------------------------------- sliding ring
def _ring(E, x_start=3.0):
    X = np.array([[0.0, 0, 0], [x_start, -1.5, 0], [10.0, 0, 0]])
    cab = SlidingCable(X, E, A_R, RHO, unstretched_length=10.5)
    fixed = np.array([True, False, True])
    m = cab.lumped_mass(X) + np.array([0, 50.0, 0])
    f = np.zeros((3, 3)); f[1, 1] = -1e5
    xe = np.array([[0.0, 0, 0], [5, -math.sqrt(5.25 ** 2 - 25), 0], [10, 0, 0]])
    dt = 0.5 * min(cab.stable_dt(X, m, fixed), cab.stable_dt(xe, m, fixed))
    x, _ = integrate(cab, X, m, f, fixed, dt, int(4.0 / dt), alpha=20.0)
    return cab, x


def test_sliding_ring_inextensible_limit():
    cab, x = _ring(E_R * 1e4)
    N = cab.tension(x)
    ang = math.degrees(math.atan2(-x[1, 1], x[1, 0]))
    assert x[1, 0] == pytest.approx(5.0, abs=1e-3)
    assert ang == pytest.approx(17.75, rel=5e-3)
    assert N[0] == pytest.approx(163.98e3, rel=5e-3)
    assert N[1] == N[0]


def test_sliding_ring_real_rope_extensible_equilibrium():
    cab, x = _ring(E_R)
    P, L = 1e5, 10.5

    def g(dd):
        l = 2 * math.hypot(5.0, dd)
        return 4 * tension_formula(l, L, E_R, A_R) * dd / l - P
    lo, hi = math.sqrt(5.25 ** 2 - 25) + 1e-9, 5.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) < 0 else (lo, mid)
    dd = 0.5 * (lo + hi)
    Nex = tension_formula(2 * math.hypot(5, dd), L, E_R, A_R)
    assert x[1, 0] == pytest.approx(5.0, abs=1e-4)
    assert -x[1, 1] == pytest.approx(dd, rel=1e-5)
    assert cab.tension(x)[0] == pytest.approx(Nex, rel=1e-5)
    assert Nex < 163.98e3 * 0.98      # visibly different from the inextensible limit


# ----------------------------------------------------------------- friction at a node
@pytest.mark.parametrize("mode", ["bisector", "resultant"])
def test_single_node_stick_then_slip(mode):
    mu, phi = 0.25, math.radians(60)
    ea = np.array([1.0, 0, 0]); eb = np.array([math.cos(phi), math.sin(phi), 0])
    X = np.array([-ea, [0, 0, 0], eb])
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=1.998,
                       friction_normal=mode)
    T0 = cab.tension(X)[0]

    def limit(Na, Nb):
        if mode == "bisector":
            return mu * (Na + Nb) * math.sin(phi / 2)
        return mu * np.linalg.norm(Na * ea - Nb * eb)
    Lc0 = cab.chain_unstretched_lengths
    x = X.copy()
    stuck = slipped = 0
    for k in range(400):
        x[0] -= 2e-6 * ea
        trialN = cab.tension(x)
        cab.update(x, 1e-5)
        Na, Nb = cab.tension(x)
        if trialN[0] - trialN[1] <= limit(*trialN):
            stuck += 1
            assert np.array_equal(cab.chain_unstretched_lengths, Lc0)   # no transfer
            assert Nb == T0 and Na - Nb <= limit(Na, Nb)
        else:
            slipped += 1
            assert cab.chain_unstretched_lengths[0] > Lc0[0]        # rope moved to side a
            assert Na - Nb == pytest.approx(limit(Na, Nb), rel=1e-8)
        assert cab.chain_unstretched_lengths.sum() == pytest.approx(1.998, rel=1e-15)
    assert stuck > 20 and slipped > 20
    # unload: sticks again (elastic unloading) -- no transfer
    Lc1 = cab.chain_unstretched_lengths
    x[0] += 1e-5 * ea
    cab.update(x, 1e-5)
    assert np.array_equal(cab.chain_unstretched_lengths, Lc1)


@pytest.mark.parametrize("phi", [math.pi / 2, math.pi])
def test_capstan_32_nodes(phi):
    mu, M, a = 0.25, 32, 0.1
    psi = np.arange(M + 1) * phi / M
    d = np.stack([np.cos(psi), np.sin(psi), 0 * psi], axis=1) * a
    X = np.vstack([[0, 0, 0], np.cumsum(d, axis=0)])
    Lref = a * (M + 1)
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=0.999 * Lref)
    T0 = cab.tension(X)[-1]
    r = (1 + mu * math.sin(phi / M / 2)) / (1 - mu * math.sin(phi / M / 2))
    x = X.copy()
    e0 = d[0] / a
    reached = None
    for k in range(20000):
        x[0] -= 2e-6 * e0
        cab.update(x, 1e-5)
        N = cab.tension(x)
        if cab.slipped_material[-1] == 0.0:
            assert N[-1] == T0                     # holds: nothing passed the last node
            assert N[0] / N[-1] <= r ** M * (1 + 1e-9)
        elif reached is None:
            reached = k
            assert N[0] / T0 == pytest.approx(r ** M, rel=1e-2)
        if reached is not None and k > reached + 50:
            break
    assert reached is not None
    N = cab.tension(x)
    assert N[-1] > T0                              # slips beyond: the far side pulled along
    assert N[0] / N[-1] == pytest.approx(r ** M, rel=1e-7)
    assert N[0] / N[-1] == pytest.approx(math.exp(mu * phi), rel=1e-2)
    assert cab.chain_unstretched_lengths.sum() == pytest.approx(0.999 * Lref, rel=1e-14)


# ----------------------------------------------------------------- roller
@pytest.mark.parametrize("mu", [0.0, 0.25])
def test_deflection_roller_with_hanging_load(mu):
    X = np.array([[0.0, 0, 0], [5.0, 0, 0], [5.0, -2.0, 0]])
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu)
    fixed = np.array([True, True, False])
    m = np.array([1.0, 1.0, 20.0])
    W = 5e4
    f = np.zeros((3, 3)); f[2, 1] = -W
    dt = 0.3 * cab.stable_dt(X, m, fixed)
    ramp = lambda t: min(1.0, t / 1.0)
    x, _ = integrate(cab, X, m, f, fixed, dt, int(2.0 / dt), alpha=200.0, load=ramp)
    N0, N1 = cab.tension(x)
    assert N1 == pytest.approx(W, rel=1e-6)
    s = math.sin(math.pi / 4)
    assert N0 == pytest.approx(W * (1 - mu * s) / (1 + mu * s), rel=1e-2)
    assert N1 - N0 <= mu * (N0 + N1) * s * (1 + 1e-9)


# ----------------------------------------------------------------- order independence
def test_reversed_path_same_forces_after_same_history():
    rng = np.random.default_rng(5)
    n = 9
    X = np.zeros((n, 3)); X[:, 0] = np.linspace(0, 8, n)
    X[1:-1, 1] = -0.3 * rng.random(n - 2)
    mu = 0.3 * rng.random(n - 2)
    L = 0.999 * np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    a = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=L)
    b = SlidingCable(X[::-1].copy(), E_R, A_R, RHO, mu=mu[::-1].copy(), unstretched_length=L)
    # prescribed history: interior nodes pushed around (kinematic), plus a dynamic phase
    for k in range(300):
        x = X.copy()
        x[1:-1, 1] -= 0.05 * np.sin(0.02 * k * np.arange(1, n - 1)) ** 2
        x[1:-1, 2] += 0.02 * np.sin(0.03 * k + np.arange(1, n - 1))
        a.update(x, 1e-4)
        b.update(x[::-1].copy(), 1e-4)
        assert np.allclose(a.tension(x), b.tension(x[::-1].copy())[::-1], rtol=1e-9)
    assert np.any(a.slipped_material != 0)
    assert np.allclose(a.internal_force(x), b.internal_force(x[::-1].copy())[::-1],
                       rtol=1e-9, atol=1e-9 * np.abs(a.internal_force(x)).max())
    assert a.dissipated_energy == pytest.approx(b.dissipated_energy, rel=1e-9)
    assert np.allclose(a.slipped_material, -b.slipped_material[::-1], rtol=1e-7,
                       atol=1e-12)


# ----------------------------------------------------------------- energy
def _energy_run(mu, nsteps=20000):
    X = np.array([[0.0, 0, 0], [3.0, -1.5, 0], [10.0, 0, 0]])
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=10.5)
    fixed = np.array([True, False, True])
    m = cab.lumped_mass(X) + np.array([0, 50.0, 0])
    f = np.zeros((3, 3)); f[1, 1] = -1e5
    dt = 0.05 * cab.stable_dt(X, m, fixed)
    hist = []

    def rec(k, x, v, fe):
        ke = 0.5 * np.sum(m[:, None] * v * v * (~fixed)[:, None])
        hist.append((ke, cab.strain_energy(x), cab.dissipated_energy,
                     float(np.sum(fe * (x - X))), cab.elastic_energy_released))
    integrate(cab, X, m, f, fixed, dt, nsteps, record=rec)
    return np.array(hist)


def test_energy_conserved_frictionless():
    h = _energy_run(0.0)
    tot = h[:, 0] + h[:, 1] - h[:, 3]
    scale = h[:, 3].max()
    assert np.abs(tot - tot[0]).max() <= 5e-3 * scale
    assert h[:, 0].max() > 0.2 * scale                     # it really vibrates


def test_energy_balance_with_friction():
    h = _energy_run(0.25)
    tot = h[:, 0] + h[:, 1] + h[:, 2] - h[:, 3]
    scale = h[:, 3].max()
    assert h[-1, 2] > 0.05 * scale                         # friction dissipates visibly
    assert np.abs(tot - tot[0]).max() <= 1e-2 * scale
    # elastic energy released by the return mappings >= friction work (O(dt) overshoot)
    assert h[-1, 4] >= h[-1, 2]


# ----------------------------------------------------------------- stable time step
def _max_eig(cab, x, m, fixed):
    n = x.shape[0]
    free = np.nonzero(~fixed)[0]
    dofs = [(i, k) for i in free for k in range(3)]
    K = np.zeros((len(dofs), len(dofs)))
    h = 1e-7
    for j, (i, k) in enumerate(dofs):
        xp = x.copy(); xp[i, k] += h
        xm = x.copy(); xm[i, k] -= h
        df = (cab.internal_force(xp) - cab.internal_force(xm)) / (2 * h)
        K[:, j] = [df[ii, kk] for ii, kk in dofs]
    K = 0.5 * (K + K.T)
    s = 1 / np.sqrt(np.array([m[i] for i, _ in dofs]))
    return np.linalg.eigvalsh(s[:, None] * K * s[None, :]).max()


@pytest.mark.parametrize("mu", [0.0, 0.25])
def test_stable_dt_bounds_true_eigenvalue(mu):
    rng = np.random.default_rng(3)
    n = 8
    X = np.zeros((n, 3)); X[:, 0] = np.linspace(0, 7, n)
    X[:, 1] = -0.8 * np.sin(np.pi * X[:, 0] / 7)
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu,
                       unstretched_length=0.995 * np.linalg.norm(np.diff(X, axis=0),
                                                                  axis=1).sum())
    m = rng.uniform(1.0, 5.0, n)
    fixed = np.zeros(n, bool); fixed[[0, -1]] = True
    lam = _max_eig(cab, X, m, fixed)
    dt_true = 2 / math.sqrt(lam)
    dt = cab.stable_dt(X, m, fixed)
    assert dt <= dt_true * (1 + 1e-6)
    assert dt >= 0.6 * dt_true
    if mu > 0:   # stuck segments are much stiffer than the rank-one frictionless cable
        cab0 = SlidingCable(X, E_R, A_R, RHO, unstretched_length=cab.L)
        assert cab0.stable_dt(X, m, fixed) > 2 * dt


# ----------------------------------------------------------------- robustness (slack, rollers,
# large motions): the committed friction state must stay physical for ANY positions
def _check_physical(cab, x, L, mu_tol=1e-7, n_tol=1e-4):
    """L_c > 0, rope conserved, and the friction law at every friction node in true
    tensions (ghost allowance n_tol [N]): stick within the limit, slip at the limit."""
    Lc = cab.chain_unstretched_lengths
    assert np.all(np.isfinite(Lc)) and np.all(Lc > 0.0), Lc
    assert Lc.sum() == pytest.approx(L, rel=1e-13)
    N = cab.tension(x)
    assert np.all(np.isfinite(N)) and np.all(N >= 0.0)
    d = np.diff(x, axis=0)
    ls = np.linalg.norm(d, axis=1)
    e = np.where(ls[:, None] > 0, d / np.where(ls > 0, ls, 1.0)[:, None], 0.0)
    lc = np.bincount(cab._seg_chain, weights=ls, minlength=cab.n_chains)
    for k, p in enumerate(cab.friction_nodes):
        if lc[k] == 0.0 or lc[k + 1] == 0.0:
            continue        # a chain of coincident nodes holds no tension: law undefined
        Na, Nb = N[p - 1], N[p]
        s = 0.5 * np.linalg.norm(e[p - 1] - e[p])
        lim = cab.mu[p - 1] * (Na + Nb) * s
        assert abs(Na - Nb) <= lim * (1 + mu_tol) + n_tol, (k, Na, Nb, lim)
        if cab.slip_state[k] > 0:          # rope moved into the lower side: Na is higher
            assert Na - Nb >= lim * (1 - mu_tol) - n_tol, (k, Na, Nb, lim)
        elif cab.slip_state[k] < 0:
            assert Nb - Na >= lim * (1 - mu_tol) - n_tol, (k, Na, Nb, lim)
    return N


def _bend(phi=math.radians(60)):
    ea = np.array([1.0, 0, 0])
    eb = np.array([math.cos(phi), math.sin(phi), 0])
    return ea, eb, np.array([-ea, [0, 0, 0], eb])


@pytest.mark.parametrize("spre", [0.0, 2e7])
def test_slack_rope_over_friction_node_one_side_loaded(spre):
    """Rope exactly unstrained (slack under no_compression when spre = 0): pulling one
    end tightens side a only; a slack side b cannot hold any tension difference, so rope
    passes from b to a until the law holds with both sides taut."""
    mu = 0.25
    ea, eb, X = _bend()
    s = math.sin(math.radians(30))
    cab = SlidingCable(X, E_R, A_R, RHO, prestress=spre, mu=mu, unstretched_length=2.0)
    x = X.copy()
    x[0] -= 1e-3 * ea
    cab.update(x, 1e-5)
    assert cab.n_not_converged == 0
    Na, Nb = _check_physical(cab, x, 2.0)
    assert Nb > 0.0 and Na > Nb                          # b was pulled taut
    assert Na - Nb == pytest.approx(mu * (Na + Nb) * s, rel=1e-8)
    assert cab.chain_unstretched_lengths[1] < 1.0        # b gave rope to a
    # a lot of slack on side b (its end moved towards the node): both end up slack, the
    # rope that passes does not go negative
    x[2] = 0.5 * eb
    x[0] -= 1e-3 * ea
    cab.update(x, 1e-5)
    Na, Nb = _check_physical(cab, x, 2.0)
    if spre == 0.0:
        assert Na < 1e-4 and Nb == 0.0


def test_rope_pulled_through_fixed_roller_between_fixed_nodes():
    """anchor -> roller (both fixed: that chain's length never changes) -> free end pulled
    away in large steps, starting unstrained (slack): rope must pass the roller from the
    fixed-fixed chain, its unstretched length shrinking but staying positive."""
    mu = 0.25
    X = np.array([[0.0, 0, 0], [5.0, 0, 0], [5.0, -2.0, 0]])
    L = 7.0
    cab = SlidingCable(X, E_R, A_R, RHO, mu=mu, unstretched_length=L)
    x = X.copy()
    s = math.sin(math.pi / 4)
    for k in range(60):
        x[2, 1] = -2.0 - 2e-4 * (k + 1) ** 2          # growing steps, up to 0.7 m
        cab.update(x, 1e-5)
        N0, N1 = _check_physical(cab, x, L)
        if N1 > 0:
            assert N1 - N0 == pytest.approx(mu * (N0 + N1) * s, rel=1e-7)
        assert cab.chain_unstretched_lengths[0] < 5.0
    assert cab.n_not_converged == 0
    # and back: unload to slack, then reload: still physical
    for k in range(20):
        x[2, 1] = -2.0 + 0.05 * k * (-1) ** k
        cab.update(x, 1e-5)
        _check_physical(cab, x, L)


def _random_history(n, nsteps, seed, scale, spre=0.0):
    rng = np.random.default_rng(seed)
    X = np.zeros((n, 3)); X[:, 0] = np.linspace(0, n - 1, n)
    X[1:-1, 1] = -0.3 * rng.random(n - 2)
    mu = rng.uniform(0.05, 0.5, n - 2)
    mu[rng.random(n - 2) < 0.2] = 0.0                  # some frictionless nodes
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    xs = []
    for k in range(nsteps):
        x = X + scale * rng.standard_normal(X.shape) * rng.random()
        if k % 7 == 3:                                 # coincident consecutive nodes
            j = rng.integers(0, n - 1)
            x[j + 1] = x[j]
        if k % 11 == 5:                                # stretched hard on one side
            x[-1, 0] += 0.05 * rng.random()
        xs.append(x)
    return X, mu, L, xs


@pytest.mark.parametrize("spre", [0.0, 2e7])
def test_random_large_motions_physical_and_order_independent(spre):
    n = 14
    X, mu, L, xs = _random_history(n, 300, 11, 0.15, spre)
    a = SlidingCable(X, E_R, A_R, RHO, prestress=spre, mu=mu, unstretched_length=L)
    b = SlidingCable(X[::-1].copy(), E_R, A_R, RHO, prestress=spre, mu=mu[::-1].copy(),
                     unstretched_length=L)
    for x in xs:
        a.update(x, 1e-5)
        xr = x[::-1].copy()
        b.update(xr, 1e-5)
        Na = _check_physical(a, x, L)
        Nb = _check_physical(b, xr, L)
        assert np.allclose(Na, Nb[::-1], rtol=1e-6, atol=1e-3)
        assert np.allclose(a.chain_unstretched_lengths, b.chain_unstretched_lengths[::-1],
                           rtol=1e-9, atol=1e-12 * L)
    assert np.any(a.slipped_material != 0)
    assert a.n_kept_state == 0 and b.n_kept_state == 0


@pytest.mark.parametrize("spre,amp", [(0.0, 1e-5), (0.0, 1e-4), (2e7, 1e-4)])
def test_nearly_slack_rope_with_roller_jittering(spre, amp):
    """A rope starting exactly unstrained (spre = 0: slack, all tensions 0) or prestressed,
    fixed anchor -> fixed roller -> 10 nodes whose positions jump by ~amp every step, so
    chains go slack and taut in every pattern (the barrier's dead-load relaxation): every
    committed state physical, the law holding, the same for the reversed path."""
    rng = np.random.default_rng(4)
    n = 12
    X = np.zeros((n, 3)); X[:, 0] = np.arange(n); X[1:-1, 1] = -0.1 * (np.arange(1, n - 1) % 2)
    X[0] = [1.0, 2.0, 0.0]
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
    a = SlidingCable(X, E_R, A_R, RHO, prestress=spre, mu=0.25, unstretched_length=L)
    b = SlidingCable(X[::-1].copy(), E_R, A_R, RHO, prestress=spre, mu=0.25,
                     unstretched_length=L)
    for k in range(100):
        x = X.copy()
        x[2:-1] += amp * rng.standard_normal((n - 3, 3))
        a.update(x, 1e-5)
        b.update(x[::-1].copy(), 1e-5)
        Na = _check_physical(a, x, L)
        Nb = _check_physical(b, x[::-1].copy(), L)
        assert np.allclose(Na, Nb[::-1], rtol=1e-7, atol=1e-4)
    assert a.n_not_converged == 0 and b.n_not_converged == 0
    assert a.n_kept_state == 0


# ----------------------------------------------------------------- the attenuator barrier
@pytest.mark.parametrize("spre", [0.0, 2e7])
def test_barrier_dead_load_relaxation_with_friction(spre):
    """demos/t092.toml, coarse net: the top rope (anchor -> fixed roller -> post head ->
    net edge -> post heads -> anchor, mu 0.25) starts slack (spre = 0) or prestressed; the
    dead-load dynamic relaxation used to break the friction state (negative unstretched
    lengths, zero tension).  It must converge, with a physical state obeying the law."""
    import os
    from coupling.scene import load_scene
    from coupling.simulation import Simulation
    from structure_fenicsx.dynamic_relaxation import relax
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sc = load_scene(os.path.join(root, "demos", "t092.toml"),
                    ["barrier.mesh_size=1.0", f"sliding_cable.0.prestress={spre}"])
    sim = Simulation(sc, out=None)
    s = sim.structure
    comp = [c for c in s.components if c.name == "top_rope"][0]
    cab = comp.cable
    dt = 0.8 * sim.limits["structure"]
    ok, steps, res = relax(s, dt, tol=1e-5, max_steps=120000, check_every=500)
    assert ok, (steps, res)
    comp.pull_displacement()
    N = _check_physical(cab, comp.x, cab.L, mu_tol=1e-6, n_tol=1e-3)
    assert N.min() > 100.0                      # taut all along, no collapse
    assert cab.n_not_converged == 0 and cab.n_kept_state == 0
    s.destroy()


def test_solver_paths_agree_with_exact_dp_on_a_stiff_nearly_slack_rope():
    """The T092 top rope regime: E A = 1.86e7 N, 0.5 m chains carrying ~20-700 N (elastic
    elongation 1e-6..2e-5 m) while the nodes move ~1 mm per step, so chains go slack in the
    trial state. Every step, the default solver (Newton, then the active-set iteration with
    exact group tensions, then the DP) must give the unique solution of the DP alone, and
    the fast paths must carry most steps."""
    n = 40
    X = np.column_stack([np.linspace(0.0, 19.5, n), np.zeros(n), np.zeros(n)])
    X[1:-1, 1] = -0.05 * np.sin(np.linspace(0, math.pi, n))[1:-1]      # a slight sag
    kw = dict(E=1.13e11, A=1.645e-4, rho=7850.0, mu=0.25, unstretched_length=None)
    L = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum()) * (1 - 2e-5)
    kw["unstretched_length"] = L
    fast = SlidingCable(X, **kw)
    ref = SlidingCable(X, **kw)
    ref.max_iter = 0
    ref.max_active_set = 0
    rng = np.random.default_rng(3)
    x = X.copy()
    drift = np.zeros_like(X)
    worst = worst_n = 0.0
    paths = {"newton": 0, "active set": 0, "dp": 0}
    for k in range(400):
        drift[1:-1] = 0.9 * drift[1:-1] + 1e-3 * rng.standard_normal((n - 2, 3))
        x = x + drift
        x[[0, -1]] = X[[0, -1]]
        ref.set_state(fast.get_state())
        ref._warm, ref._delta[:] = fast._warm, fast._delta
        fast.update(x)
        ref.update(x)
        worst = max(worst, float(np.abs(fast.chain_unstretched_lengths - ref.chain_unstretched_lengths).max()))
        Nf, Nr = fast.tension(x), ref.tension(x)
        worst_n = max(worst_n, float(np.abs(Nf - Nr).max() / max(Nr.max(), 1.0)))
        st = fast.last_status
        paths["dp" if st >= ReturnMapStatus.DUAL_DP else ("active set" if st is ReturnMapStatus.ACTIVE_SET
                                                         else "newton")] += 1
    # the KKT test accepts 1e-10 in log-tension: on a slack chain (-d ln P/dL ~ 1/L) that is
    # ~1e-10 m of rope; the forces agree to round-off
    assert worst <= 1e-10, worst
    assert worst_n <= 1e-9, worst_n
    print(paths, worst, worst_n)
    assert paths["active set"] > 0                        # the regime is really reached
    assert paths["dp"] <= 0.05 * sum(paths.values()), paths
