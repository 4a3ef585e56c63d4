"""The control laws: each equation against an independent form, one arm against a batch."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.special import erf

from arm_control.control import fuzzy, ops, specialise
from arm_control.control.afsmc import AFSMC, AFSMCGains, model_error, v_fa_step
from arm_control.control.estimators import ModelEstimator, WithoutPhi
from arm_control.control.pd import PD, PDGains
from arm_control.control.smc import (
    SMC,
    Oracle,
    SMCGains,
    guard_gain,
    resolve_phi,
    sliding_surface,
    smc_target,
)
from arm_control.plant.params import ArmParams

P = ArmParams()


def test_sliding_surface_is_eq_5():
    assert sliding_surface(0.1, -0.3, 8.0) == pytest.approx(8 * 0.1 - 0.3, rel=1e-15)


def test_smc_target_is_eq_8_without_phi():
    g = SMCGains(c=8, K=3, eps=0.05)
    e_dot, s, xdd, f, gh = (np.array([x]) for x in (0.1, 0.02, -0.5, 2.0, 3.0))
    want = (-8 * 0.1 - 2.0 - 0.5 - 3 * erf(0.02 / 0.05)) / 3.0
    assert_allclose(smc_target(e_dot, s, xdd, f, gh, g), [want], rtol=1e-15)


def test_resolve_phi_converges_for_a_smooth_saturation():
    # phi_hat(v) = a tanh(v / a) - v: a soft saturation whose inverse is atanh.
    a = 11.0

    def phi(v):
        return a * np.tanh(v / a) - v

    w = np.array([-10.0, -3.0, 0.0, 4.0, 9.5])
    v, phi_v = resolve_phi(w, phi, iterations=200, tol=1e-12)
    assert_array_equal(phi_v, phi(v))
    assert_allclose(v + phi(v), w, atol=1e-9)
    assert_allclose(v, a * np.arctanh(w / a), rtol=1e-8)


def test_resolve_phi_with_a_hard_clip():
    def phi(v):
        return np.clip(v, -11, 11) - v

    w = np.array([-20.0, -5.0, 5.0, 20.0])
    assert_array_equal(resolve_phi(w, phi)[0], w)  # inside: v = w; beyond: v = w too
    # The literal one-tick delay winds up while saturated.
    v_prev = np.array([-30.0, -5.0, 5.0, 30.0])
    v, _ = resolve_phi(w, phi, mode="delay", v_prev=v_prev)
    assert_allclose(v, [-39, -5, 5, 39])


def test_resolve_phi_mixed_batch_keeps_converging_entries():
    # A soft saturation reaching at most 11: w = 12 has no solution, the others do.
    def phi(v):
        return 11.0 * np.tanh(v / 11.0) - v

    w = np.array([3.0, 9.0, 12.0])
    v, _ = resolve_phi(w, phi, iterations=500, tol=1e-10)
    assert_allclose((v + phi(v))[:2], w[:2], atol=1e-8)
    assert v[2] == 12.0  # no solution: the law asks for what it wants


@pytest.mark.parametrize("flavour", ["array", "numpy"])
def test_resolve_phi_gives_each_arm_of_a_batch_what_it_gets_alone(flavour):
    # Each row (arm) stops on its own residuals: a row just past its level (by less than
    # the tolerance, so it converges at once) beside rows that iterate (a soft saturation)
    # or run away (a clip beyond it) gets the bits it gets alone, in any batch.
    o = ops.ARRAY if flavour == "array" else ops.NUMPY
    a = np.array([14.0, 3.0])

    def phi(v):
        hard = np.minimum(np.maximum(v, -a), a) - v
        return np.where(v[:, :1] >= 14.0, hard, a * np.tanh(v / a) - v)

    rows = np.array([[14.0 + 1e-9, 0.5], [20.0, 0.5], [13.0, -2.9], [-5.0, 1.0]])
    alone = [resolve_phi(rows[[b]], phi, o=o) for b in range(len(rows))]
    for order in ([0, 1], [1, 0, 2], [3, 2, 1, 0], [0, 0, 1]):
        v, phi_v = resolve_phi(rows[order], phi, o=o)
        for i, b in enumerate(order):
            assert_array_equal(v[i], alone[b][0][0], err_msg=f"row {b} in {order}")
            assert_array_equal(phi_v[i], alone[b][1][0], err_msg=f"row {b} in {order}")
    # The row past its level converged at once: v = w, not w doubled by later iterations.
    assert alone[0][1][0, 0] == pytest.approx(-1e-9, rel=1e-6)


def test_guard_gain_keeps_sign_and_magnitude():
    g = np.array([-1.0, -0.01, 0.0, 0.01, 1.0])
    assert_array_equal(guard_gain(g, 0.05), [-1.0, -0.05, 0.05, 0.05, 1.0])
    assert guard_gain(_one(-0.01), 0.05) == -0.05
    assert guard_gain(_one(0.0), 0.05) == 0.05


def test_the_array_flavour_is_libm_entry_by_entry():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 3, 200)
    for name, fn in (("erf", math.erf), ("tanh", math.tanh), ("cos", math.cos), ("abs", abs)):
        assert_array_equal(getattr(ops.ARRAY, name)(x), [fn(float(v)) for v in x], err_msg=name)
        # A small array (one arm's) goes through a list of floats: the same bits.
        assert_array_equal(getattr(ops.ARRAY, name)(x[:3]), [fn(float(v)) for v in x[:3]])
    assert_array_equal(ops.ARRAY.clip(x, -1, 2), [min(max(float(v), -1), 2) for v in x])
    assert_array_equal(ops.ARRAY.maximum(x, 0.5), [max(float(v), 0.5) for v in x])


def test_model_estimator_is_eq_30_for_one_arm_and_a_batch():
    est = ModelEstimator(P, knows_saturation=True)
    f, g = est.fg(_one(0.3), _one(-0.7), ops.ARRAY)
    assert f[0, 0] == pytest.approx(
        -(4.0 * -0.7 + 2.0 * 9.8 * 0.4 * math.cos(0.3)) / P.inertia, rel=1e-14
    )
    assert g[0, 0] == pytest.approx(1.0 / P.inertia, rel=1e-15)
    assert est.phi(_one(0.0), _one(0.0), _one(15.0), ops.ARRAY) == -4.0
    # Three different arms in one estimator are, arm by arm, the single-arm estimators.
    ms, ds = np.array([0.8, 1.0, 1.3]), np.array([1.2, 1.0, 0.7])
    batch = ModelEstimator(P.scaled(ms, ds), knows_saturation=True)
    th, om, v = np.array([0.1, -0.4, 1.2]), np.array([0.5, 0.0, -2.0]), np.array([3.0, 20.0, -12.0])
    fb, gb = batch.fg(th, om, ops.ARRAY)
    for b in range(3):
        one = ModelEstimator(P.scaled(float(ms[b]), float(ds[b])), knows_saturation=True)
        fo, go = one.fg(_one(th[b]), _one(om[b]), ops.ARRAY)
        assert (fb[b], gb[b]) == (fo[0, 0], go[0, 0])
        phi_one = one.phi(_one(0.0), _one(0.0), _one(v[b]), ops.ARRAY)
        assert batch.phi(th, om, v, ops.ARRAY)[b] == phi_one[0, 0]
    assert ModelEstimator(P).phi(_one(0.0), _one(0.0), _one(30.0), ops.ARRAY) == 0.0
    assert WithoutPhi(est).phi(_one(0.0), _one(0.0), _one(30.0), ops.ARRAY) == 0.0


LAWS = ["pd", "smc", "oracle", "afsmc", "afsmc_unfiltered", "afsmc_faithful", "afsmc_default",
        "afsmc_mamdani"]  # fmt: skip


def _law(make):
    if make == "pd":
        return PD(PDGains())
    if make == "smc":
        return SMC(SMCGains(), ModelEstimator(P))
    if make == "oracle":
        return Oracle(SMCGains(), P)
    gains = AFSMCGains(accel_filter_hz=30.0, leak=0.5, v_fa_max=8.0)
    if make == "afsmc_faithful":
        gains = gains.paper_faithful()
    elif make == "afsmc_unfiltered":
        gains = AFSMCGains(leak=0.5, v_fa_max=0.3)
    elif make == "afsmc_default":
        gains = AFSMCGains()
    elif make == "afsmc_mamdani":
        gains = AFSMCGains(inference="mamdani")
    return AFSMC(gains, ModelEstimator(P, knows_saturation=True))


def _one(x):
    """One arm's (1, 1) number."""
    return np.full((1, 1), float(x))


class _OneArm:
    """A law on one arm of one hinge as the loop runs it: reset on (1, 1) arrays, and its
    generated step (`specialise.install`) given (1, 1) nested tuples, or its own step
    (1, 1) arrays where it has none."""

    def __init__(self, law, dt=1e-3):
        self.law = law
        law.reset((1, 1), dt, ops.ARRAY)
        self.generated = specialise.install(law, ((1, 1),) * 6)

    def step(self, *floats):
        """The command of these inputs (floats), as a float."""
        if self.generated:
            # Nested tuples, or arrays at a tick that traced a new branch.
            v = self.law.step(*(((float(x),),) for x in floats))
        else:
            v = self.law.step(*(_one(x) for x in floats))
        return float(np.asarray(v)[0, 0])

    def get(self, name):
        """A state or telemetry of the law, as a Python number (a float or a bool)."""
        return np.ravel(np.asarray(getattr(self.law, name)))[0].item()


@pytest.mark.parametrize("make", LAWS)
def test_one_arms_generated_step_equals_the_batch_bit_for_bit(make):
    rng = np.random.default_rng(3)
    n = 400
    theta, omega = rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n)
    acc = rng.normal(0, 5, n)
    xd, xdd, xddd = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    single, batch = _OneArm(_law(make)), _law(make)
    batch.reset(3, 1e-3, ops.ARRAY)
    for k in range(n):
        args = [float(x[k]) for x in (theta, omega, acc, xd, xdd, xddd)]
        vs = single.step(*args)
        vb = batch.step(*[np.full(3, a) for a in args])
        assert_array_equal(vb, vs)
        if make.startswith("afsmc"):
            assert_array_equal(batch.v_fa, single.get("v_fa"))
            assert_array_equal(batch.s, single.get("s"))


def test_batch_law_on_different_arms_equals_each_arm_alone():
    rng = np.random.default_rng(5)
    ms, ds = np.array([0.8, 1.1, 1.25]), np.array([1.3, 0.9, 0.7])
    batch = Oracle(SMCGains(), P.scaled(ms, ds))
    singles = [
        Oracle(SMCGains(), P.scaled(float(m), float(d))) for m, d in zip(ms, ds, strict=True)
    ]
    batch.reset(3, 1e-3, ops.ARRAY)
    singles = [_OneArm(s) for s in singles]
    for _ in range(100):
        th, om = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        vb = batch.step(th, om, np.zeros(3), 0.2, 0.1, -0.3)
        for b, s in enumerate(singles):
            assert vb[b] == s.step(float(th[b]), float(om[b]), 0.0, 0.2, 0.1, -0.3)


def test_model_error_and_v_fa_step_are_eqs_21_and_23():
    assert model_error(5.0, 3.0, 0.5) == 1.5
    g = AFSMCGains(lambda_a=100.0, fuzzy_width=2.0, freeze_when_saturated=False)
    # F(1.0) = 0.5 with width 2: one Euler step of lambda F dt.
    assert v_fa_step(0.2, 1.0, False, g, 1e-3) == pytest.approx(0.2 + 1e-3 * 100.0 * 0.5, rel=1e-15)
    frozen = dataclasses.replace(g, freeze_when_saturated=True)
    assert v_fa_step(0.2, 1.0, True, frozen, 1e-3) == 0.2


def _afsmc_run(gains, sat_level, e_m_bias=5.0, ticks=50):
    """AFSMC on a fake plant whose acceleration is always 5 rad/s^2 above the model."""
    est = ModelEstimator(dataclasses.replace(P, umax=sat_level), knows_saturation=True)
    law = _OneArm(AFSMC(gains, est))
    vs = []
    for _ in range(ticks):
        law.step(0.0, 0.0, law.get("predicted") + e_m_bias, 1.0, 0.0, 0.0)
        vs.append(law.get("v_fa"))
    return np.array(vs)


def test_v_fa_integrates_e_m_with_rate_lambda():
    gains = AFSMCGains(lambda_a=100.0, fuzzy_width=1.0)
    v_fa = _afsmc_run(gains, sat_level=1e6)
    # e_m = 5 - v_FA stays beyond the fuzzy width, so v_FA grows at lambda_A per second.
    assert_allclose(np.diff(v_fa)[:20], 100.0 * 1e-3, rtol=1e-12)


def test_v_fa_freezes_while_saturated():
    # The reference is 1 rad away, so the command saturates an actuator limited to 1 N m.
    frozen = _afsmc_run(AFSMCGains(freeze_when_saturated=True), sat_level=1.0)
    assert_array_equal(frozen, 0.0)
    free = _afsmc_run(AFSMCGains(freeze_when_saturated=False), sat_level=1.0)
    assert free[-1] > 0.5


def test_v_fa_bound_and_leak():
    bounded = _afsmc_run(AFSMCGains(lambda_a=1000.0, v_fa_max=0.3), 1e6, ticks=200)
    assert np.max(np.abs(bounded)) == pytest.approx(0.3)
    leaky = _afsmc_run(AFSMCGains(lambda_a=100.0, leak=50.0), 1e6, ticks=2000)
    plain = _afsmc_run(AFSMCGains(lambda_a=100.0), 1e6, ticks=2000)
    assert leaky[-1] < plain[-1] - 0.5


def test_no_fuzzy_means_no_v_fa():
    assert_array_equal(_afsmc_run(AFSMCGains(fuzzy=False), 1e6), 0.0)


def test_paper_faithful_turns_every_switch_off():
    g = AFSMCGains(v_fa_max=3.0, leak=1.0, accel_filter_hz=20.0).paper_faithful()
    assert (g.freeze_when_saturated, g.v_fa_max, g.leak, g.accel_filter_hz, g.phi_loop) == (
        False, 0.0, 0.0, 0.0, "delay",
    )  # fmt: skip


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"lambda_a": 0.0}, "lambda_a"),
        ({"eps": 0.0}, "eps"),
        ({"eps": -1.0}, "eps"),
        ({"phi_loop": "newton"}, "phi_loop"),
        ({"v_fa_max": -1.0}, "v_fa_max"),
        ({"fuzzy_width": math.nan}, "fuzzy_width"),
        ({"inference": "sugeno"}, "inference"),
        ({"phi_iterations": 2.5}, "phi_iterations"),
        ({"K": True}, "K"),
    ],
)
def test_bad_gains(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AFSMCGains(**kwargs)


def test_pd_is_its_formula_and_bad_pd_gains_are_refused():
    law = _OneArm(PD(PDGains(kp=60, kd=10)))
    assert law.step(0.3, 0.5, 0.0, 0.1, 0.2, 0.0) == pytest.approx(-60 * 0.2 - 10 * 0.3)
    with pytest.raises(ValueError, match="kd"):
        PDGains(kd=-1.0)


# --- Table I -----------------------------------------------------------------------------


def test_memberships_at_the_corners():
    w = 2.0
    e = np.array([-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0])
    mu_n, mu_zo, mu_p = fuzzy.memberships(e, w)
    assert_allclose(mu_n, [1, 1, 0.5, 0, 0, 0, 0])
    assert_allclose(mu_zo, [0, 0, 0.5, 1, 0.5, 0, 0])
    assert_allclose(mu_p, [0, 0, 0, 0, 0.5, 1, 1])
    assert_allclose(mu_n + mu_zo + mu_p, 1.0)


def test_centroid_output_by_hand():
    # At e = w/2: N fires 0, ZO 0.5, P 0.5; centroid (0 * 0.5 + 1 * 0.5) / 1 = 0.5.
    w = 2.0
    e = np.array([-10.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 10.0])
    assert_allclose(fuzzy.infer(e, w), [-1, -1, -0.5, -0.25, 0, 0.25, 0.5, 1, 1], atol=1e-15)


@pytest.mark.parametrize("method", fuzzy.INFERENCES)
def test_each_entrys_inference_is_that_of_an_array_of_one(method):
    f = fuzzy.inference(method)
    e = np.linspace(-3, 3, 61)
    # Entry by entry: each entry's F is that of an array of one.
    assert_array_equal(f(e, 1.3, ops.ARRAY), [f(np.array([x]), 1.3, ops.ARRAY)[0] for x in e])


def test_mamdani_by_hand_at_a_quarter_width():
    # e = w/4: ZO fires 0.75 and P 0.25. The clipped ZO triangle (height 0.75, centre 0)
    # and the clipped P triangle (0.25 at 1) under their maximum have the centroid
    # 0.2895 = 11/38, worked out by integrating the piecewise-linear shape by hand.
    f = fuzzy.mamdani(np.array([0.25, 5.0, 0.0]), 1.0, ops.ARRAY)
    assert f[0] == pytest.approx(11 / 38, abs=2e-5)
    assert f[1] == pytest.approx(1.0, abs=1e-9)
    assert f[2] == pytest.approx(0.0, abs=1e-12)


def test_width_must_be_positive():
    with pytest.raises(ValueError, match="width"):
        fuzzy.memberships(np.zeros(1), 0.0)


# --- The generated step of one arm of one hinge (control.specialise) --------------------


def _network_estimator(seed=0):
    from arm_control.identification.network import Architecture, Network, Normalisation

    norm = Normalisation(0.1, 0.8, 0.0, 1.5, 9.0, -2.0, 12.0)
    return Network.initial(Architecture(), norm, seed).estimator()


SPECIALISED = LAWS + ["afsmc_network", "smc_network", "afsmc_network_faithful"]


def _any_law(make):
    if make == "afsmc_network":
        return AFSMC(AFSMCGains(), _network_estimator())
    if make == "afsmc_network_faithful":
        return AFSMC(AFSMCGains(leak=0.2).paper_faithful(), _network_estimator(1))
    if make == "smc_network":
        return SMC(SMCGains(), _network_estimator(2))
    return _law(make)


def _inputs(n, seed):
    """Inputs that visit every branch: saturated and not, e_m beyond and within the fuzzy
    width, and a state outside the network's usual range."""
    rng = np.random.default_rng(seed)
    theta, omega = rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n)
    acc = rng.normal(0, 5, n)
    xd, xdd, xddd = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-30, 30, n)
    return [tuple(float(x[k]) for x in (theta, omega, acc, xd, xdd, xddd)) for k in range(n)]


class _Own(AFSMC):
    specialise = False  # the same law on its own step


def _nested(args):
    return tuple(((float(x),),) for x in args)


def _arrays(args):
    return tuple(_one(x) for x in args)


def _reset(*laws):
    for law in laws:
        law.reset((1, 1), 1e-3, ops.ARRAY)


@pytest.mark.parametrize("make", SPECIALISED)
def test_the_generated_step_is_the_laws_own_bit_for_bit(make):
    # The one definition run both ways on the same inputs: the law's own step on (1, 1)
    # arrays and the step generated from it by tracing, on (1, 1) nested tuples.
    fast, own = _any_law(make), _any_law(make)
    _reset(fast, own)
    generated = specialise.install(fast, ((1, 1),) * 6)
    names = ("s", "v_fa", "f_hat", "g_hat", "predicted", "saturated", "v_prev", "e_m")
    for args in _inputs(600, seed=7):
        vf = fast.step(*(_nested(args) if generated else _arrays(args)))
        vo = own.step(*_arrays(args))
        assert_array_equal(np.asarray(vf), vo)
        for name in names:
            if hasattr(own, name):
                assert_array_equal(
                    np.asarray(getattr(fast, name)), getattr(own, name), err_msg=name
                )
    spec = specialise.specialised(fast)
    if make == "afsmc_mamdani":
        # Mamdani's F is computed on a numpy array: the tracer cannot follow it, and every
        # tick its traced branches do not cover runs the law's own step.
        assert generated and spec is not None and spec.failed
    else:
        assert generated and spec is not None and not spec.failed
        assert 1 <= spec.paths <= specialise.MAX_PATHS
        assert "def step(" in spec.source()


def test_the_generated_step_has_no_call_but_the_math_functions():
    law = AFSMC(AFSMCGains(), _network_estimator())
    _reset(law)
    assert specialise.install(law, ((1, 1),) * 6)
    for args in _inputs(200, seed=1):
        law.step(*_nested(args))
    body = specialise.specialised(law).source().split("def step(", 1)[1]
    called = set(re.findall(r"([A-Za-z_][A-Za-z_0-9]*)\(", body))
    assert called <= {"tanh", "erf", "cos", "abs", "miss"}, called
    assert {"tanh", "erf"} <= called


def test_a_kept_step_of_an_earlier_shape_forwards_to_the_latest():
    # A caller that bound law.step once (before later branches were traced) still gets the
    # generated results, without a trace per call.
    law, own = (
        AFSMC(AFSMCGains(), ModelEstimator(P, knows_saturation=True)),
        _Own(AFSMCGains(), ModelEstimator(P, knows_saturation=True)),
    )
    _reset(law, own)
    assert specialise.install(law, ((1, 1),) * 6)
    first = law.step
    for args in _inputs(300, seed=2):
        assert_array_equal(np.asarray(first(*_nested(args))), own.step(*_arrays(args)))
    spec = specialise.specialised(law)
    assert spec.paths <= 8 and law.step is spec.current


def test_an_opted_out_subclass_and_a_new_step_keep_their_own_step():
    class Counting(AFSMC):
        def step(self, *args):
            return super().step(*args)

    for law in (_Own(AFSMCGains(), ModelEstimator(P)), Counting(AFSMCGains(), ModelEstimator(P))):
        _reset(law)
        assert not specialise.install(law, ((1, 1),) * 6)
        assert "step" not in vars(law) and specialise.specialised(law) is None
    # A reset puts every law back on its own step.
    law = AFSMC(AFSMCGains(), ModelEstimator(P))
    _reset(law)
    assert specialise.install(law, ((1, 1),) * 6) and "step" in vars(law)
    law.reset(3, 1e-3, ops.NUMPY)
    assert "step" not in vars(law)


def test_refresh_traces_the_new_constants_of_a_changed_plant():
    law, own = Oracle(SMCGains(), P), Oracle(SMCGains(), P)
    _reset(law, own)
    assert specialise.install(law, ((1, 1),) * 6)
    inputs = _inputs(100, seed=3)
    for args in inputs:
        assert_array_equal(np.asarray(law.step(*_nested(args))), own.step(*_arrays(args)))
    heavy = P.scaled(1.4)
    for x in (law, own):
        x.on_plant_change(heavy)
    specialise.refresh(law)
    for args in inputs:
        assert_array_equal(np.asarray(law.step(*_nested(args))), own.step(*_arrays(args)))
    # The heavier arm's constants are in the traced step: it differs from the old one's.
    old = Oracle(SMCGains(), P)
    _reset(old)
    assert any(
        not np.array_equal(np.asarray(law.step(*_nested(a))), old.step(*_arrays(a))) for a in inputs
    )


# --- The array flavours ------------------------------------------------------------------


def test_numpy_flavour_differs_from_libm_only_in_the_last_bits():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 3, 2000)
    for name in ("erf", "tanh", "cos"):
        exact, fast = getattr(ops.ARRAY, name)(x), getattr(ops.NUMPY, name)(x)
        assert_allclose(fast, exact, rtol=4e-16, atol=1e-300, err_msg=name)
    for name in ("abs", "maximum", "minimum", "clip", "where", "all", "any"):
        assert getattr(ops.NUMPY, name) is getattr(ops.ARRAY, name), name


def test_the_network_is_the_same_on_one_arm_a_libm_batch_and_a_numpy_batch():
    est = _network_estimator()
    rng = np.random.default_rng(4)
    th, om = rng.uniform(-2, 2, 300), rng.uniform(-4, 4, 300)
    fa, ga = est.fg(th, om, ops.ARRAY)
    fn, gn = est.fg(th, om, ops.NUMPY)
    for b in range(300):
        # One arm's (1, 1) numbers take the (B, n) form; the (B,) batch the one-joint form.
        f, g = est.fg(_one(th[b]), _one(om[b]), ops.ARRAY)
        assert (fa[b], ga[b]) == (f[0, 0], g[0, 0])  # bit for bit
    assert_allclose(fn, fa, rtol=1e-13, atol=1e-12)
    assert_allclose(gn, ga, rtol=1e-13, atol=1e-13)
    # The layer is the units' own numbers.
    assert [tuple(u) for u in zip(est.p, est.q, est.r, est.s, est.t, strict=True)] == list(
        est.units
    )
    assert est.p.col.shape == (len(est.units), 1)


@pytest.mark.parametrize("make", LAWS)
def test_the_numpy_batch_is_one_arms_step_to_rounding_per_step(make):
    # One step at a time from the same state: ops.NUMPY's law against one arm's. Over a
    # run the two part further where a sliding mode chatters (see tests/test_sweep.py).
    state = ("v_fa", "predicted", "saturated", "v_prev", "acc_f", "pred_f", "started")
    law, batch = _law(make), _law(make)
    single = _OneArm(law)
    batch.reset(2, 1e-3, ops.NUMPY)
    for args in _inputs(300, seed=5):
        vs = single.step(*args)
        vb = batch.step(*[np.full(2, a) for a in args])
        assert_allclose(vb, vs, rtol=1e-12, atol=1e-9)
        for name in state:
            if hasattr(law, name):
                value = getattr(law, name)
                value = value if isinstance(value, bool) else single.get(name)
                setattr(
                    batch,
                    name,
                    value if isinstance(value, bool) and name == "started" else np.full(2, value),
                )
