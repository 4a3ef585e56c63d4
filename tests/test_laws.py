"""Control laws: equations, the algebraic loop, the v_FA switches, scalar against batch."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.special import erf

from arm_control.control import laws, ops
from arm_control.control.estimators import ModelEstimator
from arm_control.plant.params import ArmParams

P = ArmParams()


def test_smc_target_is_eq_8_without_phi():
    g = laws.SMCGains(c=8, K=3, eps=0.05)
    e_dot, s, xdd, f, gh = (
        np.array([0.1]),
        np.array([0.02]),
        np.array([-0.5]),
        np.array([2.0]),
        np.array([3.0]),
    )
    want = (-8 * 0.1 - 2.0 - 0.5 - 3 * erf(0.02 / 0.05)) / 3.0
    assert_allclose(laws.smc_target(e_dot, s, xdd, f, gh, g), [want], rtol=1e-15)


def test_resolve_phi_converges_for_a_smooth_saturation():
    # phi_hat(v) = a tanh(v / a) - v: a soft saturation whose inverse is atanh.
    a = 11.0

    def phi(v):
        return a * np.tanh(v / a) - v

    w = np.array([-10.0, -3.0, 0.0, 4.0, 9.5])
    v, phi_v = laws.resolve_phi(w, phi, iterations=200, tol=1e-12)
    assert_array_equal(phi_v, phi(v))
    assert_allclose(v + phi(v), w, atol=1e-9)
    assert_allclose(v, a * np.arctanh(w / a), rtol=1e-8)


def test_resolve_phi_with_a_hard_clip():
    def phi(v):
        return np.clip(v, -11, 11) - v

    w = np.array([-20.0, -5.0, 5.0, 20.0])
    assert_array_equal(laws.resolve_phi(w, phi)[0], w)  # inside: v = w; beyond: v = w too
    # The literal one-tick delay winds up while saturated.
    v_prev = np.array([-30.0, -5.0, 5.0, 30.0])
    v, _ = laws.resolve_phi(w, phi, mode="delay", v_prev=v_prev)
    assert_allclose(v, [-39, -5, 5, 39])


def test_guard_gain_keeps_sign_and_magnitude():
    g = np.array([-1.0, -0.01, 0.0, 0.01, 1.0])
    assert_array_equal(laws.guard_gain(g, 0.05), [-1.0, -0.05, 0.05, 0.05, 1.0])
    assert laws.guard_gain(-0.01, 0.05, ops.SCALAR) == -0.05


@pytest.mark.parametrize(
    "make", ["pd", "smc", "oracle", "afsmc", "afsmc_unfiltered", "afsmc_faithful", "afsmc_default"]
)
def test_scalar_path_equals_the_batch_path(make):
    rng = np.random.default_rng(3)
    n = 400
    theta, omega = rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n)
    acc = rng.normal(0, 5, n)
    xd, xdd, xddd = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)

    def build():
        if make == "pd":
            return laws.PD(laws.PDGains())
        if make == "smc":
            return laws.SMC(laws.SMCGains(), ModelEstimator(P))
        if make == "oracle":
            return laws.Oracle(laws.SMCGains(), P)
        gains = laws.AFSMCGains(accel_filter_hz=30.0, leak=0.5, v_fa_max=8.0)
        if make == "afsmc_faithful":
            gains = gains.paper_faithful()
        elif make == "afsmc_unfiltered":
            gains = laws.AFSMCGains(leak=0.5, v_fa_max=0.3)
        elif make == "afsmc_default":
            gains = laws.AFSMCGains()
        return laws.AFSMC(gains, ModelEstimator(P, knows_saturation=True))

    scalar, batch = build(), build()
    scalar.reset(1, 1e-3, scalar=True)
    batch.reset(3, 1e-3)
    for k in range(n):
        vs = scalar.step(
            float(theta[k]),
            float(omega[k]),
            float(acc[k]),
            float(xd[k]),
            float(xdd[k]),
            float(xddd[k]),
        )
        rep = [np.full(3, x[k]) for x in (theta, omega, acc, xd, xdd, xddd)]
        vb = batch.step(*rep)
        assert isinstance(vs, float)
        assert_allclose(vb, vs, rtol=1e-12, atol=1e-12)
        if make.startswith("afsmc"):
            assert_allclose(batch.v_fa, scalar.v_fa, rtol=1e-12, atol=1e-12)


def _afsmc_run(gains, sat_level, e_m_bias=5.0, ticks=50):
    """AFSMC on a fake plant whose acceleration is always 5 rad/s^2 above the model."""
    est = ModelEstimator(dataclasses.replace(P, umax=sat_level), knows_saturation=True)
    law = laws.AFSMC(gains, est)
    law.reset(1, 1e-3, scalar=True)
    vs = []
    for _ in range(ticks):
        law.step(0.0, 0.0, law._pred_prev + e_m_bias, 1.0, 0.0, 0.0)
        vs.append(law.v_fa)
    return np.array(vs)


def test_v_fa_integrates_e_m_with_rate_lambda():
    gains = laws.AFSMCGains(lambda_a=100.0, fuzzy_width=1.0)
    v_fa = _afsmc_run(gains, sat_level=1e6)
    # e_m = 5 - v_FA stays beyond the fuzzy width, so v_FA grows at lambda_A per second.
    assert_allclose(np.diff(v_fa)[:20], 100.0 * 1e-3, rtol=1e-12)


def test_v_fa_freezes_while_saturated():
    # The reference is 1 rad away, so the command saturates an actuator limited to 1 N m.
    frozen = _afsmc_run(laws.AFSMCGains(freeze_when_saturated=True), sat_level=1.0)
    assert_array_equal(frozen, 0.0)
    free = _afsmc_run(laws.AFSMCGains(freeze_when_saturated=False), sat_level=1.0)
    assert free[-1] > 0.5


def test_v_fa_bound_and_leak():
    bounded = _afsmc_run(laws.AFSMCGains(lambda_a=1000.0, v_fa_max=0.3), 1e6, ticks=200)
    assert np.max(np.abs(bounded)) == pytest.approx(0.3)
    leaky = _afsmc_run(laws.AFSMCGains(lambda_a=100.0, leak=50.0), 1e6, ticks=2000)
    plain = _afsmc_run(laws.AFSMCGains(lambda_a=100.0), 1e6, ticks=2000)
    assert leaky[-1] < plain[-1] - 0.5


def test_no_fuzzy_means_no_v_fa():
    assert_array_equal(_afsmc_run(laws.AFSMCGains(fuzzy=False), 1e6), 0.0)


def test_paper_faithful_turns_every_switch_off():
    g = laws.AFSMCGains(v_fa_max=3.0, leak=1.0, accel_filter_hz=20.0).paper_faithful()
    assert (g.freeze_when_saturated, g.v_fa_max, g.leak, g.accel_filter_hz, g.phi_loop) == (
        False,
        0.0,
        0.0,
        0.0,
        "delay",
    )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lambda_a": 0.0}, "lambda_a"),
        ({"eps": 0.0}, "eps"),
        ({"eps": -1.0}, "eps"),
        ({"phi_loop": "newton"}, "phi_loop"),
        ({"v_fa_max": -1.0}, "v_fa_max"),
        ({"fuzzy_width": math.nan}, "fuzzy_width"),
    ],
)
def test_bad_gains(kwargs, message):
    with pytest.raises(ValueError, match=message):
        laws.AFSMCGains(**kwargs)


def test_resolve_phi_mixed_batch_keeps_converging_entries():
    # A soft saturation reaching at most 11: w = 12 has no solution, the others do.
    def phi(v):
        return 11.0 * np.tanh(v / 11.0) - v

    w = np.array([3.0, 9.0, 12.0])
    v, _ = laws.resolve_phi(w, phi, iterations=500, tol=1e-10)
    assert_allclose((v + phi(v))[:2], w[:2], atol=1e-8)
    assert v[2] == 12.0  # no solution: the law asks for what it wants
