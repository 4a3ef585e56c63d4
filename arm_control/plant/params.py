"""Physical parameters of the single-joint arm (paper eq. 30)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

#: The paper's arm (section V): m = 2 kg, l = 0.4 m, d = 4 N m s/rad, I = 4/3 m l^2.
PAPER_MASS = 2.0  # kg
PAPER_LENGTH = 0.4  # m, hinge to centre of mass
PAPER_DAMPING = 4.0  # N m s / rad
GRAVITY = 9.8  # m / s^2
PAPER_UMAX = 11.0  # N m


@dataclass(frozen=True)
class ArmParams:
    """The arm's physical constants.

    The dynamics are  I theta_ddot = -d theta_dot - m g l cos(theta) + u + tau_dist.
    """

    mass: float = PAPER_MASS  # kg, m
    length: float = PAPER_LENGTH  # m, l: hinge to centre of mass
    inertia: float = 4.0 / 3.0 * PAPER_MASS * PAPER_LENGTH**2  # kg m^2, I about the hinge
    damping: float = PAPER_DAMPING  # N m s / rad, d
    gravity: float = GRAVITY  # m / s^2, g
    umax: float = PAPER_UMAX  # N m, actuator saturation

    def __post_init__(self) -> None:
        for name in ("mass", "length", "inertia", "gravity", "umax"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"ArmParams.{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise ValueError(f"ArmParams.damping must be finite and >= 0, got {self.damping!r}")

    @property
    def gravity_torque(self) -> float:
        """m g l, N m: the peak gravity torque (at theta = 0)."""
        return self.mass * self.gravity * self.length

    def scaled(self, mass_scale: float = 1.0, damping_scale: float = 1.0) -> ArmParams:
        """The same arm with its mass (and so its inertia) and damping scaled."""
        return dataclasses.replace(
            self,
            mass=self.mass * mass_scale,
            inertia=self.inertia * mass_scale,
            damping=self.damping * damping_scale,
        )
