"""Control laws: PD, sliding mode (eqs. 5, 8, 10, 11) and the AFSMC of eq. (20).

Every law is vectorised over a batch of B arms: state arrays of shape (B,) in, the
command v of shape (B,) out. The same code runs on Python floats for a single arm (see
`ops`), which is what MuJoCo's control callback uses. The laws never touch MjData.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_control.control import fuzzy
from arm_control.control import ops as ops_mod
from arm_control.control.estimators import Estimator, ModelEstimator
from arm_control.plant.params import ArmParams

PHI_LOOPS = ("fixed_point", "delay")


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _check_nonnegative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class PDGains:
    """v = -kp e - kd e_dot, with no model and no gravity compensation."""

    kp: float = 60.0  # N m / rad
    kd: float = 10.0  # N m s / rad

    def __post_init__(self) -> None:
        _check_nonnegative(self, "kp", "kd")


@dataclass(frozen=True)
class SMCGains:
    """Sliding mode gains. The paper's "k1 = 1, k2 = 8" is read as s = k1 e_dot + k2 e,
    that is, the monic surface of eq. (5) with c = 8."""

    c: float = 8.0  # 1/s, slope of s = c e + e_dot
    K: float = 3.0  # rad/s^2, switching gain of K erf(s / eps)
    eps: float = 0.05  # rad/s, boundary width of the erf smoothing (eq. 11)
    g_min: float = 0.05  # rad/s^2 per N m, guard: |g_hat| is never taken below this

    def __post_init__(self) -> None:
        _check_positive(self, "c", "eps", "g_min")
        _check_nonnegative(self, "K")


@dataclass(frozen=True)
class AFSMCGains(SMCGains):
    """The AFSMC of eq. (20): sliding mode on the estimated model plus the fuzzy term v_FA.

    The switches after `lambda_a` keep v_FA well-behaved under saturation and mismatch;
    `AFSMCGains.paper_faithful()` turns every one of them off.
    """

    lambda_a: float = 200.0  # rad/s^3, gain of v_FA_dot = lambda_A F(e_m)  (eq. 23)
    fuzzy_width: float = 1.0  # rad/s^2, half-width of the ZO membership on e_m
    fuzzy: bool = True  # use v_FA at all (False gives the NNSMC of eq. 10)
    freeze_when_saturated: bool = True  # conditional integration: hold v_FA while saturated
    v_fa_max: float = 0.0  # rad/s^2, bound on |v_FA|; 0 = unbounded
    leak: float = 0.0  # 1/s, sigma-modification: v_FA_dot -= leak * v_FA
    accel_filter_hz: float = 0.0  # Hz, low-pass on measured and predicted acceleration; 0 = off
    phi_loop: str = "fixed_point"  # how v = w - phi_hat(v) is resolved: see resolve_phi
    phi_iterations: int = 8  # most fixed-point iterations per tick

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(self, "lambda_a", "fuzzy_width")
        _check_nonnegative(self, "v_fa_max", "leak", "accel_filter_hz")
        if self.phi_loop not in PHI_LOOPS:
            raise ValueError(
                f"phi_loop must be one of {', '.join(PHI_LOOPS)}, got {self.phi_loop!r}"
            )
        if not (isinstance(self.phi_iterations, int) and self.phi_iterations >= 1):
            raise ValueError(f"phi_iterations must be an integer >= 1, got {self.phi_iterations!r}")

    def paper_faithful(self) -> AFSMCGains:
        """These gains with every engineering switch off, as eqs. (20) to (23) are written."""
        from dataclasses import replace

        return replace(
            self,
            freeze_when_saturated=False,
            v_fa_max=0.0,
            leak=0.0,
            accel_filter_hz=0.0,
            phi_loop="delay",
        )


# ---------------------------------------------------------------------------------------
# Pure functions: floats or (B,) arrays in, of the same kind out.


def sliding_surface(e: Any, e_dot: Any, c: float) -> Any:
    """s = c e + e_dot  (eq. 5, n = 2)."""
    return c * e + e_dot


def guard_gain(g: Any, g_min: float, ops: ops_mod.Ops = ops_mod.ARRAY) -> Any:
    """g with its magnitude kept >= g_min and its sign kept (zero counts as positive)."""
    if ops.scalar:
        # The same rule as below, spelt out for a float: builtins min and max cost more.
        if g < 0:
            return g if g < -g_min else -g_min
        return g if g > g_min else g_min
    return np.where(g < 0, np.minimum(g, -g_min), np.maximum(g, g_min))


def surface_and_model(
    theta: Any, omega: Any, xd: Any, xd_dot: Any, gains: SMCGains, est: Estimator, ops: Any
) -> tuple[Any, Any, Any, Any]:
    """(e_dot, s, f_hat, g_hat): the surface of eq. (5) and the guarded model of eq. (9)."""
    e_dot = omega - xd_dot
    s = sliding_surface(theta - xd, e_dot, gains.c)
    f_hat, g_hat = est.fg(theta, omega)
    return e_dot, s, f_hat, guard_gain(g_hat, gains.g_min, ops)


def smc_target(
    e_dot: Any,
    s: Any,
    xd_ddot: Any,
    f_hat: Any,
    g_hat: Any,
    gains: SMCGains,
    v_fa: Any = 0.0,
    ops: ops_mod.Ops = ops_mod.ARRAY,
) -> Any:
    """w = (-c e_dot - f_hat + xd_ddot - K erf(s/eps) - v_FA) / g_hat.

    This is eqs. (8), (10) and (20) before the phi compensation: the law asks for
    v + phi_hat(v) = w, the input the actuator should apply.
    """
    return (-gains.c * e_dot - f_hat + xd_ddot - gains.K * ops.erf(s / gains.eps) - v_fa) / g_hat


def resolve_phi(
    w: Any,
    phi: Callable[[Any], Any],
    *,
    mode: str = "fixed_point",
    v_prev: Any = None,
    iterations: int = 8,
    tol: float = 1e-9,
    ops: ops_mod.Ops = ops_mod.ARRAY,
) -> tuple[Any, Any]:
    """Solve the algebraic loop v = w - phi_hat(v) of eqs. (8), (10) and (20).

    "fixed_point" iterates v <- w - phi_hat(v) from v = w. Where phi_hat is a smooth
    saturation (slope of v + phi_hat in (0, 1]) it converges to the v whose predicted applied
    input equals w. Where no such v exists (|w| beyond what the actuator can apply, and
    phi_hat a hard clip) the iteration runs away; those entries keep v = w, the input the
    law wants, since no command can apply more. "delay" uses the last tick's command,
    v = w - phi_hat(v_prev): the literal reading, which winds v up while saturated.

    Args:
        w: the target v + phi_hat(v), N m, (B,).
        phi: phi_hat as a function of v, (B,) -> (B,).
        mode: "fixed_point" or "delay".
        v_prev: the previous tick's v, for "delay".
        iterations: the most fixed-point iterations.
        tol: convergence tolerance on the residual, relative to 1 + |w|.
        ops: ARRAY for arrays, SCALAR for floats.

    Returns:
        (v, phi_hat(v)), N m, each (B,).
    """
    if mode == "delay":
        v = w - phi(w if v_prev is None else v_prev)
        return v, phi(v)
    v = w
    phi_v = phi_w = phi(w)
    bound = tol * (1.0 + ops.abs(w))
    previous = None
    for _ in range(iterations):
        residual = ops.abs(v + phi_v - w)
        if ops.all(residual <= bound):
            return v, phi_v
        # A hard clip gives the same residual at every iteration: stop as soon as no entry
        # contracts any more, since more iterations cannot help.
        if previous is not None and not ops.any(residual < previous):
            break
        previous = residual
        v = w - phi_v
        phi_v = phi(v)
    ok = ops.abs(v + phi_v - w) <= bound
    return ops.where(ok, v, w), ops.where(ok, phi_v, phi_w)


# ---------------------------------------------------------------------------------------
# Stateful wrappers: one object per controller, reset before each run.


class Law:
    """A controller: `reset(n, dt)` once, then `step(...)` once per control tick.

    `reset(1, dt, scalar=True)` makes the law run on Python floats: the single-arm path.
    After each step the telemetry `s`, `v_fa`, `f_hat` and `g_hat` (each (B,) or a float,
    NaN where a law has no such quantity) describe that tick.
    """

    name = "law"
    ops: ops_mod.Ops = ops_mod.ARRAY

    def reset(self, n: int, dt: float, scalar: bool = False) -> None:
        if scalar and n != 1:
            raise ValueError(f"the scalar path runs one arm, got n = {n}")
        self.n, self.dt = n, dt
        self.ops = o = ops_mod.SCALAR if scalar else ops_mod.ARRAY
        self.s, self.v_fa = o.full(n, np.nan), o.full(n, np.nan)
        self.f_hat, self.g_hat = o.full(n, np.nan), o.full(n, np.nan)

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        """The command v, N m, (B,), from measured theta, omega, acceleration and the reference."""
        raise NotImplementedError

    def on_plant_change(self, params: ArmParams) -> None:
        """Told when the true plant changes mid-run; only the oracle listens."""


class PD(Law):
    """v = -kp e - kd e_dot."""

    name = "pd"

    def __init__(self, gains: PDGains):
        self.gains = gains

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        return -self.gains.kp * (theta - xd) - self.gains.kd * (omega - xd_dot)


class SMC(Law):
    """Sliding mode control on a model: v solves v + phi_hat(v) = w  (eqs. 8 and 10).

    w = (-c e_dot - f_hat + xd_ddot - K erf(s/eps)) / g_hat, s = c e + e_dot. With the true
    model and phi this is the oracle of eq. (8); with the nominal model and phi_hat = 0 it
    is the plain SMC; with the network it is the NNSMC of eq. (10).
    """

    def __init__(self, gains: SMCGains, estimator: Estimator, name: str = "smc"):
        self.gains = gains
        self.estimator = estimator
        self.name = name

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        g, o, est = self.gains, self.ops, self.estimator
        e_dot, s, f_hat, g_hat = surface_and_model(theta, omega, xd, xd_dot, g, est, o)
        w = smc_target(e_dot, s, xd_ddot, f_hat, g_hat, g, 0.0, o)
        v, _ = resolve_phi(w, lambda v: est.phi(theta, omega, v), ops=o)
        self.s, self.f_hat, self.g_hat = s, f_hat, g_hat
        return v


class Oracle(SMC):
    """Eq. (8) with the true f, g and phi of the plant it runs on; never the disturbance."""

    def __init__(self, gains: SMCGains, params: ArmParams, gain: str = "physical"):
        self.gain = gain
        super().__init__(gains, ModelEstimator(params, gain, knows_saturation=True), "oracle")

    def on_plant_change(self, params: ArmParams) -> None:
        self.estimator = ModelEstimator(params, self.gain, knows_saturation=True)


class AFSMC(Law):
    """The adaptive fuzzy sliding mode law of eq. (20):

        v = (1/g_hat) (-c e_dot - f_hat + xd_ddot - K erf(s/eps) - phi_hat g_hat - v_FA)

    with e_m = x_ddot - f_hat - g_hat (v + phi_hat) - v_FA  (eq. 21) and
    v_FA_dot = lambda_A F(e_m)  (eqs. 23 and Table I), integrated once per control tick.

    The measured acceleration arriving at tick k is that of the previous tick, so e_m is
    formed against the prediction stored at the previous tick. With `accel_filter_hz` both
    the measurement and that prediction pass through the same first-order low-pass, so the
    filter's lag does not appear as model error.
    """

    def __init__(self, gains: AFSMCGains, estimator: Estimator, name: str = "afsmc"):
        self.gains = gains
        self.estimator = estimator
        self.name = name

    def reset(self, n: int, dt: float, scalar: bool = False) -> None:
        super().reset(n, dt, scalar)
        o = self.ops
        self.v_fa = o.zeros(n)
        self.e_m = o.zeros(n)
        self._pred_prev = o.zeros(n)
        self._sat_prev: Any = o.zeros(n) > 0
        self._v_prev = o.zeros(n)
        self._acc_f = o.zeros(n)
        self._pred_f = o.zeros(n)
        self._started = False
        self._filter_started = False
        hz = self.gains.accel_filter_hz
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * hz * dt) if hz > 0 else 1.0
        if scalar:
            g = self.gains
            fa = (g.lambda_a, g.fuzzy_width, g.freeze_when_saturated, g.leak, g.v_fa_max, dt)
            est = self.estimator
            delay = g.phi_loop == "delay"
            # v_FA: 0 off, 1 without the filter (spelt out below), 2 with it (_update_v_fa).
            fuzzy_mode = 0 if not g.fuzzy else (2 if self._alpha < 1.0 else 1)
            self._consts = (g.c, g.K, g.eps, g.g_min, fuzzy_mode, delay, fa, est.fg, est.phi)
            self.step = self._step_float  # type: ignore[method-assign]
        elif "step" in self.__dict__:
            del self.step

    def _step_float(
        self, theta: float, omega: float, acc: float, xd: float, xd_dot: float, xd_ddot: float
    ) -> float:
        """step() spelt out on Python floats, with the gains bound once at reset.

        The same equations in the same order: this is what MuJoCo's 1 kHz callback runs,
        and the tests hold it to the batch path within 1e-12.
        """
        c, K, eps, g_min, fuzzy_mode, delay, fa, fg, phi = self._consts
        e_dot = omega - xd_dot
        s = c * (theta - xd) + e_dot
        f_hat, g_hat = fg(theta, omega)
        if g_hat < 0:
            if g_hat > -g_min:
                g_hat = -g_min
        elif g_hat < g_min:
            g_hat = g_min
        started = self._started
        if fuzzy_mode == 1 and started:
            # _update_v_fa without the filter, in the same order (eqs. 21 and 23).
            lam, width, freeze, leak, v_max, dt = fa
            v_fa = self.v_fa
            e_m = self.e_m = acc - self._pred_prev - v_fa
            rate = 0.0 if freeze and self._sat_prev else lam * fuzzy.infer(e_m, width)
            if leak > 0:
                rate = rate - leak * v_fa
            v_fa = v_fa + dt * rate
            if v_max > 0:
                v_fa = -v_max if v_fa < -v_max else (v_max if v_fa > v_max else v_fa)
            self.v_fa = v_fa
        else:
            if fuzzy_mode == 2 and started:
                self._update_v_fa(acc)
            v_fa = self.v_fa
        w = (-c * e_dot - f_hat + xd_ddot - K * math.erf(s / eps) - v_fa) / g_hat
        if delay:
            v = w - phi(theta, omega, self._v_prev)
            phi_v = phi(theta, omega, v)
        else:
            v, phi_v = w, phi(theta, omega, w)
            if abs(w + phi_v - w) > 1e-9 * (1.0 + abs(w)):
                v, phi_v = resolve_phi(
                    w,
                    lambda u: phi(theta, omega, u),
                    iterations=self.gains.phi_iterations,
                    ops=ops_mod.SCALAR,
                )
        self._pred_prev = f_hat + g_hat * (v + phi_v)
        self._sat_prev = abs(phi_v) > 1e-9
        if delay:
            self._v_prev = v  # only the delayed phi loop reads it
        if not started:
            self._started = True
        self.s, self.f_hat, self.g_hat = s, f_hat, g_hat
        return v

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        g, o, est = self.gains, self.ops, self.estimator
        e_dot, s, f_hat, g_hat = surface_and_model(theta, omega, xd, xd_dot, g, est, o)
        if g.fuzzy and self._started:
            self._update_v_fa(acc)
        w = smc_target(e_dot, s, xd_ddot, f_hat, g_hat, g, self.v_fa, o)

        def phi(v: Any) -> Any:
            return est.phi(theta, omega, v)

        v, phi_v = resolve_phi(
            w, phi, mode=g.phi_loop, v_prev=self._v_prev, iterations=g.phi_iterations, ops=o
        )
        # The prediction x_ddot_hat* for this tick (eq. 9), held for the next tick's e_m.
        self._pred_prev = f_hat + g_hat * (v + phi_v)
        self._sat_prev = o.abs(phi_v) > 1e-9
        self._v_prev = v
        self._started = True
        self.s, self.f_hat, self.g_hat = s, f_hat, g_hat
        return v

    def _update_v_fa(self, acc: Any) -> None:
        g, o = self.gains, self.ops
        a = self._alpha
        if a < 1.0 and not self._filter_started:
            # Start the filters at the first samples, so they begin without a transient.
            self._acc_f, self._pred_f = acc, self._pred_prev
            self._filter_started = True
        elif a < 1.0:
            self._acc_f = self._acc_f + a * (acc - self._acc_f)
            self._pred_f = self._pred_f + a * (self._pred_prev - self._pred_f)
        if a < 1.0:
            acc_m, pred = self._acc_f, self._pred_f
        else:
            acc_m, pred = acc, self._pred_prev
        self.e_m = acc_m - pred - self.v_fa
        rate: Any = g.lambda_a * fuzzy.infer(self.e_m, g.fuzzy_width)
        if g.freeze_when_saturated:
            rate = o.where(self._sat_prev, 0.0, rate)
        if g.leak > 0:
            rate = rate - g.leak * self.v_fa
        v_fa = self.v_fa + self.dt * rate
        if g.v_fa_max > 0:
            v_fa = o.clip(v_fa, -g.v_fa_max, g.v_fa_max)
        self.v_fa = v_fa
