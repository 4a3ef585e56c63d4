"""External torque disturbances tau_dist(t), unknown to every controller, per joint."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.plant.joints import PerJoint, normalise, per_joint

DISTURBANCE_KINDS = ("none", "sine", "step")


@dataclass(frozen=True)
class DisturbanceSpec:
    """A torque added at each joint, outside the actuator (so it is not saturated).

    amplitude and omega are per joint: one number for every joint, or one per joint.
    """

    kind: str = "none"  # one of DISTURBANCE_KINDS
    amplitude: PerJoint = 0.0  # N m
    omega: PerJoint = 1.0  # rad/s (sine)
    start: float = 0.0  # s, when a step begins

    #: The keys that may hold one number per joint.
    PER_JOINT = ("amplitude", "omega")

    def __post_init__(self) -> None:
        normalise(self)
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(
                f"kind must be one of {', '.join(DISTURBANCE_KINDS)}, got {self.kind!r}"
            )
        checks.numbers(self.amplitude, "amplitude")
        checks.numbers(self.omega, "omega", above=0)
        checks.number(self.start, "start")


def torque(spec: DisturbanceSpec, t: npt.ArrayLike, n: int | None = None) -> np.ndarray:
    """tau_dist at times t, N m: of t's shape (n None, a spec of plain numbers), or of t's
    shape + (n,), the joint axis last."""
    t = np.asarray(t, dtype=float)
    a: Any
    w: Any
    if n is None:
        a, w = spec.amplitude, spec.omega
        if not (isinstance(a, (int, float)) and isinstance(w, (int, float))):
            raise ValueError("[disturbance] is per joint: evaluate it with the arm's n")
    else:
        a = per_joint(spec.amplitude, n, "[disturbance] amplitude")
        w = per_joint(spec.omega, n, "[disturbance] omega")
        t = t[..., None]
    if spec.kind == "sine":
        return np.asarray(a * np.sin(w * t))
    if spec.kind == "step":
        return np.where(t >= spec.start, a, 0.0) * np.ones_like(w * t)
    return np.zeros_like(w * t)
