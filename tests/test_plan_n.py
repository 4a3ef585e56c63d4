"""afsmc_plan on n hinges: the n-joint MPC's problem on the network's coupled model, one
angle fit per joint, the n-joint AFSMC on the plan; on the shipped two-link arm and on a
random arm nobody tuned for."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from arms import random_arm, random_scenario
from cli_contract import check_ctrl_c_within_2_s
from numpy.testing import assert_allclose, assert_array_equal
from test_mpc import _FailingSolver

from arm_control import api
from arm_control.closed_loop.arms import Arms
from arm_control.closed_loop.core import simulate
from arm_control.control import ops
from arm_control.control.smc import guard_gain
from arm_control.experiments import factory, ladder, statistics
from arm_control.identification.network import untrained_estimator
from arm_control.optimal import mpc as mpc_mod
from arm_control.optimal.mpc import MPC, MPCGains, RigidModel, network_model
from arm_control.optimal.plan import AFSMCPlan
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import ArmParams
from arm_control.resources import SCENARIOS_DIR
from arm_control.scenario.arm import make_plant

TWO_LINK = SCENARIOS_DIR / "two_link.toml"
DURATION = 0.5  # s: short runs, so that each plan is small


def _with(sc, **changes):
    g = dataclasses.replace(sc.controller.afsmc_plan, **changes)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, afsmc_plan=g))


@pytest.fixture(scope="module")
def two_link():
    sc = api.load_scenario(str(TWO_LINK), duration=DURATION)
    return sc, factory.Models.load(sc, ["afsmc_plan"])


@pytest.fixture(scope="module")
def random_three(tmp_path_factory):
    """A random 3-link arm (a 3D chain, 2 ms ticks) and an untrained network of it: an arm
    and a model nobody tuned for."""
    arm = random_arm(12, n=3, layout="chain3d")
    folder = tmp_path_factory.mktemp("arm")
    sc = api.load_scenario(str(random_scenario(arm, folder, duration=0.3)))
    est = untrained_estimator(sc, seed=3)
    plant = make_plant(sc.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
    assert isinstance(plant, MujocoArm)
    return sc, factory.Models(None, "physical", trained=est, arm=plant)


def _offline_plan(law: AFSMCPlan, sc, theta0: np.ndarray) -> np.ndarray:
    """The offline plan the law makes at its first tick from the measured (theta0, 0)."""
    n = len(theta0)
    law.reset((1, n), sc.run.control_dt, ops.ARRAY)
    z = np.zeros((1, n))
    law.step(theta0.reshape(1, n), z, z, z, z, z)
    p = law.offline_plan
    return np.stack([p.theta, p.omega, p.acc, p.u])


def test_the_n_joint_plan_never_reads_the_true_plant_or_the_episode(two_link):
    """The plan built on two-link scenarios whose true arm, disturbance and payload differ,
    and on drawn episodes' arms, is bit for bit the nominal's; while a planner that did
    read the true arm (the MPC on each one's rigid body) plans differently on each, so a
    plan that read it would fail here."""
    base, models = two_link
    theta0 = np.array([0.1, 0.9])
    nominal_sc = ladder.variant(base, "nominal")
    nominal = _offline_plan(factory.build("afsmc_plan", nominal_sc, models), base, theta0)
    assert nominal.shape == (4, round(DURATION / base.run.control_dt) + 2, 2)
    assert np.isfinite(nominal[:, : round(DURATION / base.run.control_dt)]).all()

    def truth_plan(sc):
        # The MPC's problem on the true rigid body of the arm the run would drive.
        mpc = MPC(RigidModel(make_plant(sc).model), sc.reference,
                  MPCGains(horizon=0.2, rate=0.02, substeps=2))  # fmt: skip
        mpc.reset((1, 2), sc.run.control_dt, ops.ARRAY)
        mpc.solve(0.0, theta0, np.zeros(2))
        return mpc.plan

    # (The payload arrives mid-run, and the disturbance is no part of the arm's model.)
    mismatch = ladder.variant(base, "mismatch")
    assert np.abs(truth_plan(mismatch) - truth_plan(nominal_sc)).max() > 1e-3
    for name in ("mismatch", "disturbance", "payload"):
        sc = ladder.variant(base, name)
        assert_array_equal(_offline_plan(factory.build("afsmc_plan", sc, models), sc, theta0),
                           nominal, err_msg=name)  # fmt: skip
    # The law the statistics build for drawn episodes (their own arms, each link's mass
    # drawn, and disturbances handed to the factory) plans the same.
    sc = ladder.variant(base, "mismatch")
    eps = statistics.draw(sc, 3, seed=0)
    arms = eps.subset([1, 2]).arms(sc)
    assert not np.array_equal(arms.mass_scale[0], arms.mass_scale[1])
    law = factory.build("afsmc_plan", sc, models, arms=arms)
    assert not any(isinstance(v, ArmParams | Arms | MujocoArm) for v in vars(law).values())
    assert_array_equal(_offline_plan(law, sc, theta0), nominal)


def test_the_plan_starts_at_the_measured_state_under_each_motors_bound(two_link):
    sc, models = two_link
    theta0 = np.array([0.3, 0.5])
    law = factory.build("afsmc_plan", sc, models)
    plan = _offline_plan(law, sc, theta0)
    assert_array_equal(plan[0, 0], theta0)
    assert_array_equal(plan[1, 0], [0.0, 0.0])
    # Each joint's learned level within its motor (the n-joint MPC's bound), per joint.
    est = models.trained
    assert_array_equal(law.u_max, np.minimum(est.levels, sc.arm.umax_per_joint))
    assert np.all(np.nanmax(np.abs(plan[3]), axis=0) <= law.u_max)
    # The plan's acceleration is the network's coupled model under the planned torque,
    # K (f_hat + G_hat u) (K the implicit damping of the 1 ms Euler step), with G_hat's
    # off-diagonal entries: the other joint's torque moves each joint.
    k = 3
    q, qd = plan[0, k : k + 1], plan[1, k : k + 1]
    f, _ = est.fg(q, qd, ops.ARRAY)
    G = est.input_matrix(q, qd, ops.ARRAY)
    u = plan[3, k]
    kappa = law._planner.offline._kappa(np.r_[theta0, 0.0, 0.0], sc.run.control_dt)  # noqa: SLF001
    assert_allclose(plan[2, k], kappa @ (f[0] + G[0] @ u), rtol=1e-9, atol=1e-9)
    assert np.abs(plan[2, k] - kappa @ (f[0] + np.diag(G[0]) * u)).max() > 1e-3


@pytest.mark.parametrize(
    ("mode", "model"), [("offline", "sine"), ("receding", "sine"), ("receding", "v_fa")]
)
def test_runs_on_two_link_within_each_motor_and_deterministic(two_link, mode, model):
    # The angle fit's sines (the single hinge's estimate), and v_FA, two_link.toml's own.
    base, models = two_link
    sc = _with(ladder.variant(base, "disturbance"), mode=mode, disturbance_model=model)
    runs = []
    for _ in range(2):
        law = factory.build("afsmc_plan", sc, models)
        runs.append((simulate(sc, law), law))
    (a, law), (b, _) = runs
    assert a.status == "ok" and law.failures == 0
    assert a.u.shape == (round(DURATION / sc.run.control_dt), 2)
    assert np.all(np.max(np.abs(a.u), axis=0) <= np.asarray(sc.arm.umax_per_joint))
    assert_array_equal(a.u, b.u)
    assert_array_equal(a.theta, b.theta)
    if mode == "receding":
        assert len(law.plan_times) == 1 + round(DURATION / 0.1) - 1
    if mode == "receding" and model == "sine":
        # One offline plan, then one every 0.1 s after t = 0, each holding a disturbance
        # estimate per joint over its horizon, fitted one joint at a time.
        assert len(law.offsets) == len(law.plan_times) - 1
        horizon = round(sc.controller.afsmc_plan.horizon / sc.controller.afsmc_plan.rate)
        assert all(o.shape == (horizon, 2) for _, o in law.offsets)
        assert all(len(f) == 2 for _, f in law.fits)
        assert len(law.margins) == len(law.offsets) and law.margins[0].shape == (2,)
    # It tracks the plan: the tracking error against the plan stays small.
    n = len(a.t)
    assert np.max(np.abs(a.theta - law.plan.theta[:n])) < 0.1


def test_the_angle_fit_reads_the_coupled_prediction(two_link):
    """The decentralised inner law predicts with G_hat's diagonal; each joint's angle fit
    is fed f_hat + G_hat (v + phi_hat), the model the plan holds, so that what the other
    joint's torque does is not fitted as a disturbance."""
    sc, models = two_link
    sc = _with(sc, disturbance_model="sine")  # an angle fit (two_link.toml holds v_FA)
    built = factory.build("afsmc_plan", sc, models)
    law = AFSMCPlan(built.gains, sc.controller.afsmc, models.trained, sc.reference,
                    DURATION, u_max=built.u_max, step=built.step_s)  # fmt: skip
    assert not law.inner.coupled
    law.reset((1, 2), sc.run.control_dt, ops.ARRAY)
    theta, omega = np.array([[0.1, 0.9]]), np.array([[0.2, -0.4]])
    z = np.zeros((1, 2))
    v = law.step(theta, omega, z, z, z, z)
    est = models.trained
    f, g = est.fg(theta, omega, ops.ARRAY)
    applied = v + est.phi(theta, omega, v, ops.ARRAY)
    G = est.input_matrix(theta, omega, ops.ARRAY)
    expected = f[0] + G[0] @ applied[0]
    got = [fit.predicted[-1] for fit in law.angle_fits]
    assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
    diagonal = f[0] + guard_gain(g, sc.controller.afsmc.g_min, ops.ARRAY)[0] * applied[0]
    assert np.abs(np.asarray(got) - diagonal).max() > 1e-3


def test_the_inner_law_is_the_coupled_afsmc_and_the_decentralised_one_runs(two_link):
    sc, models = two_link
    base = factory.build("afsmc_plan", sc, models)
    assert base.inner.coupled
    law = AFSMCPlan(base.gains, sc.controller.afsmc, models.trained, sc.reference,
                    DURATION, u_max=base.u_max, step=base.step_s)  # fmt: skip
    tr = simulate(sc, law)
    assert tr.status == "ok" and not law.inner.coupled
    with pytest.raises(ValueError, match="coupled inner law needs n > 1"):
        AFSMCPlan(base.gains, sc.controller.afsmc, _OneJoint(), sc.reference, 1.0,
                  u_max=1.0, coupled=True)  # fmt: skip


class _OneJoint:
    joints = 1


def test_reset_refuses_a_batch_or_another_arm(two_link):
    sc, models = two_link
    law = factory.build("afsmc_plan", sc, models)
    for shape, o in (((4, 2), ops.ARRAY), ((1, 3), ops.ARRAY), (1, ops.ARRAY)):
        with pytest.raises(ValueError, match="of its network's 2 hinges on \\(1, n\\) arrays"):
            law.reset(shape, 0.001, o)


def test_on_a_random_arm_nobody_tuned_for(random_three):
    """A random 3-link arm, an untrained network: the plan within each motor's bound,
    the run within the motors, and no divergence."""
    sc, models = random_three
    law = factory.build("afsmc_plan", sc, models)
    tr = simulate(sc, law)
    assert tr.status in ("ok", "failed"), tr.reason  # never diverged
    assert tr.u.shape[1] == 3
    assert np.all(np.max(np.abs(tr.u), axis=0) <= np.asarray(sc.arm.umax_per_joint) + 1e-12)
    assert np.all(np.nanmax(np.abs(law.plan.u), axis=0) <= law.u_max)
    assert np.isfinite(tr.theta).all()
    assert len(law.plan_times) == 1 + math.ceil(0.3 / 0.1 - 1e-9) - 1
    # The offline plan solved (an untrained network's receding plans may stop at
    # max_iter: the run then says "failed", and the inner law tracks the last plan).
    assert law._planner.offline.failures == 0  # noqa: SLF001
    assert np.isfinite(law.plan.theta[: len(tr.t)]).all()


def test_a_first_plan_that_fails_leaves_the_inner_law_on_the_reference(two_link):
    """No plan has solved yet: nothing is rolled out, the inner AFSMC tracks x_d itself,
    and the run says its solves failed."""
    sc, models = two_link
    sc = _with(sc, mode="offline")
    law = factory.build("afsmc_plan", sc, models)
    law.reset((1, 2), sc.run.control_dt, ops.ARRAY)
    offline = law._planner.offline  # noqa: SLF001
    real = offline._solver  # noqa: SLF001
    offline._solver = _FailingSolver(real)  # noqa: SLF001
    try:
        tr = simulate(sc, law)
    finally:
        offline._solver = real  # noqa: SLF001 - the planner is cached for the process
    assert tr.status == "failed" and law.failures == 1
    assert np.isnan(law.plan.theta).all()
    assert np.isfinite(tr.theta).all()


def test_rollout_at_finer_substeps_is_the_same_euler_step_finer(two_link):
    """The n-joint plan's problem steps as the MPC does; its rollout at every tick is the
    same semi-implicit Euler at the tick, which converges on the problem's nodes."""
    sc, models = two_link
    mpc = MPC(network_model(models.trained, sc.arm.umax_per_joint), sc.reference,
              MPCGains(horizon=0.1, rate=0.01, substeps=1))  # fmt: skip
    u = np.array([[3.0, -1.0], [5.0, 0.5], [-2.0, 1.0], [0.0, 0.0], [1.0, 1.0]])
    th, om = np.array([0.1, 0.9]), np.array([0.2, -0.3])
    assert_array_equal(mpc.rollout(th, om, u, None, 1), mpc.rollout(th, om, u))
    nodes = mpc.predict(th, om, u)
    coarse = np.abs(mpc.rollout(th, om, u)[:, :4] - nodes).max()
    fine = mpc.rollout(th, om, u, None, 10)
    assert fine.shape == (51, 6)
    assert_array_equal(fine[0, :4], nodes[0])
    assert coarse < 1e-12
    # First order in the step: halving it about halves the distance to a fine rollout.
    finest = mpc.rollout(th, om, u, None, 40)[::40, :4]
    five = np.abs(mpc.rollout(th, om, u, None, 5)[::5, :4] - finest).max()
    ten = np.abs(fine[::10, :4] - finest).max()
    assert 0 < ten < 0.6 * five
    # Rolled out in pieces (so that a signal waits for one piece): the same steps, the
    # same bits.
    chunk, mpc_mod.ROLLOUT_CHUNK = mpc_mod.ROLLOUT_CHUNK, 7
    try:
        assert_array_equal(mpc.rollout(th, om, u, None, 10), fine)
    finally:
        mpc_mod.ROLLOUT_CHUNK = chunk


def test_simulate_json_on_two_link(tmp_path, capsys):
    from arm_control.cli import main as cli

    args = ["simulate", "--controller", "afsmc_plan", "--scenario", str(TWO_LINK),
            "--duration", "0.3", "--json", "-"]  # fmt: skip
    assert cli.main(args) == 0
    out = capsys.readouterr().out
    data = json.loads(out[out.index("{") :])
    assert data["status"] == "ok", data
    assert data["controller"] == "afsmc_plan"


@pytest.mark.parametrize("delay", [0.3, 2.0])
def test_ctrl_c_in_the_n_joint_plan_ends_simulate_within_2_s(tmp_path, delay):
    # The shipped two-link run of 10 s: the offline plan over the whole run (500 intervals
    # x 2 joints, over MX), then receding plans; IPOPT stops at its next iteration.
    check_ctrl_c_within_2_s(
        ["simulate", "--controller", "afsmc_plan", "--scenario", str(TWO_LINK)], tmp_path, delay
    )
