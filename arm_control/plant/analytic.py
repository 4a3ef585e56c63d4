"""The analytic arm of eq. (30), integrated with RK4: the plant without a physics engine."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from arm_control import checks
from arm_control.plant.params import GAIN_KINDS, ArmParams, drift, input_gain


class AnalyticArm:
    """theta_ddot = f(x) + g(x) u + tau_dist / I  (eq. 30), with RK4 steps of `timestep`.

    gain "physical" uses g = 1/I, which the MJCF reproduces; "paper" uses the paper's
    g = (1 + x1 + x2)/I, which vanishes on the line theta + theta_dot = -1. States are
    floats for one arm or (B,) arrays; `cos` is the cosine to use, by default `math.cos`
    on floats and numpy's on arrays.
    """

    def __init__(
        self,
        params: ArmParams,
        gain: str = "physical",
        timestep: float = 0.001,
        cos: Callable[[Any], Any] | None = None,
    ):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        checks.number(timestep, "timestep", above=0)
        self.nominal = params
        self.params = params
        self.gain = gain
        self.timestep = float(timestep)
        self.cos = cos

    def set_params(self, params: ArmParams) -> None:
        """The true arm from now on (a payload)."""
        self.params = params

    def accel(self, theta: Any, omega: Any, u: Any, tau: Any) -> Any:
        """theta_ddot, rad/s^2, for the applied torque u and the disturbance tau (N m)."""
        p = self.params
        cos = self.cos or (math.cos if isinstance(theta, float) else np.cos)
        f = drift(p, theta, omega, cos)
        return f + input_gain(p, theta, omega, self.gain) * u + tau / p.inertia

    def rk4(self, theta: Any, omega: Any, u: Any, tau: Any, h: float) -> tuple[Any, Any]:
        """One RK4 step of length h (s) with u and tau held; returns (theta, omega)."""
        a = self.accel
        k1t, k1w = omega, a(theta, omega, u, tau)
        k2t = omega + 0.5 * h * k1w
        k2w = a(theta + 0.5 * h * k1t, k2t, u, tau)
        k3t = omega + 0.5 * h * k2w
        k3w = a(theta + 0.5 * h * k2t, k3t, u, tau)
        k4t = omega + h * k3w
        k4w = a(theta + h * k3t, k4t, u, tau)
        theta = theta + h / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
        omega = omega + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
        return theta, omega
