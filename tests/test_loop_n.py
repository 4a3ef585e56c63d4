"""The closed loop on n hinges: simulate and run_batch on the shipped two- and seven-link
arms and on random arms nobody tuned; the batch against each arm alone, the shapes, the
metrics per joint, the payload on the last link, and the refusals of single-hinge-only
parts."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control import scenario
from arm_control.closed_loop import core, metrics
from arm_control.closed_loop.arms import Arms
from arm_control.control import ops
from arm_control.control.afsmc import AFSMC, AFSMCGains
from arm_control.control.estimators import RigidBodyEstimator
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.resources import SCENARIOS_DIR
from tests.arms import random_arm

BASE = scenario.load().replace(plant={"umax": None}, run={"duration": 0.3})
LAWS = ("pd", "smc", "oracle")


def _scene(model, **run):
    return BASE.replace(plant={"model": str(model)}, run={"duration": 0.3, **run})


def _arms(n, B, seed=0, disturbance=None):
    rng = np.random.default_rng(seed)
    return Arms(
        mass_scale=rng.uniform(0.8, 1.2, (B, n)),
        damping_scale=rng.uniform(0.7, 1.3, (B, n)),
        theta0=rng.uniform(-0.2, 0.2, (B, n)),
        omega0=rng.uniform(-0.1, 0.1, (B, n)),
        disturbances=((disturbance or BASE.disturbance,),) * B,
        noise_seeds=np.arange(B),
    )


def _law(name, sc, arms):
    models = factory.Models.load(sc, [name])
    return factory.build(name, sc, models, arms=arms)


def _batch_is_each_arm_alone(sc, name, arms):
    bt = core.run_batch(sc, _law(name, sc, arms), arms, ops=ops.ARRAY, full=True)
    n = arms.joints
    assert bt.theta.shape == (sc.ticks, len(arms), n)
    for b in range(len(arms)):
        one = arms.subset([b])
        alone = core.simulate(sc, _law(name, sc, one), arm=one)
        mine = bt.arm(b)
        assert alone.status == mine.status == "ok"
        assert alone.theta.shape == (sc.ticks, n)
        # The same law on the same numbers, stepped by MuJoCo one arm or B at a time.
        for ch in ("theta", "omega", "v", "u", "s", "f_hat", "g_hat"):
            assert_array_equal(getattr(mine, ch), getattr(alone, ch), err_msg=ch)
    return bt


@pytest.mark.parametrize("name", LAWS)
def test_the_two_link_arm_batch_is_each_arm_alone(name):
    sc = _scene("two_link_scene.xml")
    _batch_is_each_arm_alone(sc, name, _arms(2, 3))


@pytest.mark.parametrize("name", LAWS)
def test_the_seven_link_arm_batch_is_each_arm_alone(name):
    sc = _scene("seven_link_scene.xml", duration=0.1)
    _batch_is_each_arm_alone(sc, name, _arms(7, 2, seed=1))


@pytest.mark.parametrize("seed", [2, 5, 11])
def test_random_arms_run_and_batch_as_alone(tmp_path, seed):
    arm = random_arm(seed, n=int(2 + seed % 5))
    sc = _scene(arm.write(tmp_path), duration=0.05)
    for name in LAWS:
        _batch_is_each_arm_alone(sc, name, _arms(arm.n, 2, seed=seed))


def test_a_disturbance_and_substeps_on_n_hinges(tmp_path):
    arm = random_arm(3, n=3)
    path = arm.write(tmp_path)
    timestep = MujocoArm(path).timestep
    dist = BASE.disturbance.__class__(kind="sine", amplitude=0.5, omega=3.0)
    sc = _scene(path, duration=0.05, control_dt=2 * timestep)
    sc = sc.replace(disturbance=dist)
    bt = _batch_is_each_arm_alone(sc, "oracle", _arms(3, 2, disturbance=dist))
    assert sc.steps_per_tick == 2 and bt.physics_steps == 2 * sc.ticks


def test_the_same_seed_gives_the_same_bits():
    sc = _scene("two_link_scene.xml")
    runs = [core.simulate(sc, _law("smc", sc, None)) for _ in range(2)]
    for ch in ("theta", "u", "v"):
        assert_array_equal(getattr(runs[0], ch), getattr(runs[1], ch))


def test_the_metrics_are_per_joint_and_summed_or_worst():
    sc = _scene("two_link_scene.xml")
    tr = core.simulate(sc, _law("pd", sc, None))
    joints = metrics.of_trace_per_joint(tr)
    assert len(joints) == 2
    whole = metrics.of_trace(tr)
    assert whole["iae"] == pytest.approx(joints[0]["iae"] + joints[1]["iae"], rel=1e-15)
    assert whole["max_abs_u"] == max(j["max_abs_u"] for j in joints)
    # Each joint is judged on its own column, against its own saturation.
    e = tr.error[:, 1]
    assert joints[1]["iae"] == pytest.approx(float(np.sum(np.abs(e)) * sc.run.control_dt))
    assert list(tr.umax) == [14.0, 3.0]
    assert joints[1]["max_abs_u"] <= 3.0 + 1e-12


def test_a_payload_lands_on_the_last_link_and_the_oracle_is_told():
    sc = _scene("two_link_scene.xml").replace(payload={"time": 0.1, "mass_scale": 1.5})
    arms = _arms(2, 2, seed=4)
    law = _law("oracle", sc, arms)
    seen = []
    inner = law.on_plant_change

    def spy(after):
        seen.append(np.array(after))
        inner(after)

    law.on_plant_change = spy  # type: ignore[method-assign]
    bt = _batch_is_each_arm_alone(sc, "oracle", arms)
    assert bt.status == ["ok", "ok"]
    core.run_batch(sc, law, arms, ops=ops.ARRAY)
    want = arms.mass_scale.copy()
    want[:, -1] *= 1.5
    assert_array_equal(seen[0], want)


def test_afsmc_on_a_model_estimator_runs_per_joint_and_coupled():
    sc = _scene("two_link_scene.xml")
    arm = MujocoArm(sc.model_path)
    for coupled in (False, True):
        est = RigidBodyEstimator.of_arm(arm, knows_saturation=True)
        tr = core.simulate(sc, AFSMC(AFSMCGains(), est, coupled=coupled))
        assert tr.status == "ok" and tr.v_fa.shape == (sc.ticks, 2)
        assert np.all(np.isfinite(tr.v_fa[1:]))


def test_a_network_law_on_n_hinges_without_its_network_is_one_line():
    sc = _scene("two_link_scene.xml")
    with pytest.raises(OptionError, match="the trained network was not loaded"):
        models = factory.Models(None, "physical", arm=MujocoArm(sc.model_path))
        factory.build("mpc", sc, models)


def test_a_single_hinge_batch_has_one_joint_column():
    sc = BASE.replace(run={"duration": 0.05})
    arms = Arms.of(sc)
    assert arms.theta0.shape == (1, 1)
    bt = core.run_batch(sc, _law("pd", sc, arms), arms, ops=ops.ARRAY)
    tr = core.simulate(sc, _law("pd", sc, arms))
    assert bt.theta.shape == (sc.ticks, 1, 1) and tr.theta.shape == (sc.ticks, 1)
    assert_array_equal(bt.arm(0).theta, tr.theta)


def test_simulate_json_of_an_n_hinge_arm_has_each_joint(tmp_path, capsys):
    import json

    from arm_control.cli import main as cli

    toml = tmp_path / "two.toml"
    toml.write_text('name = "two"\n[plant]\nmodel = "two_link_scene.xml"\n[run]\nduration = 0.2\n')
    j = tmp_path / "r.json"
    code = cli.main(["simulate", "--scenario", str(toml), "--controller", "smc", "--json", str(j)])
    capsys.readouterr()
    assert code == 0
    r = json.loads(j.read_text())
    assert r["n_joints"] == 2 and r["joints"] == ["shoulder", "elbow"]
    assert r["umax_per_joint"] == [14.0, 3.0]
    per = r["metrics_per_joint"]
    assert set(per) == set(metrics.METRIC_KEYS) and all(len(v) == 2 for v in per.values())
    assert r["metrics"]["iae"] == pytest.approx(sum(per["iae"]), rel=1e-15)
    assert r["metrics"]["max_abs_u"] == max(per["max_abs_u"])


def test_simulate_json_of_the_single_hinge_reads_as_before(tmp_path, capsys):
    import json

    from arm_control.cli import main as cli

    j = tmp_path / "r.json"
    code = cli.main(["simulate", "--controller", "pd", "--duration", "0.2", "--json", str(j)])
    capsys.readouterr()
    assert code == 0
    r = json.loads(j.read_text())
    assert r["n_joints"] == 1 and r["umax"] == 11.0 and r["umax_per_joint"] == [11.0]
    assert {k: [v] for k, v in r["metrics"].items()} == r["metrics_per_joint"]


def test_episodes_of_an_n_hinge_arm_draw_each_link_and_joint():
    from arm_control.experiments import episodes

    sc = scenario.load(SCENARIOS_DIR / "two_link.toml").replace(run={"duration": 0.05})
    eps = episodes.draw(sc, 6, seed=3, family="randomised")
    assert eps.mass_scale.shape == eps.damping_scale.shape == eps.theta0.shape == (6, 2)
    assert np.all((eps.mass_scale >= 0.8) & (eps.mass_scale <= 1.2))
    assert len(np.unique(eps.mass_scale)) == 12  # each link its own draw
    # Episode i depends on the seed and i alone.
    more = episodes.draw(sc, 9, seed=3, family="randomised")
    assert_array_equal(more.mass_scale[:6], eps.mass_scale)
    assert_array_equal(more.theta0[:6], eps.theta0)
    assert isinstance(eps.params(0)["mass_scale"], list)
    arms = eps.subset(slice(0, 2)).arms(sc)
    assert arms.joints == 2 and arms.omega0.shape == (2, 2)
    _batch_is_each_arm_alone(sc, "smc", arms)


def test_every_law_builds_on_an_n_hinge_arm():
    # afsmc_plan, the last law that was one hinge's only, runs on n (tests/test_plan_n.py).
    assert factory.JOINT_LAWS == factory.CONTROLLERS


def test_a_sweep_of_an_n_hinge_arm_runs_and_resumes(tmp_path, capsys):
    from arm_control.cli import main as cli

    args = [
        "sweep", "--scenario", str(SCENARIOS_DIR / "two_link.toml"), "--controllers",
        "pd,oracle", "--n", "3", "--duration", "0.05", "--out", str(tmp_path / "s.jsonl"),
        "--json", str(tmp_path / "s.json"), "--quiet",
    ]  # fmt: skip
    assert cli.main(args) == 0
    first = (tmp_path / "s.jsonl").read_text()
    assert '"mass_scale": [' in first  # each link's own scale
    # The records written per joint are read back: a resume has nothing left to run.
    assert cli.main([*args, "--resume"]) == 0
    assert "nothing to run" in capsys.readouterr().out


def test_the_network_laws_of_an_n_hinge_arm_run_on_its_estimator():
    # Any estimator of the (B, n) contract serves: here the arm's own rigid body.
    sc = _scene("two_link_scene.xml", duration=0.05)
    arm = MujocoArm(sc.model_path)
    est = RigidBodyEstimator.of_arm(arm, knows_saturation=True)
    models = factory.Models(None, "physical", trained=est, untrained=est, arm=arm)
    arms = _arms(2, 2, seed=6)
    for name in ("nnsmc", "afsmc", "nnsmc_no_de"):
        law = factory.build(name, sc, models, arms=arms)
        assert isinstance(law, AFSMC) and law.gains.fuzzy == (name == "afsmc")
        bt = core.run_batch(sc, law, arms, ops=ops.ARRAY, full=True)
        for b in range(2):
            one = arms.subset([b])
            alone = core.simulate(sc, factory.build(name, sc, models, arms=one), arm=one)
            assert_array_equal(bt.arm(b).theta, alone.theta)
            assert_array_equal(bt.arm(b).v_fa, alone.v_fa)


def test_the_aggregate_of_joint_metrics_sums_the_integrals_and_takes_the_worst():
    a = {k: 1.0 for k in metrics.METRIC_KEYS}
    b = {k: 2.0 for k in metrics.METRIC_KEYS}
    b["t_settle"] = None  # joint 1 never settles: the arm does not
    agg = metrics.aggregate([a, b])
    for k in metrics.SUMMED:
        assert agg[k] == 3.0
    assert agg["t_reach"] == agg["max_abs_u"] == agg["rms_error_after_1s"] == 2.0
    assert agg["t_settle"] is None
    assert metrics.aggregate([a]) == a
    assert metrics.transpose([a, b])["t_settle"] == [1.0, None]
