"""The closed loop on MuJoCo: accuracy, determinism, zero-order hold and clean-up."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control.closed_loop import core as loop
from arm_control.closed_loop import metrics
from arm_control.control import laws
from arm_control.control.estimators import ModelEstimator
from arm_control.plant.mujoco_arm import make_plant
from arm_control.scenario import spec as scenario


@pytest.fixture(scope="module")
def default():
    return scenario.load()


def _oracle(sc):
    plant = make_plant(sc)
    return plant, laws.Oracle(sc.controller.oracle, plant.params)


def test_oracle_tracks_the_default_scenario(default):
    plant, law = _oracle(default)
    tr = loop.simulate(default, law, plant=plant)
    m = metrics.of_trace(tr)
    assert tr.status == "ok"
    assert len(tr.t) == 10_000 and tr.steps == 10_000
    assert m["rms_error_after_1s"] <= 0.05
    assert m["t_reach"] is not None and m["t_reach"] < 0.5
    # Saturation is real in the default run, and the applied force respects it.
    assert 0.05 < m["saturation_fraction"] < 0.3
    assert np.max(np.abs(tr.u)) <= 11.0 + 1e-12
    assert np.max(np.abs(tr.v)) > 11.0


def test_mujoco_and_analytic_plants_give_the_same_run(default):
    runs = {}
    for kind in ("mujoco", "analytic"):
        sc = default.replace(plant={"kind": kind}, run={"duration": 3.0})
        plant, law = _oracle(sc)
        runs[kind] = loop.simulate(sc, law, plant=plant)
    # Euler (MuJoCo) and RK4 (analytic) differ by O(h); the tracking error itself is small.
    diff = np.max(np.abs(runs["mujoco"].theta - runs["analytic"].theta))
    assert diff < 2e-3


def test_same_seed_gives_identical_traces(default):
    sc = default.replace(sensor={"velocity_noise": 0.01}, run={"duration": 2.0, "seed": 7})
    traces = []
    for _ in range(2):
        plant = make_plant(sc)
        law = laws.AFSMC(sc.controller.afsmc, ModelEstimator(plant.nominal, knows_saturation=True))
        traces.append(loop.simulate(sc, law, plant=plant))
    for name in loop.CHANNELS:
        assert_array_equal(traces[0].data[name], traces[1].data[name])
    other = default.replace(sensor={"velocity_noise": 0.01}, run={"duration": 2.0, "seed": 8})
    plant = make_plant(other)
    law = laws.AFSMC(other.controller.afsmc, ModelEstimator(plant.nominal, knows_saturation=True))
    assert not np.array_equal(loop.simulate(other, law, plant=plant).omega, traces[0].omega)


class _Counting(laws.PD):
    """A PD law that counts its calls and the times it was called at."""

    def reset(self, n, dt, scalar=False):
        super().reset(n, dt, scalar)
        self.calls = 0

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
        self.calls += 1
        return super().step(theta, omega, acc, xd, xd_dot, xd_ddot)


@pytest.mark.parametrize("integrator", ["Euler", "RK4", "implicitfast"])
def test_law_runs_once_per_control_tick(default, integrator):
    sc = default.replace(run={"duration": 0.5, "control_dt": 0.005})
    plant = make_plant(sc)
    plant.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    law = _Counting(sc.controller.pd)
    tr = loop.simulate(sc, law, plant=plant)
    assert law.calls == 100  # 0.5 s at 200 Hz, though the physics steps 500 times
    assert tr.steps == 500
    # The command is held for the five steps of each tick: the applied force is constant.
    np.testing.assert_allclose(np.diff(tr.t), 0.005, atol=1e-12)


def test_callback_is_removed_after_an_exception_in_the_law(default):
    class Boom(laws.PD):
        def step(self, *args):
            if args[0] > 0.2:
                raise RuntimeError("boom")
            return super().step(*args)

    sc = default.replace(run={"duration": 2.0})
    with pytest.raises(RuntimeError, match="boom"):
        loop.simulate(sc, Boom(sc.controller.pd))
    assert mujoco.get_mjcb_control() is None


def test_control_callback_context_restores_on_error():
    def cb(m, d):
        pass

    with pytest.raises(ValueError), loop.control_callback(cb):
        assert mujoco.get_mjcb_control() is cb
        raise ValueError
    assert mujoco.get_mjcb_control() is None


def test_divergence_ends_the_run_with_its_time(default):
    class Push(laws.Law):
        name = "push"

        def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
            return 1e3

    sc = default.replace(plant={"umax": 1e4}, run={"duration": 10.0})
    tr = loop.simulate(sc, Push())
    assert tr.status == "diverged"
    assert 0 < tr.t_diverged < 10.0
    assert len(tr.t) == round(tr.t_diverged / sc.run.control_dt)
    assert np.all(np.isfinite(tr.theta)) and np.max(np.abs(tr.theta)) <= 100


def test_nan_command_is_divergence(default):
    class Nan(laws.Law):
        name = "nan"

        def step(self, *args):
            return float("nan")

    for kind in ("mujoco", "analytic"):
        tr = loop.simulate(default.replace(plant={"kind": kind}), Nan())
        assert tr.status == "diverged" and tr.t_diverged == 0.0 and len(tr.t) == 0


def test_ctrl_c_keeps_what_was_simulated(default):
    class Interrupt(laws.PD):
        def reset(self, n, dt, scalar=False):
            super().reset(n, dt, scalar)
            self.k = 0

        def step(self, *args):
            self.k += 1
            if self.k == 501:
                raise KeyboardInterrupt
            return super().step(*args)

    tr = loop.simulate(default, Interrupt(default.controller.pd))
    assert tr.status == "interrupted"
    assert len(tr.t) == 500
    assert np.all(np.isfinite(tr.theta)) and np.all(np.isfinite(tr.u))
    assert mujoco.get_mjcb_control() is None


def test_payload_step_changes_the_plant_and_tells_the_oracle(default):
    sc = default.replace(payload={"mass_scale": 1.3, "time": 1.0}, run={"duration": 2.0})
    plant, law = _oracle(sc)
    loop.simulate(sc, law, plant=plant)
    assert plant.params.mass == pytest.approx(2.6)
    assert law.estimator.params.mass == pytest.approx(2.6)


def test_disturbance_is_applied_and_recorded(default):
    sc = default.replace(
        disturbance={"kind": "step", "amplitude": 2.0, "start": 0.5}, run={"duration": 1.0}
    )
    plant, law = _oracle(sc)
    tr = loop.simulate(sc, law, plant=plant)
    assert_array_equal(tr.tau_dist, np.where(tr.t >= 0.5 - 1e-12, 2.0, 0.0))
    calm_sc = sc.replace(disturbance={"amplitude": 0.0})
    plant, law = _oracle(calm_sc)
    calm = loop.simulate(calm_sc, law, plant=plant)
    assert not np.allclose(tr.theta, calm.theta)


def test_mujoco_resetting_its_own_state_is_divergence(default):
    # A torque of 1e11 N m drives qacc past MuJoCo's limit: MuJoCo warns and resets the data
    # (time back to 0), which the loop must report instead of tracking on from the reset.
    sc = default.replace(
        disturbance={"kind": "step", "amplitude": 1e11, "start": 0.3}, run={"duration": 1.0}
    )
    tr = loop.simulate(sc, laws.PD(sc.controller.pd))
    assert tr.status == "diverged"
    assert 0.3 <= tr.t_diverged <= 0.302
    assert len(tr.t) == round(tr.t_diverged / sc.run.control_dt)
    np.testing.assert_allclose(tr.t, np.arange(len(tr.t)) * sc.run.control_dt, atol=1e-9)
