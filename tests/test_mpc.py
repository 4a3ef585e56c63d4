"""Tests of the MPC law: its models, its settings, its hold, warm start and closed loop."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.control import ops
from arm_control.control.smc import SMCGains
from arm_control.optimal.mpc import MPC, EstimatorModel, MPCGains, arm_model, network_model
from arm_control.plant.params import ArmParams
from arm_control.signals.reference import ReferenceSpec, evaluate

MODELS = Path(__file__).resolve().parents[1] / "models"
SCENE = MODELS / "scene.xml"
WEIGHTS = MODELS / "paper_weights.safetensors"
DT = 0.001  # s, the default scenario's control interval and timestep
THETA0 = math.pi / 20  # rad, x(0) = [pi/20, 0]
BOUND = 0.0714  # rad s, the physical limit's IAE on the default scenario (METHOD.md)

# The nominal arm in closed form: I = 4/3 m l^2, d = 4, m g l = 2 * 9.8 * 0.4, umax = 11.
NOMINAL = arm_model(ArmParams())

# An arm nobody tuned for: 3 kg on the same 0.8 m rod, a gear of 2 and ctrlrange +-7.5, so
# the joint torque saturates at 15 N m, where sin t asks up to 15.8 N m (the default arm:
# 11.8 N m against 11).
HEAVY_GEAR = 2.0
HEAVY = arm_model(ArmParams(mass=3.0, inertia=4 / 3 * 3 * 0.4**2, umax=15.0))
HEAVY_XML = """
<mujoco model="heavy arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.8" integrator="Euler"/>
  <worldbody>
    <body name="link" pos="0 0 1">
      <joint name="shoulder" type="hinge" axis="0 -1 0" damping="4"/>
      <inertial pos="0.4 0 0" mass="3" diaginertia="0.0001 0.16 0.16"/>
      <geom name="rod" type="capsule" size="0.03" fromto="0 0 0 0.8 0 0" mass="0"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder_motor" joint="shoulder" gear="2" ctrlrange="-7.5 7.5"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Run:
    """One closed-loop run: the state before each tick and the command of that tick."""

    theta: np.ndarray  # rad, (K,)
    xd: np.ndarray  # rad, (K,)
    v: np.ndarray  # N m at the joint, (K,)

    @property
    def error(self) -> np.ndarray:
        return self.theta - self.xd

    @property
    def iae(self) -> float:
        """sum_k |theta(t_k) - x_d(t_k)| dt, rad s."""
        return float(np.sum(np.abs(self.error)) * DT)


def _one(x):
    """One arm's (1, 1) number, as the MPC takes it."""
    return np.full((1, 1), float(x))


def closed_loop(law, model: mujoco.MjModel, duration: float, gear: float = 1.0) -> Run:
    """The law in MuJoCo between steps, one tick per 1 ms step, from x(0) = [pi/20, 0].

    The project's loop runs the law in MuJoCo's control callback; stepping it between
    mj_step calls is the same for one physics step per tick, and keeps this test
    independent of the loop module.
    """
    data = mujoco.MjData(model)
    data.qpos[0] = THETA0
    ticks = round(duration / DT)
    xd, xd_dot, xd_ddot = evaluate(law.reference, np.arange(ticks) * DT)
    theta, v = np.empty(ticks), np.empty(ticks)
    law.reset((1, 1), DT, ops.ARRAY)
    for k in range(ticks):
        theta[k] = data.qpos[0]
        state = (data.qpos[0], data.qvel[0], 0.0, xd[k], xd_dot[k], xd_ddot[k])
        v[k] = np.ravel(law.step(*map(_one, state)))[0]
        # The law speaks joint torque; the motor's ctrl is in actuator units.
        data.ctrl[0] = v[k] / gear
        mujoco.mj_step(model, data)
    return Run(theta, xd, v)


@pytest.fixture(scope="module")
def estimator():
    from arm_control.identification import weights
    from arm_control.scenario import load

    return weights.load(WEIGHTS, load()).estimator()


@pytest.fixture(scope="module")
def network(estimator) -> EstimatorModel:
    return network_model(estimator)


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE))


@pytest.fixture(scope="module")
def short_run(network, scene):
    """Three seconds of the default scenario on the network's MPC: the law and its run."""
    law = MPC(network, ReferenceSpec())
    return law, closed_loop(law, scene, 3.0)


# ---------------------------------------------------------------------------------------
# The prediction models.


def test_network_model_matches_the_estimator(estimator, network):
    rng = np.random.default_rng(0)
    th, om = ca.SX.sym("th"), ca.SX.sym("om")
    fg = ca.Function("fg", [th, om], list(network.fg(th, om)))
    for theta, omega in zip(rng.uniform(-2, 2, 50), rng.uniform(-6, 6, 50), strict=True):
        f_ref, g_ref = estimator.fg(_one(theta), _one(omega), ops.ARRAY)
        f, g = (float(y) for y in fg(theta, omega))
        assert_allclose([f, g], [f_ref[0, 0], g_ref[0, 0]], rtol=0, atol=1e-9)
        # On numbers, the estimator's own arithmetic.
        f_num, g_num = network.fg(_one(theta), _one(omega))
        assert (f_num, g_num) == (f_ref, g_ref)
    assert network.u_max == estimator.a


def test_rigid_model_matches_the_mjcf():
    """f + g u of the closed form against MuJoCo's qacc on the heavy, geared arm."""
    model = mujoco.MjModel.from_xml_string(HEAVY_XML)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for theta, omega, ctrl in zip(
        rng.uniform(-2, 2, 20), rng.uniform(-5, 5, 20), rng.uniform(-9, 9, 20), strict=True
    ):
        data.qpos[0], data.qvel[0], data.ctrl[0] = theta, omega, ctrl
        mujoco.mj_forward(model, data)
        f, g = HEAVY.fg(float(theta), float(omega))
        u = HEAVY_GEAR * min(max(ctrl, -7.5), 7.5)
        assert_allclose(data.qacc[0], f + g * u, rtol=1e-9, atol=1e-9)


def test_prediction_is_mujocos_euler_step(scene):
    """With 1 ms substeps the prediction is MuJoCo's semi-implicit Euler, damping implicit."""
    gains = MPCGains(horizon=0.1, rate=0.02, substeps=20)
    law = MPC(NOMINAL, ReferenceSpec(), gains)
    rng = np.random.default_rng(2)
    u = rng.uniform(-11, 11, 5)
    predicted = law.predict(THETA0, 0.5, u)
    data = mujoco.MjData(scene)
    data.qpos[0], data.qvel[0] = THETA0, 0.5
    for j, uj in enumerate(u):
        data.ctrl[0] = uj
        for _ in range(20):
            mujoco.mj_step(scene, data)
        assert_allclose([data.qpos[0], data.qvel[0]], predicted[j + 1], rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# Settings.


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("horizon", 0.0),
        ("horizon", math.inf),
        ("horizon", 0.03),  # not a whole number of 20 ms intervals
        ("rate", -0.01),
        ("rate", math.nan),
        ("substeps", 0),
        ("substeps", 2.0),
        ("max_iter", 0),
        ("tol", 0.0),
        ("du_weight", -1e-6),
        ("warm_start", 1),
        ("solver", "rti"),
    ],
)
def test_bad_gains_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        MPCGains(**{field: value})


def test_a_bad_input_bound_is_refused(estimator):
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="u_max"):
            EstimatorModel(estimator, bad)


def test_the_telemetry_s_is_the_scenarios_surface():
    # The surface of smc.sliding_surface with the scenario's [controller.smc] c, not a c of
    # its own: with c = 5 the MPC reports 5 e + e_dot, and the default is SMCGains()'s c.
    theta, omega, xd, xd_dot = 0.3, -0.2, 0.1, 0.4
    for surface, c in ((SMCGains(c=5.0), 5.0), (None, SMCGains().c)):
        law = MPC(NOMINAL, ReferenceSpec(), MPCGains(horizon=0.2), surface)
        law.reset((1, 1), DT, ops.ARRAY)
        law.step(*map(_one, (theta, omega, 0.0, xd, xd_dot, 0.0)))
        assert law.s == _one(c * (theta - xd) + (omega - xd_dot))
    # The comparison's MPC takes the scenario's c.
    from arm_control import scenario
    from arm_control.experiments import factory

    base = scenario.load()
    gains = dataclasses.replace(base.controller, smc=SMCGains(c=5.0), mpc=MPCGains(horizon=0.2))
    sc = base.replace(controller=gains)
    built = factory.build("mpc", sc, factory.Models.load(sc, ["mpc"]))
    assert built.surface_c == 5.0  # type: ignore[attr-defined]


def test_reset_refuses_batches_and_an_off_grid_rate():
    law = MPC(NOMINAL, ReferenceSpec(), MPCGains(horizon=0.2))
    with pytest.raises(ValueError, match="one arm"):
        law.reset(4, DT, ops.ARRAY)
    with pytest.raises(ValueError, match="one arm"):
        law.reset((4, 1), DT, ops.ARRAY)
    with pytest.raises(ValueError, match="rate"):
        law.reset((1, 1), 0.003, ops.ARRAY)


# ---------------------------------------------------------------------------------------
# The law in closed loop.


def test_command_is_bounded_and_held_between_solves(short_run, network):
    law, run = short_run
    assert np.max(np.abs(run.v)) <= network.u_max
    # The bound is active somewhere in the first 3 s: the test is not vacuous.
    assert np.max(np.abs(run.v)) > 0.99 * network.u_max
    held = run.v.reshape(-1, round(law.gains.rate / DT))
    assert_array_equal(held, np.repeat(held[:, :1], held.shape[1], axis=1))
    assert len(law.solve_times) == len(law.iterations) == held.shape[0] == 150


def test_short_run_tracks(short_run):
    law, run = short_run
    assert law.failures == 0
    tail = np.abs(run.error[1000:])
    assert tail.max() < 5e-3, tail.max()
    assert np.sqrt(np.mean(tail**2)) < 2e-3
    # From 0.157 rad off into the 0.01 rad band by 0.3 s: the IAE optimum lets the rising
    # reference come up to the arm rather than push the arm down to meet it.
    assert np.argmax(np.abs(run.error) < 0.01) * DT < 0.3
    assert np.isfinite([law.f_hat, law.g_hat, law.s]).all()
    assert np.isnan(law.v_fa).all()


def test_warm_start_saves_iterations(network, scene):
    gains = MPCGains()
    warm = MPC(network, ReferenceSpec(), gains)
    cold = MPC(network, ReferenceSpec(), dataclasses.replace(gains, warm_start=False))
    closed_loop(warm, scene, 1.0)
    closed_loop(cold, scene, 1.0)
    assert sum(warm.iterations) < 0.4 * sum(cold.iterations), (
        sum(warm.iterations),
        sum(cold.iterations),
    )
    assert warm.failures == cold.failures == 0


class _FailingSolver:
    """IPOPT as it is, but every solve reported as not finished."""

    def __init__(self, solver):
        self._solver = solver

    def __call__(self, **kwargs):
        return self._solver(**kwargs)

    def stats(self):
        return {"return_status": "Maximum_Iterations_Exceeded", "iter_count": 0}


def test_failed_solve_falls_back_on_the_shifted_plan():
    law = MPC(NOMINAL, ReferenceSpec(), MPCGains(horizon=0.4))
    law.reset((1, 1), DT, ops.ARRAY)
    state = [_one(y) for y in (THETA0, 0.0, 0.0, *(float(y) for y in evaluate(law.reference, 0.0)))]
    v0 = law.step(*state)
    plan = law.plan
    assert v0[0, 0] == plan[0] and law.failures == 0
    for _ in range(19):
        law.step(*state)
    law._solver = _FailingSolver(law._solver)  # noqa: SLF001 - the one way to make IPOPT fail on cue
    v1 = law.step(*state)
    assert law.failures == 1
    assert v1[0, 0] == plan[1]
    assert_array_equal(law.plan[:-1], plan[1:])


def test_first_solve_failing_gives_zero():
    law = MPC(NOMINAL, ReferenceSpec(), MPCGains(horizon=0.4, max_iter=1))
    law.reset((1, 1), DT, ops.ARRAY)
    assert law.step(*map(_one, (THETA0, 0.0, 0.0, 0.0, 1.0, 0.0))) == _one(0.0)
    assert law.failures == 1


@pytest.mark.slow
def test_nominal_run_is_near_the_physical_limit(network, scene):
    law = MPC(network, ReferenceSpec())
    run = closed_loop(law, scene, 10.0)
    assert law.failures == 0
    assert np.max(np.abs(run.v)) <= network.u_max
    assert run.iae <= 1.15 * BOUND, run.iae / BOUND


@pytest.mark.slow
def test_untuned_heavy_arm_beats_a_law_without_preview():
    """On a 3 kg arm with gear 2 and 12 N m, the MPC on the true model against the clipped
    computed-torque law on the same model, which knows everything but the future."""
    model = mujoco.MjModel.from_xml_string(HEAVY_XML)
    law = MPC(HEAVY, ReferenceSpec())
    run = closed_loop(law, model, 10.0, gear=HEAVY_GEAR)
    baseline = closed_loop(_ComputedTorque(HEAVY, ReferenceSpec()), model, 10.0, gear=HEAVY_GEAR)
    assert law.failures == 0
    assert np.max(np.abs(run.v)) <= HEAVY.u_max
    assert run.iae < 0.8 * baseline.iae, (run.iae, baseline.iae)


class _ComputedTorque:
    """u = clip((x_d'' - kd e_dot - kp e - f) / g, -u_max, u_max) on the true model."""

    kp, kd = 100.0, 20.0  # 1/s^2, 1/s: a critically damped error at 10 rad/s

    def __init__(self, model: EstimatorModel, reference: ReferenceSpec):
        self.model, self.reference = model, reference

    def reset(self, n, dt, ops):
        pass

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
        f, g = self.model.fg(theta, omega)
        u = (xd_ddot - self.kd * (omega - xd_dot) - self.kp * (theta - xd) - f) / g
        return np.clip(u, -self.model.u_max, self.model.u_max)


def test_an_mpc_whose_solves_fail_is_never_ok_and_says_what_it_applied(tmp_path, capsys):
    # One IPOPT iteration per solve: none finishes, and the arm gets the fallback (zero
    # torque, as no plan ever solved), which a run reported as "ok" would hide.
    import json

    from arm_control.cli import main as cli

    (tmp_path / "m.toml").write_text("[controller.mpc]\nmax_iter = 1\n")
    out = tmp_path / "m.json"
    argv = ["simulate", "--controller", "mpc", "--duration", "0.1", "--scenario",
            str(tmp_path / "m.toml"), "--json", str(out)]  # fmt: skip
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["status"] == "failed" and d["solves"] == 5 and d["failed_solves"] == 5
    assert "5 of 5 solves failed" in d["reason"] and "zero torque" in d["reason"]
    assert "solver failed" in err and err.count("\n") == 1
    # The same run with the shipped settings solves every time and is ok.
    (tmp_path / "m.toml").write_text('name = "m"\n')
    assert cli.main(argv) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "ok" and d["solves"] == 5 and d["failed_solves"] == 0
