"""`arm_control/Tracking-v0`: a scenario's arm as a Gymnasium environment.

The agent plays the part of a control law, and the project's one closed loop
(`closed_loop.core`) runs around it: the same plan (reference, disturbance, payload), the
same tick (`core.make_control`: the divergence rules and the record), the same zero-order
hold over the tick's physics steps. One `step` is one control tick.

The physics is stepped without MuJoCo's control callback, which is one for the whole
process: the environment sets the tick's ctrl itself, then calls `mj_step` once per
physics step, which is what the callback did at the tick's first call (the same bits).
So environments stepped in several threads at once do not meet in the callback.

- Action: the motor's ctrl, in ctrlrange units, an array of shape (1,) of real numbers
  (`action_space`); a value outside the space is clipped to it, as MuJoCo clips any law's
  command to the ctrlrange, and the joint torque is ctrl x gear. Any other shape, a
  bool, complex, string or object, and a value that is not finite are refused
  (`InvalidAction`, one line).
- Observation: (theta, omega, acc, theta_d, theta_d_dot, theta_d_ddot) at the tick, in rad,
  rad/s, rad/s^2: the measurements a law gets (acc is the acceleration paired with the
  previous tick's command, 0 at the first) and the reference.
- Reward: -|e_k| control_dt with e_k = theta_k - theta_d_k of the tick the action is taken
  at, so that an episode's return is exactly -IAE as `closed_loop.metrics` counts it
  (rectangle rule over the ticks).
- Termination: a divergence rule broke (theta beyond 100 rad or not finite, a command not
  finite). Truncation: the scenario's duration is over.

Rendering: `render_mode="rgb_array"` makes `render()` return the arm at its current angle
with its reference as a translucent ghost (`outputs.video`), an RGB uint8 frame of
`RENDER_SIZE`; `render_mode=None` (the default) renders nothing.

So that an agent can be put on the scale of the paper's controllers, `physical_limit()` is
the episode's least IAE any controller could reach (`optimal.bound`) and
`afsmc_iae()` the IAE of the AFSMC on the same episode; both are computed on first call and
kept (the AFSMC needs weights identified on the scenario's arm). `info` carries the
running IAE, so `info["iae"] / env.unwrapped.afsmc_iae()` places an episode on that scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from arm_control.closed_loop import engines
from arm_control.closed_loop.arms import Arms, plan
from arm_control.closed_loop.core import FloatRecorder, Health, make_control, simulate
from arm_control.control.law import Law
from arm_control.control.ops import FLOAT
from arm_control.errors import OptionError, ScenarioError
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.arm import make_plant
from arm_control.scenario.spec import Scenario

#: The observation's entries, in order, with their units.
OBSERVATION = (
    ("theta", "rad"),
    ("omega", "rad/s"),
    ("acc", "rad/s^2"),
    ("theta_d", "rad"),
    ("theta_d_dot", "rad/s"),
    ("theta_d_ddot", "rad/s^2"),
)


#: The render modes `TrackingEnv` has (None renders nothing).
RENDER_MODES = ("rgb_array",)
#: (width, height) of a rendered frame, pixels.
RENDER_SIZE = (480, 360)


class InvalidAction(OptionError, gym.error.InvalidAction):
    """An action that is not in the environment's action space (shape, dtype, finiteness)."""


class _AgentLaw(Law):
    """The law the loop calls at each tick: it applies the agent's action, and checks that
    the loop measured what the agent was shown."""

    name = "agent"

    def __init__(self, gear: float):
        self.gear = gear
        self.torque = 0.0  # N m at the joint
        self.shown: tuple[float, ...] = ()

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        seen = (theta, omega, acc, xd, xd_dot, xd_ddot)
        if seen != self.shown:
            raise RuntimeError(f"the loop measured {seen}, the agent was shown {self.shown}")
        return self.torque


class TrackingEnv(gym.Env[np.ndarray, np.ndarray]):
    """A scenario's arm tracking its reference, one control tick per step.

    Args:
        scenario: a scenario TOML file, a `Scenario`, or None for the shipped default.
        weights: the network weights `afsmc_iae()` runs the AFSMC with (default: the
            shipped ones, which fit the shipped arm only; identify your own arm's first).
        render_mode: None (no rendering) or "rgb_array" (`render()` returns a frame).
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __init__(
        self,
        scenario: str | Path | Scenario | None = None,
        weights: str | Path | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in RENDER_MODES:
            modes = ", ".join(repr(m) for m in (None, *RENDER_MODES))
            raise OptionError(f"render_mode must be one of {modes}, got {render_mode!r}")
        self.render_mode = render_mode
        self.scenario = scenario if isinstance(scenario, Scenario) else scenario_mod.load(scenario)
        if self.scenario.plant.kind != "mujoco":
            raise ScenarioError(
                f"{self.scenario.name}: the environment runs the MuJoCo arm, not the "
                f"{self.scenario.plant.kind} plant"
            )
        if self.scenario.sensor.velocity_noise > 0:
            raise ScenarioError(
                f"{self.scenario.name}: [sensor] velocity noise is not modelled by the "
                "environment; remove it or use the commands"
            )
        self.weights = weights
        arm = self.scenario.arm
        ctrl_max = arm.umax / arm.gear
        self.action_space = gym.spaces.Box(-ctrl_max, ctrl_max, shape=(1,), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64)
        self.dt = self.scenario.run.control_dt
        self._law = _AgentLaw(arm.gear)
        self._limit: float | None = None
        self._afsmc: float | None = None
        self._control: Any = None
        self._over = False

    # -- the episode -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start the episode at the scenario's initial state. The scenario is deterministic:
        `seed` seeds only `self.np_random`, which the environment itself does not use."""
        super().reset(seed=seed)
        sc = self.scenario
        arms = Arms.of(sc)
        self._plan = p = plan(sc, arms)
        plant = make_plant(sc)
        assert isinstance(plant, MujocoArm)  # checked in __init__
        self._plant = plant
        plant.reset(arms.theta0[0], arms.omega0[0])
        self._health = Health(1, p.ticks)
        self._rec = FloatRecorder(p.ticks, 1)
        self._law.reset(1, p.dt, FLOAT)
        self._control = make_control(
            p, self._law, FLOAT, self._health, self._rec.record, sc.arm.gear
        )
        # The disturbance of each physics step, and the qacc and joint torque of the last
        # tick's first physics step (where the loop reads them with several per tick).
        self._tau = None if p.tau is None else p.tau[:, 0].tolist()
        self._stash = (0.0, 0.0)
        self._u = 0.0  # N m, the joint torque of the last tick (rendered)
        self._k = 0
        self._iae = 0.0
        self._over = False
        obs = self._observe()
        return obs, {"iae": 0.0, "t": 0.0}

    def _observe(self) -> np.ndarray:
        """The measurements the loop hands a law at tick k, and the reference there."""
        p, k = self._plan, self._k
        d, dof = self._plant.data, self._plant.dof
        theta = float(d.qpos[self._plant.qpos_adr])
        omega = float(d.qvel[dof])
        # Where the loop reads it (`engines.MujocoSingle`): MjData's qacc with one physics
        # step per tick, else the first step's, stashed. _AgentLaw checks that they agree.
        acc = float(d.qacc[dof]) if p.n_sub == 1 else self._stash[0]
        shown = (theta, omega, acc, p.xd[k], p.xd_dot[k], p.xd_ddot[k])
        self._law.shown = shown
        return np.array(shown, dtype=np.float64)

    def action_of(self, action: Any) -> float:
        """The agent's action as the ctrl it sets, clipped to `action_space`.

        Raises:
            InvalidAction: the action is not an array of `action_space`'s shape of finite
                real numbers (one line, naming what is wrong).
        """
        space = self.action_space
        assert isinstance(space, gym.spaces.Box)
        where = f"the action must be in the action space {space}"
        if isinstance(action, (str, bytes, bool, np.bool_)):
            raise InvalidAction(f"{where}: got {type(action).__name__} {action!r}")
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as exc:
            raise InvalidAction(f"{where}: got {type(action).__name__} ({exc})") from None
        if a.dtype.kind not in "fiu":
            raise InvalidAction(f"{where}: got dtype {a.dtype} (real numbers only)")
        if a.shape != space.shape:
            raise InvalidAction(f"{where}: got shape {a.shape}, not {space.shape}")
        value = float(a.reshape(-1)[0])
        if not np.isfinite(value):
            raise InvalidAction(f"{where}: got {value!r}, not a finite number")
        return float(np.clip(value, space.low[0], space.high[0]))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._control is None:
            raise RuntimeError("call reset() before step()")
        if self._over:
            raise RuntimeError("the episode is over; call reset()")
        a = self.action_of(action)
        p, k = self._plan, self._k
        self._check_callback()
        self._law.torque = a * self._law.gear
        error = self._law.shown[0] - self._law.shown[3]
        reward = -abs(error) * self.dt
        self._iae += abs(error) * self.dt
        if k == p.payload_tick:
            plant = self._plant
            plant.set_params(plant.params.scaled(float(p.payload_scale[0])))
        self._tick(k)
        self._k = k + 1
        terminated = self._health.reason[0] is not None
        truncated = not terminated and self._k >= p.ticks
        self._over = terminated or truncated
        info: dict[str, Any] = {"iae": self._iae, "t": self._k * self.dt}
        if terminated:
            info["reason"] = self._health.reason[0]
            obs = np.array(self._law.shown, dtype=np.float64)
        elif truncated:
            obs = np.array(self._law.shown, dtype=np.float64)
        else:
            obs = self._observe()
        return obs, reward, terminated, truncated, info

    def _tick(self, k: int) -> None:
        """Tick k as `engines.MujocoSingle` runs it, without the control callback: the
        loop's tick (`make_control`) on what the agent was shown, the command held over
        the tick's physics steps with each step's disturbance, and MuJoCo's bad-state
        warnings read after them (MuJoCo resets such a state by itself)."""
        plant, p = self._plant, self._plan
        m, d, dof, tau = plant.model, plant.data, plant.dof, self._tau
        theta, omega, acc = self._law.shown[:3]
        if k:
            # The joint torque of the last tick's first physics step.
            self._u = float(d.qfrc_actuator[dof]) if p.n_sub == 1 else self._stash[1]
            self._rec.u[k - 1] = self._u
        v = self._control(k, float(d.time), theta, omega, acc)
        if v is None:  # a divergence rule broke: `Health` says which
            return
        d.ctrl[plant.actuator_id] = v * (1.0 / plant.gear)
        for j in range(p.n_sub):
            if tau is not None:
                d.qfrc_applied[dof] = tau[k * p.n_sub + j]
            mujoco.mj_step(m, d)
            if j == 0 and p.n_sub > 1:
                self._stash = (float(d.qacc[dof]), float(d.qfrc_actuator[dof]))
        if engines.bad_warnings(d):
            self._health.kill(True, k, engines.BAD_STATE_RULE)

    @staticmethod
    def _check_callback() -> None:
        """The physics is stepped without MuJoCo's control callback, which is one for the
        whole process: one installed (a project run in another thread) would be called by
        this environment's steps, with another run's law."""
        if mujoco.get_mjcb_control() is not None:
            raise RuntimeError(
                "MuJoCo's control callback is set in this process (a simulate run in "
                "another thread?): step the environment when no such run is going"
            )

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The arm at its current angle and its reference's ghost, an RGB frame (uint8,
        RENDER_SIZE) with render_mode="rgb_array"; None with render_mode=None."""
        if self.render_mode is None:
            return None
        if self._control is None:
            raise RuntimeError("call reset() before render()")
        from arm_control.outputs import video

        theta, _, _, xd, *_ = self._law.shown
        frames = video.render_frames(
            self._plant.model,
            [self._k * self.dt],
            [theta],
            [xd],
            [self._u],
            umax=self.scenario.arm.umax,
            title=f"agent  {self.scenario.name}",
            size=RENDER_SIZE,
        )
        try:
            return next(iter(frames))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    # -- the scale -----------------------------------------------------------------------

    def physical_limit(self) -> float:
        """The least IAE found for any controller on this episode, rad s (the limit:
        full knowledge, |u| <= umax on the default 10 ms grid; seconds to solve)."""
        if self._limit is None:
            from arm_control.optimal import bound, bound_n

            # Multi-start, as every limit: the least IAE found from the default starts.
            problem = bound.problem_of(self.scenario)
            result = bound.solve(problem, starts=bound_n.DEFAULT_STARTS)
            if result.status != "ok":
                raise RuntimeError(f"the bound's solve failed: {result.message}")
            self._limit = float(result.iae)
        return self._limit

    def afsmc_iae(self) -> float:
        """The AFSMC's IAE on this episode, rad s (`simulate` with the scenario's gains)."""
        if self._afsmc is None:
            self._afsmc = float(run_law("afsmc", self.scenario, self.weights))
        return self._afsmc


def run_law(name: str, scenario: Scenario, weights: str | Path | None = None) -> float:
    """The IAE of one of the project's laws on the scenario, rad s."""
    from arm_control.closed_loop import metrics
    from arm_control.experiments import factory

    models = factory.Models.load(scenario, [name], weights=weights)
    trace = simulate(scenario, factory.build(name, scenario, models))
    iae = metrics.of_trace(trace)["iae"]
    assert iae is not None
    return iae


class LawPolicy:
    """One of the project's laws as a policy for the environment: obs -> action.

    The law is reset on the first call of each episode (when the observation's clock is
    back at tick 0), so one policy serves many episodes.
    """

    def __init__(self, name: str, env: TrackingEnv, weights: str | Path | None = None):
        from arm_control.experiments import factory

        sc = env.scenario
        self.law = factory.build(name, sc, factory.Models.load(sc, [name], weights=weights))
        self.gear = sc.arm.gear
        self.dt = env.dt
        self.fresh = True

    def reset(self) -> None:
        self.fresh = True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.fresh:
            self.law.reset(1, self.dt, FLOAT)
            self.fresh = False
        theta, omega, acc, xd, xd_dot, xd_ddot = (float(x) for x in obs)
        v = self.law.step(theta, omega, acc, xd, xd_dot, xd_ddot)
        return np.array([v / self.gear], dtype=np.float64)
