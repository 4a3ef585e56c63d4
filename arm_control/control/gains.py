"""The gains and settings of every law: frozen dataclasses, checked when they are made.

They are data only, so that a scenario reads and checks its `[controller.*]` tables without
importing any law; each law module imports its own from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

from arm_control import checks

#: Table I's inference methods (`control.fuzzy`): sum-product with centroid, or Mamdani.
INFERENCES = ("product", "mamdani")

#: How the MPC solves (`MPCGains.solver`, `optimal.mpc`): "ipopt" with the exact Hessian of
#: the Lagrangian; "gauss_newton", IPOPT with the cost's Hessian alone (the constraints'
#: curvature dropped: cheaper iterations, but 2 of 25 solves failed on seven links and 19 of
#: 500 on two); "sqp", a Gauss-Newton SQP (casadi's sqpmethod, each QP by PIQP's interior
#: point) that takes at most `optimal.mpc.SQP_STEPS` steps from each warm start, the
#: real-time iteration scheme: 5.4 against 23.8 ms of CPU per solve on two links at 0.45 %
#: lower IAE, 27 against 134 on seven at 0.65 % higher (docs/method.md, "The MPC").
MPC_SOLVERS = ("ipopt", "gauss_newton", "sqp")

#: How the algebraic loop v = w - phi_hat(v) is resolved: see `resolve_phi`.
PHI_LOOPS = ("fixed_point", "delay")

#: A gain per joint (the fields a gains class names in PER_JOINT): one number for every
#: joint, or a tuple of one per joint in dof order, as a scenario's list gives it. A law
#: resolves it against its arm at reset (`control.law.joint_gains`). The same type as
#: `plant.joints.PerJoint`, which this module, importing nothing of the package, does not name.
PerJoint = float | tuple[float, ...]


@dataclass(frozen=True)
class SMCGains:
    """Sliding mode gains. The paper's "k1 = 1, k2 = 8" is read as s = k1 e_dot + k2 e,
    that is, the monic surface of eq. (5) with c = 8."""

    c: PerJoint = 8.0  # 1/s, slope of s = c e + e_dot
    K: PerJoint = 3.0  # rad/s^2, switching gain of K erf(s / eps)
    eps: PerJoint = 0.05  # rad/s, boundary width of the erf smoothing (eq. 11)
    g_min: PerJoint = 0.05  # rad/s^2 per N m, guard: |g_hat| is never taken below this

    #: The gains that may hold one number per joint (a scenario's list of n).
    PER_JOINT: ClassVar[tuple[str, ...]] = ("c", "K", "eps", "g_min")

    def __post_init__(self) -> None:
        # A per-joint gain is checked entry by entry (`checks.numbers`).
        for name in ("c", "eps", "g_min"):
            checks.numbers(getattr(self, name), name, above=0)
        checks.numbers(self.K, "K", minimum=0)


@dataclass(frozen=True)
class PDGains:
    """v = -kp e - kd e_dot, with no model and no gravity compensation."""

    kp: PerJoint = 60.0  # N m / rad
    kd: PerJoint = 10.0  # N m s / rad

    #: The gains that may hold one number per joint (a scenario's list of n).
    PER_JOINT: ClassVar[tuple[str, ...]] = ("kp", "kd")

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            checks.numbers(getattr(self, name), name, minimum=0)


@dataclass(frozen=True)
class AFSMCGains(SMCGains):
    """The AFSMC of eq. (20): sliding mode on the estimated model plus the fuzzy term v_FA.

    The switches after `lambda_a` keep v_FA well-behaved under saturation and mismatch;
    `AFSMCGains.paper_faithful()` turns every one of them off.
    """

    lambda_a: PerJoint = 200.0  # rad/s^3, gain of v_FA_dot = lambda_A F(e_m)  (eq. 23)
    fuzzy_width: PerJoint = 1.0  # rad/s^2, half-width of the ZO membership on e_m
    fuzzy: bool = True  # use v_FA at all (False gives the NNSMC of eq. 10)
    inference: str = "product"  # Table I's inference: "product" (sum, centroid) or "mamdani"
    freeze_when_saturated: bool = True  # conditional integration: hold v_FA while saturated
    v_fa_max: PerJoint = 0.0  # rad/s^2, bound on |v_FA|; 0 = unbounded
    leak: float = 0.0  # 1/s, sigma-modification: v_FA_dot -= leak * v_FA
    accel_filter_hz: float = 0.0  # Hz, low-pass on measured and predicted acceleration; 0 = off
    phi_loop: str = "fixed_point"  # how v = w - phi_hat(v) is resolved: see resolve_phi
    phi_iterations: int = 8  # most fixed-point iterations per tick

    #: The gains that may hold one number per joint; the rest (the switches, the leak's
    #: and the filter's rates, the phi loop) are one setting for the whole law.
    PER_JOINT: ClassVar[tuple[str, ...]] = SMCGains.PER_JOINT + (
        "lambda_a",
        "fuzzy_width",
        "v_fa_max",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("lambda_a", "fuzzy_width"):
            checks.numbers(getattr(self, name), name, above=0)
        for name in ("v_fa_max", "leak", "accel_filter_hz"):
            check = checks.numbers if name in self.PER_JOINT else checks.number
            check(getattr(self, name), name, minimum=0)
        if self.inference not in INFERENCES:
            raise ValueError(
                f"inference must be one of {', '.join(INFERENCES)}, got {self.inference!r}"
            )
        if self.phi_loop not in PHI_LOOPS:
            raise ValueError(
                f"phi_loop must be one of {', '.join(PHI_LOOPS)}, got {self.phi_loop!r}"
            )
        checks.integer(self.phi_iterations, "phi_iterations", minimum=1)

    def paper_faithful(self) -> AFSMCGains:
        """These gains with every engineering switch off, as eqs. (20) to (23) are written."""
        return dataclasses.replace(
            self,
            freeze_when_saturated=False,
            v_fa_max=0.0,
            leak=0.0,
            accel_filter_hz=0.0,
            phi_loop="delay",
        )


@dataclass(frozen=True)
class MPCGains:
    """Settings of the MPC (the scenario's `[controller.mpc]`).

    Measured on the default scenario with the shipped network (IAE over the physical limit,
    0.0714 rad s), each setting varied alone from these defaults, which give 1.014:
    - horizon: the saturated stretch at 6 to 7.5 s must be seen about a second ahead;
      1.0 s gives 1.14, 1.2 s 1.08, 1.5 s 1.014, 2.0 s 1.008 for 1.2 times the solve time.
    - rate: 10 ms (with 2 substeps, the same 5 ms step) gives 1.013 for twice the solves.
    - substeps: MuJoCo's own twenty 1 ms steps give 1.010 for 3 to 4 times the solve time.
    - tol (on an objective in rad s): 1e-4 gives 1.017, 1e-6 1.012 for twice the
      iterations; at 1e-5 a warm-started solve takes 1 or 2 IPOPT iterations, a cold one 13.
    """

    horizon: float = 1.5  # s, the prediction horizon: a whole number of `rate` intervals
    rate: float = 0.02  # s, between solves and of the prediction grid (whole multiple of dt)
    substeps: int = 4  # semi-implicit Euler steps per interval in the prediction
    max_iter: int = 50  # IPOPT iterations per solve; a cold one takes 13 to 19
    tol: float = 1e-5  # IPOPT's convergence tolerance, on an objective in rad s
    du_weight: float = 1e-6  # rad s per (N m)^2: the weight of sum (u_j - u_{j-1})^2
    warm_start: bool = True  # start each solve from the last one, shifted by one interval
    solver: str = "ipopt"  # see MPC_SOLVERS: "ipopt" (exact Hessian), "gauss_newton" or "sqp"

    def __post_init__(self) -> None:
        if self.solver not in MPC_SOLVERS:
            raise ValueError(
                f"MPCGains.solver must be one of {', '.join(MPC_SOLVERS)}, got {self.solver!r}"
            )
        for name in ("horizon", "rate", "tol"):
            checks.number(getattr(self, name), f"MPCGains.{name}", above=0)
        checks.number(self.du_weight, "MPCGains.du_weight", minimum=0)
        for name in ("substeps", "max_iter"):
            checks.integer(getattr(self, name), f"MPCGains.{name}", minimum=1)
        if not isinstance(self.warm_start, bool):
            raise ValueError(f"MPCGains.warm_start must be a bool, got {self.warm_start!r}")
        whole_intervals(self.horizon, self.rate, "MPCGains.horizon")

    @property
    def intervals(self) -> int:
        """N, the intervals of the horizon."""
        return round(self.horizon / self.rate)


#: The plan modes.
MODES = ("offline", "receding")
#: How the torque left to the inner loop is chosen.
MARGINS = ("fixed", "measured")
#: The disturbance estimates the receding plan can hold (`PlanGains.disturbance_model`):
#: the AFSMC's v_FA held, or `AngleFit` on the measured angle (a constant, or sines).
DISTURBANCE_MODELS = ("v_fa", "window", "sine")
#: Whose gains the plan's inner AFSMC runs on (`PlanGains.inner`): the scenario's
#: `[controller.afsmc]` (tuned there to track x_d alone), `AFSMCGains`' defaults (the
#: paper's single-hinge gains), gentler, which the plan's own torque may leave room for, or
#: the plan's own `inner_c`, `inner_K` and `inner_lambda_a` (what `tune`'s DE of the inner
#: gains writes), on [controller.afsmc]'s other settings.
INNERS = ("afsmc", "default", "own")


@dataclass(frozen=True)
class PlanGains:
    """Settings of the plan-then-track controller (the scenario's `[controller.afsmc_plan]`).

    Measured on the default scenario (`scripts/bench_plan.py`, README "Plan, then track").
    """

    mode: str = "receding"  # "offline" or "receding"
    rate: float = 0.01  # s, the plan's control grid (a whole multiple of control_dt)
    horizon: float = 1.5  # s, the receding plan's horizon (a whole number of rate intervals)
    replan: float = 0.1  # s, between receding plans (a whole number of rate intervals)
    disturbance: bool = True  # a disturbance estimate in the receding plan's model
    disturbance_model: str = "sine"  # which: see DISTURBANCE_MODELS
    disturbance_window: float = 2.0  # s, the angle fit's window ("window" and "sine")
    disturbance_sines: int = 2  # the most sines of the "sine" model
    disturbance_floor: float = 0.1  # rad/s^2, the least amplitude a fitted sine must explain
    disturbance_gains: bool = False  # also fit the model's control-gain and damping errors
    disturbance_decay: float = 0.0  # s, v_FA's weight decays as exp(-tau / this); 0: held
    disturbance_mean: bool = False  # v_FA averaged over the ticks since the last plan
    disturbance_gate: float = 0.0  # v_FA used only if |mean| > this x its std since the last plan
    margin_mode: str = "fixed"  # "fixed": `margin`; "measured": the torque the inner loop lacked
    margin: float = 0.0  # N m, the fixed margin, or the floor of the measured one
    margin_max: float = 2.0  # N m, the most the measured margin may take from the plan
    tol: float = 1e-5  # IPOPT's tolerance, on an objective in rad s
    max_iter: int = 60  # IPOPT iterations per receding plan
    offline_max_iter: int = 300  # IPOPT iterations of the offline plan
    inner: str = "afsmc"  # the inner AFSMC's gains: see INNERS
    inner_c: PerJoint = 8.0  # 1/s, the inner AFSMC's c where inner = "own"
    inner_K: PerJoint = 3.0  # rad/s^2, its K there
    inner_lambda_a: PerJoint = 200.0  # rad/s^3, its lambda_a there

    #: The settings that may hold one number per joint (a scenario's list of n).
    PER_JOINT: ClassVar[tuple[str, ...]] = ("inner_c", "inner_K", "inner_lambda_a")

    def inner_gains(self, afsmc: AFSMCGains) -> AFSMCGains:
        """The inner AFSMC's gains, given the scenario's `[controller.afsmc]`."""
        if self.inner == "afsmc":
            return afsmc
        if self.inner == "default":
            return AFSMCGains()
        return dataclasses.replace(
            afsmc, c=self.inner_c, K=self.inner_K, lambda_a=self.inner_lambda_a
        )

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"PlanGains.mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.disturbance_model not in DISTURBANCE_MODELS:
            raise ValueError(
                f"PlanGains.disturbance_model must be one of {', '.join(DISTURBANCE_MODELS)}, "
                f"got {self.disturbance_model!r}"
            )
        if self.inner not in INNERS:
            raise ValueError(
                f"PlanGains.inner must be one of {', '.join(INNERS)}, got {self.inner!r}"
            )
        if self.margin_mode not in MARGINS:
            raise ValueError(
                f"PlanGains.margin_mode must be one of {', '.join(MARGINS)}, "
                f"got {self.margin_mode!r}"
            )
        for name in ("inner_c", "inner_lambda_a"):
            checks.numbers(getattr(self, name), f"PlanGains.{name}", above=0)
        checks.numbers(self.inner_K, "PlanGains.inner_K", minimum=0)
        for name in ("disturbance", "disturbance_mean", "disturbance_gains"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"PlanGains.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("rate", "horizon", "replan", "tol", "disturbance_window"):
            checks.number(getattr(self, name), f"PlanGains.{name}", above=0)
        for name in ("margin", "margin_max", "disturbance_decay", "disturbance_gate",
                     "disturbance_floor"):  # fmt: skip
            checks.number(getattr(self, name), f"PlanGains.{name}", minimum=0)
        checks.integer(self.disturbance_sines, "PlanGains.disturbance_sines", minimum=0, maximum=4)
        for name in ("max_iter", "offline_max_iter"):
            checks.integer(getattr(self, name), f"PlanGains.{name}", minimum=1)
        for name in ("horizon", "replan"):
            whole_intervals(getattr(self, name), self.rate, f"PlanGains.{name}")


def whole_intervals(span: float, step: float, what: str) -> int:
    """span / step as a whole number >= 1, or a ValueError naming `what`."""
    ratio = span / step
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(f"{what} = {span!r} s must be a whole number (>= 1) of {step!r} s")
    return round(ratio)
