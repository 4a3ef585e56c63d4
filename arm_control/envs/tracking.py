"""`arm_control/Tracking-v0`: a scenario's arm of n hinges as a Gymnasium environment.

The agent plays the part of a control law, and the project's one closed loop
(`closed_loop.core`) runs around it: the same plan (reference, disturbance, payload, velocity
noise), the same tick (`core.make_control`: the divergence rules), the same zero-order hold
over the tick's physics steps. One `step` is `decimation` control ticks (1 by default), the
agent's action held over them.

The physics is stepped without MuJoCo's control callback, which is one for the whole
process: the environment sets each tick's ctrl itself, then calls `mj_step` once per
physics step, which is what the callback did at the tick's first call (the same bits).
So environments stepped in several threads at once do not meet in the callback.

- Action: (n,) float32 in [-1, 1], one per hinge in dof order: joint i's torque is
  action_i x umax_i (N m, `umax`, the joint's saturation), so the ends of the box are the
  motors' limits. A value outside [-1, 1] is clipped to it, as MuJoCo clips any law's
  command to the ctrlrange. Any other shape, a bool, complex, string or object, and a value
  that is not finite are refused (`InvalidAction`, one line).
- Observation: (8 n,) float32 in [-1, 1], the eight quantities of OBSERVATION one after the
  other, each an (n,) block in dof order, each divided by its scale and clipped to [-1, 1]:
  the error theta - theta_d and its rate, the measurements a law gets (theta, omega, and
  acc, the acceleration paired with the previous tick's command, 0 at the first), and the
  reference. `measurement` holds the unscaled numbers.
- Reward: -sum_i |e_i| control_dt over the step's ticks, e = theta - theta_d at each tick
  before its command, so that an episode's return is exactly -IAE as `closed_loop.metrics`
  counts it (rectangle rule over the ticks, summed over the joints).
- Termination: a divergence rule broke (theta beyond 100 rad or not finite, a command not
  finite, MuJoCo flagged a bad state). Truncation: the scenario's duration is over
  (`episode_steps` steps).
- Episodes (`family`): "nominal" (the default) is the scenario's own episode, whatever the
  seed; any other family of `experiments.episodes.FAMILIES` draws each episode from the
  comparison's distribution of that family (`episodes.draw`, on `ladder.variant` of the
  scenario for the ladder's names): `reset(seed=s)` gives episode 0 of seed s, the same
  one every time; a reset without a seed draws its seed from `np_random`.

Rendering: `render_mode="rgb_array"` makes `render()` return the arm at its current angles
with its reference as a translucent ghost (`outputs.video`), an RGB uint8 frame of
`RENDER_SIZE`; `"human"` shows the episode in MuJoCo's live viewer in real time (it needs a
display, and is refused in one line without one); `None` (the default) renders nothing.

So that an agent can be put on the scale of the paper's controllers, `physical_limit()` is
the current episode's least IAE any controller could reach (`optimal.bound`) and
`afsmc_iae()` the IAE of the AFSMC on the same episode; both are computed on first call and
kept per episode (the AFSMC needs weights identified on the scenario's arm). `info` carries
the running IAE, so `info["iae"] / env.unwrapped.afsmc_iae()` places an episode on that
scale.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from arm_control import checks
from arm_control.closed_loop import engines
from arm_control.closed_loop.arms import Arms, Plan, plan
from arm_control.closed_loop.core import Health, make_control, simulate
from arm_control.control.law import Law
from arm_control.control.ops import ARRAY
from arm_control.errors import OptionError, ScenarioError
from arm_control.experiments import episodes as episodes_mod
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario
from arm_control.signals.sensor import Sensor

#: What an observation's entries are scaled by, per kind of quantity.
ERROR_SCALE = 1.0  # rad
ANGLE_SCALE = math.pi  # rad
VELOCITY_SCALE = 10.0  # rad/s
ACCELERATION_SCALE = 100.0  # rad/s^2

#: The observation's quantities, in order, each an (n,) block: (name, unit, scale). Entry
#: j of block q is clip(quantity_q[j] / scale_q, -1, 1).
OBSERVATION = (
    ("error", "rad", ERROR_SCALE),
    ("error_dot", "rad/s", VELOCITY_SCALE),
    ("theta", "rad", ANGLE_SCALE),
    ("omega", "rad/s", VELOCITY_SCALE),
    ("acc", "rad/s^2", ACCELERATION_SCALE),
    ("theta_d", "rad", ANGLE_SCALE),
    ("theta_d_dot", "rad/s", VELOCITY_SCALE),
    ("theta_d_ddot", "rad/s^2", ACCELERATION_SCALE),
)
_SCALES = np.array([s for _, _, s in OBSERVATION])

#: The info keys of every reset and step: (name, unit, what).
INFO = (
    ("iae", "rad s", "the episode's IAE so far, summed over the joints (= -return)"),
    ("t", "s", "the clock at the observation's tick"),
    ("error", "rad", "theta - theta_d at the observation's tick, (n,)"),
    ("torque", "N m", "the joint torque applied over the last tick, (n,)"),
    ("saturated", "", "whether the action asked each joint for its umax or more, (n,) bool"),
)

#: The episode families `family=` takes: the comparison's (`episodes.FAMILIES`).
FAMILIES = tuple(episodes_mod.FAMILIES)

#: The render modes `TrackingEnv` has (None renders nothing).
RENDER_MODES = ("rgb_array", "human")
#: (width, height) of a rendered frame, pixels.
RENDER_SIZE = (480, 360)
#: Frames per second the live viewer is synced at, at most.
HUMAN_FPS = 30


class InvalidAction(OptionError, gym.error.InvalidAction):
    """An action that is not in the environment's action space (shape, dtype, finiteness)."""


class _AgentLaw(Law):
    """The law the loop calls at each tick: it applies the agent's torque, and checks that
    the loop handed it the reference the agent was shown."""

    name = "agent"

    def __init__(self) -> None:
        self.torque: Any = 0.0  # N m at each joint, (1, n)
        self.reference: tuple[Any, ...] = ()

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        # The angle only: the three come from the same tick of the same plan.
        ref = self.reference[0]
        if xd is not ref and not np.array_equal(xd, ref):
            raise RuntimeError(
                f"the loop's reference {xd} is not the one the agent was shown {self.reference}"
            )
        return self.torque


class TrackingEnv(gym.Env[np.ndarray, np.ndarray]):
    """A scenario's arm of n hinges tracking its reference, `decimation` control ticks per
    step.

    Args:
        scenario: a scenario TOML file, a `Scenario`, or None for the shipped default.
        weights: the network weights `afsmc_iae()` runs the AFSMC with (default: the
            shipped ones, which fit the shipped arm only; identify your own arm's first).
        render_mode: None (no rendering), "rgb_array" (`render()` returns a frame) or
            "human" (the live viewer; it needs a display).
        family: the episodes `reset` gives: "nominal" (the scenario's own) or another of
            FAMILIES, drawn from the seed.
        decimation: control ticks per step, >= 1: the agent acts at 1 / (decimation x
            control_dt) Hz (20 at a 1 kHz control rate: 50 Hz).

    Raises:
        OptionError: a render mode, family or decimation that does not exist, or "human"
            without a display.
        ScenarioError: the scenario's plant is not the MuJoCo arm.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": HUMAN_FPS}

    def __init__(
        self,
        scenario: str | Path | Scenario | None = None,
        weights: str | Path | None = None,
        render_mode: str | None = None,
        *,
        family: str = "nominal",
        decimation: int = 1,
    ):
        if render_mode is not None and render_mode not in RENDER_MODES:
            modes = ", ".join(repr(m) for m in (None, *RENDER_MODES))
            raise OptionError(f"render_mode must be one of {modes}, got {render_mode!r}")
        if render_mode == "human":
            from arm_control.outputs import viewer

            try:
                viewer.check_display()
            except OptionError as exc:
                # The viewer's reason (no display, or one that does not open), for this env.
                why = str(exc).replace("--viewer", 'render_mode="human"', 1)
                raise OptionError(f'{why}; render_mode="rgb_array" renders without one') from None
        if family not in FAMILIES:
            raise OptionError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
        self.decimation = checks.integer(decimation, "decimation", minimum=1, error=OptionError)
        self.render_mode = render_mode
        self.family = family
        self.scenario = scenario if isinstance(scenario, Scenario) else scenario_mod.load(scenario)
        if self.scenario.plant.kind != "mujoco":
            raise ScenarioError(
                f"{self.scenario.name}: the environment runs the MuJoCo arm, not the "
                f"{self.scenario.plant.kind} plant"
            )
        #: The scenario the episodes are drawn on: the comparison's variant of the family.
        self.family_scenario = self.scenario
        if family not in ("nominal", "randomised"):
            from arm_control.experiments import ladder

            self.family_scenario = ladder.variant(self.scenario, family)
        self.weights = weights
        arm = self.scenario.arm
        self.n = n = arm.n_joints
        #: Each joint's saturation, N m, (n,): the torque of an action of 1.
        self.umax = np.asarray(arm.umax_per_joint, dtype=np.float64).copy()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            -1.0, 1.0, shape=(len(OBSERVATION) * n,), dtype=np.float32
        )
        self.dt = self.scenario.run.control_dt
        #: Control ticks of an episode, and steps (ticks / decimation, rounded up).
        self.episode_ticks = self.scenario.ticks
        self.episode_steps = steps_of(self.scenario, self.decimation)
        self._law = _AgentLaw()
        self._scale: dict[Any, float] = {}
        self._control: Any = None
        self._over = False
        self._viewer: _Viewer | None = None
        #: The current episode: its arm (`Arms` of one), and its drawn parameters (None
        #: for the scenario's own).
        self.episode: Arms | None = None
        self.episode_params: dict[str, Any] | None = None
        self._episodes: episodes_mod.Episodes | None = None
        self._key: Any = None

    # -- the episode -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode of the family: the scenario's own ("nominal", whatever the
        seed), or episode 0 drawn from `seed` (a reset without one draws its seed from
        `np_random`, itself seeded by the last seed given)."""
        super().reset(seed=seed)
        sc = self.family_scenario
        if self.family == "nominal":
            arms, self._episodes, self.episode_params = Arms.of(sc), None, None
            self._key = "nominal"
        else:
            draw_seed = int(seed) if seed is not None else int(self.np_random.integers(2**62))
            eps = episodes_mod.draw(sc, 1, draw_seed, self.family)
            arms, self._episodes = eps.arms(sc), eps
            self.episode_params = {"seed": draw_seed, **eps.params(0)}
            self._key = draw_seed
        self.episode = arms
        n = self.n
        p = plan(sc, arms, channels=0)
        plant = engines.own_plant(sc, arms)
        assert isinstance(plant, MujocoArm)  # checked in __init__
        self._plant, self._plan = plant, p
        self._one = n == 1
        plant.reset(arms.theta0[0], arms.omega0[0])
        self._health = Health(1, p.ticks)
        self._law.reset((1, n), p.dt, ARRAY)
        # The environment measures (the sensor's noise included) before the loop's tick,
        # so that the agent is shown what the loop hands a law: the loop gets the plan
        # without noise and the measurement as it is.
        self._sensor = Sensor(p.noise, p.dt)
        loop_plan: Plan = dataclasses.replace(p, noise=None)
        self._control = make_control(
            loop_plan, self._law, ARRAY, self._health, _no_record, sc.arm.gears
        )
        self._xd = [
            np.asarray(r, dtype=np.float64).reshape(p.ticks, n) for r in (p.xd, p.xd_dot, p.xd_ddot)
        ]
        self._loop_ref = tuple(r[:, None, :] for r in self._xd)
        self._tau = None if p.tau is None else p.tau.reshape(p.tau.shape[0], n)
        self._link_scales = arms.mass_scale.astype(float)
        self._adrs, self._dofs = plant.qpos_adrs, plant.dofs
        self._aids, self._inv_gears = plant.actuator_ids, 1.0 / plant.gears
        # The qacc and joint torque of the last tick's first physics step (where the loop
        # reads them with several per tick), zero before the first (as `engines` keeps them).
        self._stash = (np.zeros(n), np.zeros(n))
        self._u = np.zeros(n)  # N m, the joint torque of the last tick
        self._saturated = np.zeros(n, dtype=bool)
        self._k = 0
        self._iae = 0.0
        self._over = False
        self._measure()
        if self._viewer is not None:
            self._viewer.reset()
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info()

    def _measure(self) -> None:
        """The measurements the loop hands a law at tick k (the sensor's noise included),
        in the loop's numbers ((1, n) arrays), and the reference there."""
        p, k = self._plan, self._k
        d = self._plant.data
        theta = d.qpos[self._adrs]
        omega = d.qvel[self._dofs]
        # Where the loop reads it (`engines.MujocoSingle`): MjData's qacc with one physics
        # step per tick, else the first step's, stashed.
        acc = d.qacc[self._dofs] if p.n_sub == 1 else self._stash[0]
        th, om, ac = theta[None, :], omega[None, :], acc[None, :].copy()
        if self._sensor.noisy:
            om, ac = self._sensor.measure(k, om, ac)
        self._loop = (th, om, ac)
        self._law.reference = tuple(r[k] for r in self._loop_ref)

    @property
    def measurement(self) -> tuple[np.ndarray, ...]:
        """(theta, omega, acc, theta_d, theta_d_dot, theta_d_ddot) at the observation's
        tick, each (n,) float64, unscaled (rad, rad/s, rad/s^2): what a law is handed."""
        n, k = self.n, min(self._k, self._plan.ticks - 1)
        loop = tuple(np.asarray(x, dtype=np.float64).reshape(n) for x in self._loop)
        return loop + tuple(r[k] for r in self._xd)

    def _abs_error(self) -> float:
        """sum_i |theta_i - theta_d_i| at the current tick, rad."""
        theta, xd = self._loop[0], self._law.reference[0]
        return float(np.abs(theta - xd).sum())

    def _observation(self) -> np.ndarray:
        theta, omega, acc, xd, xd_dot, xd_ddot = self.measurement
        rows = np.stack([theta - xd, omega - xd_dot, theta, omega, acc, xd, xd_dot, xd_ddot])
        scaled = np.clip(rows / _SCALES[:, None], -1.0, 1.0).astype(np.float32).reshape(-1)
        if not np.isfinite(scaled).all():
            # NaN (a diverged arm's last state) is shown at the box's edge, never outside.
            scaled[np.isnan(scaled)] = 1.0
        return scaled

    def _info(self) -> dict[str, Any]:
        theta, _, _, xd, *_ = self.measurement
        return {
            "iae": self._iae,
            "t": self._k * self.dt,
            "error": theta - xd,
            "torque": self._u.copy(),
            "saturated": self._saturated.copy(),
        }

    def action_of(self, action: Any) -> np.ndarray:
        """The agent's action as (n,) float64, clipped to `action_space`.

        Raises:
            InvalidAction: the action is not an array of `action_space`'s shape of finite
                real numbers (one line, naming what is wrong).
        """
        space = self.action_space
        assert isinstance(space, gym.spaces.Box)
        if type(action) is np.ndarray and action.dtype.kind == "f" and action.shape == space.shape:
            # The common case (an agent's float array), checked without the rest.
            value = action.astype(np.float64).reshape(-1)
            if np.isfinite(value).all():
                return value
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
        value = a.astype(np.float64).reshape(-1)
        if not np.isfinite(value).all():
            bad = float(value[~np.isfinite(value)][0])
            raise InvalidAction(f"{where}: got {bad!r}, not a finite number")
        return value

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._control is None:
            raise RuntimeError("call reset() before step()")
        if self._over:
            raise RuntimeError("the episode is over; call reset()")
        a = self.action_of(action)
        self._check_callback()
        self._saturated = np.abs(a) >= 1.0
        torque = np.clip(a, -1.0, 1.0) * self.umax
        self._law.torque = torque[None, :]
        p = self._plan
        reward = 0.0
        terminated = ran = False
        for _ in range(self.decimation):
            k = self._k
            ae = self._abs_error() * self.dt
            reward -= ae
            self._iae += ae
            if k == p.payload_tick:
                self._land_payload()
            ran = self._tick(k)
            self._k = k + 1
            terminated = not ran or self._health.reason[0] is not None
            if terminated or self._k >= p.ticks:
                break
            self._measure()
        if ran:
            # The joint torque of the step's last tick (of its first physics step).
            d = self._plant.data
            self._u = d.qfrc_actuator[self._dofs].copy() if p.n_sub == 1 else self._stash[1]
        truncated = not terminated and self._k >= p.ticks
        self._over = terminated or truncated
        info = self._info()
        if terminated:
            info["reason"] = self._health.reason[0]
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, info

    def _land_payload(self) -> None:
        """The payload lands, as `engines.MujocoSingle.scale_mass` lands it."""
        plant, scale = self._plant, self._plan.payload_scale
        if self._one:
            plant.set_params(plant.params.scaled(float(scale[0])))
        else:
            self._link_scales = engines.payload_scales(self._link_scales, scale)
            plant.set_link_mass_scales(self._link_scales[0])

    def _tick(self, k: int) -> bool:
        """Tick k as `engines.MujocoSingle` runs it, without the control callback: the
        loop's tick (`make_control`) on what the agent was shown, the command held over
        the tick's physics steps with each step's disturbance, and MuJoCo's bad state
        found after them (MuJoCo resets such a state by itself, clock included). False when
        a divergence rule broke."""
        plant, p = self._plant, self._plan
        m, d, dofs, tau = plant.model, plant.data, self._dofs, self._tau
        v = self._control(k, d.time, *self._loop)
        if v is None:  # a divergence rule broke: `Health` says which
            return False
        d.ctrl[self._aids] = v[0] * self._inv_gears
        n_sub = p.n_sub
        for j in range(n_sub):
            if tau is not None:
                d.qfrc_applied[dofs] = tau[k * n_sub + j]
            mujoco.mj_step(m, d)
            if j == 0 and n_sub > 1:
                self._stash = (d.qacc[dofs].copy(), d.qfrc_actuator[dofs].copy())
        # A reset puts MuJoCo's clock back to 0 (a whole step's read of its warnings costs
        # as much as the tick); at tick 0 the clock cannot tell, its warning does.
        if abs(d.time - (k + 1) * n_sub * p.h) > 0.5 * p.h or (k == 0 and engines.bad_warnings(d)):
            self._health.kill(True, k, engines.BAD_STATE_RULE)
        return True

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

    # -- rendering ----------------------------------------------------------------------

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """With render_mode="rgb_array", the arm at its current angles and its reference's
        ghost, an RGB frame (uint8, RENDER_SIZE); with "human", the live viewer brought to
        the current tick (in real time); None otherwise."""
        if self.render_mode is None:
            return None
        if self._control is None:
            raise RuntimeError("call reset() before render()")
        theta, _, _, xd, *_ = self.measurement
        if self.render_mode == "human":
            if self._viewer is None:
                self._viewer = _Viewer(self._plant.model)
            self._viewer.show(theta, xd, self._k * self.dt)
            return None
        from arm_control.outputs import video

        frames = video.render_frames(
            self._plant.model,
            [self._k * self.dt],
            [theta],
            [xd],
            [self._u],
            umax=self.umax if self.n > 1 else float(self.umax[0]),  # type: ignore[arg-type]
            title=f"agent  {self.scenario.name}",
            size=RENDER_SIZE,
        )
        try:
            return next(iter(frames))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        super().close()

    # -- the scale -----------------------------------------------------------------------

    def physical_limit(self) -> float:
        """The least IAE any controller could reach on the current episode (the scenario's
        own before the first reset), rad s: the bound's (full knowledge, |u| <= umax on the
        default 10 ms grid; seconds to minutes to solve)."""
        key = ("limit", self._key)
        if key not in self._scale:
            from arm_control.optimal import bound, bound_n

            sc = self.family_scenario
            status: str
            iae: Any
            why: Any
            if self._episodes is None:
                if self.n == 1:
                    # Multi-start, as every limit: the least IAE from the default starts.
                    result = bound.solve(bound.problem_of(sc), starts=bound_n.DEFAULT_STARTS)
                    status, iae, why = result.status, result.iae, result.message
                else:
                    d = bound.bound_of(sc).to_dict()
                    status, iae, why = d["status"], d["iae"], d.get("message")
            else:
                s = bound.bound_summary(bound.episode_problem(sc, self._episodes, 0))
                status, iae, why = s["status"], s["iae"], s.get("message")
            if status != "ok" or iae is None:
                raise RuntimeError(f"the bound's solve failed: {why}")
            self._scale[key] = float(iae)
        return self._scale[key]

    def afsmc_iae(self) -> float:
        """The AFSMC's IAE on the current episode (the scenario's own before the first
        reset), rad s (`simulate` with the scenario's gains)."""
        return self.law_iae("afsmc")

    def law_iae(self, name: str) -> float:
        """The IAE of one of the project's laws (`factory.LADDER`) on the current episode,
        rad s."""
        key = (name, self._key)
        if key not in self._scale:
            arms = self.episode if self._episodes is not None else None
            self._scale[key] = run_law(name, self.family_scenario, self.weights, arms)
        return self._scale[key]


def _no_record(*args: Any) -> None:
    """The loop's record, which the environment does not keep (`info` carries the tick)."""


def steps_of(scenario: Scenario, decimation: int = 1) -> int:
    """The steps of an episode of `scenario` at `decimation` ticks a step."""
    return -(-scenario.ticks // decimation)


def run_law(
    name: str, scenario: Scenario, weights: str | Path | None = None, arms: Arms | None = None
) -> float:
    """The IAE of one of the project's laws on the scenario (or on one arm of it), rad s."""
    from arm_control.closed_loop import metrics
    from arm_control.experiments import factory

    models = factory.Models.load(scenario, [name], weights=weights)
    truth = None
    if arms is not None and models.nominal is not None and arms.joints == 1:
        truth = arms.params(models.nominal, single=True)
    law = factory.build(name, scenario, models, truth=truth, arms=arms)
    trace = simulate(scenario, law, arm=arms)
    iae = metrics.of_trace(trace)["iae"]
    assert iae is not None
    return float(iae)


class _Viewer:
    """MuJoCo's live viewer on a copy of the arm, brought to each tick the environment
    shows, at most HUMAN_FPS frames a wall second, in real time; the reference as a ghost."""

    def __init__(self, model: mujoco.MjModel):
        import mujoco.viewer

        from arm_control.outputs import bodies

        self.model = model
        self.data = mujoco.MjData(model)
        self.ghost = mujoco.MjData(model)
        self.adrs = model.jnt_qposadr[bodies.hinges(model)]
        before = set(threading.enumerate())
        self.handle = mujoco.viewer.launch_passive(model, self.data)
        # The viewer draws from a daemon thread of its own; left running at exit, its
        # teardown races the interpreter's (see `outputs.viewer`), so it is joined.
        self.drawing = set(threading.enumerate()) - before
        self.reset()

    def reset(self) -> None:
        self.start: float | None = None
        self.last = -math.inf

    def show(self, theta: np.ndarray, xd: np.ndarray, t: float) -> None:
        from arm_control.outputs import video

        now = time.perf_counter()
        if self.start is None:
            self.start = now - t
        if now - self.last < 1.0 / HUMAN_FPS:
            late = self.start + t - now
            if late > 0:
                time.sleep(late)
            return
        self.last = now
        self.data.qpos[self.adrs] = theta
        self.ghost.qpos[self.adrs] = xd
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_kinematics(self.model, self.ghost)
        with self.handle.lock():
            self.handle.user_scn.ngeom = 0
            video.add_ghost(self.model, self.ghost, self.handle.user_scn)
        self.handle.sync()
        late = self.start + t - time.perf_counter()
        if late > 0:
            time.sleep(late)

    def close(self) -> None:
        self.handle.close()
        for thread in self.drawing:
            thread.join(timeout=5.0)


class LawPolicy:
    """One of the project's laws as a policy for the environment: obs -> action.

    The law reads the environment's exact measurement (`TrackingEnv.measurement`; the
    observation is scaled, clipped and float32) and its action is its command over each
    joint's umax. The law is reset on the first call of each episode (when the clock is
    back at tick 0), so one policy serves many episodes.
    """

    def __init__(self, name: str, env: TrackingEnv, weights: str | Path | None = None):
        from arm_control.experiments import factory

        sc = env.family_scenario
        self.env = env
        self.law = factory.build(name, sc, factory.Models.load(sc, [name], weights=weights))
        self.umax = env.umax
        self.dt = env.dt

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        env = self.env
        if env._k == 0:
            self.law.reset((1, env.n), self.dt, ARRAY)
        theta, omega, acc = env._loop
        v = self.law.step(theta, omega, acc, *env._law.reference)
        return (np.ravel(v) / self.umax).astype(np.float64)
