"""Estimators of f(x), g(x) and phi(v): the model the sliding mode laws invert (eq. 9)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .params import ArmParams

GAIN_KINDS = ("physical", "paper")


class Estimator(Protocol):
    """What a model-based law needs: x_ddot_hat = f_hat + g_hat (v + phi_hat)  (eq. 9)."""

    def fg(self, theta: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f_hat (rad/s^2) and g_hat (rad/s^2 per N m) at the states, each (B,)."""
        ...

    def phi(self, theta: np.ndarray, omega: np.ndarray, v: np.ndarray) -> np.ndarray:
        """phi_hat = u_hat - v, N m, the estimated saturation error for command v, (B,)."""
        ...


def true_f(params: ArmParams, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """f(x) = -(d x2 + m g l cos x1) / I  (eq. 30), rad/s^2."""
    return -(params.damping * omega + params.gravity_torque * np.cos(theta)) / params.inertia


def true_g(params: ArmParams, theta: np.ndarray, omega: np.ndarray, gain: str) -> np.ndarray:
    """g(x): 1/I for the physical arm, (1 + x1 + x2)/I for the paper's eq. (30)."""
    if gain == "paper":
        return (1.0 + theta + omega) / params.inertia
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

    def fg(self, theta: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return true_f(self.params, theta, omega), true_g(self.params, theta, omega, self.gain)

    def phi(self, theta: np.ndarray, omega: np.ndarray, v: np.ndarray) -> np.ndarray:
        if not self.knows_saturation:
            return np.zeros_like(v)
        umax = self.params.umax
        return np.clip(v, -umax, umax) - v
