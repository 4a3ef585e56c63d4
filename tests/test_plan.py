"""Tests of afsmc_plan: the AFSMC tracking a plan made on the identified network."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest
from cli_contract import check_ctrl_c_within_2_s
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import simulate
from arm_control.control import ops
from arm_control.control.afsmc import AFSMCGains
from arm_control.control.estimators import ModelEstimator
from arm_control.experiments import factory, ladder, statistics
from arm_control.optimal import mpc as mpc_mod
from arm_control.optimal.mpc import MPC, MPCGains, _shift, network_model
from arm_control.optimal.plan import AFSMCPlan, AngleFit, PlanGains
from arm_control.plant.params import ArmParams
from arm_control.scenario import load
from arm_control.signals.reference import ReferenceSpec

DURATION = 1.0  # s: short runs, so that each plan is small


def _one(x):
    """One arm's (1, 1) number, as a law on one hinge takes it."""
    return np.full((1, 1), float(x))


@pytest.fixture(scope="module")
def base():
    return load().replace(run={"duration": DURATION})


@pytest.fixture(scope="module")
def models(base):
    return factory.Models.load(base, ["afsmc_plan"])


def _with(sc, **changes):
    g = dataclasses.replace(sc.controller.afsmc_plan, **changes)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, afsmc_plan=g))


def first_plan(sc, models, theta0: float) -> np.ndarray:
    """The offline plan the law makes at its first tick from the measured (theta0, 0)."""
    law = factory.build("afsmc_plan", sc, models)
    law.reset((1, 1), sc.run.control_dt, ops.ARRAY)
    law.step(*map(_one, (theta0, 0.0, 0.0, 0.0, 1.0, 0.0)))
    p = law.offline_plan
    return np.stack([p.theta[:, 0], p.omega[:, 0], p.acc[:, 0], p.u[:, 0]])


def test_gains_are_checked():
    with pytest.raises(ValueError, match="PlanGains.mode"):
        PlanGains(mode="online")
    with pytest.raises(ValueError, match="PlanGains.margin must"):
        PlanGains(margin=-1.0)
    with pytest.raises(ValueError, match="PlanGains.replan"):
        PlanGains(replan=0.015)
    with pytest.raises(ValueError, match="PlanGains.inner must be one of afsmc, default, own"):
        PlanGains(inner="paper")
    with pytest.raises(ValueError, match=r"PlanGains.inner_c\[1\] must be"):
        PlanGains(inner_c=(2.0, 0.0))
    with pytest.raises(ValueError, match="PlanGains.inner_K must be"):
        PlanGains(inner_K=-1.0)


def test_the_inner_law_runs_on_the_gains_the_plan_names(base, models):
    # "afsmc": the scenario's [controller.afsmc] (whatever tune wrote there); "default":
    # AFSMCGains' own, whatever the table holds.
    tuned = base.replace(controller={"afsmc": {"c": 4.5, "K": 40.0, "lambda_a": 900.0}})
    law = factory.build("afsmc_plan", tuned, models)
    assert law.inner.gains == tuned.controller.afsmc != AFSMCGains()
    plain = tuned.replace(controller={"afsmc_plan": {"inner": "default"}})
    assert factory.build("afsmc_plan", plain, models).inner.gains == AFSMCGains()
    # "own": the plan's inner_c, inner_K and inner_lambda_a, on [controller.afsmc]'s other
    # settings.
    mine = tuned.replace(
        controller={
            "afsmc": {"eps": 0.07},
            "afsmc_plan": {"inner": "own", "inner_c": 6.0, "inner_K": 11.0, "inner_lambda_a": 50.0},
        }
    )
    got = factory.build("afsmc_plan", mine, models).inner.gains
    assert (got.c, got.K, got.lambda_a, got.eps) == (6.0, 11.0, 50.0, 0.07)
    assert dataclasses.replace(got, c=4.5, K=40.0, lambda_a=900.0) == mine.controller.afsmc


def test_the_plan_never_reads_the_true_plant_or_the_episode(base, models):
    """The plan built on a scenario whose true arm, disturbance and payload differ, and on
    an episode's drawn arm, is bit for bit the nominal's: the planner sees the network,
    the reference, the duration and the measured state only."""
    theta0 = math.pi / 20
    nominal = first_plan(ladder.variant(base, "nominal"), models, theta0)
    assert np.isfinite(nominal[:, : round(DURATION / 0.001)]).all()
    for name in ("mismatch", "disturbance", "payload"):
        other = first_plan(ladder.variant(base, name), models, theta0)
        assert_array_equal(other, nominal)
    # And the law the statistics build for a drawn episode (its own truth and disturbance
    # handed to the factory) plans the same.
    sc = ladder.variant(base, "mismatch")
    eps = statistics.draw(sc, 2, seed=0)
    arms = eps.subset([1]).arms(sc)
    truth = arms.params(models.nominal, single=True)
    law = factory.build("afsmc_plan", sc, models, truth=truth, arms=arms)
    assert not any(isinstance(v, ArmParams) for v in vars(law).values())
    law.reset((1, 1), sc.run.control_dt, ops.ARRAY)
    law.step(*map(_one, (theta0, 0.0, 0.0, 0.0, 1.0, 0.0)))
    p = law.offline_plan
    assert_array_equal(np.stack([p.theta[:, 0], p.omega[:, 0], p.acc[:, 0], p.u[:, 0]]), nominal)


def test_the_plan_starts_at_the_measured_state(base, models):
    plan = first_plan(ladder.variant(base, "nominal"), models, 0.3)
    assert plan[0, 0] == 0.3 and plan[1, 0] == 0.0


@pytest.mark.parametrize("mode", ["offline", "receding"])
def test_runs_in_mujoco_within_umax_and_deterministic(base, models, mode):
    sc = _with(ladder.variant(base, "disturbance"), mode=mode)
    runs = [simulate(sc, factory.build("afsmc_plan", sc, models)) for _ in range(2)]
    a, b = runs
    assert a.status == "ok"
    umax = sc.arm.umax
    assert np.max(np.abs(a.u)) <= umax
    assert_array_equal(a.u, b.u)
    assert_array_equal(a.theta, b.theta)
    # It tracks: after the first half second the error is small against the reference's 1 rad.
    m = metrics.of_trace(a)
    assert m["iae"] < 0.1


def test_receding_replans_from_the_measurement(base, models):
    sc = _with(ladder.variant(base, "nominal"), mode="receding", replan=0.1)
    law = factory.build("afsmc_plan", sc, models)
    simulate(sc, law)
    # One offline plan, then one plan every 0.1 s after t = 0.
    assert len(law.plan_times) == 1 + round(DURATION / 0.1) - 1
    assert law.failures == 0
    assert np.nanmax(np.abs(law.plan.u)) <= models.trained.a


def test_no_batch_path(base, models):
    law = factory.build("afsmc_plan", base, models)
    with pytest.raises(ValueError, match="no batch path"):
        law.reset(4, 0.001, ops.ARRAY)
    with pytest.raises(ValueError, match="no batch path"):
        law.reset((4, 1), 0.001, ops.ARRAY)
    assert "afsmc_plan" in factory.LADDER and "afsmc_plan" not in factory.BATCHED


def test_statistics_run_it_one_episode_at_a_time(base, models):
    """Like the MPC, the statistics run it per episode on the single MuJoCo engine."""
    sc = ladder.variant(base, "nominal")
    recs = statistics.episode_records(sc, "afsmc_plan", models, 2, seed=0)
    alone = statistics.one_episode(sc, "afsmc_plan", models, statistics.draw(sc, 2, 0), 1)
    assert [r["episode"] for r in recs] == [0, 1]
    assert recs[1] == alone
    assert all(r["status"] == "ok" for r in recs)


def test_rollout_matches_the_prediction_and_adds_the_offset(models):
    mpc = MPC(network_model(models.trained), ReferenceSpec(), MPCGains(horizon=0.1, rate=0.02))
    u = np.linspace(-3.0, 9.0, 5)
    rows = mpc.rollout(0.2, 0.5, u)
    nodes = mpc.predict(0.2, 0.5, u)
    assert_allclose(rows[:: mpc.gains.substeps, :2], nodes, rtol=0, atol=1e-12)
    # An acceleration offset d is an acceleration: the first substep's rises by kappa d.
    d = np.full(5, 2.0)
    shifted = mpc.rollout(0.2, 0.5, u, d)
    kappa = float(mpc._kappa(np.array([0.2, 0.5]))[0, 0])
    assert_allclose(shifted[0, 2] - rows[0, 2], kappa * 2.0, rtol=1e-12)


def test_warm_start_shift_by_k_is_k_shifts_by_one():
    n = 6
    w = np.arange(4 * n + 2, dtype=float)
    twice = _shift(_shift(w, n), n)
    assert_array_equal(_shift(w, n, 2), twice)


def test_on_an_arm_nobody_tuned_for():
    """A 3 kg arm with a gear of 2, a +-7.5 ctrlrange (15 N m at the joint) and 2 ms ticks,
    planned on its own model: the plan within the joint limit, the arm on the plan, and
    back on the reference once the saturated start (sin t asks 15.8 N m) is past."""
    xml = """
    <mujoco model="heavy arm">
      <compiler angle="radian" autolimits="true"/>
      <option timestep="0.002" gravity="0 0 -9.8" integrator="Euler"/>
      <worldbody>
        <body name="link" pos="0 0 1">
          <joint name="elbow" type="hinge" axis="0 -1 0" damping="4"/>
          <inertial pos="0.4 0 0" mass="3" diaginertia="0.0001 0.16 0.16"/>
        </body>
      </worldbody>
      <actuator><motor name="m" joint="elbow" gear="2" ctrlrange="-7.5 7.5"/></actuator>
    </mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    params = ArmParams(mass=3.0, inertia=4 / 3 * 3 * 0.4**2, umax=15.0)
    ref = ReferenceSpec()
    dt = 0.002
    law = AFSMCPlan(PlanGains(rate=0.02, replan=0.1), AFSMCGains(), ModelEstimator(params), ref,
                    2.0, u_max=15.0)  # fmt: skip
    law.reset((1, 1), dt, ops.ARRAY)
    ticks = 1000
    err, off_plan = np.empty(ticks), np.empty(ticks)
    acc = 0.0
    for k in range(ticks):
        t = k * dt
        th, om = float(data.qpos[0]), float(data.qvel[0])
        err[k] = th - math.sin(t)
        v = law.step(*map(_one, (th, om, acc, math.sin(t), math.cos(t), -math.sin(t))))[0, 0]
        off_plan[k] = th - law.plan.theta[k, 0]
        data.ctrl[0] = np.clip(v, -15.0, 15.0) / 2.0
        mujoco.mj_step(model, data)
        acc = float(data.qacc[0])
    assert np.nanmax(np.abs(law.plan.u)) <= 15.0
    assert np.max(np.abs(off_plan)) < 0.02
    assert np.max(np.abs(err[-250:])) < 0.01


def test_the_scenario_file_holds_the_gains(tmp_path):
    assert load().controller.afsmc_plan == PlanGains()
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller.afsmc_plan]\nmode = "online"\n')
    with pytest.raises(Exception, match="mode"):
        load(bad)


def test_large_horizons_are_built_over_mx_and_one_problem_has_one_optimum_on_both(models):
    # The offline plan's 1000 intervals x 10 substeps expanded into one SX graph took
    # nlpsol 8 to 20 s, in C, where no signal is handled; over MX the map stays one node.
    model, ref = network_model(models.trained), ReferenceSpec()
    small = MPCGains(horizon=0.2, rate=0.02, substeps=4)
    assert MPC(model, ref, small)._symbolic == "SX"
    assert MPC(model, ref, MPCGains(horizon=1.2, rate=0.01, substeps=10))._symbolic == "MX"
    sx = MPC(model, ref, small)
    limit, mpc_mod.SX_NODES = mpc_mod.SX_NODES, 0
    try:
        mx = MPC(model, ref, small)
    finally:
        mpc_mod.SX_NODES = limit
    assert mx._symbolic == "MX"
    for law in (sx, mx):
        law.reset((1, 1), 0.001)
        assert law.solve(0.0, 0.1, -0.2)
    assert_allclose(mx.plan, sx.plan, rtol=0, atol=1e-6)


@pytest.mark.parametrize("delay", [0.25, 0.6])
def test_ctrl_c_while_the_offline_planner_is_built_ends_simulate_within_2_s(tmp_path, delay):
    # The default 10 s run: right after the header the planner is built, the offline plan
    # of 1000 intervals x 10 substeps first. Expanded over SX, nlpsol spent 8 to 20 s in C
    # (after a first part that casadi polls signals in): both delays waited 9 s for it.
    # Now either lands in the build or in the solves after it, which IPOPT stops.
    check_ctrl_c_within_2_s(["simulate", "--controller", "afsmc_plan"], tmp_path, delay)


def test_compare_runs_afsmc_plan_only_when_named():
    # Opt-in: its plans doubled the default comparison's time; the ladder keeps it.
    import argparse

    from arm_control.cli import compare as compare_cli
    from arm_control.experiments.compare import CompareOptions

    assert "afsmc_plan" not in CompareOptions().controllers
    assert set(CompareOptions().controllers) == set(factory.LADDER) - {"afsmc_plan"}
    p = argparse.ArgumentParser()
    compare_cli.configure(p)
    assert compare_cli.options(p.parse_args([])).options.controllers == factory.COMPARED
    named = compare_cli.options(p.parse_args(["--controllers", "afsmc,afsmc_plan"]))
    assert named.options.controllers == ("afsmc", "afsmc_plan")


def _fed_fit(d, ticks: int, *, sines: int, window: float = 2.0, dt: float = 0.001) -> AngleFit:
    """An AngleFit fed the angles of an arm whose acceleration is a known prediction
    (3 sin 5t rad/s^2, standing for the inner law's) plus the disturbance d(t), stepped as
    MuJoCo steps (semi-implicit Euler)."""
    fit = AngleFit(dt, window, sines, stride=5)
    theta, omega = 0.1, 0.3
    for k in range(ticks):
        t = k * dt
        fit.push_angle(theta)
        p = 3.0 * math.sin(5.0 * t)
        fit.push_prediction(p)
        omega += dt * (p + d(t + dt / 2))
        theta += dt * omega
    fit.push_angle(theta)
    return fit


def test_the_angle_fit_finds_a_constant_disturbance_exactly():
    for sines in (0, 2):
        c, w, a, b = _fed_fit(lambda t: 0.7, 3000, sines=sines).fit()
        assert c == pytest.approx(0.7, abs=1e-9)
        assert len(w) == 0  # no sine removes a fifth of a residual that is already none


def test_the_angle_fit_predicts_two_sines_from_the_angle_alone():
    def d(t):
        return 0.4 + 1.5 * np.sin(3.0 * t) + 0.8 * np.sin(1.9 * t + 0.5)

    fit = _fed_fit(d, 4000, sines=2)
    _, w, _, _ = fit.fit()
    assert sorted(w) == pytest.approx([1.9, 3.0], rel=0.08)
    ahead = 4.0 + np.arange(0.0, 1.5, 0.01)  # the receding plan's horizon
    err = fit.predict(ahead) - d(ahead)
    held = d(4.0) - d(ahead)  # what holding today's value would get wrong
    assert np.sqrt(np.mean(err**2)) < 0.15 * np.sqrt(np.mean(held**2))
    # With no sine allowed, it is the window's mean: it cannot predict.
    flat = _fed_fit(d, 4000, sines=0)
    assert np.sqrt(np.mean((flat.predict(ahead) - d(ahead)) ** 2)) > 0.5


def test_velocity_noise_does_not_reach_the_plans_disturbance_estimate(base, models):
    """Under the noise scenario (0.01 rad/s RMS on omega, the acceleration differenced from
    it) the AFSMC's v_FA swings by rad/s^2, and the plan's estimate, fitted on the angle,
    stays near the network's own small error."""
    sc = ladder.variant(base, "noise")
    law = factory.build("afsmc_plan", sc, models)
    tr = simulate(sc, law)
    assert law.gains.disturbance_model == "sine" and law.fits
    half = tr.t > 0.3
    assert np.max(np.abs(tr.v_fa[half])) > 0.5
    held = np.concatenate([o for _, o in law.offsets])
    assert len(law.offsets) == len(law.plan_times) - 1  # every receding plan held one
    assert np.max(np.abs(held)) < 0.1


def test_disturbance_model_gains_are_checked():
    with pytest.raises(ValueError, match="PlanGains.disturbance_model"):
        PlanGains(disturbance_model="kalman")
    with pytest.raises(ValueError, match="PlanGains.disturbance_sines"):
        PlanGains(disturbance_sines=5)
    with pytest.raises(ValueError, match="PlanGains.disturbance_window"):
        PlanGains(disturbance_window=0.0)


def test_the_angle_fit_tells_a_wrong_mass_and_damping_from_a_disturbance():
    """An arm whose control term is 20% stronger than the model's and whose damping adds
    -0.5 omega rad/s^2, under 1.5 sin 3t: the fit finds all three from the angle."""
    dt = 0.001
    fit = AngleFit(dt, 2.0, 2, stride=5, floor=0.1, gains_too=True)
    theta, omega = 0.1, 0.3
    for k in range(4000):
        t = k * dt
        fit.push_angle(theta)
        control = 8.0 * math.sin(t) + 2.0 * math.sin(7.0 * t)
        p = control - 3.0 * math.sin(theta)
        fit.push_prediction(p, control)
        omega += dt * (p + 0.2 * control - 0.5 * omega + 1.5 * math.sin(3.0 * (t + dt / 2)))
        theta += dt * omega
    fit.push_angle(theta)
    c, w, a, b = fit.fit()
    assert fit.gain == pytest.approx(0.2, rel=0.05)
    assert fit.damping == pytest.approx(-0.5, rel=0.05)
    main = int(np.argmax(np.hypot(a, b)))
    assert w[main] == pytest.approx(3.0, rel=0.03)
    assert np.hypot(a[main], b[main]) == pytest.approx(1.5, rel=0.05)
    # Without the two columns the same angles read as a disturbance that is not there.
    plain = AngleFit(dt, 2.0, 2, stride=5, floor=0.1)
    plain.theta, plain.predicted = fit.theta, fit.predicted
    c0, *_ = plain.fit()
    assert abs(c0) > 10 * abs(c)
