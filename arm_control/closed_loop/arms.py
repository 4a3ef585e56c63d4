"""The arms of a run and everything precomputed for it: reference, disturbance, noise, payload."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_control import sizes
from arm_control.errors import OptionError
from arm_control.plant.joints import values
from arm_control.plant.params import ArmParams
from arm_control.scenario.spec import Scenario
from arm_control.signals import disturbance as disturbance_mod
from arm_control.signals import reference as reference_mod
from arm_control.signals.disturbance import DisturbanceSpec
from arm_control.signals.sensor import noise_table

#: The most float64 values one run may allocate (ticks x substeps x arms and the recording):
#: about 3.2 GB. A larger run is refused before anything is allocated.
MAX_VALUES = 400_000_000


#: The fields of Arms that have one value per arm and joint, (B, n).
PER_JOINT = ("mass_scale", "damping_scale", "theta0", "omega0")


@dataclass(frozen=True)
class Arms:
    """The B arms of one run of n-hinge arms, each a variant of its scenario's arm.

    mass_scale, damping_scale, theta0 and omega0 are (B, n), one column per hinge (a
    (B,) array given to the constructor is the column of a single hinge); the other
    fields are (B,). The scales are relative to the model file's arm, as [plant]
    mass_scale is: column i of mass_scale scales link i (`MujocoArm.link_bodies`), of
    damping_scale joint i's damping. A single run is `Arms.of(scenario)`, a batch of
    episodes is built by `experiments.episodes`.
    """

    mass_scale: np.ndarray  # true mass (and inertia) / model-file mass, per link
    damping_scale: np.ndarray  # true damping / model-file damping, per joint
    theta0: np.ndarray  # rad, the initial angle of each joint
    omega0: np.ndarray  # rad/s, the initial velocity of each joint
    disturbances: tuple[tuple[DisturbanceSpec, ...], ...]  # each arm's torques, summed
    noise_seeds: np.ndarray  # int, the seed of each arm's velocity noise
    #: The factor the payload brings to each arm's mass when it lands, (B,); None: the
    #: scenario's [payload] mass_scale for every arm.
    payload_scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.disturbances)
        names = ["noise_seeds"] + (["payload_scale"] if self.payload_scale is not None else [])
        for name in names:
            a = np.atleast_1d(np.asarray(getattr(self, name)))
            if a.shape != (n,):
                raise ValueError(f"Arms.{name} must have shape ({n},), got {a.shape}")
            object.__setattr__(self, name, a)
        joints = None
        for name in PER_JOINT:
            a = np.asarray(getattr(self, name))
            if a.ndim <= 1:
                a = np.atleast_1d(a).reshape(-1, 1)
            if joints is None:
                joints = a.shape[-1]
            if a.shape != (n, joints):
                raise ValueError(f"Arms.{name} must have shape ({n}, {joints}), got {a.shape}")
            object.__setattr__(self, name, a)
        if n < 1:
            raise ValueError("a run needs at least one arm")

    def __len__(self) -> int:
        return len(self.disturbances)

    @property
    def joints(self) -> int:
        """The hinges of each arm, n."""
        return int(self.theta0.shape[1])

    @classmethod
    def of(cls, scenario: Scenario) -> Arms:
        """The scenario's own arm: its scales, initial state, disturbance and seed."""
        p, init = scenario.plant, scenario.initial
        n = scenario.arm.n_joints

        def row(x: Any) -> np.ndarray:
            # One number for every joint, or n of them.
            return np.broadcast_to(np.asarray(x, dtype=np.float64), (n,))[None, :].copy()

        return cls(
            mass_scale=row(p.mass_scale),
            damping_scale=row(p.damping_scale),
            theta0=row(init.theta),
            omega0=row(init.omega),
            disturbances=((scenario.disturbance,),),
            noise_seeds=np.array([scenario.run.seed], dtype=np.int64),
        )

    def subset(self, rows: Any) -> Arms:
        """The arms at positions `rows` (an index array or a slice), in that order."""
        idx = np.arange(len(self))[rows]
        return Arms(
            mass_scale=self.mass_scale[idx],
            damping_scale=self.damping_scale[idx],
            theta0=self.theta0[idx],
            omega0=self.omega0[idx],
            disturbances=tuple(self.disturbances[int(i)] for i in np.atleast_1d(idx)),
            noise_seeds=self.noise_seeds[idx],
            payload_scale=None if self.payload_scale is None else self.payload_scale[idx],
        )

    def params(self, nominal: ArmParams, *, single: bool) -> ArmParams:
        """Each single-hinge arm's true constants (eq. 30): floats for a single run, else
        (B,) arrays."""
        if self.joints != 1:
            raise ValueError(f"the constants of eq. (30) are a single hinge's; n = {self.joints}")
        mass, damping = self.mass_scale[:, 0], self.damping_scale[:, 0]
        if single:
            return nominal.scaled(float(mass[0]), float(damping[0]))
        return nominal.scaled(mass.astype(float), damping.astype(float))


@dataclass(frozen=True)
class Plan:
    """Everything a run needs before its first tick, computed once.

    Attributes:
        ticks: control ticks; n_sub: physics steps per tick; dt, h: their lengths, s.
        joints: the hinges of each arm, n.
        xd, xd_dot, xd_ddot: the reference at each tick, (ticks, n) arrays.
        tau: the disturbance at each physics step, N m, (ticks x n_sub, B) for one hinge,
            (ticks x n_sub, B, n) for n; None if zero.
        noise: the velocity noise at each tick, rad/s, (ticks, B) for one hinge, (ticks,
            B, n) for n; None without noise.
        payload_tick: the tick at which the payload lands (beyond `ticks` if never).
        payload_scale: the mass factor it brings to each arm, (B,).
    """

    ticks: int
    n_sub: int
    dt: float
    h: float
    xd: np.ndarray
    xd_dot: np.ndarray
    xd_ddot: np.ndarray
    tau: np.ndarray | None
    noise: np.ndarray | None
    payload_tick: int
    payload_scale: np.ndarray
    joints: int = 1

    @property
    def has_payload(self) -> bool:
        return self.payload_tick < self.ticks

    def reference_arrays(self) -> np.ndarray:
        """theta_d at each tick, rad, (ticks, n)."""
        return np.asarray(self.xd).reshape(self.ticks, self.joints)


def check_size(scenario: Scenario, n_arms: int, channels: int) -> None:
    """Refuse a run whose arrays cannot fit, before anything is allocated.

    Raises:
        OptionError: naming the number of values and what to shorten.
    """
    ticks, n_sub = scenario.ticks, scenario.steps_per_tick
    values = ticks * n_arms * (n_sub + channels)
    # Exact integers, as the other sizes are: rounded to 3 digits, a refused count could
    # read as the limit itself ("4e+08 values, more than the 4e+08 allowed").
    arms = f"{n_arms} arms" if n_arms > 1 else "1 arm"
    steps = f"{n_sub} steps" if n_sub > 1 else "1 step"
    what = f"the run's {values} values ({ticks} ticks x ({steps} + {channels} channels) x {arms})"
    fewer = " use fewer arms," if n_arms > 1 else ""
    hint = f"shorten the duration,{fewer} or use a longer control_dt or timestep"
    if values > MAX_VALUES:
        raise OptionError(
            f"{what} need about {sizes.human(8.0 * values)} of memory, more than the "
            f"{MAX_VALUES} values a run may hold: {hint}"
        )
    sizes.refuse_past(what, 8.0 * values, hint)


def plan(scenario: Scenario, arms: Arms, channels: int = 12) -> Plan:
    """The plan of a run of `arms` on `scenario` (see `Plan`).

    The reference is evaluated at t_k = k control_dt, the disturbance at every physics step
    t_j = j timestep, each arm's noise from its own seed: the same numbers whether an arm
    runs alone or in a batch.

    Raises:
        OptionError: the run is too large to allocate.
    """
    n = arms.joints
    check_size(scenario, len(arms) * n, channels)
    ticks, n_sub = scenario.ticks, scenario.steps_per_tick
    dt, h = scenario.run.control_dt, scenario.timestep
    t = np.arange(ticks) * dt
    ref: Any = reference_mod.evaluate(scenario.reference, t, n)
    xd, xd_dot, xd_ddot = (
        np.ascontiguousarray(np.reshape(r, (ticks, n)), dtype=np.float64) for r in ref
    )
    steps_t = np.arange(ticks * n_sub) * h
    tau: Any = None
    if any(
        s.kind != "none" and np.any(values(s.amplitude) != 0)
        for specs in arms.disturbances
        for s in specs
    ):
        tau = np.zeros((ticks * n_sub, len(arms)) + ((n,) if n > 1 else ()))
        for b, specs in enumerate(arms.disturbances):
            for spec in specs:
                torque = disturbance_mod.torque(spec, steps_t, n)
                tau[:, b] += torque[:, 0] if n == 1 else torque
    payload = scenario.payload
    if arms.payload_scale is None:
        scales = np.full(len(arms), float(payload.mass_scale))
    else:
        scales = arms.payload_scale.astype(float)
    active = bool(np.any(scales != 1.0)) and payload.time < scenario.run.duration
    # The first tick at or after the payload's time; 1e-9 absorbs the rounding of time / dt.
    payload_tick = int(math.ceil(payload.time / dt - 1e-9)) if active else ticks + 1
    return Plan(
        ticks=ticks,
        n_sub=n_sub,
        dt=dt,
        h=h,
        xd=xd,
        xd_dot=xd_dot,
        xd_ddot=xd_ddot,
        tau=tau,
        noise=noise_table(scenario.sensor, ticks, arms.noise_seeds.tolist(), None if n == 1 else n),
        payload_tick=payload_tick,
        payload_scale=scales,
        joints=n,
    )
