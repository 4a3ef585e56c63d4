"""The arm's physical constants, and its dynamics f, g (eq. 30) and saturation (eq. 2), once."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from arm_control import checks

#: The paper's arm (section V): m = 2 kg, l = 0.4 m, d = 4 N m s/rad, I = 4/3 m l^2.
PAPER_MASS = 2.0  # kg
PAPER_LENGTH = 0.4  # m, hinge to centre of mass
PAPER_DAMPING = 4.0  # N m s / rad
GRAVITY = 9.8  # m / s^2
PAPER_UMAX = 11.0  # N m

#: The input gains of eq. (30): the physical 1/I, or the paper's (1 + x1 + x2)/I.
GAIN_KINDS = ("physical", "paper")


@dataclass(frozen=True)
class ArmParams:
    """The arm's constants: floats for one arm, or (B,) arrays for B different arms.

    The dynamics are  I theta_ddot = -d theta_dot - m g l cos(theta) + u + tau_dist,
    with u = sat(v) the joint torque. Every field may be a (B,) array, so that the same
    arithmetic (and so the same bits) describes one arm and a batch of arms.
    """

    mass: Any = PAPER_MASS  # kg, m
    length: Any = PAPER_LENGTH  # m, l: hinge to centre of mass
    inertia: Any = 4.0 / 3.0 * PAPER_MASS * PAPER_LENGTH**2  # kg m^2, I about the hinge
    damping: Any = PAPER_DAMPING  # N m s / rad, d
    gravity: Any = GRAVITY  # m / s^2, g
    umax: Any = PAPER_UMAX  # N m at the joint, the actuator's saturation

    def __post_init__(self) -> None:
        for name in ("mass", "length", "inertia", "gravity", "umax"):
            checks.numbers(getattr(self, name), f"ArmParams.{name}", above=0)
        checks.numbers(self.damping, "ArmParams.damping", minimum=0)

    @property
    def gravity_torque(self) -> Any:
        """m g l, N m: the peak gravity torque (at theta = 0)."""
        return self.mass * self.gravity * self.length

    def scaled(self, mass_scale: Any = 1.0, damping_scale: Any = 1.0) -> ArmParams:
        """The same arm with its mass (and so its inertia) and damping scaled.

        With (B,) scales this is B arms; the arithmetic is the same as for one.
        """
        return dataclasses.replace(
            self,
            mass=self.mass * mass_scale,
            inertia=self.inertia * mass_scale,
            damping=self.damping * damping_scale,
        )

    def as_floats(self) -> dict[str, float]:
        """The constants of a one-arm instance as plain floats (for JSON)."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}


def drift(params: ArmParams, theta: Any, omega: Any, cos: Callable[[Any], Any] = math.cos) -> Any:
    """f(x) = -(d x2 + m g l cos x1) / I  (eq. 30), rad/s^2.

    Args:
        params: the arm (floats, or (B,) arrays for B arms).
        theta, omega: the state x1 (rad) and x2 (rad/s), floats or (B,).
        cos: the cosine of the number flavour (`math.cos`, or `ops.ARRAY.cos`).
    """
    return -(params.damping * omega + params.gravity_torque * cos(theta)) / params.inertia


def input_gain(params: ArmParams, theta: Any, omega: Any, gain: str) -> Any:
    """g(x) of eq. (30), rad/s^2 per N m: 1/I for the physical arm, (1 + x1 + x2)/I for
    the paper's, which vanishes on the line theta + theta_dot = -1."""
    if gain == "paper":
        return (1.0 + theta + omega) / params.inertia
    if gain != "physical":
        raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
    # theta * 0 gives g the state's shape (and is exact): a float for a float.
    return 1.0 / params.inertia + theta * 0.0


def saturate(v: Any, umax: Any, clip: Callable[[Any, Any, Any], Any]) -> Any:
    """u = sat(v) = clip(v, -umax, umax)  (eq. 2), N m.

    Args:
        v: the command, N m, a float or (B,).
        umax: the saturation level, N m, a float or (B,).
        clip: the clip of the number flavour (`ops.ARRAY.clip`, or casadi's).
    """
    return clip(v, -umax, umax)
