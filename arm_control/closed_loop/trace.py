"""What a closed-loop run recorded: one frozen trace, with named fields and their units."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from arm_control.scenario.spec import Scenario

#: Run statuses: finished, stopped by a divergence rule, cut short by an interrupt, or gone
#: its whole length with some of its controller's solves failed (the law applied its
#: fallback then: never a result to judge as it stands).
STATUSES = ("ok", "diverged", "interrupted", "failed")


@dataclass(frozen=True)
class Trace:
    """One arm's run, one entry per control tick k at t_k = k control_dt.

    `t` is (ticks,) (the ticks actually run); every other channel is (ticks, n), one
    column per hinge in the plant's joint order (a single hinge's are (ticks, 1); a
    (ticks,) array given to the constructor is that column). `u` is the joint torque
    applied over tick k, after the actuator's saturation, and `v` the command the law
    asked for. NaN stands for a quantity a law does not have (v_fa of pd, say).
    """

    UNITS: ClassVar[dict[str, str]] = {
        "t": "s",
        "theta": "rad",
        "omega": "rad/s (as measured)",
        "theta_d": "rad",
        "error": "rad",
        "v": "N m (joint)",
        "u": "N m (joint, applied)",
        "s": "rad/s",
        "v_fa": "rad/s^2",
        "f_hat": "rad/s^2",
        "g_hat": "rad/s^2 per N m",
        "tau_dist": "N m (joint)",
    }
    CHANNELS: ClassVar[tuple[str, ...]] = tuple(UNITS)

    controller: str
    scenario: Scenario
    umax: Any  # N m at each joint: a float for one hinge, (n,) for n, the plant's saturation
    status: str  # one of STATUSES
    t_diverged: float | None  # s, the tick a divergence rule stopped the run, if one did
    reason: str | None  # which rule, in words
    steps: int  # physics steps taken
    wall_s: float  # s, the stepping loop's wall time
    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    theta_d: np.ndarray
    error: np.ndarray
    v: np.ndarray
    u: np.ndarray
    s: np.ndarray
    v_fa: np.ndarray
    f_hat: np.ndarray
    g_hat: np.ndarray
    tau_dist: np.ndarray
    solves: int = 0  # optimisations the controller ran (the MPC's and afsmc_plan's), 0 for others
    failed_solves: int = 0  # of those, the ones that did not finish

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {', '.join(STATUSES)}, got {self.status!r}")
        t = np.asarray(self.t, dtype=np.float64)
        n = len(t)
        if t.shape != (n,):
            raise ValueError(f"Trace.t must have shape ({n},), got {t.shape}")
        joints = int(np.size(self.umax))
        for name in self.CHANNELS:
            a = t if name == "t" else np.asarray(getattr(self, name), dtype=np.float64)
            if a.ndim == 1 and name != "t":
                a = a.reshape(-1, 1)
            want = (n,) if name == "t" else (n, joints)
            if a.shape != want:
                raise ValueError(f"Trace.{name} must have shape {want}, got {a.shape}")
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def ticks(self) -> int:
        """The ticks recorded."""
        return len(self.t)

    @property
    def n_joints(self) -> int:
        """The hinges of the arm it ran on."""
        return int(np.size(self.umax))

    @property
    def umax_per_joint(self) -> np.ndarray:
        """The saturation at each joint, N m, (n,)."""
        return np.atleast_1d(np.asarray(self.umax, dtype=np.float64))

    @property
    def sim_time_s(self) -> float:
        """Simulated time, s."""
        return self.steps * self.scenario.timestep

    @property
    def finished(self) -> bool:
        """Whether the run went its whole duration: only such runs are judged."""
        return self.status == "ok"

    def channels(self) -> dict[str, np.ndarray]:
        """The channels by name."""
        return {name: getattr(self, name) for name in self.CHANNELS}

    def head(self, ticks: int) -> Trace:
        """The first `ticks` ticks of this trace (for tests and figures)."""
        cut: dict[str, Any] = {k: v[:ticks] for k, v in self.channels().items()}
        return dataclasses.replace(self, **cut)

    @classmethod
    def empty(cls, controller: str, scenario: Scenario, **kw: Any) -> Trace:
        """A trace of no tick (a run that stopped before its first)."""
        arm = scenario.arm
        umax = arm.umax if arm.n_joints == 1 else np.asarray(arm.umax_per_joint, float)
        base: dict[str, Any] = dict(
            umax=umax, status="ok", t_diverged=None, reason=None, steps=0, wall_s=0.0
        )
        base.update(kw)
        joints = int(np.size(base["umax"]))
        zeros: dict[str, Any] = {
            name: np.zeros(0) if name == "t" else np.zeros((0, joints)) for name in cls.CHANNELS
        }
        return cls(controller=controller, scenario=scenario, **base, **zeros)
