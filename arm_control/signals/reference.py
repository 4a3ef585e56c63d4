"""Reference trajectories x_d(t) with their first two derivatives, per joint."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.plant.joints import PerJoint, normalise, per_joint, values

REFERENCE_KINDS = ("sine", "multisine", "step")

# The multisine is a fixed sum of three incommensurate sines: amplitudes are fractions of
# `amplitude` and frequencies multiples of `omega`, chosen so that the peak stays below
# `amplitude` and the signal does not repeat within a 10 s run.
_MULTISINE = ((0.6, 1.0), (0.3, 2.3), (0.1, 3.7))


@dataclass(frozen=True)
class ReferenceSpec:
    """A reference trajectory for each joint's angle.

    amplitude, omega, phase and offset are per joint: one number for every joint, or a
    tuple of one per joint (in dof order), resolved against the arm's n by `per_joint`.
    """

    kind: str = "sine"  # one of REFERENCE_KINDS
    amplitude: PerJoint = 1.0  # rad
    omega: PerJoint = 1.0  # rad/s (sine, multisine)
    offset: PerJoint = 0.0  # rad, added to every kind
    start: float = 0.0  # s, when the step starts to rise
    rise_time: float = 0.5  # s, the step's smooth rise from 0 to amplitude
    phase: PerJoint = 0.0  # rad (sine, multisine): sin(omega t + phase)

    #: The keys that may hold one number per joint.
    PER_JOINT = ("amplitude", "omega", "phase", "offset")

    def __post_init__(self) -> None:
        normalise(self)
        if self.kind not in REFERENCE_KINDS:
            raise ValueError(f"kind must be one of {', '.join(REFERENCE_KINDS)}, got {self.kind!r}")
        for name in ("amplitude", "offset", "phase"):
            checks.numbers(getattr(self, name), name)
        checks.numbers(self.omega, "omega", above=0)
        checks.number(self.rise_time, "rise_time", above=0)
        checks.number(self.start, "start", minimum=0)
        if self.kind == "step" and np.any(values(self.phase) != 0):
            raise ValueError(f"phase applies to sine and multisine, not step; got {self.phase!r}")


def _resolved(spec: ReferenceSpec, n: int | None) -> tuple[Any, Any, Any, Any]:
    """amplitude, omega, phase and offset: floats when n is None, else (n,) arrays."""
    if n is None:
        for name in ReferenceSpec.PER_JOINT:
            if not isinstance(getattr(spec, name), (int, float)):
                raise ValueError(f"[reference] {name} is per joint: evaluate it with the arm's n")
        return spec.amplitude, spec.omega, spec.phase, spec.offset
    return tuple(
        per_joint(getattr(spec, k), n, f"[reference] {k}") for k in ReferenceSpec.PER_JOINT
    )  # type: ignore[return-value]


def evaluate(
    spec: ReferenceSpec, t: npt.ArrayLike, n: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x_d, x_d_dot and x_d_ddot at times t.

    Args:
        spec: the reference.
        t: times, s, any shape.
        n: the arm's number of joints; None for a spec of plain numbers, evaluated at t's
            shape as for one joint.

    Returns:
        (x_d in rad, x_d_dot in rad/s, x_d_ddot in rad/s^2), each of t's shape, or of
        t's shape + (n,) when n is given (the joint axis last; joint i's column is the
        same arithmetic, so the same bits, as a single joint of joint i's numbers).
    """
    t = np.asarray(t, dtype=float)
    a, w, phase, offset = _resolved(spec, n)
    if n is not None:
        t = t[..., None]
    shifted = bool(np.any(phase != 0))  # no addition at all without a phase: the same bits
    if spec.kind == "sine":
        arg = w * t + phase if shifted else w * t
        x, xd, xdd = a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)
    elif spec.kind == "multisine":
        x = np.zeros(np.broadcast_shapes(np.shape(t), np.shape(a)))
        xd = np.zeros_like(x)
        xdd = np.zeros_like(x)
        for frac, mult in _MULTISINE:
            wk = w * mult
            arg = wk * t + phase if shifted else wk * t
            x = x + a * frac * np.sin(arg)
            xd = xd + a * frac * wk * np.cos(arg)
            xdd = xdd - a * frac * wk * wk * np.sin(arg)
    else:
        # A quintic smoothstep: continuous in position, velocity and acceleration, so the
        # sliding surface sees no impulse when the step starts or ends.
        T = spec.rise_time
        tau = np.clip((t - spec.start) / T, 0.0, 1.0)
        x = a * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        xd = a * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
        xdd = a * (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
    return x + offset, xd, xdd


def envelope(spec: ReferenceSpec, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest angle each joint's reference can reach, rad, (n,) each: for
    the sines offset -+ |amplitude| (the multisine's fractions sum to 1), for the step the
    offset and offset + amplitude. Bounds, reached or not within a given run."""
    a, _, _, offset = _resolved(spec, n)
    if spec.kind == "step":
        return np.minimum(offset, offset + a), np.maximum(offset, offset + a)
    peak = np.abs(a) * (sum(f for f, _ in _MULTISINE) if spec.kind == "multisine" else 1.0)
    return offset - peak, offset + peak
