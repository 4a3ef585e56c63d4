"""Sliding mode control: the surface (eq. 5), the target (eqs. 8, 10, 11) and the phi loop."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from arm_control.control.estimators import Estimator, ModelEstimator, per_arm
from arm_control.control.gains import PHI_LOOPS, SMCGains  # noqa: F401  (re-exported)
from arm_control.control.law import Law, Shape, joint_gains
from arm_control.control.ops import ARRAY, Ops
from arm_control.plant.params import ArmParams


def sliding_surface(e: Any, e_dot: Any, c: Any) -> Any:
    """s = c e + e_dot  (eq. 5, n = 2), rad/s; c a float, or one per joint ((n,))."""
    return c * e + e_dot


def guard_gain(g: Any, g_min: Any, o: Ops = ARRAY) -> Any:
    """g with its magnitude kept >= g_min and its sign kept (zero counts as positive)."""
    return o.where(g < 0, o.minimum(g, -g_min), o.maximum(g, g_min))


def surface_and_model(
    theta: Any, omega: Any, xd: Any, xd_dot: Any, gains: SMCGains, est: Estimator, o: Ops
) -> tuple[Any, Any, Any, Any]:
    """(e_dot, s, f_hat, g_hat): the surface of eq. (5) and the guarded model of eq. (9)."""
    e_dot = omega - xd_dot
    s = sliding_surface(theta - xd, e_dot, gains.c)
    f_hat, g_hat = est.fg(theta, omega, o)
    return e_dot, s, f_hat, guard_gain(g_hat, gains.g_min, o)


def smc_target(
    e_dot: Any,
    s: Any,
    xd_ddot: Any,
    f_hat: Any,
    g_hat: Any,
    gains: SMCGains,
    v_fa: Any = 0.0,
    o: Ops = ARRAY,
    k: Any = None,
    G: Any = None,
) -> Any:
    """w = (-c e_dot - f_hat + xd_ddot - K erf(s/eps) - v_FA) / g_hat, N m.

    This is eqs. (8), (10) and (20) before the phi compensation, with the switching term
    smoothed by erf (eq. 11): the law asks for v + phi_hat(v) = w, the input the actuator
    should apply. Per joint (decentralised) on (B, n) numbers; with the input matrix `G`
    ((B, n, n), the coupled law) w = G^-1 (...) instead of the division by g_hat. `k`
    overrides gains.K (a float, or an array that broadcasts against s).
    """
    k = gains.K if k is None else k
    c: Any = gains.c  # a float, or (n,) per joint (`law.joint_gains`)
    a = -c * e_dot - f_hat + xd_ddot - k * o.erf(s / gains.eps) - v_fa
    return a / g_hat if G is None else solve_input(G, a)


def solve_input(G: np.ndarray, a: Any) -> np.ndarray:
    """x with G x = a, per arm: G (B, n, n), a (B, n)."""
    return np.linalg.solve(G, np.asarray(a)[..., None])[..., 0]


def apply_input(g_hat: Any, G: Any, u: Any) -> Any:
    """The acceleration the input u gives: g_hat u per joint, or G u with the input matrix."""
    return g_hat * u if G is None else (G @ np.asarray(u)[..., None])[..., 0]


def resolve_phi(
    w: Any,
    phi: Callable[[Any], Any],
    *,
    mode: str = "fixed_point",
    v_prev: Any = None,
    iterations: int = 8,
    tol: float = 1e-9,
    o: Ops = ARRAY,
) -> tuple[Any, Any]:
    """Solve the algebraic loop v = w - phi_hat(v) of eqs. (8), (10) and (20).

    "fixed_point" iterates v <- w - phi_hat(v) from v = w. Where phi_hat is a smooth
    saturation (slope of v + phi_hat in (0, 1]) it converges to the v whose predicted applied
    input equals w. Where no such v exists (|w| beyond what the actuator can apply, and
    phi_hat a hard clip) the iteration runs away; those entries keep v = w, the input the
    law wants, since no command can apply more. "delay" uses the last tick's command,
    v = w - phi_hat(v_prev): the literal reading, which winds v up while saturated.

    Args:
        w: the target v + phi_hat(v), N m.
        phi: phi_hat as a function of v.
        mode: "fixed_point" or "delay".
        v_prev: the previous tick's v, for "delay".
        iterations: the most fixed-point iterations.
        tol: convergence tolerance on the residual, relative to 1 + |w|.
        o: the number flavour.

    Returns:
        (v, phi_hat(v)), N m.
    """
    if mode == "delay":
        v = w - phi(w if v_prev is None else v_prev)
        return v, phi(v)
    phi_w = phi(w)
    # The common case, every entry short of the saturation: w is its own fixed point (the
    # residual below would be exactly 0), so return at once.
    if o.all(phi_w == 0.0):
        return w, phi_w
    return _fixed_point(np.asarray(w), phi, np.asarray(phi_w), iterations, tol)


def _fixed_point(
    w: np.ndarray, phi: Callable[[Any], Any], phi_w: np.ndarray, iterations: int, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """`resolve_phi`'s fixed point, each arm stopped by its own residuals: a batch (B, n)
    row by row, anything else as one arm. An arm that has converged, or whose entries no
    longer contract (a hard clip gives the same residual at every iteration, so more
    iterations cannot help), is held while the others iterate, so no arm's command depends
    on what else is in its batch. An entry left unresolved keeps v = w."""
    shape = w.shape
    rows = (-1, shape[-1]) if w.ndim == 2 else (1, -1)
    w2, phi_w2 = w.reshape(rows), phi_w.reshape(rows)
    v, phi_v = w2, phi_w2
    bound = tol * (1.0 + np.abs(w2))
    active = np.ones(len(w2), dtype=bool)
    previous = None
    for _ in range(iterations):
        residual = np.abs(v + phi_v - w2)
        done = np.all(residual <= bound, axis=1)
        if previous is not None:
            done |= ~np.any(residual < previous, axis=1)
        active &= ~done
        if not active.any():
            break
        previous = residual
        hold = ~active[:, None]
        v = np.where(hold, v, w2 - phi_v)
        phi_v = np.where(hold, phi_v, np.asarray(phi(v.reshape(shape))).reshape(rows))
    ok = np.abs(v + phi_v - w2) <= bound
    return np.where(ok, v, w2).reshape(shape), np.where(ok, phi_v, phi_w2).reshape(shape)


class SMC(Law):
    """Sliding mode control on a model: v solves v + phi_hat(v) = w  (eqs. 8 and 10).

    w = (-c e_dot - f_hat + xd_ddot - K erf(s/eps)) / g_hat, s = c e + e_dot. With the true
    model and phi this is the oracle of eq. (8); with the nominal model and phi_hat = 0 it
    is the plain SMC; with the network it is the NNSMC of eq. (10). On n hinges each joint
    has its own surface; `coupled` inverts the estimator's full input matrix
    (`smc_target`'s G) instead of dividing by its diagonal.
    """

    specialise = True
    #: sup |tau_dist| per joint, N m, that the switching gain meets through the input
    #: matrix (`coupled_sliding_gain`); None: the switching gain is K.
    disturbance_bound: Any = None

    def __init__(
        self, gains: SMCGains, estimator: Estimator, name: str = "smc", coupled: bool = False
    ):
        self.gains = gains
        self.estimator = estimator
        self.name = name
        self.coupled = coupled
        # The switching gain, rad/s^2, where a law sets its own; None: gains.K per joint.
        self.K: Any = None

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):  # type: ignore[no-untyped-def]
        g, o, est = self.joint_gains, self.ops, self.estimator
        e_dot, s, f_hat, g_hat = surface_and_model(theta, omega, xd, xd_dot, g, est, o)
        G = est.input_matrix(theta, omega, o) if self.coupled else None  # type: ignore[attr-defined]
        k = g.K if self.K is None else self.K
        if self.disturbance_bound is not None:
            k = coupled_sliding_gain(k, self.disturbance_bound, G)
        w = smc_target(e_dot, s, xd_ddot, f_hat, g_hat, g, 0.0, o, k, G)
        v, _ = resolve_phi(w, lambda v: est.phi(theta, omega, v, o), o=o)
        self.s, self.f_hat, self.g_hat = s, f_hat, g_hat
        return v


def sliding_gain(K: Any, disturbance_bound: Any, inertia: Any) -> Any:
    """The switching gain that meets the sliding condition against a bounded disturbance:
    K + D / I, rad/s^2.

    With the exact model, s_dot = -K_eff erf(s/eps) + tau_dist / I, so s s_dot <= -K |s|
    outside the boundary layer needs K_eff >= K + sup |tau_dist| / I: the margin K of the
    nominal design plus the disturbance's largest acceleration. D (N m) and I (kg m^2) may
    be (B,) arrays.
    """
    return K + disturbance_bound / inertia


def coupled_sliding_gain(K: Any, disturbance_bound: Any, G: np.ndarray) -> np.ndarray:
    """`sliding_gain` on n hinges: K + |G| D per joint, rad/s^2, (B, n).

    A disturbance d with |d_j| <= D_j adds G d to the acceleration, and |(G d)_i| <=
    sum_j |G_ij| D_j at the state of the tick: the bound the switching term must meet at
    joint i. D is (n,), (B, n) or a number; for one hinge this is K + D / I.
    """
    D = np.broadcast_to(np.asarray(disturbance_bound, dtype=np.float64), G.shape[:-1])
    return K + (np.abs(G) @ D[..., None])[..., 0]


class Oracle(SMC):
    """Eq. (8) with the true f, g and phi of the plant it runs on, and a switching gain that
    meets the sliding condition against the disturbance's bound (`sliding_gain`); it never
    knows the disturbance's signal.

    Args:
        gains: the sliding mode gains; gains.K is the margin over the disturbance.
        params: the true arm (floats, or (B,) arrays for a batch of different arms).
        gain: the plant's input gain, "physical" or "paper".
        disturbance_bound: N m, sup |tau_dist| of each arm (0: none, K = gains.K).
    """

    def __init__(
        self, gains: SMCGains, params: ArmParams, gain: str = "physical",
        disturbance_bound: Any = 0.0,
    ):  # fmt: skip
        self.gain = gain
        super().__init__(gains, ModelEstimator(params, gain, knows_saturation=True), "oracle")
        K = joint_gains(gains, 1).K  # a single hinge's
        if isinstance(disturbance_bound, float | int) and disturbance_bound == 0:
            self.K = K
        else:
            self.K = sliding_gain(K, disturbance_bound, params.inertia)
        self._K = self.K

    def reset(self, n: Shape, dt: float, ops: Ops = ARRAY) -> None:
        super().reset(n, dt, ops)
        # On (B, 1) numbers a batch's (B,) gains act as (B, 1) columns.
        self.K = per_arm(self._K, np.empty(n) if not isinstance(n, int) else 0.0)

    def on_plant_change(self, params: Any) -> None:
        self.estimator = ModelEstimator(params, self.gain, knows_saturation=True)


class RigidOracle(SMC):
    """The oracle on n hinges: computed torque with the true rigid-body model of each arm.

    w = G^-1 (-c e_dot - f + xd_ddot - K_i erf(s_i/eps)) = M (...) per arm, with f and
    G = M^-1 the plant's own (`estimators.RigidBodyEstimator` at the arms' true link
    masses), the true saturation of each motor as phi, and a switching gain that meets the
    sliding condition against the disturbance's bound through the input matrix
    (`coupled_sliding_gain`); it never knows the disturbance's signal. A payload gives it
    the arms' new link mass scales (`on_plant_change`).

    Args:
        gains: the sliding mode gains; gains.K is the margin over the disturbance.
        truth: the true model of arms of given link mass scales ((B, n)) as an estimator.
        scales: the arms' link mass scales, (B, n).
        disturbance_bound: N m, sup |tau_dist| of each arm's joints ((B, n), (n,) or a
            number; 0: none, K = gains.K).
    """

    def __init__(
        self,
        gains: SMCGains,
        truth: Callable[[Any], Estimator],
        scales: Any,
        disturbance_bound: Any = 0.0,
    ):
        super().__init__(gains, truth(scales), "oracle", coupled=True)
        self.truth = truth
        if np.any(np.asarray(disturbance_bound) != 0):
            self.disturbance_bound = np.asarray(disturbance_bound, dtype=np.float64)

    def on_plant_change(self, params: Any) -> None:
        self.estimator = self.truth(params)
