"""Episodes of many arms stepped together by mujoco.batch: drawing them, their laws, one chunk.

Episodes
    `draw_episodes(scenario, n, seed)` draws every episode before anything runs, as one
    (N, 6) block of `np.random.default_rng(seed).random` read row by row, so episode i's
    parameters depend on the seed and i alone: chunking, resuming or a larger N never
    change them. Episode i replaces the scenario's plant scales and disturbance and
    perturbs its start:

    - `mass_scale` ~ U[0.8, 1.2]: true mass / model-file mass; every body the hinge moves
      has its body_mass and body_inertia scaled, so m, I and m g l scale together.
    - `damping_scale` ~ U[0.7, 1.3]: true joint damping / model-file damping.
    - `theta0` = [initial] theta + U[-0.3, 0.3] rad: an OFFSET around the scenario's start
      (pi/20 in paper.toml), stored as the absolute angle; omega0 is the scenario's.
    - the disturbance tau = `dist_amplitude` sin(`dist_omega` t), amplitude ~ U[0, 2] N m,
      frequency ~ U[0.5, 5] rad/s.
    - `noise_seed` = floor(u 2^53), an exact integer: the seed of the episode's own velocity
      noise stream, used only when [sensor] velocity_noise > 0.

    `episode_scenario(scenario, episodes, b)` is the single-arm scenario of an episode;
    `loop.simulate` on it gives the run the sweep computed (the tests check it to 1e-9).

Stepping
    A chunk of B episodes runs as one `mujoco.batch.Batch` of the nominal model, with no
    control callback (a Python one makes the batch raise): the law is called from Python
    between batch calls, on (B,) arrays, once per control tick. Per-episode parameters go in
    through `expand("body_mass")`, `expand("body_inertia")` and `expand("dof_damping")`,
    computed with the arithmetic of `MujocoArm.set_params`, then `set_const()`. The initial
    state is written to the bound qpos and qvel and `forward()` computes qacc there, as
    `MujocoArm.reset` does. At each tick the law reads the bound qpos, qvel and qacc (the
    acceleration of the last physics step, one step behind the state, as in the single
    loop's callback), and its command, divided by the gear, is written to the bound ctrl and
    held (zero-order hold) over the tick. The disturbance changes at every physics step, as in
    `loop.simulate`: with one step per tick it is written to the bound qfrc_applied before
    `step()`; with k steps per tick one `rollout(k)` call sets qfrc_applied before each of
    the k substeps. With velocity noise, omega gets the episode's noise and the acceleration
    is the difference of the measured velocity, as in the single loop.

Divergence
    An arm whose theta is NaN or beyond 100 rad, whose command is not finite, which MuJoCo
    flags as unstable (bad qpos, qvel or qacc warnings) or resets by itself (its time no
    longer matches the clock), or which MuJoCo raises on, is diverged at that tick: its
    later ticks are dropped, its ctrl is 0 and it is no longer stepped. The law keeps being
    called on all B arms, with the diverged arms' inputs replaced by zeros, so a NaN never
    reaches a law's arithmetic and cannot poison its neighbours.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.core import DIVERGED_ANGLE
from arm_control.control.batch_estimators import BatchModelEstimator
from arm_control.control.estimators import Estimator, ModelEstimator
from arm_control.control.laws import SMC, Law
from arm_control.errors import OptionError
from arm_control.experiments import factory as controllers_mod
from arm_control.plant.mujoco_arm import MujocoArm, make_plant
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario
from arm_control.signals import reference as reference_mod

if TYPE_CHECKING:
    from mujoco.batch import Batch

# The ranges the episodes are drawn from.
MASS_SCALE = (0.8, 1.2)  # true / model-file mass (and inertia)
DAMPING_SCALE = (0.7, 1.3)  # true / model-file joint damping
THETA_OFFSET = 0.3  # rad: theta0 = [initial] theta + U[-THETA_OFFSET, THETA_OFFSET]
DIST_AMPLITUDE = (0.0, 2.0)  # N m, of the sine disturbance
DIST_OMEGA = (0.5, 5.0)  # rad/s, of the sine disturbance

DEFAULT_CHUNK = 256  # episodes per batch: past about 256 the per-tick Python cost is amortised

#: MuJoCo's warnings that mean the state went bad (it then resets the simulation itself).
_BAD_WARNINGS = slice(
    int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADCTRL) + 1
)

#: The laws that do not need an identified network.
MODEL_LAWS = ("pd", "smc", "oracle")


# ---------------------------------------------------------------------------------------
# Episodes


@dataclass(frozen=True)
class Episodes:
    """The drawn parameters of B episodes, each field (B,)."""

    index: np.ndarray  # episode numbers, int
    mass_scale: np.ndarray  # true / model-file mass and inertia
    damping_scale: np.ndarray  # true / model-file damping
    theta0: np.ndarray  # rad, the absolute initial angle
    dist_amplitude: np.ndarray  # N m
    dist_omega: np.ndarray  # rad/s
    noise_seed: np.ndarray  # int, seed of the episode's velocity noise

    def __len__(self) -> int:
        return len(self.index)

    def subset(self, rows: Any) -> Episodes:
        """The episodes at positions `rows` (an index array, a slice or a mask)."""
        return Episodes(**{k: np.asarray(getattr(self, k)[rows]) for k in _EPISODE_FIELDS})

    def params(self, b: int) -> dict[str, Any]:
        """Episode b's parameters as JSON-ready Python numbers."""
        return {
            "mass_scale": float(self.mass_scale[b]),
            "damping_scale": float(self.damping_scale[b]),
            "theta0": float(self.theta0[b]),
            "dist_amplitude": float(self.dist_amplitude[b]),
            "dist_omega": float(self.dist_omega[b]),
            "noise_seed": int(self.noise_seed[b]),
        }


_EPISODE_FIELDS = (
    "index", "mass_scale", "damping_scale", "theta0", "dist_amplitude", "dist_omega", "noise_seed"
)  # fmt: skip


def _between(u: np.ndarray, lo_hi: tuple[float, float]) -> np.ndarray:
    lo, hi = lo_hi
    return lo + (hi - lo) * u


def draw_episodes(scenario: Scenario, n: int, seed: int) -> Episodes:
    """Draw the parameters of episodes 0 .. n-1 (see the module docstring).

    Args:
        scenario: gives the initial angle the offsets are drawn around.
        n: the number of episodes, >= 1.
        seed: the seed of `np.random.default_rng`, >= 0.

    Returns:
        The episodes; episode i's parameters depend on `seed` and i only.
    """
    # One row of six uniforms per episode, read in order: a prefix of a longer sweep.
    u = np.random.default_rng(seed).random((n, 6))
    return Episodes(
        index=np.arange(n),
        mass_scale=_between(u[:, 0], MASS_SCALE),
        damping_scale=_between(u[:, 1], DAMPING_SCALE),
        theta0=scenario.initial.theta + _between(u[:, 2], (-THETA_OFFSET, THETA_OFFSET)),
        dist_amplitude=_between(u[:, 3], DIST_AMPLITUDE),
        dist_omega=_between(u[:, 4], DIST_OMEGA),
        # random() gives k / 2^53, so this is the integer k exactly.
        noise_seed=(u[:, 5] * 2.0**53).astype(np.int64),
    )


def episode_scenario(scenario: Scenario, episodes: Episodes, b: int) -> Scenario:
    """The single-arm scenario of episode b: what `loop.simulate` runs for it."""
    p = episodes.params(b)
    return scenario.replace(
        plant={"mass_scale": p["mass_scale"], "damping_scale": p["damping_scale"]},
        initial={"theta": p["theta0"]},
        disturbance={
            "kind": "sine", "amplitude": p["dist_amplitude"], "omega": p["dist_omega"], "start": 0.0
        },
        run={"seed": p["noise_seed"]},
    )  # fmt: skip


# ---------------------------------------------------------------------------------------
# Laws


def nominal_scenario(scenario: Scenario) -> Scenario:
    """The scenario with the plant's mass and damping scales at 1: the model-file arm."""
    return scenario.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0})


def nominal_plant(scenario: Scenario) -> MujocoArm:
    """The model-file MuJoCo arm of the scenario, which every batch starts from.

    Raises:
        OptionError: the scenario's plant is not the MuJoCo arm.
    """
    if scenario.plant.kind != "mujoco":
        raise OptionError(
            f"sweep steps the MuJoCo arm with mujoco.batch; the scenario's plant is "
            f'{scenario.plant.kind!r} (set [plant] kind = "mujoco")'
        )
    plant = make_plant(nominal_scenario(scenario))
    assert isinstance(plant, MujocoArm)
    return plant


def network_estimator(
    scenario: Scenario, plant: MujocoArm, weights: str | Path | None = None
) -> tuple[Estimator | None, str]:
    """The estimator for the network laws, and a line saying which it is.

    Without `weights` and without the shipped file, the afsmc law falls back to the
    nominal model with the saturation known, `ModelEstimator(nominal, knows_saturation=True)`.

    Returns:
        (None, description) to let `controllers.build` load the network, or (the
        fallback estimator, description).
    """
    if weights is None and not controllers_mod.SHIPPED_WEIGHTS.exists():
        return (
            ModelEstimator(plant.nominal, plant.gain, knows_saturation=True),
            f"nominal model with the saturation known (fallback: no network weights, "
            f"{controllers_mod.SHIPPED_WEIGHTS.name} is missing)",
        )
    path = Path(weights) if weights is not None else controllers_mod.SHIPPED_WEIGHTS
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError as exc:
        raise OptionError(f"--weights: cannot read {path} ({exc.strerror})") from None
    return None, f"network {path.name} sha256:{digest}"


def make_law(
    name: str,
    scenario: Scenario,
    plant: MujocoArm,
    episodes: Episodes,
    *,
    weights: str | Path | None = None,
    estimator: Estimator | None = None,
) -> Law:
    """The batched law `name` for these episodes.

    The oracle is `SMC(gains.oracle, BatchModelEstimator(...), "oracle")` with each arm's
    true constants; every other law is `controllers.build` on the nominal plant (smc on the
    nominal model, the network laws on `estimator` if given, else the network).
    """
    if name == "oracle":
        est = BatchModelEstimator.from_scales(
            plant.nominal, episodes.mass_scale, episodes.damping_scale, plant.gain
        )
        return SMC(scenario.controller.oracle, est, "oracle")
    if name in MODEL_LAWS:
        return controllers_mod.build(name, scenario, plant)
    return controllers_mod.build(name, scenario, plant, weights=weights, estimator=estimator)


# ---------------------------------------------------------------------------------------
# One chunk: B arms stepped together


@dataclass
class ChunkTrace:
    """What one chunk recorded, per control tick and arm: arrays (ticks, B).

    Rows at or after an arm's `done` tick are not part of its run.
    """

    t: np.ndarray  # (ticks,) s, the time at each tick (MuJoCo's clock)
    theta: np.ndarray  # rad
    omega: np.ndarray  # rad/s, as measured (with noise, if any)
    theta_d: np.ndarray  # (ticks,) rad, the reference
    v: np.ndarray  # N m, the law's command
    u: np.ndarray  # N m, the actuator force applied over the tick
    done: np.ndarray  # (B,) int, ticks that belong to each arm's run
    reason: list[str | None]  # why each arm diverged, None if it did not
    wall_s: float = 0.0  # s, the stepping loop's wall time
    physics_steps: int = 0  # physics steps per arm the loop took

    @property
    def error(self) -> np.ndarray:
        """e = theta - theta_d, rad, (ticks, B)."""
        return self.theta - self.theta_d[:, None]

    @property
    def diverged(self) -> np.ndarray:
        """(B,) bool."""
        return np.array([r is not None for r in self.reason])


def _apply_parameters(batch: Batch, arm: MujocoArm, episodes: Episodes) -> None:
    """Give each simulation its episode's mass, inertia and damping, then set_const()."""
    m = arm.model
    nominal = arm.nominal
    # MujocoArm.set_params scales by params.mass / self.params.mass; the same arithmetic
    # here gives bit-identical models.
    ratio = (nominal.mass * episodes.mass_scale) / nominal.mass
    moving = [b for b in range(m.nbody) if arm._moves(b, int(m.jnt_bodyid[arm.joint_id]))]
    mass, inertia = batch.expand("body_mass"), batch.expand("body_inertia")
    for b in moving:
        mass[:, b] *= ratio
        inertia[:, b, :] *= ratio[:, None]
    dof = int(m.jnt_dofadr[arm.joint_id])
    batch.expand("dof_damping")[:, dof] = nominal.damping * episodes.damping_scale
    batch.set_const()


def _scale_payload(batch: Batch, arm: MujocoArm, ratio: np.ndarray) -> None:
    """Scale the moving bodies' masses and inertias by `ratio` (B,) mid-run (the payload)."""
    m = arm.model
    mass, inertia = batch.expand("body_mass"), batch.expand("body_inertia")
    for b in range(m.nbody):
        if arm._moves(b, int(m.jnt_bodyid[arm.joint_id])):
            mass[:, b] *= ratio
            inertia[:, b, :] *= ratio[:, None]
    batch.set_const()


def run_chunk(
    scenario: Scenario,
    law: Law,
    episodes: Episodes,
    *,
    plant: MujocoArm | None = None,
    threads: int = 0,
    progress: Callable[[int], None] | None = None,
) -> ChunkTrace:
    """Run `law` on the B arms of `episodes` at once, for the scenario's duration.

    This is `loop.simulate` for a batch: the same ticks, zero-order hold, measurements and
    divergence rules (see the module docstring), with the law's array path on (B,) arrays.

    Args:
        scenario: the run; its disturbance, plant scales and initial angle are replaced
            by each episode's.
        law: the controller, built for these episodes (see `make_law`); it is reset here.
        episodes: the B episodes.
        plant: the nominal MuJoCo arm (`nominal_plant`), or None to build it.
        threads: the batch's threads, 0 for all cores.
        progress: called with the number of ticks done since its last call.

    Returns:
        The chunk's trace.
    """
    # Imported here: mujoco.batch builds its field tables on import, and the CLI imports
    # every subcommand's module to build its parser.
    from mujoco.batch import Batch, SimulationError

    arm = nominal_plant(scenario) if plant is None else plant
    B = len(episodes)
    run = scenario.run
    n_sub = scenario.steps_per_tick
    h = arm.timestep
    dt = run.control_dt
    ticks = int(round(run.duration / dt))
    t_ticks = np.arange(ticks) * dt
    xd_a, xdd_a, xddd_a = reference_mod.evaluate(scenario.reference, t_ticks)
    xd_l, xdd_l, xddd_l = xd_a.tolist(), xdd_a.tolist(), xddd_a.tolist()
    # The disturbance's times, one per physics step, exactly as loop.simulate forms them.
    steps_t = np.arange(ticks * n_sub) * h
    steps_l = steps_t.tolist()
    amp, w_dist = episodes.dist_amplitude.astype(float), episodes.dist_omega.astype(float)
    sigma = scenario.sensor.velocity_noise
    noise = None
    if sigma > 0:
        # Each episode's own stream, as loop.simulate draws it from run.seed.
        noise = np.empty((ticks, B))
        for b in range(B):
            noise[:, b] = np.random.default_rng(int(episodes.noise_seed[b])).normal(
                0.0, sigma, ticks
            )

    batch = Batch(arm.model, B, nthread=threads)
    _apply_parameters(batch, arm, episodes)
    qadr = int(arm.model.jnt_qposadr[arm.joint_id])
    dadr = int(arm.model.jnt_dofadr[arm.joint_id])
    aid = arm.actuator_id
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    qpos_all, qvel_all = batch.bind("qpos"), batch.bind("qvel")
    qfrc_all, ctrl_all = batch.bind("qfrc_applied"), batch.bind("ctrl")
    qpos_all[:, qadr] = episodes.theta0
    qvel_all[:, dadr] = scenario.initial.omega
    ctrl_all[:] = 0.0
    qfrc_all[:] = 0.0
    batch.forward()
    # Views taken once: each is a strided (B,) column of the batch's live arrays.
    qpos, qvel, qfrc, ctrl = (
        qpos_all[:, qadr],
        qvel_all[:, dadr],
        qfrc_all[:, dadr],
        ctrl_all[:, aid],
    )
    qacc = batch.bind("qacc")[:, dadr]
    force = batch.bind("actuator_force")[:, aid]
    clock = batch.bind("time")
    warn = batch.warning[:, _BAD_WARNINGS, 1]
    inv_gear = 1.0 / arm.gear

    law.reset(B, dt)
    payload = scenario.payload
    payload_tick = (
        int(math.ceil(payload.time / dt - 1e-9))
        if payload.mass_scale != 1.0 and payload.time < run.duration
        else ticks + 1
    )
    oracle_est = getattr(law, "estimator", None)

    rec_theta = np.full((ticks, B), np.nan)
    rec_omega = np.full((ticks, B), np.nan)
    rec_v = np.full((ticks, B), np.nan)
    rec_u = np.full((ticks, B), np.nan)
    rec_t = np.full(ticks, np.nan)
    done = np.full(B, ticks, dtype=np.int64)
    reason: list[str | None] = [None] * B
    alive = np.ones(B, dtype=bool)
    any_dead = False
    ids: np.ndarray | None = None  # the simulations to step; None for all
    ref = 0  # an alive arm, whose clock is the clock
    zeros = np.zeros(B)
    dist = np.empty(B)
    ctl = np.empty((B, n_sub, 1)) if n_sub > 1 else None
    omega_prev = zeros
    qfrc_spec = int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
    report = max(1, ticks // 50)
    reported = 0
    half_h = 0.5 * h

    def kill(mask: np.ndarray, k: int, why: str) -> None:
        nonlocal any_dead, ids, ref
        for b in np.flatnonzero(mask & alive):
            done[b], reason[b] = k, why
        alive[mask] = False
        ctrl[~alive] = 0.0
        any_dead = True
        ids = np.flatnonzero(alive).astype(np.int32)
        if len(ids):
            ref = int(ids[0])

    start = time.perf_counter()
    k = 0
    try:
        with np.errstate(all="ignore"):
            for k in range(ticks):
                if k == payload_tick:
                    # As MujocoArm.set_params: the ratio of new to old mass, then set_const.
                    mass_now = arm.nominal.mass * episodes.mass_scale
                    ratio = (mass_now * payload.mass_scale) / mass_now
                    _scale_payload(batch, arm, ratio)
                    if isinstance(oracle_est, BatchModelEstimator):
                        law.estimator = oracle_est.scaled_mass(payload.mass_scale)  # type: ignore[attr-defined]
                # Copies, not views: a law may keep its inputs for the next tick.
                theta = qpos.copy()
                if noise is None:
                    omega = qvel.copy()
                    acc = qacc.copy()
                else:
                    omega = qvel + noise[k]
                    # An encoder-only arm: the acceleration is the difference of measured velocity.
                    acc = (omega - omega_prev) / dt if k > 0 else zeros.copy()
                    omega_prev = omega
                bad = ~(np.abs(theta) <= DIVERGED_ANGLE)  # also catches NaN
                if bad.any() and (bad & alive).any():
                    kill(bad, k, "theta not finite or beyond 100 rad")
                if any_dead:
                    if not alive.any():
                        break
                    dead = ~alive
                    theta[dead] = 0.0
                    omega[dead] = 0.0
                    acc[dead] = 0.0
                rec_t[k] = clock[ref]
                v = law.step(theta, omega, acc, xd_l[k], xdd_l[k], xddd_l[k])
                finite = np.isfinite(v)
                if not finite.all() and (~finite & alive).any():
                    kill(~finite, k, "command not finite")
                    if not alive.any():
                        break
                np.multiply(v, inv_gear, out=ctrl)
                if any_dead:
                    ctrl[~alive] = 0.0
                base = k * n_sub
                if ctl is None:
                    np.multiply(w_dist, steps_l[base], out=dist)
                    np.sin(dist, out=dist)
                    np.multiply(amp, dist, out=qfrc)
                    try:
                        batch.step(ids)
                    except SimulationError as exc:
                        kill(np.isin(np.arange(B), exc.ids), k, f"MuJoCo error: {exc}")
                else:
                    for j in range(n_sub):
                        np.multiply(w_dist, steps_l[base + j], out=dist)
                        np.sin(dist, out=dist)
                        np.multiply(amp, dist, out=ctl[:, j, 0])
                    c = ctl if ids is None else ctl[ids]
                    try:
                        batch.rollout(n_sub, control=c, control_spec=qfrc_spec, record=(), ids=ids)
                    except SimulationError as exc:
                        kill(np.isin(np.arange(B), exc.ids), k, f"MuJoCo error: {exc}")
                rec_theta[k] = theta
                rec_omega[k] = omega
                rec_v[k] = v
                rec_u[k] = force
                # MuJoCo resets a simulation whose state turns bad, with a warning: the reset
                # shows as a warning or as a clock that no longer matches the steps taken.
                late = np.abs(clock - (base + n_sub) * h) > half_h
                if late.any() and (late & alive).any():
                    kill(late, k, "MuJoCo reset the simulation (clock mismatch)")
                if warn.any():
                    flagged = warn.any(axis=1)
                    if (flagged & alive).any():
                        kill(flagged, k, "MuJoCo flagged a bad state and reset it")
                if progress is not None and (k + 1) % report == 0:
                    progress(report)
                    reported += report
            else:
                k = ticks
    finally:
        wall = time.perf_counter() - start
        if isinstance(oracle_est, BatchModelEstimator):
            law.estimator = oracle_est  # type: ignore[attr-defined]
    if progress is not None and reported < ticks:
        progress(ticks - reported)
    return ChunkTrace(
        t=rec_t, theta=rec_theta, omega=rec_omega, theta_d=xd_a, v=rec_v, u=rec_u,
        done=done, reason=reason, wall_s=wall, physics_steps=k * n_sub,
    )  # fmt: skip


def chunk_metrics(scenario: Scenario, trace: ChunkTrace, umax: float) -> list[dict[str, Any]]:
    """`metrics.compute` for each arm of a chunk, on the ticks of its own run."""
    duration = scenario.run.duration
    err = trace.error
    out = []
    for b in range(len(trace.done)):
        d = int(trace.done[b])
        out.append(
            metrics_mod.compute(
                trace.t[:d], err[:d, b], trace.v[:d, b], trace.u[:d, b], umax, duration
            )
        )
    return out


def time_sweep(
    n_arms: int = 256,
    controller: str = "afsmc",
    duration: float = 2.0,
    seed: int = 0,
    *,
    threads: int = 0,
    scenario: Scenario | None = None,
    weights: str | Path | None = None,
) -> float:
    """Microseconds per arm-step of one batched chunk: the benchmark's entry point.

    Args:
        n_arms: B, the episodes stepped together.
        controller: a name of `controllers.CONTROLLERS`.
        duration: simulated seconds.
        seed: the episodes' seed.
        threads: the batch's threads, 0 for all cores.
        scenario: the scenario, default the shipped paper.toml.
        weights: network weights for the network laws (default: shipped, else fallback).

    Returns:
        Wall time of the stepping loop / (arms x physics steps), us.
    """
    sc = scenario_mod.load(None) if scenario is None else scenario
    sc = sc.replace(run={"duration": duration})
    plant = nominal_plant(sc)
    eps = draw_episodes(sc, n_arms, seed)
    est, _ = network_estimator(sc, plant, weights)
    law = make_law(controller, sc, plant, eps, weights=weights, estimator=est)
    trace = run_chunk(sc, law, eps, plant=plant, threads=threads)
    return trace.wall_s / (n_arms * max(1, trace.physics_steps)) * 1e6
