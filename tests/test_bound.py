"""Tests of the physical limit: the transcription against mj_step, optimality, replay, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from arm_control.errors import OptionError
from arm_control.optimal import bound
from arm_control.plant.params import ArmParams
from arm_control.resources import MODELS_DIR
from arm_control.scenario import spec as scenario_mod

SCENE = Path(__file__).resolve().parent.parent / "models" / "scene.xml"
GRAVITY = 9.81  # m/s^2, not the project's 9.8, so nothing leans on the default

_MJ = {
    "euler": "Euler",
    "implicitfast": "implicitfast",
    "implicit": "implicit",
    "rk4": "RK4",
}


def _arm_xml(
    *, mass: float, length: float, damping: float, gear: float, integrator: str, h: float
) -> str:
    """A uniform rod of length 2l on a hinge about -y, theta from the horizontal, one motor."""
    ic = mass * (2 * length) ** 2 / 12  # about the centre of mass, normal to the rod
    return f"""
<mujoco model="rod">
  <option timestep="{h}" gravity="0 0 -{GRAVITY}" integrator="{_MJ[integrator]}"/>
  <worldbody>
    <body name="link" pos="0 0 1">
      <joint name="hinge" type="hinge" axis="0 -1 0" damping="{damping}"/>
      <inertial pos="{length} 0 0" mass="{mass}" diaginertia="1e-4 {ic} {ic}"/>
      <geom type="capsule" fromto="0 0 0 {2 * length} 0 0" size="0.02" mass="0"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor" joint="hinge" gear="{gear}" ctrlrange="-100 100"/>
  </actuator>
</mujoco>"""


def _rod_params(mass: float, length: float, damping: float, umax: float = 11.0) -> ArmParams:
    return ArmParams(
        mass=mass,
        length=length,
        inertia=4.0 / 3.0 * mass * length**2,
        damping=damping,
        gravity=GRAVITY,
        umax=umax,
    )


ARMS = [
    # (mass kg, length m, damping N m s/rad, gear): the paper's arm, then another one.
    (2.0, 0.4, 4.0, 1.0),
    (0.7, 0.25, 0.6, 2.0),
]


@pytest.mark.parametrize("integrator", bound.INTEGRATORS)
@pytest.mark.parametrize("arm", ARMS)
def test_one_step_matches_mj_step(arm: tuple[float, ...], integrator: str) -> None:
    mass, length, damping, gear = arm
    h = 0.002
    model = mujoco.MjModel.from_xml_string(
        _arm_xml(mass=mass, length=length, damping=damping, gear=gear, integrator=integrator, h=h)
    )
    assert bound.integrator_name(model) == integrator
    params = _rod_params(mass, length, damping, umax=50.0)
    problem = bound.BoundProblem(
        params=params, timestep=h, control_dt=h, grid_dt=h, duration=h, integrator=integrator
    )
    f = bound.interval_function(problem)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v = rng.uniform(-3.0, 3.0), rng.uniform(-5.0, 5.0)
        u, tau = rng.uniform(-40.0, 40.0), rng.uniform(-5.0, 5.0)
        mujoco.mj_resetData(model, data)
        data.qpos[0], data.qvel[0] = q, v
        data.ctrl[0] = u / gear
        data.qfrc_applied[0] = tau
        mujoco.mj_step(model, data)
        x_next, e = f([q, v], u, [tau, params.inertia, params.gravity_torque, 0.25, damping])
        assert_allclose(np.asarray(x_next).ravel(), [data.qpos[0], data.qvel[0]], atol=1e-12)
        assert_allclose(float(e), q - 0.25, atol=0)
        # The same step on plain floats, as the docstring states it.
        q2, v2 = bound.physics_step(
            q, v, u, tau, params.inertia, params.gravity_torque, damping, h, integrator
        )
        assert_allclose([q2, v2], [data.qpos[0], data.qvel[0]], atol=1e-12)


def _pd_torques(problem: bound.BoundProblem, kp: float, kd: float) -> np.ndarray:
    """u of a saturated PD law on theta - theta_d, held over each grid interval, in MuJoCo."""
    from arm_control.signals import reference

    model = mujoco.MjModel.from_xml_path(str(SCENE))
    data = mujoco.MjData(model)
    n_steps = round(problem.grid_dt / problem.timestep)
    data.qpos[0], data.qvel[0] = problem.theta0, problem.omega0
    us = np.empty(problem.intervals)
    for j in range(problem.intervals):
        xd, xd_dot, _ = reference.evaluate(problem.reference, j * problem.grid_dt)
        u = -kp * (data.qpos[0] - xd) - kd * (data.qvel[0] - xd_dot) + problem.params.gravity_torque
        us[j] = np.clip(u, -problem.params.umax, problem.params.umax)
        data.ctrl[0] = us[j]
        for _ in range(n_steps):
            mujoco.mj_step(model, data)
    return us


def test_bound_beats_a_feasible_controller_and_respects_umax() -> None:
    problem = bound.BoundProblem(duration=2.0, grid_dt=0.02)
    u_pd = _pd_torques(problem, kp=60.0, kd=10.0)
    pd = bound.rollout(problem, u_pd)
    result = bound.solve(problem)
    assert result.status == "ok", result.message
    assert np.max(np.abs(result.u)) <= problem.params.umax
    assert result.iae <= pd["iae"]
    assert result.iae < 0.5 * pd["iae"]  # not merely equal: the optimum anticipates
    assert_allclose(result.objective, result.iae, rtol=1e-6)
    assert result.t.shape == result.error.shape == (problem.ticks,)
    assert result.u.shape == (problem.intervals,)
    # Started from the PD torques, IPOPT reaches the same optimum.
    warm = bound.solve(problem, warm_start=u_pd)
    assert warm.status == "ok", warm.message
    assert_allclose(warm.iae, result.iae, rtol=1e-4)


def _scenario(tmp_path: Path, integrator: str = "Euler", **tables: dict) -> scenario_mod.Scenario:
    """The default scenario on a copy of the shipped arm with another integrator."""
    arm = (
        (MODELS_DIR / "arm.xml")
        .read_text()
        .replace('integrator="Euler"', f'integrator="{integrator}"')
    )
    (tmp_path / "arm.xml").write_text(arm)
    (tmp_path / "s.toml").write_text('name = "replay"\n[plant]\nmodel = "arm.xml"\n')
    return scenario_mod.load(tmp_path / "s.toml").replace(**tables)


def test_replay_matches_with_disturbance_payload_and_rk4(tmp_path: Path) -> None:
    sc = _scenario(
        tmp_path,
        "RK4",
        plant={"mass_scale": 1.2, "damping_scale": 0.75},
        run={"duration": 1.5, "control_dt": 0.002},
        disturbance={"kind": "sine", "amplitude": 2.0, "omega": 3.0},
        payload={"mass_scale": 1.5, "time": 0.75},
    )
    problem = bound.problem_of(sc, grid_dt=0.02)
    assert problem.integrator == "rk4" and problem.params.mass == pytest.approx(2.4)
    result = bound.solve(problem)
    assert result.status == "ok", result.message
    replayed = bound.replay(sc, problem, result.u)
    assert replayed["status"] == "ok"
    assert_allclose(replayed["theta"], result.theta, atol=1e-10)
    assert_allclose(replayed["iae"], result.iae, rtol=1e-8)
    # Without the payload the same u tracks differently: the payload path is live.
    calm = sc.replace(payload={"mass_scale": 1.0})
    other = bound.replay(calm, bound.problem_of(calm, grid_dt=0.02), result.u)
    assert np.max(np.abs(other["theta"] - result.theta)) > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize(
    ("plant", "low", "high"),
    [
        # The independent check: its u replayed in MuJoCo gave 0.0713 on the 1 ms clock.
        ({}, 0.0705, 0.0722),
        # Its mismatch figure, 0.360 at 10 ms.
        ({"mass_scale": 1.2, "damping_scale": 0.75}, 0.355, 0.362),
    ],
    ids=["nominal", "mismatch"],
)
def test_default_scenario_bound_and_replay(plant: dict, low: float, high: float) -> None:
    sc = scenario_mod.load().replace(plant=plant)
    problem = bound.problem_of(sc)
    assert problem.grid_dt == 0.01 and problem.integrator == "euler"
    result = bound.solve(problem)
    assert result.status == "ok", result.message
    assert low < result.iae < high
    replayed = bound.replay(sc, problem, result.u)
    assert abs(replayed["iae"] - result.iae) <= 0.02 * result.iae
    assert_allclose(replayed["iae"], result.iae, rtol=1e-8)
    d = bound.solution_dict(result, replay_iae=replayed["iae"])
    assert d["status"] == "ok" and d["replay_iae"] == replayed["iae"]


@pytest.mark.slow
def test_finer_grid_is_no_worse() -> None:
    problem = bound.BoundProblem(duration=3.0)
    coarse, fine = bound.solve_refined(problem, grids=(0.02, 0.005))
    assert coarse.status == fine.status == "ok"
    # The coarse u is admissible on the fine grid, so the fine optimum cannot be larger.
    assert fine.iae <= coarse.iae * (1 + 1e-6)
    resampled = bound.resample(coarse, dataclasses.replace(problem, grid_dt=0.005))
    assert_allclose(resampled[::4], coarse.u, atol=0)


def test_failed_solve_reports_without_raising() -> None:
    problem = bound.BoundProblem(duration=0.5, grid_dt=0.05)
    result = bound.solve(problem, max_iter=1)
    assert result.status == "failed"
    assert "Maximum_Iterations" in result.message
    assert np.isfinite(result.iae)  # the iterate's u, rolled out
    d = bound.solution_dict(result)
    assert d["status"] == "failed" and d["message"] == result.message and d["replay_iae"] is None


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"timestep": 0.0}, "timestep"),
        ({"control_dt": -0.001}, "control_dt"),
        ({"grid_dt": 0.0015}, "grid_dt"),
        ({"control_dt": 0.0015}, "control_dt"),
        ({"duration": 10.005}, "duration"),
        ({"integrator": "verlet"}, "integrator"),
        ({"theta0": float("nan")}, "theta0"),
        ({"payload_scale": 0.0}, "payload_scale"),
        ({"payload_time": -1.0}, "payload_time"),
        ({"params": None}, "params"),
    ],
)
def test_bad_problem_raises_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(OptionError, match=rf"BoundProblem\.{field}\b"):
        dataclasses.replace(bound.BoundProblem(), **changes)


def test_bad_solve_options_raise() -> None:
    problem = bound.BoundProblem(duration=0.1, grid_dt=0.05)
    with pytest.raises(OptionError, match="max_iter"):
        bound.solve(problem, max_iter=-1)
    with pytest.raises(OptionError, match="tol"):
        bound.solve(problem, tol=0.0)
    with pytest.raises(OptionError, match="warm_start"):
        bound.solve(problem, warm_start=np.zeros(3))
    with pytest.raises(OptionError, match="one per interval"):
        bound.replay(scenario_mod.load(), problem, np.zeros(3))
