"""External torque disturbances tau_dist(t), unknown to every controller."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

DISTURBANCE_KINDS = ("none", "sine", "step")


@dataclass(frozen=True)
class DisturbanceSpec:
    """A torque added at the joint, outside the actuator (so it is not saturated)."""

    kind: str = "none"  # one of DISTURBANCE_KINDS
    amplitude: float = 0.0  # N m
    omega: float = 1.0  # rad/s (sine)
    start: float = 0.0  # s, when a step begins

    def __post_init__(self) -> None:
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(
                f"kind must be one of {', '.join(DISTURBANCE_KINDS)}, got {self.kind!r}"
            )
        for name in ("amplitude", "omega", "start"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.omega <= 0:
            raise ValueError(f"omega must be > 0, got {self.omega!r}")


def torque(spec: DisturbanceSpec, t: npt.ArrayLike) -> np.ndarray:
    """tau_dist at times t, N m, of t's shape."""
    t = np.asarray(t, dtype=float)
    if spec.kind == "sine":
        return spec.amplitude * np.sin(spec.omega * t)
    if spec.kind == "step":
        return np.where(t >= spec.start, spec.amplitude, 0.0)
    return np.zeros_like(t)
