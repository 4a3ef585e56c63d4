"""Identification data: many short rollouts of the arm under random piecewise-constant commands.

On n joints each joint is driven by its own command, held and redrawn uniformly within
+-v_factor umax_i, so that every joint's saturation is exercised; the samples are
(N, n) arrays, joint axis last, and the true f and g (the diagonal of M^-1) that judge a
model come from MuJoCo itself (`true_fg`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

import mujoco
import mujoco.batch
import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.errors import ArmControlError
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import ArmParams, drift, input_gain, saturate
from arm_control.scenario.arm import Plant, make_plant
from arm_control.scenario.spec import Scenario
from arm_control.signals import reference as reference_mod

#: Below this share of the acceleration's spread the torque's effect is lost in the rest.
MIN_TORQUE_SHARE = 1e-3
#: Each of the saturated and the unsaturated samples must be at least this fraction.
MIN_FRACTION = 0.01


class ExcitationError(ArmControlError):
    """The plant cannot be excited enough to identify f, g and phi from its rollouts."""


#: MuJoCo's warnings of a bad state, which it resets (as `closed_loop.engines.BAD_WARNINGS`).
_BAD_WARNINGS = slice(
    int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADCTRL) + 1
)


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
    # Rollouts started on the region's path (the reference, or a run's visited states),
    # on top of `rollouts` from the box: 0 keeps the box alone, as every shipped weights
    # file was identified.
    path_rollouts: int = 0
    path_spread: float = 0.25  # path starts are offset within +-path_spread x the margins

    def __post_init__(self) -> None:
        what = "ExcitationOptions."
        checks.integer(self.rollouts, what + "rollouts", minimum=2)
        checks.integer(self.stride, what + "stride", minimum=1)
        checks.integer(self.seed, what + "seed", minimum=0)
        checks.integer(self.path_rollouts, what + "path_rollouts", minimum=0)
        checks.number(self.path_spread, what + "path_spread", minimum=0)
        for name in ("duration", "hold"):
            checks.number(getattr(self, name), what + name, above=0)
        checks.number(self.v_factor, what + "v_factor", above=1)
        for name in ("theta_margin", "omega_margin", "noise"):
            checks.number(getattr(self, name), what + name, minimum=0)
        checks.number(self.heldout, what + "heldout", above=0, below=1)

    def to_dict(self) -> dict[str, float | int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Region:
    """Where the rollouts start: a box around the states the controller visits, with
    margins, each field (n,) joint by joint; and the path those states lie on, (T, n)
    (the reference, or the states a run visited), where the path rollouts start."""

    theta_lo: np.ndarray  # rad
    theta_hi: np.ndarray  # rad
    omega_max: np.ndarray  # rad/s, |qd_i| <= omega_max_i
    v_max: np.ndarray  # N m, |v_i| <= v_max_i
    path_theta: np.ndarray | None = None  # rad, (T, n)
    path_omega: np.ndarray | None = None  # rad/s, (T, n)

    def on_path(self, theta: np.ndarray, omega: np.ndarray) -> Region:
        """This box with the path (theta, omega), (T, n) each, in place of its own."""
        th, om = np.asarray(theta, dtype=np.float64), np.asarray(omega, dtype=np.float64)
        n = np.size(self.theta_lo)
        if th.ndim != 2 or th.shape[1] != n or om.shape != th.shape or len(th) == 0:
            raise ExcitationError(
                f"a path is (T, {n}) angles and velocities; got {th.shape} and {om.shape}"
            )
        if not (np.all(np.isfinite(th)) and np.all(np.isfinite(om))):
            raise ExcitationError("the path holds NaN or inf")
        return dataclasses.replace(self, path_theta=th, path_omega=om)


@dataclass(frozen=True)
class Samples:
    """Samples of the arm, each (N, n), joint axis last: the state (q, qd) before a step,
    the command v, the applied joint torque u = sat(v) and the acceleration qdd over the
    step; `rollout` (N,) says which run each came from."""

    theta: np.ndarray  # rad, q
    omega: np.ndarray  # rad/s, qd
    v: np.ndarray  # N m
    u: np.ndarray  # N m
    acc: np.ndarray  # rad/s^2, qdd
    rollout: np.ndarray  # int, (N,)

    def __len__(self) -> int:
        return int(self.theta.shape[0])

    def take(self, index: npt.ArrayLike) -> Samples:
        return Samples(*(getattr(self, f.name)[index] for f in fields(self)))

    @property
    def phi(self) -> np.ndarray:
        """phi = u - v, N m, (N, n)."""
        return self.u - self.v


def joint_ranges(arm: MujocoArm) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), rad, (n,): each hinge's range, +-inf where it has none."""
    m = arm.model
    limited = m.jnt_limited[arm.joint_ids].astype(bool)
    lo = np.where(limited, m.jnt_range[arm.joint_ids, 0], -np.inf)
    hi = np.where(limited, m.jnt_range[arm.joint_ids, 1], np.inf)
    return lo, hi


def true_model(arm: MujocoArm, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's true f and input matrix at states (N, n), from MuJoCo itself: f = qacc
    at zero command (mj_forward), (N, n), and M(q)^-1 over the hinges' dofs (mj_solveM on
    the unit vectors), (N, n, n): [k, i, j] is joint i's acceleration per N m at joint j."""
    m = arm.model
    d = mujoco.MjData(m)
    n = arm.n_joints
    f = np.empty((len(q), n))
    G = np.empty((len(q), n, n))
    unit = np.zeros((n, m.nv))
    unit[np.arange(n), arm.dofs] = 1.0
    out = np.empty((n, m.nv))
    for k in range(len(q)):
        d.qpos[:] = m.qpos0
        d.qpos[arm.qpos_adrs] = q[k]
        d.qvel[:] = 0.0
        d.qvel[arm.dofs] = qd[k]
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        f[k] = d.qacc[arm.dofs]
        mujoco.mj_solveM(m, d, out, unit)
        G[k] = out[:, arm.dofs].T  # row j of out is M^-1 e_j: column j of M^-1
    return f, G


def true_fg(arm: MujocoArm, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's true f and g, the diagonal of M^-1 (`true_model`), (N, n) each."""
    f, G = true_model(arm, q, qd)
    return f, np.diagonal(G, axis1=1, axis2=2).copy()


@dataclass(frozen=True)
class Dataset:
    """Training and held-out samples of one plant.

    `train` is what a sensor would give: with noise, qd filtered and the acceleration
    differentiated from it. `heldout` is the plant's own state and acceleration, for
    judging the model.
    """

    train: Samples
    heldout: Samples
    region: Region
    params: ArmParams | None  # the single hinge's true constants (eq. 30); None for n > 1
    gain: str  # "physical" or "paper"
    options: ExcitationOptions = field(default_factory=ExcitationOptions)
    arm: MujocoArm | None = None  # the MuJoCo plant rolled out; None for the analytic plant
    umax_per_joint: np.ndarray = field(default_factory=lambda: np.zeros(0))  # N m, (n,)
    #: Rollouts 0 .. box_rollouts - 1 started in the region's box, the rest on its path;
    #: None: all from the box.
    box_rollouts: int | None = None

    def from_box(self, samples: Samples) -> Samples:
        """The samples of the rollouts started in the box (all of them without path ones)."""
        if self.box_rollouts is None:
            return samples
        return samples.take(samples.rollout < self.box_rollouts)

    @property
    def umax(self) -> float:
        """The single hinge's umax, N m (`umax_per_joint` for n joints)."""
        if self.params is not None:
            return self.params.umax
        if self.n_joints != 1:
            raise ValueError(f"umax is a single hinge's; this arm has {self.n_joints}")
        return float(self.umax_per_joint[0])

    @property
    def n_joints(self) -> int:
        return int(self.train.theta.shape[1])

    @property
    def joint_names(self) -> tuple[str, ...]:
        if self.arm is not None:
            return self.arm.joint_names
        return tuple(f"joint{i}" for i in range(self.n_joints))

    def truth(self, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
        """The true f (N, n) and input matrix M^-1 (N, n, n) at the samples' states:
        MuJoCo's for the MuJoCo arm (`true_model`), eq. (30)'s for the analytic plant."""
        return self.truth_at(samples.theta, samples.omega)

    def truth_at(self, th: np.ndarray, om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The true f and input matrix at states (N, n), as `truth`."""
        if self.arm is not None:
            return true_model(self.arm, th, om)
        assert self.params is not None
        g = input_gain(self.params, th, om, self.gain)
        return drift(self.params, th, om, np.cos), np.asarray(g)[..., None]


def region(scenario: Scenario, umax: npt.ArrayLike, options: ExcitationOptions) -> Region:
    """The excitation region: the reference's range over the run, and the initial state,
    with the margins of `options`, joint by joint; v within +-v_factor umax_i; its path is
    the reference at each control tick."""
    umax = np.atleast_1d(np.asarray(umax, dtype=np.float64))
    n = umax.size
    t = np.arange(0.0, scenario.run.duration + 1e-12, scenario.run.control_dt)
    xd, xd_dot, _ = reference_mod.evaluate(scenario.reference, t, n)
    th0, om0 = scenario.per_joint("initial", "theta"), scenario.per_joint("initial", "omega")
    lo = np.minimum(xd.min(axis=0), th0) - options.theta_margin
    hi = np.maximum(xd.max(axis=0), th0) + options.theta_margin
    w = np.maximum(np.abs(xd_dot).max(axis=0), np.abs(om0)) + options.omega_margin
    flat = hi <= lo
    lo, hi = np.where(flat, lo - 1e-3, lo), np.where(flat, lo + 1e-3, hi)
    return Region(lo, hi, np.maximum(w, 1e-3), options.v_factor * umax, xd, xd_dot)


#: rad: how far inside a hinge's range every rollout starts.
RANGE_MARGIN = 0.05


def within_ranges(reg: Region, arm: MujocoArm | None, margin: float = RANGE_MARGIN) -> Region:
    """The region with each joint's start range kept inside its hinge's range (less
    `margin` rad on each side), where the hinge has one."""
    if arm is None:
        return reg
    lo, hi = joint_ranges(arm)
    if not np.any(np.isfinite(lo) | np.isfinite(hi)):
        return reg
    t_lo = np.clip(reg.theta_lo, lo + margin, hi - margin)
    t_hi = np.clip(reg.theta_hi, lo + margin, hi - margin)
    path = None if reg.path_theta is None else np.clip(reg.path_theta, lo + margin, hi - margin)
    return dataclasses.replace(
        reg, theta_lo=t_lo, theta_hi=np.maximum(t_hi, t_lo + 1e-3), path_theta=path
    )


def rollout(
    plant: Plant, theta0: np.ndarray, omega0: np.ndarray, v: np.ndarray
) -> dict[str, np.ndarray]:
    """Run R rollouts of nstep physics steps with the commands v held over each step.

    The MuJoCo arm is stepped by `mujoco.batch.Batch.rollout`. Its derived fields (qacc,
    actuator_force) recorded after substep k describe the state before that substep,
    while qpos and qvel are after it; so the state of row k is the initial state for
    k = 0 and the recorded qpos, qvel of row k - 1 after that. The analytic arm (one
    joint) is stepped by its vectorised RK4, with the acceleration taken at the start of
    each step, which is also what the closed loop measures.

    Args:
        plant: the arm (the MuJoCo plant, or the analytic plant).
        theta0, omega0: initial states, rad and rad/s, (R, n) (or (R,) for one joint).
        v: commands, N m, (R, nstep, n) (or (R, nstep) for one joint).

    Returns:
        theta, omega (the state before each step), u (the applied joint torque) and acc
        (the acceleration over the step), each of v's shape.
    """
    shape = v.shape
    R, nstep = shape[0], shape[1]
    v3 = v.reshape(R, nstep, -1)
    th0, om0 = theta0.reshape(R, -1), omega0.reshape(R, -1)
    if isinstance(plant, MujocoArm):
        m = plant.model
        q, dof, act = plant.qpos_adrs, plant.dofs, plant.actuator_ids
        batch = mujoco.batch.Batch(m, R, nthread=0)
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        batch.qpos[:, q] = th0
        batch.qvel[:, dof] = om0
        ctrl = np.zeros((R, nstep, m.nu))
        ctrl[:, :, act] = v3 / plant.gears
        rec = batch.rollout(nstep, control=ctrl, record=("qpos", "qvel", "qacc", "qfrc_actuator"))
        # MuJoCo resets a bad state (past 1e10, not finite) and steps on from rest: that
        # rollout's rows would pair its start with the reset arm's motion.
        reset = np.flatnonzero(batch.warning[:, _BAD_WARNINGS, 1].any(axis=1))
        if len(reset):
            raise ExcitationError(
                f"MuJoCo flagged a bad state in {len(reset)} of {R} excitation rollouts "
                f"(the first: rollout {int(reset[0])}) and reset it; their data would be "
                "the reset arm's"
            )
        theta = np.concatenate([th0[:, None, :], rec["qpos"][:, :-1][:, :, q]], axis=1)
        omega = np.concatenate([om0[:, None, :], rec["qvel"][:, :-1][:, :, dof]], axis=1)
        # The applied joint torque (actuator force x gear), as the closed loop records u.
        u = rec["qfrc_actuator"][:, :, dof]
        acc = rec["qacc"][:, :, dof]
        out = {"theta": theta, "omega": omega, "u": u, "acc": acc}
        return {k: np.ascontiguousarray(a).reshape(shape) for k, a in out.items()}
    assert isinstance(plant, AnalyticArm)
    if v3.shape[2] != 1:
        raise ValueError(f"the analytic plant has one joint; got commands for {v3.shape[2]}")
    umax, h = plant.params.umax, plant.timestep
    res = {k: np.empty((R, nstep)) for k in ("theta", "omega", "u", "acc")}
    th, om = np.array(th0[:, 0], dtype=float), np.array(om0[:, 0], dtype=float)
    zero = np.zeros(R)
    for k in range(nstep):
        u = saturate(v3[:, k, 0], umax, np.clip)
        res["theta"][:, k], res["omega"][:, k], res["u"][:, k] = th, om, u
        res["acc"][:, k] = plant.accel(th, om, u, zero)
        th, om = plant.rk4(th, om, u, zero, h)
    return {k: a.reshape(shape) for k, a in res.items()}


def _differentiate(omega: np.ndarray, hold_steps: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed qd and its derivative from noisy qd (R, nstep, n), segment by segment.

    Within one hold the applied torque is constant, so qd is smooth there; a quadratic
    Savitzky-Golay fit over each hold (zero phase, its own polynomial at the ends) gives
    both without smearing the jumps of the acceleration where the command changes.
    """
    # Imported here: scipy.signal takes seconds to import, and only noisy identification uses it.
    from scipy.signal import savgol_filter

    R, nstep, n = omega.shape
    seg = omega.reshape(R, nstep // hold_steps, hold_steps, n)
    window = hold_steps if hold_steps % 2 else hold_steps - 1
    smooth = savgol_filter(seg, window, 2, deriv=0, axis=2, mode="interp")
    acc = savgol_filter(seg, window, 2, deriv=1, delta=h, axis=2, mode="interp")
    return smooth.reshape(R, nstep, n), acc.reshape(R, nstep, n)


def _check(samples: Samples, umax: np.ndarray, names: tuple[str, ...]) -> None:
    """Raise ExcitationError if the data cannot identify f, g and phi at every joint."""
    values = np.stack([samples.theta, samples.omega, samples.v, samples.u, samples.acc])
    if not np.all(np.isfinite(values)):
        raise ExcitationError("the excitation rollouts diverged: their data hold NaN or inf")
    n = samples.theta.shape[1]
    for name in ("theta", "omega", "v", "acc"):
        std = np.std(getattr(samples, name), axis=0)
        if not np.all(std > 0):
            i = int(np.argmin(std > 0))
            raise ExcitationError(
                f"the excitation shows no variation of {name} at joint {names[i]!r}"
            )
    sat = np.abs(samples.v - samples.u) > 1e-9 * (1.0 + np.abs(samples.v))
    for i in range(n):
        frac = float(sat[:, i].mean())
        if frac < MIN_FRACTION or frac > 1 - MIN_FRACTION:
            raise ExcitationError(
                f"{100 * frac:.1f}% of the excitation's commands saturate at joint {names[i]!r} "
                f"(umax = {umax[i]:g} N m); phi cannot be identified unless both saturated "
                "and unsaturated ones occur"
            )
    # How much of each joint's acceleration its torque explains: a linear fit on features
    # that span a single hinge's f, for every joint, plus a gain on each joint's u.
    th = samples.theta
    basis = np.concatenate(
        [np.ones((len(th), 1)), th, samples.omega, np.cos(th), np.sin(th), samples.u], axis=1
    )
    coef, *_ = np.linalg.lstsq(basis, samples.acc, rcond=None)
    for i in range(n):
        share = float(
            np.std(coef[basis.shape[1] - n + i, i] * samples.u[:, i]) / np.std(samples.acc[:, i])
        )
        if not share >= MIN_TORQUE_SHARE:
            raise ExcitationError(
                f"the torque explains {share:.2g} of the acceleration's spread at joint "
                f"{names[i]!r} (umax = {umax[i]:g} N m), under {MIN_TORQUE_SHARE:g}: g cannot "
                "be identified"
            )


def collect(
    scenario: Scenario, options: ExcitationOptions | None = None, plant: Plant | None = None
) -> Dataset:
    """Roll out the scenario's plant under random excitation and split it by rollout.

    The region is the scenario's (`region`), kept inside the hinges' ranges; see
    `collect_from` for the rest. Deterministic for a given `options.seed`.

    Args:
        scenario: the scenario; its plant (MuJoCo by default) is rolled out.
        options: the excitation; the defaults if None.
        plant: the plant to roll out instead of `make_plant(scenario)`.

    Raises:
        ExcitationError: the rollouts diverged, or saturation or the torque's effect is
            not seen at some joint.
    """
    opts = options if options is not None else ExcitationOptions()
    plant = make_plant(scenario) if plant is None else plant
    return collect_from(plant, scenario_region(scenario, opts, plant), opts)


def scenario_region(scenario: Scenario, options: ExcitationOptions, plant: Plant) -> Region:
    """The scenario's excitation region (`region`) for its plant, inside the hinges' ranges."""
    arm = plant if isinstance(plant, MujocoArm) else None
    umax = arm.umax if arm is not None else np.array([plant.params.umax])
    return within_ranges(region(scenario, umax, options), arm)


def collect_from(plant: Plant, reg: Region, options: ExcitationOptions | None = None) -> Dataset:
    """Roll out the arm under random excitation from the region and split it by rollout.

    Initial states are uniform over the region, joint by joint; each rollout holds a
    uniformly drawn v_i (each joint its own, within +-v_max_i) for `hold` seconds at a
    time. Deterministic for a given `options.seed`.

    Args:
        plant: the arm: the MuJoCo plant (n hinges) or the analytic plant (one).
        reg: where the rollouts start and how hard they are driven, (n,) per field.
        options: the excitation; the defaults if None.

    Returns:
        The dataset, samples (N, n).

    Raises:
        ExcitationError: as `collect`.
    """
    opts = options if options is not None else ExcitationOptions()
    arm = plant if isinstance(plant, MujocoArm) else None
    params: ArmParams | None
    names: tuple[str, ...]
    if arm is None:
        params, gain = plant.params, plant.gain
        umax, names = np.array([plant.params.umax]), ("joint0",)
    else:
        params = arm.params if arm.n_joints == 1 else None
        gain = "physical"
        umax, names = np.asarray(arm.umax, dtype=np.float64), arm.joint_names
    h = plant.timestep
    n = umax.size
    if np.shape(reg.theta_lo) != (n,):
        raise ExcitationError(
            f"the excitation region is for {np.size(reg.theta_lo)} joints; the arm has {n}"
        )
    hold_steps = max(1, int(round(opts.hold / h)))
    nseg = max(1, int(round(opts.duration / (hold_steps * h))))
    nstep = nseg * hold_steps
    if opts.noise > 0 and hold_steps < 5:
        raise ExcitationError(
            f"hold = {opts.hold} s is {hold_steps} steps; differentiating noisy omega needs >= 5"
        )
    rng = np.random.default_rng(opts.seed)
    R = opts.rollouts
    theta0 = rng.uniform(reg.theta_lo, reg.theta_hi, (R, n))
    omega0 = rng.uniform(-reg.omega_max, reg.omega_max, (R, n))
    v = np.repeat(rng.uniform(-reg.v_max, reg.v_max, (R, nseg, n)), hold_steps, axis=1)
    n_held = min(R - 1, max(1, int(round(opts.heldout * R))))
    held = np.zeros(R, dtype=bool)
    held[rng.permutation(R)[:n_held]] = True
    # The noise is drawn last, so that the same seed gives the same rollouts and split
    # with and without it.
    noise = rng.normal(0.0, opts.noise, (R, nstep, n)) if opts.noise > 0 else None
    if opts.path_rollouts:
        # Their own stream: the box's rollouts and split are the same with and without them.
        p0, pv, p_held, p_noise = _path_starts(arm, reg, opts, nseg, hold_steps, nstep)
        theta0, omega0 = np.concatenate([theta0, p0[0]]), np.concatenate([omega0, p0[1]])
        v, held = np.concatenate([v, pv]), np.concatenate([held, p_held])
        if noise is not None:
            noise = np.concatenate([noise, p_noise])

    rec = rollout(plant, theta0, omega0, v)
    ids = np.broadcast_to(np.arange(len(held))[:, None], (len(held), nstep))
    omega_m, acc_m = rec["omega"], rec["acc"]
    if noise is not None:
        omega_m, acc_m = _differentiate(rec["omega"] + noise, hold_steps, h)
    keep = np.zeros(nstep, dtype=bool)
    keep[min(opts.stride // 2, nstep - 1) :: opts.stride] = True
    tr = ~held[:, None] & keep[None, :]
    train = Samples(rec["theta"][tr], omega_m[tr], v[tr], rec["u"][tr], acc_m[tr], ids[tr])
    he = np.broadcast_to(held[:, None], (len(held), nstep))
    heldout = Samples(
        rec["theta"][he], rec["omega"][he], v[he], rec["u"][he], rec["acc"][he], ids[he]
    )
    _check(train, umax, names)
    _check(heldout, umax, names)
    return Dataset(train, heldout, reg, params, gain, opts, arm, umax, R)


def _path_starts(
    arm: MujocoArm | None,
    reg: Region,
    opts: ExcitationOptions,
    nseg: int,
    hold_steps: int,
    nstep: int,
) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray, np.ndarray | None]:
    """The path rollouts' starts ((P, n) angles, velocities), commands (P, nstep, n), held-out
    flags (P,) and noise: each starts at a point of the path drawn uniformly, offset
    uniformly within +-path_spread x (theta_margin, omega_margin), inside the hinges' ranges;
    commands as the box's. Drawn from a stream of their own."""
    if reg.path_theta is None or reg.path_omega is None:
        raise ExcitationError(
            f"path_rollouts = {opts.path_rollouts}, but the excitation region has no path"
        )
    P, n = opts.path_rollouts, reg.path_theta.shape[1]
    rng = np.random.default_rng([opts.seed, 1])
    k = rng.integers(0, len(reg.path_theta), P)
    spread = opts.path_spread
    theta0 = reg.path_theta[k] + rng.uniform(-1.0, 1.0, (P, n)) * spread * opts.theta_margin
    omega0 = reg.path_omega[k] + rng.uniform(-1.0, 1.0, (P, n)) * spread * opts.omega_margin
    if arm is not None:
        lo, hi = joint_ranges(arm)
        theta0 = np.clip(theta0, lo + RANGE_MARGIN, hi - RANGE_MARGIN)
    v = np.repeat(rng.uniform(-reg.v_max, reg.v_max, (P, nseg, n)), hold_steps, axis=1)
    held = np.zeros(P, dtype=bool)
    held[rng.permutation(P)[: int(round(opts.heldout * P))]] = True
    noise = rng.normal(0.0, opts.noise, (P, nstep, n)) if opts.noise > 0 else None
    return (theta0, omega0), v, held, noise


def as_arrays(samples: Samples) -> dict[str, np.ndarray]:
    """The samples as a dict of arrays, for saving."""
    return {f.name: getattr(samples, f.name) for f in fields(samples)}
