"""The one closed loop: accuracy, units, pairing, hold, divergence, determinism, clean-up."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.closed_loop import core as loop
from arm_control.closed_loop import metrics
from arm_control.closed_loop.arms import Arms
from arm_control.closed_loop.trace import Trace
from arm_control.control import ops
from arm_control.control.afsmc import AFSMC
from arm_control.control.estimators import ModelEstimator
from arm_control.control.law import Law
from arm_control.control.pd import PD
from arm_control.control.smc import Oracle
from arm_control.errors import OptionError, ScenarioError
from arm_control.experiments import factory
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant

# An arm nobody tuned for: another mass, length and damping, a motor of gear 2 whose
# ctrlrange +-3 gives 6 N m at the joint, its own names and its own 2 ms timestep.
GEARED = """
<mujoco model="geared">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="shoulder_link" pos="0 0 1">
      <joint name="elbow" type="hinge" axis="0 -1 0" damping="1.5"/>
      <inertial pos="0.25 0 0" mass="0.9" diaginertia="0.001 0.02 0.02"/>
      <geom name="bar" type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="0"/>
    </body>
  </worldbody>
  <actuator><motor name="drive" joint="elbow" gear="2" ctrlrange="-{limit} {limit}"/></actuator>
</mujoco>
"""


def _geared(tmp_path, limit=3.0, extra=""):
    (tmp_path / "geared.xml").write_text(GEARED.format(limit=limit))
    toml = tmp_path / "geared.toml"
    toml.write_text(
        f'name = "geared"\n[plant]\nmodel = "geared.xml"\n{extra}\n'
        "[initial]\ntheta = 0.5\n[reference]\namplitude = 0.6\n[run]\nduration = 4.0\n"
        "control_dt = 0.002\n"
    )
    return scenario.load(toml)


@pytest.fixture(scope="module")
def default():
    return scenario.load()


def _oracle(sc):
    plant = make_plant(sc)
    return plant, Oracle(sc.controller.oracle, plant.params)


def test_oracle_tracks_the_default_scenario(default):
    plant, law = _oracle(default)
    tr = loop.simulate(default, law, plant=plant)
    m = metrics.of_trace(tr)
    assert tr.status == "ok" and tr.reason is None
    assert len(tr.t) == 10_000 and tr.steps == 10_000
    assert m["rms_error_after_1s"] <= 0.05
    assert m["t_reach"] is not None and m["t_reach"] < 0.5
    # Saturation is real in the default run, and the applied torque respects it.
    assert 0.05 < m["saturation_fraction"] < 0.3
    assert np.max(np.abs(tr.u)) <= 11.0 + 1e-12
    assert np.max(np.abs(tr.v)) > 11.0


def test_the_trace_is_frozen_with_named_units(default):
    tr = loop.simulate(default.replace(run={"duration": 0.1}), PD(default.controller.pd))
    assert isinstance(tr, Trace) and set(Trace.UNITS) == set(Trace.CHANNELS)
    with pytest.raises(ValueError):
        tr.theta[0] = 1.0
    with pytest.raises(AttributeError):
        tr.status = "ok"  # type: ignore[misc]
    assert Trace.UNITS["u"].startswith("N m")


def test_afsmc_stays_in_a_tail_bound_and_within_umax(default):
    # A fast bound on the default AFSMC, on 3 s: the applied torque never exceeds umax and
    # the tracking error after 1 s stays small (the shipped network, the scenario's gains).
    sc = default.replace(run={"duration": 3.0})
    models = factory.Models.load(sc, ["afsmc"])
    tr = loop.simulate(sc, factory.build("afsmc", sc, models))
    late = tr.t >= 1.0
    assert tr.status == "ok"
    assert np.max(np.abs(tr.u)) <= sc.umax + 1e-9
    assert np.max(np.abs(tr.error[late])) < 0.05
    assert np.sqrt(np.mean(tr.s[late] ** 2)) < 0.5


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
        law = AFSMC(sc.controller.afsmc, ModelEstimator(plant.nominal, knows_saturation=True))
        traces.append(loop.simulate(sc, law, plant=plant))
    for name in Trace.CHANNELS:
        assert_array_equal(getattr(traces[0], name), getattr(traces[1], name))
    other = default.replace(sensor={"velocity_noise": 0.01}, run={"duration": 2.0, "seed": 8})
    plant = make_plant(other)
    law = AFSMC(other.controller.afsmc, ModelEstimator(plant.nominal, knows_saturation=True))
    assert not np.array_equal(loop.simulate(other, law, plant=plant).omega, traces[0].omega)


class _Counting(PD):
    """A PD law that counts its calls."""

    def reset(self, n, dt, o=ops.ARRAY):
        super().reset(n, dt, o)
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
    assert_allclose(np.diff(tr.t), 0.005, atol=1e-12)


def test_the_command_is_held_over_every_physics_step_of_a_tick(default):
    # Watch MuJoCo's ctrl and applied torque at every physics step, from a second callback
    # of the same process: the one the loop installs is chained in front of it.
    sc = default.replace(run={"duration": 0.2, "control_dt": 0.004})
    plant = make_plant(sc)
    seen = []
    law = PD(sc.controller.pd)
    inner = loop.make_control

    def spying(*args, **kw):
        control = inner(*args, **kw)

        def wrapped(k, t, theta, omega, acc):
            v = control(k, t, theta, omega, acc)
            seen.append(("tick", k))
            return v

        return wrapped

    ctrl_log = []
    old_step = mujoco.mj_step

    def step(m, d):
        old_step(m, d)
        ctrl_log.append(float(d.ctrl[0]))

    loop.make_control = spying
    mujoco_step, mujoco.mj_step = mujoco.mj_step, step
    try:
        tr = loop.simulate(sc, law, plant=plant)
    finally:
        loop.make_control = inner
        mujoco.mj_step = mujoco_step
    assert len(ctrl_log) == tr.steps == 200
    held = np.array(ctrl_log).reshape(50, 4)
    assert_array_equal(held, held[:, :1].repeat(4, axis=1))  # constant within each tick
    assert_array_equal(held[:, 0], np.clip(tr.v[:, 0], -11, 11))  # and it is the tick's command
    assert_array_equal(tr.u, np.clip(tr.v, -11, 11))


def test_a_geared_arm_reports_joint_torques_and_saturates_at_6(tmp_path):
    sc = _geared(tmp_path, limit=3.0)
    assert sc.umax == pytest.approx(6.0) and sc.arm.umax_source == "mjcf"
    assert sc.timestep == 0.002 and sc.arm.timestep_source == "mjcf"
    law = PD(sc.controller.pd)
    tr = loop.simulate(sc, law)
    m = metrics.of_trace(tr)
    assert tr.umax == pytest.approx(6.0)
    assert m["max_abs_u"] == pytest.approx(6.0)  # the joint limit, not the actuator's 3
    # Saturation is detected, judged in joint units (v beyond 6 N m, not beyond 3).
    assert m["saturation_fraction"] == np.mean(np.abs(tr.v) > 6.0) > 0
    assert m["saturation_fraction"] < np.mean(np.abs(tr.v) > 3.0)
    assert np.max(np.abs(tr.u)) <= 6.0 + 1e-12
    saturated = np.abs(tr.v) > 6.0
    assert_allclose(np.abs(tr.u[saturated]), 6.0, rtol=1e-12)


def test_an_arm_without_umax_in_its_scenario_runs_at_its_ctrlrange(tmp_path):
    sc = _geared(tmp_path, limit=2.5)  # gear 2: 5 N m at the joint
    tr = loop.simulate(sc, PD(sc.controller.pd))
    assert sc.umax == pytest.approx(5.0)
    assert metrics.of_trace(tr)["max_abs_u"] == pytest.approx(5.0)
    overridden = _geared(tmp_path, limit=2.5, extra="umax = 4.0")
    assert overridden.umax == 4.0 and overridden.arm.umax_source == "scenario"
    tr = loop.simulate(overridden, PD(overridden.controller.pd))
    assert metrics.of_trace(tr)["max_abs_u"] == pytest.approx(4.0)


def test_the_oracle_runs_on_the_geared_arm(tmp_path):
    sc = _geared(tmp_path, limit=3.0).replace(reference={"amplitude": 0.3})
    plant, law = _oracle(sc)
    tr = loop.simulate(sc, law, plant=plant)
    assert tr.status == "ok"
    # s = c e + e_dot starts at 8 x 0.5 rad/s and the switching gain K = 3 rad/s^2 takes
    # about 1.3 s to reach the surface; from 2.5 s on the arm is in the 0.01 rad band.
    assert np.max(np.abs(tr.error[tr.t >= 2.5])) < 0.01


def test_v_fa_sees_no_spurious_model_error_at_a_10_ms_tick(default):
    # With ten physics steps per tick, the acceleration paired with a prediction must be
    # that of the tick's first step; the nominal network then leaves v_FA nothing to do.
    sc = default.replace(run={"control_dt": 0.01})
    models = factory.Models.load(sc, ["afsmc", "nnsmc"])
    af = loop.simulate(sc, factory.build("afsmc", sc, models))
    nn = loop.simulate(sc, factory.build("nnsmc", sc, models))
    iae_af, iae_nn = metrics.of_trace(af)["iae"], metrics.of_trace(nn)["iae"]
    assert abs(iae_af - iae_nn) <= 1e-3 * iae_nn
    assert np.max(np.abs(af.v_fa)) < 0.05


def test_callback_is_removed_after_an_exception_in_the_law(default):
    class Boom(PD):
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


class _Push(Law):
    name = "push"

    def __init__(self, value):
        self.value = value

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
        # The value at every joint of every arm, in the shape of the run's numbers.
        return theta * 0.0 + self.value


def test_divergence_ends_the_run_with_its_time(default):
    sc = default.replace(plant={"umax": 1e4}, run={"duration": 10.0})
    tr = loop.simulate(sc, _Push(1e3))
    assert tr.status == "diverged" and tr.reason == loop.THETA_RULE
    assert 0 < tr.t_diverged < 10.0
    assert len(tr.t) == round(tr.t_diverged / sc.run.control_dt)
    assert np.all(np.isfinite(tr.theta)) and np.max(np.abs(tr.theta)) <= 100


@pytest.mark.parametrize("value", [math.nan, math.inf, 2e10])
def test_a_command_mujoco_would_reject_is_divergence(default, value):
    # MuJoCo zeroes |ctrl| > 1e10 with a warning; the loop must not report that run as ok.
    for kind in ("mujoco", "analytic"):
        tr = loop.simulate(default.replace(plant={"kind": kind}), _Push(value))
        assert tr.status == "diverged" and tr.t_diverged == 0.0 and len(tr.t) == 0
        assert tr.reason == loop.COMMAND_RULE


def test_ctrl_c_keeps_what_was_simulated(default):
    class Interrupt(PD):
        def reset(self, n, dt, o=ops.ARRAY):
            super().reset(n, dt, o)
            self.k = 0

        def step(self, *args):
            self.k += 1
            if self.k == 501:
                raise KeyboardInterrupt
            return super().step(*args)

    with pytest.raises(loop.Interrupted) as stop:
        loop.simulate(default, Interrupt(default.controller.pd))
    tr = stop.value.trace
    assert isinstance(stop.value, KeyboardInterrupt)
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
    assert_array_equal(tr.tau_dist[:, 0], np.where(tr.t >= 0.5 - 1e-12, 2.0, 0.0))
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
    tr = loop.simulate(sc, PD(sc.controller.pd))
    assert tr.status == "diverged"
    assert 0.3 <= tr.t_diverged <= 0.302
    assert len(tr.t) == round(tr.t_diverged / sc.run.control_dt)
    assert_allclose(tr.t, np.arange(len(tr.t)) * sc.run.control_dt, atol=1e-9)


def test_a_run_too_large_to_allocate_is_refused_before_it_starts(default):
    sc = default.replace(run={"duration": 1e9})
    with pytest.raises(OptionError, match="values"):
        loop.simulate(sc, PD(sc.controller.pd))


def test_a_run_of_no_tick_is_refused(default):
    with pytest.raises(ScenarioError, match="no tick"):
        default.replace(run={"duration": 0.0004})


def test_simulate_of_one_arm_of_a_batch(default):
    arms = Arms.of(default.replace(run={"duration": 0.3}))
    assert len(arms) == 1 and arms.subset([0]).theta0[0] == default.initial.theta
    with pytest.raises(ValueError, match="one arm"):
        loop.simulate(default, PD(default.controller.pd), arm=Arms(
            mass_scale=np.ones(2), damping_scale=np.ones(2), theta0=np.zeros(2),
            omega0=np.zeros(2), disturbances=((default.disturbance,),) * 2,
            noise_seeds=np.zeros(2, dtype=np.int64),
        ))  # fmt: skip


@pytest.mark.parametrize("integrator", ["Euler", "RK4", "implicit", "implicitfast"])
def test_law_runs_once_per_tick_with_one_physics_step_a_tick(default, integrator):
    # One physics step a tick: under Euler and the implicit integrators one mj_step runs a
    # whole stretch of ticks with the law in the callback; RK4 calls the callback at each
    # of its stages and is stepped tick by tick.
    sc = default.replace(run={"duration": 0.3})
    plant = make_plant(sc)
    plant.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    law = _Counting(sc.controller.pd)
    tr = loop.simulate(sc, law, plant=plant)
    assert law.calls == 300 == len(tr.t) and tr.steps == 300
    assert_array_equal(tr.u, np.clip(tr.v, -11, 11))


def test_the_recorded_clock_is_mujocos(default):
    # The chunked callback keeps MuJoCo's clock as MuJoCo does (time += timestep).
    sc = default.replace(run={"duration": 1.0})
    plant = make_plant(sc)
    tr = loop.simulate(sc, PD(sc.controller.pd), plant=plant)
    t, clock = 0.0, []
    for _ in range(len(tr.t)):
        clock.append(t)
        t += plant.timestep
    assert_array_equal(tr.t, clock)
    assert plant.data.time == t


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"disturbance": {"kind": "sine", "amplitude": 1.5, "omega": 3.0},
         "sensor": {"velocity_noise": 0.02}},
        {"payload": {"mass_scale": 1.4, "time": 0.6}, "run": {"control_dt": 0.004}},
    ],
)  # fmt: skip
@pytest.mark.parametrize("name", ["afsmc", "oracle", "nnsmc"])
def test_the_generated_float_step_gives_the_laws_own_trace(default, name, changes, monkeypatch):
    sc = default.replace(run={"duration": 1.5}).replace(**changes)
    models = factory.Models.load(sc, [name])
    fast = loop.simulate(sc, factory.build(name, sc, models))
    law = factory.build(name, sc, models)
    monkeypatch.setattr(type(law).__mro__[0], "specialise", False)
    own = loop.simulate(sc, law)
    assert "step" not in vars(law)
    for channel in Trace.CHANNELS:
        assert_array_equal(getattr(fast, channel), getattr(own, channel), err_msg=channel)


def test_a_stopped_run_leaves_the_arm_at_the_tick_it_stopped(default):
    # The arm spins past 100 rad; the callback keeps no exception, so MuJoCo steps on to
    # the end of the stretch, and the arm is put back as it was at that tick.
    sc = default.replace(plant={"umax": 1e4}, run={"duration": 5.0})
    plant = make_plant(sc)
    tr = loop.simulate(sc, _Push(1e3), plant=plant)
    assert tr.status == "diverged"
    assert plant.data.time == pytest.approx(tr.t_diverged, abs=1e-9)
    assert abs(plant.data.qpos[0]) > 100


def test_a_small_batch_steps_on_one_thread_and_a_large_one_on_each_core():
    from arm_control.closed_loop.engines import ARMS_PER_THREAD, batch_threads

    assert batch_threads(1, 4) == 1 and batch_threads(ARMS_PER_THREAD - 1, 4) == 1
    assert batch_threads(2 * ARMS_PER_THREAD, 4) == 2
    assert batch_threads(100 * ARMS_PER_THREAD, 4) == 4
    assert batch_threads(100 * ARMS_PER_THREAD, 1) == 1
    assert 1 <= batch_threads(100 * ARMS_PER_THREAD, 0)


def _lost_by_hand(error, dt):
    """The lost-arm rule tick by tick, as a reader would check it: a run of ticks beyond
    pi rad at one joint, counted until it lasts LOST_TIME."""
    e = np.abs(np.asarray(error, float).reshape(len(error), -1))
    hold = round(loop.LOST_TIME / dt)
    runs = np.zeros(e.shape[1], int)
    for k, row in enumerate(e):
        runs = np.where(row > loop.LOST_ERROR, runs + 1, 0)
        if (runs >= hold).any():
            return k
    return None


@pytest.mark.parametrize("seed", range(6))
def test_the_lost_tick_is_the_rule_counted_tick_by_tick(seed):
    rng = np.random.default_rng(seed)
    dt = rng.choice([0.001, 0.002, 0.01])
    n, ticks = int(rng.integers(1, 4)), int(rng.integers(10, 3000))
    # Stretches of large and small errors of random lengths, at random joints.
    e = rng.uniform(-1, 1, (ticks, n))
    for _ in range(int(rng.integers(0, 6))):
        a = int(rng.integers(0, ticks))
        e[a : a + int(rng.integers(1, 900)), rng.integers(0, n)] = rng.choice([-4.0, 4.0])
    assert loop.lost_tick(e, dt) == _lost_by_hand(e, dt)
    assert loop.lost_tick(e[:, 0], dt) == _lost_by_hand(e[:, 0], dt)


def test_an_arm_that_spins_away_from_its_reference_is_diverged_where_it_was_lost(default):
    # umax x 1.0 held at +11 N m against a gravity torque of at most 7.84 N m: the arm
    # turns over and over, far from sin t, yet never reaches 100 rad in 10 s.
    sc = default.replace(run={"duration": 10.0})
    tr = loop.simulate(sc, _Push(11.0))
    assert tr.status == "diverged" and tr.reason == loop.LOST_RULE
    beyond = np.flatnonzero(np.abs(tr.error) > math.pi)
    assert beyond.size and tr.t_diverged == pytest.approx(
        (beyond[0] + round(loop.LOST_TIME / sc.run.control_dt)) * sc.run.control_dt, abs=1e-9
    )
    assert len(tr.t) == round(tr.t_diverged / sc.run.control_dt)
    assert np.max(np.abs(tr.theta)) < 100
    # The same arm in a batch beside one that tracks: only the lost one is diverged, at the
    # same tick.
    arms = Arms.of(sc).subset([0, 0])
    bt = loop.run_batch(sc, _Push(np.array([[11.0], [-2.0]])), arms)
    assert bt.status[0] == "diverged" and bt.reason[0] == loop.LOST_RULE
    assert bt.arm(0).t_diverged == pytest.approx(tr.t_diverged, abs=1e-9)
    assert bt.status[1] == "ok" and np.max(np.abs(bt.arm(1).error)) < math.pi


def _bad_start(sc, theta=None, omega=None):
    """The scenario's arm with an initial state no scenario file may hold (the load
    refuses it), as an API caller can still build one."""
    import dataclasses

    arms = Arms.of(sc)
    if theta is not None:
        arms = dataclasses.replace(arms, theta0=np.full_like(arms.theta0, theta))
    if omega is not None:
        o = np.array(arms.omega0, dtype=float)
        o[:, -1] = omega
        arms = dataclasses.replace(arms, omega0=o)
    return arms


@pytest.mark.parametrize(
    ("where", "state"),
    [
        ("paper", {"omega": 1e300}),
        ("paper", {"theta": 1e20}),
        ("two_link", {"omega": 1e300}),  # omega = [0, 1e300]
    ],
)
def test_mujoco_resetting_the_start_is_divergence_at_t0(default, where, state):
    # MuJoCo resets a state past 1e10 in its first step, at t = 0, and the reset state's
    # clock matches tick 0's: the run used to be "diverged" at its end, its IAE taken
    # over the arm MuJoCo had put back at rest.
    from pathlib import Path

    if where == "paper":
        sc = default.replace(run={"duration": 0.5})
    else:
        root = Path(__file__).resolve().parents[1]
        sc = scenario.load(root / "scripts" / "scenarios" / "two_link.toml")
        sc = sc.replace(run={"duration": 0.5})
    arms = _bad_start(sc, **state)
    law = factory.build("pd", sc, factory.Models.load(sc, ["pd"]))
    tr = loop.simulate(sc, law, arm=arms)
    assert tr.status == "diverged" and tr.t_diverged == 0.0 and len(tr.t) == 0
    assert metrics.of_trace(tr)["iae"] is None
    batch = loop.run_batch(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])), arms)
    assert batch.status == ["diverged"] and int(batch.done[0]) == 0


@pytest.mark.parametrize(
    ("initial", "message"),
    [
        ({"omega": 1e300}, "omega is 1e+300 rad/s, which would carry the arm past"),
        ({"theta": 1e20}, "theta is 1e+20 rad, beyond the 100 rad"),
        ({"theta": -100.5}, "theta is -100.5 rad, beyond"),
        ({"omega": 2.1e5}, "at most 200000 rad/s"),
    ],
)
def test_a_start_no_run_can_begin_from_is_refused_at_load(default, initial, message):
    import re

    with pytest.raises(ScenarioError, match=re.escape(message)):
        default.replace(initial=initial)
    # The edge is a start a run can begin from.
    default.replace(initial={"theta": 100.0, "omega": 2e5})


@pytest.mark.parametrize("after", [0.3, 0.7])
def test_a_signal_from_outside_while_mujoco_steps_interrupts_the_run_and_never_diverges_it(
    default, after
):
    # A real SIGINT sent while mj_step runs: Python raises it as the control callback is
    # entered, before the callback's own try, where ctypes dropped it; the tick went
    # uncounted and the run was reported as diverged ("MuJoCo reset the simulation").
    import os
    import signal
    import threading

    sc = default.replace(run={"duration": 500.0})
    timer = threading.Timer(after, os.kill, (os.getpid(), signal.SIGINT))
    reports = []

    def started(_: float) -> None:
        # Sent once the loop runs (the first report comes after its first 100 ticks), so
        # that the signal lands while MuJoCo steps, whatever the run's set-up took.
        reports.append(1)
        if len(reports) == 1:
            timer.start()

    try:
        with pytest.raises(loop.Interrupted) as got:
            loop.simulate(sc, PD(sc.controller.pd), progress=started, progress_ticks=100)
    finally:
        timer.cancel()
    tr = got.value.trace
    assert tr.status == "interrupted" and tr.reason is None and 0 < len(tr.t) < 500_000
    assert_allclose(tr.t, np.arange(len(tr.t)) * sc.run.control_dt, atol=1e-9)


def test_the_lost_arm_rule_takes_a_run_of_no_tick():
    # A run cut before its first tick (Ctrl-C while afsmc_plan's planner was built) has an
    # empty error: "cannot reshape array of size 0" came out of the rule.
    for shape in [(0,), (0, 1), (0, 3), (5, 2)]:
        assert loop.lost_tick(np.zeros(shape), 0.001) is None


def test_the_collector_is_off_only_while_the_engine_steps(default):
    # The loop turns Python's cyclic collector off around each stretch of ticks, and on
    # again after it, also when the law raises; a collector already off stays off.
    import gc

    seen = []

    class Watching(PD):
        boom = False

        def step(self, *args):
            seen.append(gc.isenabled())
            if len(seen) == 50 and self.boom:
                raise RuntimeError("boom")
            return super().step(*args)

    sc = default.replace(run={"duration": 0.2})
    law = Watching(sc.controller.pd)
    assert gc.isenabled()
    loop.simulate(sc, law)
    assert seen and not any(seen) and gc.isenabled()
    law.boom = True
    seen.clear()
    with pytest.raises(RuntimeError, match="boom"):
        loop.simulate(sc, law)
    assert gc.isenabled()
    gc.disable()
    try:
        loop.simulate(sc, Watching(sc.controller.pd))
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_a_law_that_returns_one_array_changed_in_place_is_recorded_tick_by_tick(default):
    # A law on its own step may hand back the same array every tick, changed in place:
    # the record keeps each tick's numbers, not the array's last ones.
    class InPlace(Law):
        name = "in_place"

        def reset(self, n, dt, o=ops.ARRAY):
            super().reset(n, dt, o)
            self.out = np.zeros(n)
            self.k = 0

        def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
            self.k += 1
            self.out[...] = 0.001 * self.k
            self.s = self.out
            return self.out

    sc = default.replace(run={"duration": 0.05})
    tr = loop.simulate(sc, InPlace())
    want = 0.001 * np.arange(1, len(tr.t) + 1)[:, None]
    assert_array_equal(tr.v, want)
    assert_array_equal(tr.s, want)
