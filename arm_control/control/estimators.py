"""Estimators of f(x), g(x) and phi(v): the model a sliding mode law inverts (eq. 9)."""

from __future__ import annotations

from typing import Any, Protocol

from arm_control.control.ops import Ops
from arm_control.plant.params import GAIN_KINDS, ArmParams, drift, input_gain, saturate


class Estimator(Protocol):
    """What a model-based law needs: x_ddot_hat = f_hat + g_hat (v + phi_hat)  (eq. 9).

    Every method takes the number flavour `o` of the run (`ops.FLOAT` or `ops.ARRAY`).
    """

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        """f_hat (rad/s^2) and g_hat (rad/s^2 per N m) at the states."""
        ...

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        """phi_hat = u_hat - v, N m: the estimated saturation error of the command v."""
        ...


class ModelEstimator:
    """An analytic model of the arm (eq. 30) as an estimator, for one arm or B arms.

    With `knows_saturation` it also knows umax, so phi_hat = sat(v) - v exactly (the
    oracle of eq. 8); without it phi_hat = 0 (the nominal SMC, blind to the saturation).

    Args:
        params: the arm's constants; (B,) arrays give each arm of a batch its own model.
        gain: "physical" (g = 1/I, the MJCF) or "paper" (g = (1 + x1 + x2)/I).
        knows_saturation: whether phi_hat models the saturation.
    """

    def __init__(self, params: ArmParams, gain: str = "physical", knows_saturation: bool = False):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        self.params = params
        self.gain = gain
        self.knows_saturation = knows_saturation

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        p = self.params
        return drift(p, theta, omega, o.cos), input_gain(p, theta, omega, self.gain)

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        if not self.knows_saturation:
            return v * 0.0
        return saturate(v, self.params.umax, o.clip) - v


class WithoutPhi:
    """An estimator with its phi_hat removed: the law is told the actuator never saturates."""

    def __init__(self, inner: Estimator):
        self.inner = inner

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        return self.inner.fg(theta, omega, o)

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        return v * 0.0
