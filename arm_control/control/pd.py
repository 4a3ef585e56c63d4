"""Proportional-derivative control: the controller without a model."""

from __future__ import annotations

from dataclasses import dataclass

from arm_control.control.law import Law
from arm_control.control.smc import check_nonnegative


@dataclass(frozen=True)
class PDGains:
    """v = -kp e - kd e_dot, with no model and no gravity compensation."""

    kp: float = 60.0  # N m / rad
    kd: float = 10.0  # N m s / rad

    def __post_init__(self) -> None:
        check_nonnegative(self, "kp", "kd")


class PD(Law):
    """v = -kp e - kd e_dot, N m."""

    name = "pd"

    specialise = True

    def __init__(self, gains: PDGains):
        self.gains = gains

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        return -self.gains.kp * (theta - xd) - self.gains.kd * (omega - xd_dot)
