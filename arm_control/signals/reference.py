"""Reference trajectories x_d(t) with their first two derivatives."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

REFERENCE_KINDS = ("sine", "multisine", "step")

# The multisine is a fixed sum of three incommensurate sines: amplitudes are fractions of
# `amplitude` and frequencies multiples of `omega`, chosen so that the peak stays below
# `amplitude` and the signal does not repeat within a 10 s run.
_MULTISINE = ((0.6, 1.0), (0.3, 2.3), (0.1, 3.7))


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference trajectory for theta."""

    kind: str = "sine"  # one of REFERENCE_KINDS
    amplitude: float = 1.0  # rad
    omega: float = 1.0  # rad/s (sine, multisine)
    offset: float = 0.0  # rad, added to every kind
    start: float = 0.0  # s, when the step starts to rise
    rise_time: float = 0.5  # s, the step's smooth rise from 0 to amplitude

    def __post_init__(self) -> None:
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"kind must be one of {', '.join(REFERENCE_KINDS)}, got {self.kind!r}")
        for name in ("amplitude", "omega", "offset", "start", "rise_time"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.omega <= 0:
            raise ValueError(f"omega must be > 0, got {self.omega!r}")
        if self.rise_time <= 0:
            raise ValueError(f"rise_time must be > 0, got {self.rise_time!r}")
        if self.start < 0:
            raise ValueError(f"start must be >= 0, got {self.start!r}")


def evaluate(spec: ReferenceSpec, t: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x_d, x_d_dot and x_d_ddot at times t.

    Args:
        spec: the reference.
        t: times, s, any shape.

    Returns:
        (x_d in rad, x_d_dot in rad/s, x_d_ddot in rad/s^2), each of t's shape.
    """
    t = np.asarray(t, dtype=float)
    a, w = spec.amplitude, spec.omega
    if spec.kind == "sine":
        x, xd, xdd = a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)
    elif spec.kind == "multisine":
        x = np.zeros_like(t)
        xd = np.zeros_like(t)
        xdd = np.zeros_like(t)
        for frac, mult in _MULTISINE:
            wk = w * mult
            x = x + a * frac * np.sin(wk * t)
            xd = xd + a * frac * wk * np.cos(wk * t)
            xdd = xdd - a * frac * wk * wk * np.sin(wk * t)
    else:
        # A quintic smoothstep: continuous in position, velocity and acceleration, so the
        # sliding surface sees no impulse when the step starts or ends.
        T = spec.rise_time
        tau = np.clip((t - spec.start) / T, 0.0, 1.0)
        x = a * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        xd = a * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
        xdd = a * (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
    return x + spec.offset, xd, xdd
