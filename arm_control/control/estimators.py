"""Estimators of f(x), g(x) and phi(v): the model the sliding mode laws invert (eq. 9)."""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from arm_control.control import ops
from arm_control.plant.params import ArmParams

GAIN_KINDS = ("physical", "paper")


class Estimator(Protocol):
    """What a model-based law needs: x_ddot_hat = f_hat + g_hat (v + phi_hat)  (eq. 9)."""

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        """f_hat (rad/s^2) and g_hat (rad/s^2 per N m) at the states, each (B,).

        Python floats in give Python floats out: the single-arm fast path.
        """
        ...

    def phi(self, theta: Any, omega: Any, v: Any) -> Any:
        """phi_hat = u_hat - v, N m, the estimated saturation error for command v, (B,)."""
        ...


def true_f(params: ArmParams, theta: Any, omega: Any) -> Any:
    """f(x) = -(d x2 + m g l cos x1) / I  (eq. 30), rad/s^2; floats or (B,) arrays."""
    cos = math.cos if isinstance(theta, float) else ops.cos
    return -(params.damping * omega + params.gravity_torque * cos(theta)) / params.inertia


def true_g(params: ArmParams, theta: Any, omega: Any, gain: str) -> Any:
    """g(x): 1/I for the physical arm, (1 + x1 + x2)/I for the paper's eq. (30)."""
    if gain == "paper":
        return (1.0 + theta + omega) / params.inertia
    if isinstance(theta, float):
        return 1.0 / params.inertia
    return np.full_like(np.asarray(theta, dtype=float), 1.0 / params.inertia)


class ModelEstimator:
    """The analytic model of an arm as an estimator.

    With `knows_saturation` the estimator also knows umax, so phi_hat = sat(v) - v exactly
    (the oracle); without it phi_hat = 0 (the nominal SMC, which ignores the saturation).
    """

    def __init__(self, params: ArmParams, gain: str = "physical", knows_saturation: bool = False):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        self.params = params
        self.gain = gain
        self.knows_saturation = knows_saturation

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        return true_f(self.params, theta, omega), true_g(self.params, theta, omega, self.gain)

    def phi(self, theta: Any, omega: Any, v: Any) -> Any:
        scalar = isinstance(v, float)
        if not self.knows_saturation:
            return 0.0 if scalar else np.zeros_like(v)
        umax = self.params.umax
        if scalar:
            return (umax if v > umax else (-umax if v < -umax else v)) - v
        return np.clip(v, -umax, umax) - v
