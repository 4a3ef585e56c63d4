"""The MPC on n joints: its prediction model is the identified network's equations (the
full input matrix), every motor's bound holds, it tracks, and a failed solve falls back on
the shifted plan; on arms nobody tuned too."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from arms import random_arm, random_scenario
from numpy.testing import assert_array_equal
from test_mpc import _FailingSolver

from arm_control import api
from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.metrics import of_trace
from arm_control.control import ops
from arm_control.control.gains import MPCGains
from arm_control.experiments import factory
from arm_control.identification.network import untrained_estimator
from arm_control.optimal import bound_n as bn
from arm_control.optimal.mpc import MPC, RigidModel, network_model
from arm_control.resources import SCENARIOS_DIR
from arm_control.scenario.arm import make_plant

TWO_LINK = SCENARIOS_DIR / "two_link.toml"
SHORT = MPCGains(horizon=0.2, rate=0.02, substeps=2)


@pytest.fixture(scope="module")
def two_link():
    sc = api.load_scenario(str(TWO_LINK), duration=0.5)
    sc = sc.replace(controller={"mpc": {"horizon": 0.4, "substeps": 2}})
    return sc, factory.Models.load(sc, ["mpc", "pd"])


@pytest.fixture(scope="module")
def random_three(tmp_path_factory):
    """A random 3-link arm (3D chain) and an untrained network of its state."""
    arm = random_arm(12, n=3, layout="chain3d")
    folder = tmp_path_factory.mktemp("arm")
    sc = api.load_scenario(str(random_scenario(arm, folder, duration=0.1)))
    return arm, sc, untrained_estimator(sc, seed=3)


def _dynamics(model, n):
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    f, G = model.dynamics(q, qd)
    return ca.Function("fg", [q, qd], [f, G])


@pytest.mark.parametrize("which", ["two_link", "random_three"])
def test_prediction_model_is_the_networks_own_equations(which, request):
    if which == "two_link":
        sc, models = request.getfixturevalue("two_link")
        est = models.network("trained")
    else:
        _, sc, est = request.getfixturevalue("random_three")
    n = est.joints
    fn = _dynamics(network_model(est), n)
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-1.5, 1.5, (20, n)), rng.uniform(-3, 3, (20, n))
    f_net, _ = est.fg(q, qd, ops.ARRAY)
    G_net = est.input_matrix(q, qd, ops.ARRAY)
    for k in range(len(q)):
        f, G = (np.asarray(x) for x in fn(q[k], qd[k]))
        # casadi's tanh against libm's: the last bits only.
        np.testing.assert_allclose(f.ravel(), f_net[k], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(G, G_net[k], rtol=1e-12, atol=1e-12)
        # The coupling is there: the network's input matrix is not diagonal.
        assert np.abs(G - np.diag(np.diag(G))).max() > 0


def test_bound_is_the_learned_level_within_each_motor(random_three):
    arm, _, est = random_three
    model = network_model(est, arm.umax)
    assert_array_equal(model.u_max, np.minimum(est.levels, arm.umax))
    assert model.joints == 3


def test_two_link_run_keeps_every_motor_within_its_limit_and_tracks(two_link):
    sc, models = two_link
    law = factory.build("mpc", sc, models)
    tr = simulate(sc, law)
    assert tr.status == "ok" and law.failures == 0
    bound = np.asarray(law.u_max)
    assert np.all(np.abs(tr.v) <= bound + 1e-12)
    assert np.all(bound <= np.asarray(sc.arm.umax_per_joint))
    # Held between solves: the command changes only at a solve's tick.
    ticks = law._ticks_per_solve  # noqa: SLF001
    changes = np.flatnonzero(np.any(np.diff(tr.v, axis=0) != 0, axis=1)) + 1
    assert np.all(changes % ticks == 0)
    assert len(law.solve_times) == round(sc.run.duration / sc.controller.mpc.rate)
    # Near the run's own physical limit, and never below it.
    limit = bn.of_scenario(sc).result.iae
    iae = of_trace(tr)["iae"]
    assert limit < iae < 1.25 * limit


def test_mpc_on_the_true_rigid_body_reaches_the_limit(two_link):
    # The MPC's own design (horizon, grid, Euler substeps) costs little: on the arm's true
    # rigid body it is within 3 % of the limit; what the network's MPC loses beyond that
    # is the network's.
    sc, _ = two_link
    law = MPC(RigidModel(make_plant(sc).model), sc.reference, sc.controller.mpc)
    tr = simulate(sc, law)
    limit = bn.of_scenario(sc).result.iae
    assert limit < of_trace(tr)["iae"] < 1.03 * limit


def test_failed_solve_falls_back_on_the_shifted_plan_on_n_joints(random_three):
    arm, sc, est = random_three
    law = MPC(network_model(est, arm.umax), sc.reference, SHORT)
    law.reset((1, 3), 0.01, ops.ARRAY)
    q, qd = np.zeros((1, 3)), np.zeros((1, 3))
    xd = np.zeros((1, 3))
    v0 = law.step(q, qd, qd, xd, xd, xd)
    plan = law.plan
    assert plan.shape == (10, 3) and v0.shape == (1, 3)
    assert_array_equal(v0[0], plan[0])
    assert np.all(np.abs(plan) <= np.asarray(law.u_max))
    law.step(q, qd, qd, xd, xd, xd)
    law._solver = _FailingSolver(law._solver)  # noqa: SLF001 - IPOPT failing on cue
    v1 = law.step(q, qd, qd, xd, xd, xd)
    assert law.failures == 1
    assert_array_equal(v1[0], plan[1])
    assert_array_equal(law.plan[:-1], plan[1:])


def test_reset_refuses_a_batch_or_another_arm(random_three):
    arm, sc, est = random_three
    law = MPC(network_model(est, arm.umax), sc.reference, SHORT)
    with pytest.raises(ValueError, match="one arm of its model's 3 joint"):
        law.reset((4, 3), 0.01, ops.ARRAY)
    with pytest.raises(ValueError, match="one arm of its model's 3 joint"):
        law.reset((1, 2), 0.01, ops.ARRAY)
    with pytest.raises(ValueError, match="one arm of its model's 3 joint"):
        law.reset(1, 0.01, ops.ARRAY)
