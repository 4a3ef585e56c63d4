"""The generated step of one arm (`specialise.install`): the same bits as the law's own
step on `ops.ARRAY`, in the loop for every law on the single hinge and the two- and
seven-link arms, and alone on inputs that saturate."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control import scenario
from arm_control.closed_loop import core
from arm_control.control import ops, specialise
from arm_control.control.estimators import RigidBodyEstimator
from arm_control.control.law import Law
from arm_control.experiments import factory
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.resources import SCENARIOS_DIR

#: The laws of the ladder on n hinges.
LAWS = ("pd", "smc", "nnsmc_no_de", "nnsmc", "afsmc", "oracle")
#: The laws whose step traces on n > 1 hinges (the oracle's coupled solve does not: it
#: keeps its own step); on one hinge every law's does.
TRACED = ("pd", "smc", "nnsmc_no_de", "nnsmc", "afsmc")


def _traced(n):
    return LAWS if n == 1 else TRACED


CHANNELS = ("t", "theta", "omega", "v", "u", "s", "v_fa", "f_hat", "g_hat")


def _scenario(n, **extra):
    files = {1: None, 2: SCENARIOS_DIR / "two_link.toml", 7: SCENARIOS_DIR / "seven_link.toml"}
    sc = scenario.load(files[n])
    return sc.replace(run={"duration": 0.4}, **extra)


def _generic(monkeypatch):
    # The loop as it runs a law that does not opt in: the law's own step on (1, n) arrays.
    monkeypatch.setattr(specialise, "install", lambda law, shapes: False)


@pytest.mark.parametrize("n", [1, 2, 7])
@pytest.mark.parametrize("name", LAWS)
def test_a_generated_step_gives_the_bits_of_the_laws_own_step_in_the_loop(n, name, monkeypatch):
    # A step disturbance, velocity noise and a payload that retraces the step mid-run.
    sc = _scenario(
        n,
        disturbance={"kind": "step", "amplitude": 2.0, "start": 0.1},
        sensor={"velocity_noise": 0.01},
        payload={"time": 0.2, "mass_scale": 1.3},
    )
    models = factory.Models.load(sc, [name])
    fast_law = factory.build(name, sc, models)
    fast = core.simulate(sc, fast_law)
    spec = specialise.specialised(fast_law)
    assert (spec is not None and not spec.failed) == (name in _traced(n))
    with monkeypatch.context() as m:
        _generic(m)
        slow = core.simulate(sc, factory.build(name, sc, models))
    assert fast.status == slow.status == "ok"
    for ch in CHANNELS:
        assert getattr(fast, ch).shape == getattr(slow, ch).shape
        assert_array_equal(getattr(fast, ch), getattr(slow, ch), err_msg=ch)
    # After the run the law's state is numpy arrays again, as its own step leaves it.
    for attr in ("s", "f_hat", "g_hat"):
        assert isinstance(getattr(fast_law, attr), np.ndarray)


@pytest.mark.parametrize("n", [1, 2, 7])
def test_a_generated_step_of_a_plain_run_is_the_generic_one(n, monkeypatch):
    sc = _scenario(n)
    for name in _traced(n):
        models = factory.Models.load(sc, [name])
        fast = core.simulate(sc, factory.build(name, sc, models))
        with monkeypatch.context() as m:
            _generic(m)
            slow = core.simulate(sc, factory.build(name, sc, models))
        for ch in CHANNELS:
            assert_array_equal(getattr(fast, ch), getattr(slow, ch), err_msg=f"{name} {ch}")


@pytest.mark.parametrize("name", ["afsmc", "nnsmc"])
def test_the_generated_step_alone_follows_saturating_inputs_bit_for_bit(name):
    # Inputs far beyond what the motors give: phi_hat's loop, the freeze of v_FA and the
    # branches of numpy's comparisons all taken, each a new branch of the generated step.
    n = 2
    sc = _scenario(n)
    arm = MujocoArm(sc.model_path)
    est = RigidBodyEstimator.of_arm(arm, knows_saturation=True)
    models = factory.Models(None, "physical", trained=est, untrained=est, arm=arm)
    generic, fast = (factory.build(name, sc, models) for _ in range(2))
    generic.reset((1, n), sc.run.control_dt, ops.ARRAY)
    fast.reset((1, n), sc.run.control_dt, ops.ARRAY)
    assert specialise.install(fast, ((1, n),) * 6)
    rng = np.random.default_rng(3)
    for _ in range(120):
        x = [rng.uniform(-4.0, 4.0, (1, n)) for _ in range(6)]
        want = generic.step(*x)
        got = fast.step(*((tuple(a[0].tolist()),) for a in x))
        assert_array_equal(np.asarray(got), want)
        for attr in ("s", "f_hat", "g_hat", "v_fa"):
            assert_array_equal(np.asarray(getattr(fast, attr)), getattr(generic, attr))
    spec = specialise.specialised(fast)
    assert spec is not None and not spec.failed and spec.paths > 1


def test_a_law_whose_step_cannot_be_traced_keeps_its_own_step():
    sc = _scenario(2)
    models = factory.Models.load(sc, ["oracle"])
    law = factory.build("oracle", sc, models)
    law.reset((1, 2), sc.run.control_dt, ops.ARRAY)
    assert not specialise.install(law, ((1, 2),) * 6)
    assert specialise.specialised(law) is None and "step" not in vars(law)


class _Ratio(Law):
    """theta / omega: a division that Python's floats refuse at omega = 0."""

    name = "ratio"
    specialise = True

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
        return theta / omega


def test_a_division_by_zero_gives_numpys_result_as_the_laws_own_step():
    law = _Ratio()
    law.reset((1, 2), 0.01, ops.ARRAY)
    assert specialise.install(law, ((1, 2),) * 6)
    zero = ((0.0, 0.0),)
    assert np.array_equal(
        np.asarray(law.step(((3.0, 1.0),), ((2.0, 4.0),), *[zero] * 4)), [[1.5, 0.25]]
    )
    with np.errstate(divide="ignore"):
        got = law.step(((1.0, 2.0),), ((0.0, 4.0),), *[zero] * 4)
    assert_array_equal(np.asarray(got), [[np.inf, 0.5]])


@pytest.mark.parametrize("n", [1, 2])
def test_a_step_that_no_longer_traces_after_a_payload_runs_the_laws_own_step(n, monkeypatch):
    # Mamdani's F does not trace; at the payload the loop traces the step anew, on the
    # law's state of that tick, where F is reached: the law must go on (its own step at
    # every tick, on the nested tuples the loop hands it), with its own step's bits.
    import dataclasses

    sc = _scenario(n, payload={"time": 0.2, "mass_scale": 1.3})
    afsmc = dataclasses.replace(sc.controller.afsmc, inference="mamdani")
    sc = sc.replace(controller=dataclasses.replace(sc.controller, afsmc=afsmc))
    models = factory.Models.load(sc, ["afsmc"])
    fast = core.simulate(sc, factory.build("afsmc", sc, models))
    with monkeypatch.context() as m:
        _generic(m)
        slow = core.simulate(sc, factory.build("afsmc", sc, models))
    assert fast.status == slow.status == "ok"
    for ch in CHANNELS:
        assert_array_equal(getattr(fast, ch), getattr(slow, ch), err_msg=ch)
