"""`arm_control/Tracking-v0`: a scenario's arm as a Gymnasium environment.

The agent plays the part of a control law, and the project's one closed loop
(`closed_loop.core`) runs around it: the same plan (reference, disturbance, payload), the
same engine (MuJoCo's control callback, the zero-order hold over the tick's physics steps),
the same divergence rules and record. One `step` is one control tick.

- Action: the motor's ctrl, in ctrlrange units, shape (1,); the joint torque is ctrl x gear,
  clipped to the ctrlrange by MuJoCo as any law's command is.
- Observation: (theta, omega, acc, theta_d, theta_d_dot, theta_d_ddot) at the tick, in rad,
  rad/s, rad/s^2: the measurements a law gets (acc is the acceleration paired with the
  previous tick's command, 0 at the first) and the reference.
- Reward: -|e_k| control_dt with e_k = theta_k - theta_d_k of the tick the action is taken
  at, so that an episode's return is exactly -IAE as `closed_loop.metrics` counts it
  (rectangle rule over the ticks).
- Termination: a divergence rule broke (theta beyond 100 rad or not finite, a command not
  finite). Truncation: the scenario's duration is over.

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
import numpy as np

from arm_control import checks
from arm_control.closed_loop import engines
from arm_control.closed_loop.arms import Arms, plan
from arm_control.closed_loop.core import FloatRecorder, Health, make_control, simulate
from arm_control.control.law import Law
from arm_control.control.ops import FLOAT
from arm_control.errors import ScenarioError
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
        render_mode: None (no rendering).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Path | Scenario | None = None,
        weights: str | Path | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None, got {render_mode!r}")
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
        self._engine: Any = None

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
        self._health = Health(1, p.ticks)
        self._rec = FloatRecorder(p.ticks, 1)
        self._law.reset(1, p.dt, FLOAT)
        control = make_control(p, self._law, FLOAT, self._health, self._rec.record, sc.arm.gear)
        self._engine = engines.single(self._plant, p, arms, control, self._rec)
        self._k = 0
        self._iae = 0.0
        obs = self._observe()
        return obs, {"iae": 0.0, "t": 0.0}

    def _observe(self) -> np.ndarray:
        """The measurements the loop hands a law at tick k, and the reference there."""
        p, k, eng = self._plan, self._k, self._engine
        d, dof = self._plant.data, self._plant.dof
        theta = float(d.qpos[self._plant.qpos_adr])
        omega = float(d.qvel[dof])
        # Where the engine reads it (`engines.MujocoSingle`): MjData's qacc with one physics
        # step per tick, else the first step's, stashed. _AgentLaw checks that they agree.
        acc = float(d.qacc[dof]) if p.n_sub == 1 else float(eng.stash[0][dof])
        shown = (theta, omega, acc, p.xd[k], p.xd_dot[k], p.xd_ddot[k])
        self._law.shown = shown
        return np.array(shown, dtype=np.float64)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._engine is None:
            raise RuntimeError("call reset() before step()")
        p, k = self._plan, self._k
        if k >= p.ticks:
            raise RuntimeError("the episode is over; call reset()")
        a = checks.number(float(np.asarray(action, dtype=np.float64).reshape(-1)[0]), "the action")
        self._law.torque = a * self._law.gear
        error = self._law.shown[0] - self._law.shown[3]
        reward = -abs(error) * self.dt
        self._iae += abs(error) * self.dt
        if k == p.payload_tick:
            self._engine.scale_mass(p.payload_scale)
        done = self._engine.advance(k, k + 1)
        self._k = k + 1
        terminated = done < k + 1 or self._health.reason[0] is not None
        truncated = not terminated and self._k >= p.ticks
        info: dict[str, Any] = {"iae": self._iae, "t": self._k * self.dt}
        if terminated:
            info["reason"] = self._health.reason[0]
            obs = np.array(self._law.shown, dtype=np.float64)
        elif truncated:
            obs = np.array(self._law.shown, dtype=np.float64)
        else:
            obs = self._observe()
        return obs, reward, terminated, truncated, info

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
