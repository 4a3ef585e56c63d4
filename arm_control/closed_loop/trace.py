"""What a closed-loop run recorded: one frozen trace, with named fields and their units."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from arm_control.scenario.spec import Scenario

#: Run statuses: finished, stopped by a divergence rule, or cut short by an interrupt.
STATUSES = ("ok", "diverged", "interrupted")


@dataclass(frozen=True)
class Trace:
    """One arm's run, one entry per control tick k at t_k = k control_dt.

    Every channel is an array of shape (ticks,) (the ticks actually run); `u` is the joint
    torque applied over tick k, after the actuator's saturation, and `v` the command the
    law asked for. NaN stands for a quantity a law does not have (v_fa of pd, say).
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
    umax: float  # N m at the joint: the saturation of the plant it ran on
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

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {', '.join(STATUSES)}, got {self.status!r}")
        n = len(self.t)
        for name in self.CHANNELS:
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (n,):
                raise ValueError(f"Trace.{name} must have shape ({n},), got {a.shape}")
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def ticks(self) -> int:
        """The ticks recorded."""
        return len(self.t)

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
        zeros: dict[str, Any] = {name: np.zeros(0) for name in cls.CHANNELS}
        base: dict[str, Any] = dict(
            umax=scenario.umax, status="ok", t_diverged=None, reason=None, steps=0, wall_s=0.0
        )
        base.update(kw)
        return cls(controller=controller, scenario=scenario, **base, **zeros)
