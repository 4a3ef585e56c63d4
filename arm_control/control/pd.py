"""Proportional-derivative control: the controller without a model."""

from __future__ import annotations

from arm_control.control.gains import PDGains  # noqa: F401  (re-exported)
from arm_control.control.law import Law


class PD(Law):
    """v = -kp e - kd e_dot, N m."""

    name = "pd"

    specialise = True

    def __init__(self, gains: PDGains):
        self.gains = gains

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        g = self.joint_gains
        return -g.kp * (theta - xd) - g.kd * (omega - xd_dot)
