"""The adaptive fuzzy sliding mode law of eq. (20), with e_m (eq. 21) and v_FA (eq. 23)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm_control.control import fuzzy
from arm_control.control.estimators import Estimator
from arm_control.control.gains import AFSMCGains  # noqa: F401  (re-exported)
from arm_control.control.law import Law, Shape
from arm_control.control.ops import ARRAY, Ops
from arm_control.control.smc import (
    apply_input,
    resolve_phi,
    smc_target,
    surface_and_model,
)

#: |phi_hat| above this (N m) counts as saturated, for the freeze of v_FA.
SATURATED = 1e-9


def model_error(acc: Any, predicted: Any, v_fa: Any) -> Any:
    """e_m = x_ddot - x_ddot_hat* - v_FA  (eqs. 21 and 22), rad/s^2.

    `predicted` is x_ddot_hat* = f_hat + g_hat (v + phi_hat) (eq. 9), made at the tick
    the measured acceleration `acc` belongs to.
    """
    return acc - predicted - v_fa


def v_fa_step(
    v_fa: Any, e_m: Any, saturated: Any, gains: AFSMCGains, dt: float, o: Ops = ARRAY
) -> Any:
    """One tick of v_FA_dot = lambda_A F(e_m)  (eq. 23, Table I), integrated by Euler.

    With the engineering switches: no integration while the actuator was saturated
    (`freeze_when_saturated`), a leakage -leak v_FA, and a bound |v_FA| <= v_fa_max.

    Args:
        v_fa: v_FA, rad/s^2.
        e_m: the model error, rad/s^2.
        saturated: whether the tick e_m belongs to was saturated (bool or (B,) bool).
        gains: the gains.
        dt: the control interval, s.
        o: the number flavour.

    Returns:
        The next v_FA, rad/s^2.
    """
    rate: Any = gains.lambda_a * fuzzy.inference(gains.inference)(e_m, gains.fuzzy_width, o)
    if gains.freeze_when_saturated:
        rate = o.where(saturated, 0.0, rate)
    if gains.leak > 0:
        rate = rate - gains.leak * v_fa
    v_fa = v_fa + dt * rate
    bound: Any = gains.v_fa_max  # a float, or (n,) per joint (`law.joint_gains`)
    if isinstance(bound, np.ndarray):  # per joint, 0 (unbounded) at some
        if np.any(bound > 0):
            bound = np.where(bound > 0, bound, np.inf)
            v_fa = o.clip(v_fa, -bound, bound)
    elif bound > 0:
        v_fa = o.clip(v_fa, -bound, bound)
    return v_fa


class AFSMC(Law):
    """The adaptive fuzzy sliding mode law of eq. (20):

        v = (1/g_hat) (-c e_dot - f_hat + xd_ddot - K erf(s/eps) - phi_hat g_hat - v_FA)

    with e_m = x_ddot - f_hat - g_hat (v + phi_hat) - v_FA  (eq. 21) and
    v_FA_dot = lambda_A F(e_m)  (eq. 23 and Table I), integrated once per control tick.

    On n hinges it is the paper's law per joint (decentralised): each joint has its own
    surface, erf term, phi_hat and v_FA, and the coupling between joints is left to v_FA.
    `coupled` uses the estimator's full input matrix G instead: w = G^-1 (...) and the
    prediction f_hat + G (v + phi_hat).

    The measured acceleration arriving at tick k belongs to tick k - 1 (see
    `closed_loop.core`), so e_m is formed against the prediction stored at tick k - 1.
    With `accel_filter_hz` both the measurement and that prediction pass through the same
    first-order low-pass, so the filter's lag does not appear as model error.
    """

    specialise = True

    def __init__(
        self, gains: AFSMCGains, estimator: Estimator, name: str = "afsmc", coupled: bool = False
    ):
        self.gains = gains
        self.estimator = estimator
        self.name = name
        self.coupled = coupled

    def reset(self, n: Shape, dt: float, ops: Ops = ARRAY) -> None:
        super().reset(n, dt, ops)
        o = self.ops
        self.v_fa = o.zeros(n)
        self.e_m = o.zeros(n)
        self.predicted = o.zeros(n)  # x_ddot_hat* of the last tick, rad/s^2
        self.saturated = o.falses(n)  # whether the last tick's command saturated
        self.v_prev = o.zeros(n)
        self.acc_f = o.zeros(n)
        self.pred_f = o.zeros(n)
        self.started = False
        self.filter_started = False
        hz = self.gains.accel_filter_hz
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * hz * dt) if hz > 0 else 1.0

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        g, o, est = self.joint_gains, self.ops, self.estimator
        e_dot, s, f_hat, g_hat = surface_and_model(theta, omega, xd, xd_dot, g, est, o)
        v_fa = self.v_fa
        if self.started and g.fuzzy:
            if self.alpha < 1.0:
                acc, predicted = self._filtered(acc)
            else:
                predicted = self.predicted
            self.e_m = e_m = model_error(acc, predicted, v_fa)
            self.v_fa = v_fa = v_fa_step(v_fa, e_m, self.saturated, g, self.dt, o)
        G = est.input_matrix(theta, omega, o) if self.coupled else None  # type: ignore[attr-defined]
        w = smc_target(e_dot, s, xd_ddot, f_hat, g_hat, g, v_fa, o, None, G)
        phi = est.phi
        v, phi_v = resolve_phi(
            w,
            lambda u: phi(theta, omega, u, o),
            mode=g.phi_loop,
            v_prev=self.v_prev,
            iterations=g.phi_iterations,
            o=o,
        )
        # The prediction x_ddot_hat* for this tick (eq. 9), held for the next tick's e_m.
        self.predicted = f_hat + apply_input(g_hat, G, v + phi_v)
        self.saturated = o.abs(phi_v) > SATURATED
        self.v_prev = v
        self.started = True
        self.s, self.f_hat, self.g_hat = s, f_hat, g_hat
        return v

    def _filtered(self, acc: Any) -> tuple[Any, Any]:
        """The measured and predicted accelerations, through the low-pass if it is on."""
        a = self.alpha
        if a >= 1.0:
            return acc, self.predicted
        if not self.filter_started:
            # The filters start at their first samples, so they begin without a transient.
            self.acc_f, self.pred_f = acc, self.predicted
            self.filter_started = True
        else:
            self.acc_f = self.acc_f + a * (acc - self.acc_f)
            self.pred_f = self.pred_f + a * (self.predicted - self.pred_f)
        return self.acc_f, self.pred_f
