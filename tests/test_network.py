"""The network of eq. (9): batched against single evaluation, numpy against torch, g's floor."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.identification import network
from arm_control.identification.network import Architecture, Network, Normalisation
from arm_control.scenario import spec as scenario

ARCH = Architecture(hidden=5, g_min=0.3)
NORM = Normalisation(
    theta_mean=0.1,
    theta_std=0.7,
    omega_mean=-0.4,
    omega_std=1.3,
    v_scale=15.0,
    acc_mean=-10.0,
    acc_std=22.0,
)


def random_params(rng: np.random.Generator, arch: Architecture, n: int) -> np.ndarray:
    p = rng.uniform(-2, 2, (n, arch.size))
    p[:, 3 * arch.hidden] = rng.uniform(-1.0, 0.5, n)  # rho: clip within the data
    return p


def samples(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n), rng.uniform(-30, 30, n)


def normalised(th, om, v):  # type: ignore[no-untyped-def]
    x = np.stack(
        [(th - NORM.theta_mean) / NORM.theta_std, (om - NORM.omega_mean) / NORM.omega_std], 1
    )
    return torch.from_numpy(x), torch.from_numpy(v / NORM.v_scale)


def test_layout_round_trips_and_has_the_documented_size():
    arch = Architecture(hidden=12)
    assert arch.size == 63 and arch.n_nonlinear == 37 and arch.n_linear == 26
    p = np.arange(arch.size, dtype=float)
    assert_array_equal(arch.join(arch.split(p)), p)
    assert list(arch.split(p)) == ["W1", "b1", "rho", "alpha", "beta"]
    # The nonlinear part is the head of the vector: what the hybrid mode evolves.
    assert arch.split(p)["rho"][0] == 3 * 12


def test_population_evaluation_equals_a_loop_over_single_networks():
    rng = np.random.default_rng(0)
    pop = torch.from_numpy(random_params(rng, ARCH, 7))
    x, v = normalised(*samples(rng, 50))
    g_min_n = NORM.g_min_normalised(ARCH.g_min)
    f, g, u = network.forward(pop, x, v, ARCH, g_min_n)
    assert f.shape == g.shape == u.shape == (7, 50)
    for i in range(7):
        fi, gi, ui = network.forward(pop[i : i + 1], x, v, ARCH, g_min_n)
        assert_allclose(f[i], fi[0], rtol=1e-13, atol=1e-13)
        assert_allclose(g[i], gi[0], rtol=1e-13, atol=1e-13)
        assert_array_equal(u[i], ui[0])


def test_forward_matches_an_independent_numpy_formula():
    rng = np.random.default_rng(1)
    p = random_params(rng, ARCH, 1)[0]
    th, om, v = samples(rng, 40)
    b = ARCH.split(p)
    xn = np.stack(
        [(th - NORM.theta_mean) / NORM.theta_std, (om - NORM.omega_mean) / NORM.omega_std], 1
    )
    h = np.tanh(xn @ b["W1"].T + b["b1"])
    f = h @ b["alpha"][:-1] + b["alpha"][-1]
    g = np.maximum(h @ b["beta"][:-1] + b["beta"][-1], NORM.g_min_normalised(ARCH.g_min))
    a = math.exp(b["rho"][0])
    u = np.clip(v / NORM.v_scale, -a, a)
    out = Network(ARCH, NORM, p).predict(th, om, v)
    assert_allclose(out["f_hat"], NORM.acc_mean + NORM.acc_std * f, rtol=1e-12)
    assert_allclose(out["g_hat"], NORM.acc_std / NORM.v_scale * g, rtol=1e-12)
    assert_allclose(out["phi_hat"], NORM.v_scale * u - v, atol=1e-12)
    assert_allclose(out["acc_hat"], out["f_hat"] + out["g_hat"] * (v + out["phi_hat"]), rtol=1e-12)


def test_mean_square_error_is_the_normalised_mean_square_of_e_m():
    rng = np.random.default_rng(2)
    p = random_params(rng, ARCH, 1)
    th, om, v = samples(rng, 60)
    acc = rng.normal(-10, 20, 60)
    x, vn = normalised(th, om, v)
    y = torch.from_numpy((acc - NORM.acc_mean) / NORM.acc_std)
    J = network.mean_square_error(
        torch.from_numpy(p), x, vn, y, ARCH, NORM.g_min_normalised(ARCH.g_min)
    )
    acc_hat = Network(ARCH, NORM, p[0]).predict(th, om, v)["acc_hat"]
    # J = mean(e_m^2) (eq. 14, as a mean square), in units of acc_std^2.
    assert_allclose(float(J[0]) * NORM.acc_std**2, np.mean((acc - acc_hat) ** 2), rtol=1e-12)


def test_hybrid_heads_recover_the_generating_network():
    rng = np.random.default_rng(3)
    truth = random_params(rng, ARCH, 1)
    b = ARCH.split(truth[0])
    b["beta"][-1] = 5.0  # keep g far above its floor, where the model is linear in the heads
    truth = ARCH.join(b)[None, :]
    x, v = normalised(*samples(rng, 400))
    f, g, u = network.forward(torch.from_numpy(truth), x, v, ARCH, -math.inf)
    y = (f + g * u)[0]
    nonlinear = torch.from_numpy(truth[:, : ARCH.n_nonlinear])
    full, J = network.hybrid_fit(nonlinear, x, v, y, ARCH, -math.inf, ridge=0.0)
    assert_allclose(full.numpy(), truth, atol=1e-7)
    assert float(J[0]) < 1e-20


def test_hybrid_fit_batched_equals_the_loop_and_least_squares():
    rng = np.random.default_rng(4)
    nonlinear = torch.from_numpy(random_params(rng, ARCH, 6)[:, : ARCH.n_nonlinear])
    x, v = normalised(*samples(rng, 300))
    y = torch.from_numpy(rng.normal(size=300))
    full, J = network.hybrid_fit(nonlinear, x, v, y, ARCH, -math.inf, ridge=0.0)
    for i in range(6):
        fi, Ji = network.hybrid_fit(nonlinear[i : i + 1], x, v, y, ARCH, -math.inf, ridge=0.0)
        assert_allclose(full[i], fi[0], rtol=1e-8, atol=1e-10)
        assert_allclose(J[i], Ji[0], rtol=1e-10)
        # The same heads from numpy's least squares on the design matrix.
        b = ARCH.split(full[i].numpy())
        h = np.tanh(x.numpy() @ b["W1"].T + b["b1"])
        h1 = np.concatenate([h, np.ones((300, 1))], 1)
        a = math.exp(b["rho"][0])
        u = np.clip(v.numpy(), -a, a)[:, None]
        heads, *_ = np.linalg.lstsq(np.concatenate([h1, u * h1], 1), y.numpy(), rcond=None)
        assert_allclose(full[i, ARCH.n_nonlinear :].numpy(), heads, rtol=1e-6, atol=1e-8)


def test_singular_normal_equations_give_nan_fitness():
    # Zero hidden weights and biases make h = 0: Phi = [0, 1, 0, u] has rank 2.
    x = torch.zeros((20, 2), dtype=torch.float64)
    v = torch.linspace(-1, 1, 20, dtype=torch.float64)
    y = torch.ones(20, dtype=torch.float64)
    nonlinear = torch.zeros((2, ARCH.n_nonlinear), dtype=torch.float64)
    _, J = network.hybrid_fit(nonlinear, x, v, y, ARCH, 0.0, ridge=0.0)
    assert torch.all(torch.isnan(J))
    # The ridge makes the same system solvable, and y = 1 is the bias of f.
    _, J = network.hybrid_fit(nonlinear, x, v, y, ARCH, 0.0, ridge=1e-8)
    assert torch.all(J < 1e-12)


def test_numpy_estimator_equals_torch_for_arrays_and_floats():
    rng = np.random.default_rng(5)
    net = Network(Architecture(hidden=12), NORM, random_params(rng, Architecture(hidden=12), 1)[0])
    est = net.estimator()
    th, om, v = samples(rng, 500)
    ref = net.predict(th, om, v)
    f, g = est.fg(th, om)
    assert f.shape == g.shape == (500,)
    assert_allclose(f, ref["f_hat"], atol=1e-6, rtol=0)
    assert_allclose(g, ref["g_hat"], atol=1e-6, rtol=0)
    assert_allclose(est.phi(th, om, v), ref["phi_hat"], atol=1e-6, rtol=0)
    # The B = 1 arrays of the control loop and the float fast path agree too.
    for i in range(0, 500, 50):
        f1, g1 = est.fg(th[i : i + 1], om[i : i + 1])
        assert f1.shape == (1,)
        assert_allclose([f1[0], g1[0]], [ref["f_hat"][i], ref["g_hat"][i]], atol=1e-6)
        ff, gf = est.fg(float(th[i]), float(om[i]))
        assert isinstance(ff, float) and isinstance(gf, float)
        assert_allclose([ff, gf], [ref["f_hat"][i], ref["g_hat"][i]], atol=1e-6)
        pf = est.phi(float(th[i]), float(om[i]), float(v[i]))
        assert isinstance(pf, float)
        assert_allclose(pf, ref["phi_hat"][i], atol=1e-6)


def test_g_hat_never_falls_below_g_min():
    rng = np.random.default_rng(6)
    th, om, v = samples(rng, 2000)
    for k in range(20):
        p = random_params(rng, ARCH, 1)[0]
        if k % 2:
            b = ARCH.split(p)
            b["beta"][:-1] *= 0.1
            b["beta"][-1] = -1.0  # a head that wants g < 0 everywhere
            p = ARCH.join(b)
        net = Network(ARCH, NORM, p)
        g_torch = net.predict(th, om, v)["g_hat"]
        _, g_np = net.estimator().fg(th, om)
        assert np.all(g_torch >= ARCH.g_min - 1e-12)
        assert np.all(g_np >= ARCH.g_min)
        assert net.estimator().fg(0.2, -0.1)[1] >= ARCH.g_min
        if k % 2:
            assert_allclose(g_np, ARCH.g_min)


def test_phi_hat_is_a_clip_at_the_learned_level():
    rng = np.random.default_rng(7)
    net = Network(ARCH, NORM, random_params(rng, ARCH, 1)[0])
    est = net.estimator()
    v = np.linspace(-40, 40, 801)
    u_hat = v + est.phi(np.zeros_like(v), np.zeros_like(v), v)
    a = net.umax_hat
    assert_allclose(u_hat, np.clip(v, -a, a), atol=1e-12)
    assert np.all(np.abs(u_hat) <= a + 1e-12)


def test_untrained_initialisation_is_seeded():
    a = Network.initial(ARCH, NORM, 3)
    assert_array_equal(a.params, Network.initial(ARCH, NORM, 3).params)
    assert not np.array_equal(a.params, Network.initial(ARCH, NORM, 4).params)
    assert a.umax_hat == NORM.v_scale  # rho = 0
    with pytest.raises(ValueError, match="read-only"):
        a.params[0] = 1.0


def test_untrained_estimator_for_a_scenario():
    sc = scenario.load(None)
    e1 = network.untrained_estimator(sc, seed=1)
    e2 = network.untrained_estimator(sc, seed=1)
    assert e1.fg(0.3, 0.1) == e2.fg(0.3, 0.1)
    f, g = e1.fg(np.array([0.3]), np.array([0.1]))
    assert f.shape == (1,) and np.isfinite(f[0]) and g[0] >= e1.g_min
    assert e1.fg(0.3, 0.1) != network.untrained_estimator(sc, seed=2).fg(0.3, 0.1)


def test_bad_architecture_and_normalisation_raise():
    with pytest.raises(ValueError, match="hidden"):
        Architecture(hidden=0)
    with pytest.raises(ValueError, match="g_min"):
        Architecture(g_min=0.0)
    with pytest.raises(ValueError, match="theta_std"):
        Normalisation.from_data(np.ones(5), np.arange(5.0), np.arange(5.0), np.arange(5.0))
    with pytest.raises(ValueError, match="shape"):
        Network(ARCH, NORM, np.zeros(3))
