"""The speed figures of `arm-control bench`: what each one measures, on tiny runs."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_array_equal

from arm_control import bench
from arm_control.closed_loop import engines
from arm_control.closed_loop.arms import plan
from arm_control.experiments import episodes
from arm_control.scenario import spec as scenario


@pytest.fixture(scope="module")
def tiny():
    return scenario.load().replace(run={"duration": 0.1})


def test_the_breakdown_names_every_part_and_adds_them_up(tiny):
    b = bench.breakdown(tiny, repeats=1)
    assert set(b) == {*bench.BREAKDOWN_PARTS, "parts", "total", "unexplained"}
    assert all(math.isfinite(v) for v in b.values())
    assert b["mj_step"] > 0 and b["law"] > 0 and b["recording"] > 0 and b["total"] > 0


def test_the_sweep_is_divided_by_rollouts_floor_on_the_same_arms(tiny, monkeypatch):
    from mujoco import rollout

    seen = []
    real = rollout.rollout

    def spy(models, datas, state, control, **kw):
        seen.append((len(models), len(datas), state.shape, control.shape))
        return real(models, datas, state, control, **kw)

    monkeypatch.setattr(rollout, "rollout", spy)
    r = bench.sweep_and_floor(tiny, repeats=1, arms=4, duration=0.05, threads=1)
    assert set(r) == {
        "sweep_us_per_arm_step", "rollout_us_per_arm_step", "sweep_over_rollout_floor",
        "sweep_threads", "sweep_arms",
    }  # fmt: skip
    # With one repeat the ratio is that repeat's: the sweep's figure over rollout's.
    assert r["sweep_over_rollout_floor"] == pytest.approx(
        r["sweep_us_per_arm_step"] / r["rollout_us_per_arm_step"]
    )
    assert r["sweep_threads"] == 1.0 and r["sweep_arms"] == 4.0
    # A warm-up and a repeat, each on the 4 arms' own models and initial states, one
    # MjData per thread, a control for each of the 50 physics steps.
    assert len(seen) == 2 and seen[0] == seen[1]
    models, datas, state, control = seen[0]
    assert (models, datas, state[0], control) == (4, 1, 4, (4, 50, 1))


def test_rollouts_arms_are_the_batchs_arms(tiny):
    # The floor runs each arm's own model: the masses, inertias and damping the batch
    # engine gives it, and its initial state.
    sc = tiny
    arms = episodes.draw(sc, 5, seed=2).arms(sc)
    models, state, gear = bench._rollout_models(sc, arms)
    engine = engines.batch(sc, plan(sc, arms), arms, None, None, 1, None)
    mass = engine.batch.expand("body_mass")
    inertia = engine.batch.expand("body_inertia")
    damping = engine.batch.expand("dof_damping")
    for b, m in enumerate(models):
        assert_array_equal(m.body_mass, mass[b])
        assert_array_equal(m.body_inertia, inertia[b])
        assert_array_equal(m.dof_damping, damping[b])
    arm = engine.arm
    assert_array_equal(state[:, 1 + arm.qpos_adr], arms.theta0[:, 0])
    assert gear == arm.gear


def test_the_table_holds_the_targets_and_the_breakdown():
    rows = {key: (floor, ok) for key, _, floor, ok in bench.ROWS}
    assert rows["loop_overhead_ratio"][0] == "<= 3.5 (aim 3)"
    assert rows["loop_overhead_ratio"][1](3.5) and not rows["loop_overhead_ratio"][1](3.51)
    assert rows["sweep_over_rollout_floor"][0] == "<= 1.5"
    assert rows["sweep_over_rollout_floor"][1](1.5)
    assert not rows["sweep_over_rollout_floor"][1](1.6)
    r = {
        "machine": {"cpu": "x", "cores": 2, "python": "3", "mujoco": "4"},
        "repeats": 5,
        "loop_overhead_ratio": 3.2,
        "sweep_over_rollout_floor": 1.7,
        "breakdown_us": {k: 1.0 for k in (*bench.BREAKDOWN_PARTS, "unexplained", "total")},
    }
    text = bench.markdown(r)
    assert "| loop / mj_step (`loop_overhead_ratio`) | 3.2 | <= 3.5 (aim 3) | yes |" in text
    assert "(`sweep_over_rollout_floor`) | 1.7 | <= 1.5 | **no** |" in text
    for key in bench.BREAKDOWN_PARTS:
        assert f"| {key} | 1 |" in text


def test_the_n_hinge_floor_runs_the_batchs_own_arms_and_the_figures_are_measured():
    # The n-hinge floor's models (RigidBodyEstimator.of_arm) are the batch engine's arms.
    from arm_control.control.estimators import RigidBodyEstimator
    from arm_control.scenario.arm import make_plant

    sc = scenario.load().replace(plant={"model": bench.JOINT_MODELS[2], "umax": None})
    sc = sc.replace(run={"duration": 0.02})
    arms = bench._joint_arms(2, 3, seed=1)
    engine = engines.batch(sc, plan(sc, arms), arms, None, None, 1, None)
    own = RigidBodyEstimator.of_arm(make_plant(sc), arms.mass_scale, arms.damping_scale)
    for b, m in enumerate(own.models):
        assert_array_equal(m.body_mass, engine.batch.expand("body_mass")[b])
        assert_array_equal(m.body_inertia, engine.batch.expand("body_inertia")[b])
        assert_array_equal(m.dof_damping, engine.batch.expand("dof_damping")[b])
    r = bench.joints_figures(2, 1, duration=0.02, arms=4)
    for key in ("loop_overhead_ratio", "sweep_over_rollout_floor"):
        assert set(r[key]) == set(bench.JOINT_LAWS)
        assert all(v > 0 and math.isfinite(v) for v in r[key].values())
    assert r["n_joints"] == 2 and r["mj_step_us"] > 0
