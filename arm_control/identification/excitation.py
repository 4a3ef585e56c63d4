"""Identification data: many short rollouts of the arm under random piecewise-constant commands."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import mujoco
import mujoco.batch
import numpy as np
import numpy.typing as npt

from arm_control.errors import ArmControlError
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import ArmParams
from arm_control.scenario.arm import Plant, make_plant
from arm_control.scenario.spec import Scenario
from arm_control.signals import reference as reference_mod

#: Below this share of the acceleration's spread the torque's effect is lost in the rest.
MIN_TORQUE_SHARE = 1e-3
#: Each of the saturated and the unsaturated samples must be at least this fraction.
MIN_FRACTION = 0.01


class ExcitationError(ArmControlError):
    """The plant cannot be excited enough to identify f, g and phi from its rollouts."""


@dataclass(frozen=True)
class ExcitationOptions:
    """How the arm is excited: `rollouts` runs of `duration` from random states, with v
    held for `hold` at a time at values uniform in +-v_factor umax.

    Raises:
        ValueError: a field out of range, named.
    """

    rollouts: int = 800  # independent short runs
    duration: float = 0.06  # s, each run's length
    hold: float = 0.02  # s, how long each random command is held
    v_factor: float = 2.5  # commands are uniform in +-v_factor umax (> 1: saturation is seen)
    theta_margin: float = 0.3  # rad, initial theta beyond the reference's range on each side
    omega_margin: float = 1.5  # rad/s, initial |omega| up to the reference's peak plus this
    heldout: float = 0.2  # fraction of the rollouts held out for evaluation
    stride: int = 10  # training keeps every stride-th sample of a rollout (they correlate)
    noise: float = 0.0  # rad/s RMS on omega; > 0: acceleration by differentiating omega
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("rollouts", "stride"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ExcitationOptions.{name} must be an integer >= 1, got {v!r}")
        if self.rollouts < 2:
            raise ValueError(f"ExcitationOptions.rollouts must be >= 2, got {self.rollouts!r}")
        for name in ("duration", "hold"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ExcitationOptions.{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.v_factor) and self.v_factor > 1):
            raise ValueError(f"ExcitationOptions.v_factor must be > 1, got {self.v_factor!r}")
        for name in ("theta_margin", "omega_margin", "noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ExcitationOptions.{name} must be finite and >= 0, got {v!r}")
        if not (0 < self.heldout < 1):
            raise ValueError(f"ExcitationOptions.heldout must be in (0, 1), got {self.heldout!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"ExcitationOptions.seed must be an integer >= 0, got {self.seed!r}")

    def to_dict(self) -> dict[str, float | int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Region:
    """Where the rollouts start: the states the controller visits, with margins."""

    theta_lo: float  # rad
    theta_hi: float  # rad
    omega_max: float  # rad/s, |omega| <= omega_max
    v_max: float  # N m, |v| <= v_max


@dataclass(frozen=True)
class Samples:
    """Samples of the arm, each (N,): the state before a step, the command v, the applied
    u = sat(v) and the acceleration over the step; `rollout` says which run each came from."""

    theta: np.ndarray  # rad
    omega: np.ndarray  # rad/s
    v: np.ndarray  # N m
    u: np.ndarray  # N m
    acc: np.ndarray  # rad/s^2
    rollout: np.ndarray  # int

    def __len__(self) -> int:
        return int(self.theta.shape[0])

    def take(self, index: npt.ArrayLike) -> Samples:
        return Samples(*(getattr(self, f.name)[index] for f in fields(self)))

    @property
    def phi(self) -> np.ndarray:
        """phi = u - v, N m."""
        return self.u - self.v


@dataclass(frozen=True)
class Dataset:
    """Training and held-out samples of one plant.

    `train` is what a sensor would give: with noise, omega filtered and the acceleration
    differentiated from it. `heldout` is the plant's own state and acceleration, for
    judging the model.
    """

    train: Samples
    heldout: Samples
    region: Region
    params: ArmParams  # the plant's true constants
    gain: str  # "physical" or "paper"
    options: ExcitationOptions = field(default_factory=ExcitationOptions)

    @property
    def umax(self) -> float:
        return self.params.umax


def region(scenario: Scenario, umax: float, options: ExcitationOptions) -> Region:
    """The excitation region: the reference's range over the run, and the initial state,
    with the margins of `options`; v within +-v_factor umax."""
    t = np.arange(0.0, scenario.run.duration + 1e-12, scenario.run.control_dt)
    xd, xd_dot, _ = reference_mod.evaluate(scenario.reference, t)
    theta0, omega0 = scenario.single("initial", "theta"), scenario.single("initial", "omega")
    lo = min(float(xd.min()), theta0) - options.theta_margin
    hi = max(float(xd.max()), theta0) + options.theta_margin
    w = max(float(np.abs(xd_dot).max()), abs(omega0)) + options.omega_margin
    if hi <= lo:
        hi, lo = lo + 1e-3, lo - 1e-3
    return Region(lo, hi, max(w, 1e-3), options.v_factor * umax)


def rollout(
    plant: Plant, theta0: np.ndarray, omega0: np.ndarray, v: np.ndarray
) -> dict[str, np.ndarray]:
    """Run n rollouts of nstep physics steps with the commands v held over each step.

    The MuJoCo arm is stepped by `mujoco.batch.Batch.rollout`. Its derived fields (qacc,
    actuator_force) recorded after substep k describe the state before that substep,
    while qpos and qvel are after it; so the state of row k is the initial state for
    k = 0 and the recorded qpos, qvel of row k - 1 after that. The analytic arm is stepped
    by its vectorised RK4, with the acceleration taken at the start of each step, which is
    also what the closed loop measures.

    Args:
        plant: the arm.
        theta0, omega0: initial states, rad and rad/s, (n,).
        v: commands, N m, (n, nstep).

    Returns:
        theta, omega (the state before each step), u (the applied torque) and acc (the
        acceleration over the step), each (n, nstep).
    """
    n, nstep = v.shape
    if isinstance(plant, MujocoArm):
        m = plant.model
        q, dof, act = m.jnt_qposadr[plant.joint_id], m.jnt_dofadr[plant.joint_id], plant.actuator_id
        batch = mujoco.batch.Batch(m, n, nthread=0)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        batch.qpos[:, q] = theta0
        batch.qvel[:, dof] = omega0
        ctrl = np.zeros((n, nstep, m.nu))
        ctrl[:, :, act] = v / plant.gear
        rec = batch.rollout(nstep, control=ctrl, record=("qpos", "qvel", "qacc", "qfrc_actuator"))
        theta = np.concatenate([theta0[:, None], rec["qpos"][:, :-1, q]], axis=1)
        omega = np.concatenate([omega0[:, None], rec["qvel"][:, :-1, dof]], axis=1)
        # The applied joint torque (actuator force x gear), as the closed loop records u.
        u = rec["qfrc_actuator"][:, :, dof].copy()
        acc = rec["qacc"][:, :, dof].copy()
        return {"theta": theta, "omega": omega, "u": u, "acc": acc}
    assert isinstance(plant, AnalyticArm)
    umax, h = plant.params.umax, plant.timestep
    out = {k: np.empty((n, nstep)) for k in ("theta", "omega", "u", "acc")}
    th, om = np.array(theta0, dtype=float), np.array(omega0, dtype=float)
    zero = np.zeros(n)
    for k in range(nstep):
        u = np.clip(v[:, k], -umax, umax)
        out["theta"][:, k], out["omega"][:, k], out["u"][:, k] = th, om, u
        out["acc"][:, k] = plant.accel(th, om, u, zero)
        th, om = plant.rk4(th, om, u, zero, h)
    return out


def _differentiate(omega: np.ndarray, hold_steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed omega and its derivative from noisy omega (n, nstep), segment by segment.

    Within one hold the applied torque is constant, so omega is smooth there; a quadratic
    Savitzky-Golay fit over each hold (zero phase, its own polynomial at the ends) gives
    both without smearing the jumps of the acceleration where the command changes.
    """
    # Imported here: scipy.signal takes seconds to import, and only noisy identification uses it.
    from scipy.signal import savgol_filter

    n, nstep = omega.shape
    seg = omega.reshape(n, nstep // hold_steps, hold_steps)
    window = hold_steps if hold_steps % 2 else hold_steps - 1
    smooth = savgol_filter(seg, window, 2, deriv=0, axis=-1, mode="interp")
    acc = savgol_filter(seg, window, 2, deriv=1, delta=h, axis=-1, mode="interp")
    return smooth.reshape(n, nstep), acc.reshape(n, nstep)


def _check(samples: Samples, umax: float) -> None:
    """Raise ExcitationError if the data cannot identify f, g and phi."""
    values = np.stack([samples.theta, samples.omega, samples.v, samples.u, samples.acc])
    if not np.all(np.isfinite(values)):
        raise ExcitationError("the excitation rollouts diverged: their data hold NaN or inf")
    for name in ("theta", "omega", "v", "acc"):
        if float(np.std(getattr(samples, name))) <= 0:
            raise ExcitationError(f"the excitation shows no variation of {name}")
    sat = np.abs(samples.v - samples.u) > 1e-9 * (1.0 + np.abs(samples.v))
    frac = float(sat.mean())
    if frac < MIN_FRACTION or frac > 1 - MIN_FRACTION:
        raise ExcitationError(
            f"{100 * frac:.1f}% of the excitation's commands saturate (umax = {umax:g} N m); "
            "phi cannot be identified unless both saturated and unsaturated ones occur"
        )
    # How much of the acceleration the torque explains: a linear fit on features that
    # span this arm's f, plus a gain on u.
    th = samples.theta
    basis = np.stack([np.ones_like(th), th, samples.omega, np.cos(th), np.sin(th), samples.u], 1)
    coef, *_ = np.linalg.lstsq(basis, samples.acc, rcond=None)
    share = float(np.std(coef[-1] * samples.u) / np.std(samples.acc))
    if not share >= MIN_TORQUE_SHARE:
        raise ExcitationError(
            f"the torque explains {share:.2g} of the acceleration's spread (umax = {umax:g} N m), "
            f"under {MIN_TORQUE_SHARE:g}: g cannot be identified"
        )


def collect(
    scenario: Scenario, options: ExcitationOptions | None = None, plant: Plant | None = None
) -> Dataset:
    """Roll out the scenario's plant under random excitation and split it by rollout.

    Initial states are uniform over the `region`; each rollout holds a uniformly drawn v
    for `hold` seconds at a time. Deterministic for a given `options.seed`.

    Args:
        scenario: the scenario; its plant (MuJoCo by default) is rolled out.
        options: the excitation; the defaults if None.
        plant: the plant to roll out instead of `make_plant(scenario)`.

    Returns:
        The dataset.

    Raises:
        ExcitationError: the rollouts diverged, or saturation or the torque's effect is
            not seen.
    """
    opts = options if options is not None else ExcitationOptions()
    plant = make_plant(scenario) if plant is None else plant
    h = plant.timestep
    hold_steps = max(1, int(round(opts.hold / h)))
    nseg = max(1, int(round(opts.duration / (hold_steps * h))))
    nstep = nseg * hold_steps
    if opts.noise > 0 and hold_steps < 5:
        raise ExcitationError(
            f"hold = {opts.hold} s is {hold_steps} steps; differentiating noisy omega needs >= 5"
        )
    umax = plant.params.umax
    reg = region(scenario, umax, opts)
    rng = np.random.default_rng(opts.seed)
    n = opts.rollouts
    theta0 = rng.uniform(reg.theta_lo, reg.theta_hi, n)
    omega0 = rng.uniform(-reg.omega_max, reg.omega_max, n)
    v = np.repeat(rng.uniform(-reg.v_max, reg.v_max, (n, nseg)), hold_steps, axis=1)
    n_held = min(n - 1, max(1, int(round(opts.heldout * n))))
    held = np.zeros(n, dtype=bool)
    held[rng.permutation(n)[:n_held]] = True
    # The noise is drawn last, so that the same seed gives the same rollouts and split
    # with and without it.
    noise = rng.normal(0.0, opts.noise, (n, nstep)) if opts.noise > 0 else None

    rec = rollout(plant, theta0, omega0, v)
    ids = np.broadcast_to(np.arange(n)[:, None], (n, nstep))
    omega_m, acc_m = rec["omega"], rec["acc"]
    if noise is not None:
        omega_m, acc_m = _differentiate(rec["omega"] + noise, hold_steps, h)
    keep = np.zeros(nstep, dtype=bool)
    keep[min(opts.stride // 2, nstep - 1) :: opts.stride] = True
    tr = ~held[:, None] & keep[None, :]
    train = Samples(rec["theta"][tr], omega_m[tr], v[tr], rec["u"][tr], acc_m[tr], ids[tr])
    he = np.broadcast_to(held[:, None], (n, nstep))
    heldout = Samples(
        rec["theta"][he], rec["omega"][he], v[he], rec["u"][he], rec["acc"][he], ids[he]
    )
    _check(train, umax)
    _check(heldout, umax)
    return Dataset(train, heldout, reg, plant.params, plant.gain, opts)


def as_arrays(samples: Samples) -> dict[str, np.ndarray]:
    """The samples as a dict of arrays, for saving."""
    return {f.name: getattr(samples, f.name) for f in fields(samples)}
