"""Plan, then track: a feasible reference planned on the identified network, tracked by the AFSMC.

The outer layer solves the MPC's optimal control problem (`optimal.mpc`: IAE against x_d
made smooth by slacks, the network as the model, |u| <= its learned saturation level a
less a margin) to turn the known reference into a plan the saturated arm can follow: it
leaves x_d ahead of a stretch the torque cannot hold and comes back after it, which a
law without preview cannot do. The inner layer is the paper's AFSMC (eq. 20), unchanged,
with the plan's angle, velocity and acceleration as its x_d, x_d_dot and x_d_ddot (the
plan's feed-forward), in MuJoCo's control callback at the physics rate.

What the planner is given is the network, the reference, the duration and the measured
state, and (receding) a disturbance estimate made from measurements and the inner law's
own predictions: never the true arm, the episode's parameters or its disturbance.

- `offline`: one plan at the first tick, from the measured start, over the whole run.
- `receding`: the same offline plan, then every `replan` seconds a plan over `horizon`
  seconds from the measured state, with a disturbance estimate in the model as an
  acceleration offset over the horizon (`disturbance`, `disturbance_model`):
  - "sine" (the default): `AngleFit` on the last `disturbance_window` seconds of measured
    angles, a constant plus up to two sines whose frequencies the fit chooses, so the plan
    holds the disturbance's predicted course over its horizon;
  - "window": the same fit with a constant only (the window's mean disturbance);
  - "v_fa": the AFSMC's v_FA at the re-plan, held (the first build's estimate; under
    velocity noise v_FA wanders and the plan takes the wander for a disturbance).
  The margin left to the inner loop is fixed or measured over the last interval.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import pickle
import time
from typing import Any

import numpy as np

from arm_control.control import ops as ops_mod
from arm_control.control.afsmc import AFSMC, AFSMCGains
from arm_control.control.gains import (  # noqa: F401  (re-exported)
    DISTURBANCE_MODELS,
    MARGINS,
    MODES,
    PlanGains,
    whole_intervals,
)
from arm_control.control.law import Law
from arm_control.control.smc import apply_input
from arm_control.optimal.mpc import MPC, EstimatorModel, MPCGains
from arm_control.signals.reference import ReferenceSpec


class Plan:
    """The plan at the control rate: theta_p, omega_p, x_ddot_p and u_p at every tick.

    Attributes:
        theta, omega, acc, u: (T, n) arrays, NaN where nothing was planned.
    """

    def __init__(self, ticks: int, joints: int = 1):
        self.joints = joints
        self.theta = np.full((ticks, joints), np.nan)
        self.omega = np.full((ticks, joints), np.nan)
        self.acc = np.full((ticks, joints), np.nan)
        self.u = np.full((ticks, joints), np.nan)

    def write(self, k: int, rows: np.ndarray, u: np.ndarray) -> None:
        """Ticks k, k + 1, ... from a rollout's rows (theta, omega, acc: n columns each) and
        controls u ((J,) or (J, n))."""
        n = min(len(self.theta) - k, len(u))
        if n <= 0:
            return
        j = self.joints
        self.theta[k : k + n] = rows[:n, :j]
        self.omega[k : k + n] = rows[:n, j : 2 * j]
        self.acc[k : k + n] = rows[:n, 2 * j : 3 * j]
        self.u[k : k + n] = np.reshape(u[:n], (n, j))


class Planner:
    """Plans on a prediction model: the MPC's problem over the whole run or a horizon.

    Args:
        model: the network with its learned saturation level (`mpc.network_model`): one
            joint or n, whose coupled model x_ddot = f_hat + G_hat u the plan is solved on,
            under each joint's bound.
        reference: the known reference.
        duration: s, the run's length (the offline plan covers it).
        dt: s, the control interval: the rollout's step, so that the plan has every tick.
        gains: the settings.
        step: s, the Euler step of the optimal control problem (a whole fraction of
            `gains.rate`); dt when None (the single hinge's plan: every tick in the
            problem too). The rollout is always at dt.
    """

    def __init__(
        self,
        model: EstimatorModel,
        reference: ReferenceSpec,
        duration: float,
        dt: float,
        gains: PlanGains,
        step: float | None = None,
    ):
        self.gains = gains
        self.joints = int(model.joints)
        # N m: a float on one joint, (n,) on n.
        self.u_max: Any = (
            float(model.u_max) if self.joints == 1 else np.asarray(model.u_max, dtype=float)
        )
        self.dt = dt
        ticks = whole_intervals(gains.rate, dt, "PlanGains.rate (as a multiple of control_dt)")
        self.ticks_per_interval = ticks
        substeps = (
            ticks
            if step is None
            else whole_intervals(
                gains.rate, step, "PlanGains.rate (as a multiple of the plan's step)"
            )
        )
        # The rollout at every tick: the problem's own substeps, or finer.
        self._rollout_substeps = None if substeps == ticks else ticks
        self.offline_intervals = max(1, math.ceil(duration / gains.rate - 1e-9))
        common = MPCGains(
            horizon=gains.rate, rate=gains.rate, substeps=substeps, tol=gains.tol, du_weight=0.0
        )
        offline = dataclasses.replace(
            common,
            horizon=self.offline_intervals * gains.rate,
            max_iter=gains.offline_max_iter,
            warm_start=False,
        )
        # n joints: over MX whatever the size (see `MPC`'s symbolic), so that a signal is
        # seen within an IPOPT iteration rather than after seconds of building in C.
        symbolic = None if self.joints == 1 else "MX"
        self.offline = MPC(model, reference, offline, symbolic=symbolic)
        self.receding: MPC | None = None
        if gains.mode == "receding":
            receding = dataclasses.replace(common, horizon=gains.horizon, max_iter=gains.max_iter)
            self.receding = MPC(model, reference, receding, symbolic=symbolic)

    def plan(
        self,
        solver: MPC,
        t: float,
        theta: Any,
        omega: Any,
        *,
        u_now: Any,
        v_fa: Any = 0.0,
        predicted: Any = None,
        decay: float = 0.0,
        margin: Any = 0.0,
        shift: int = 1,
    ) -> tuple[bool, np.ndarray, np.ndarray]:
        """One plan from the measured (theta, omega) at t (floats, or (n,) on n joints).

        Args:
            solver: `offline` or `receding`.
            u_now: N m, the plan's control held now (the smoothness term's start): a
                float, or (n,).
            v_fa: rad/s^2, the disturbance estimate held over the plan (a float, or (n,)).
            predicted: a function of time (s, (N,)) giving the disturbance estimate,
                rad/s^2, at each interval's middle ((N,), or (N, n)); replaces v_fa when given.
            decay: s, the estimate's weight decays as exp(-tau / decay) over the plan; 0: held.
            margin: N m, the torque left to the inner loop: the plan's bound is a - margin
                (a float, or (n,): each joint's).
            shift: intervals since this solver's last plan (its warm start).

        Returns:
            (solved, rows, u): the rollout's (theta, omega, acc) at every tick ((T, 3) or
            (T, 3 n)) and the control of every tick ((T,) or (T, n)).
        """
        n = solver.gains.intervals
        decays = np.exp(-solver.gains.rate * np.arange(n) / decay) if decay > 0 else None
        if predicted is not None:
            offset = np.asarray(predicted(t + solver.gains.rate * (np.arange(n) + 0.5)), float)
        elif self.joints == 1:
            offset = np.full(n, float(v_fa))
        else:
            offset = np.tile(np.broadcast_to(np.asarray(v_fa, dtype=float), self.joints), (n, 1))
        if decays is not None:
            offset *= decays if self.joints == 1 else decays[:, None]
        solver._u = np.reshape(u_now, (1, self.joints))
        ok = solver.solve(t, theta, omega, offset=offset, u_max=self.u_max - margin, shift=shift)
        u = solver.plan
        if not len(u):
            # No plan ever solved (a first solve that failed): nothing to roll out.
            return ok, np.empty((0, 3 * self.joints)), u
        rows = solver.rollout(theta, omega, u, offset, self._rollout_substeps)
        return ok, rows, np.repeat(u, self.ticks_per_interval, axis=0)


#: Planners built in this process, by what they are built from: building the offline
#: problem (thousands of network evaluations expanded into one NLP) costs seconds, and the
#: statistics run many episodes of one network in each worker.
_PLANNERS: dict[str, Planner] = {}


def _planner(
    estimator: Any,
    u_max: Any,
    reference: ReferenceSpec,
    duration: float,
    dt: float,
    gains: PlanGains,
    step: float | None = None,
) -> Planner:
    """The planner of these inputs, built once per process (keyed by their content)."""
    what: tuple[Any, ...] = (estimator, u_max, reference, duration, dt, gains)
    key = hashlib.sha256(pickle.dumps(what if step is None else (*what, step))).hexdigest()
    if key not in _PLANNERS:
        model = EstimatorModel(estimator, u_max)
        _PLANNERS[key] = Planner(model, reference, duration, dt, gains, step)
    return _PLANNERS[key]


#: rad/s, the frequencies the sine model chooses among (log-spaced), before refinement.
FREQUENCIES = np.geomspace(0.3, 12.0, 96)
#: Grid steps between the two frequencies of a pair (17% apart at the least).
PAIR_GAP = 4


def double_sum(x: np.ndarray) -> np.ndarray:
    """S_q = sum_{m < q} sum_{i <= m} x_i, q = 0 .. len(x), along axis 0: what an
    acceleration x_i held over tick i adds to the angle after q ticks, in units of dt^2
    (the semi-implicit Euler step: omega_{i+1} = omega_i + dt a_i, theta_{i+1} = theta_i +
    dt omega_{i+1})."""
    c1 = np.cumsum(x, axis=0)
    out = np.zeros((len(x) + 1,) + x.shape[1:])
    out[1:] = np.cumsum(c1, axis=0)
    return out


class AngleFit:
    """The disturbance as the measured angle shows it: a windowed least-squares fit.

    Over the last `window` seconds the angle is the model's prediction (the inner law's
    x_ddot_hat* of each tick, double-summed) plus a start angle, a start velocity and a
    disturbance acceleration d(t), all unknown and fitted by least squares on the measured
    angles. d(t) is a constant (`sines = 0`, the "window" estimate), or a constant plus up
    to `sines` sines whose frequencies are chosen among `FREQUENCIES` by the fit's residual
    (refined by a parabola through the best one and its neighbours); a sine is kept only
    where it removes at least `keep` of the residual left without it, and the first only
    if its amplitude is at least `floor` (rad/s^2): so the network's own small errors,
    which a pair of sines could fit and extrapolate into beats, stay out. The angle is what
    the fit reads because it is the measurement the velocity noise does not reach: the
    velocity (and the acceleration differenced from it) enter only through the prediction's
    f_hat, never as data.
    """

    def __init__(self, dt: float, window: float, sines: int, stride: int, keep: float = 0.2,
                 floor: float = 0.0, gains_too: bool = False):  # fmt: skip
        """Args: dt: s, the tick; window: s; sines: the most sines; stride: ticks between
        the angles fitted; keep: the share of the residual a sine must remove; floor:
        rad/s^2, the least amplitude of the first sine; gains_too: also fit
        the error proportional to the control term and to the velocity."""
        self.floor = floor
        self.dt = dt
        self.ticks = max(2, round(window / dt))
        self.sines = sines
        self.stride = max(1, stride)
        self.keep = keep
        self.theta: list[float] = []
        self.predicted: list[float] = []
        self.control: list[float] = []
        self.gains_too = gains_too
        # The fitted relative error of the control term and the velocity's coefficient,
        # 1/s (with `gains_too`; zero otherwise).
        self.gain, self.damping = 0.0, 0.0
        self.limit = math.inf  # rad/s^2, the most |d| a prediction gives (set by each fit)

    def push_angle(self, theta: float) -> None:
        self.theta.append(theta)

    def push_prediction(self, predicted: float, control: float = 0.0) -> None:
        """The inner law's x_ddot_hat* of this tick and, of it, the control term g_hat (v +
        phi_hat), rad/s^2."""
        self.predicted.append(predicted)
        self.control.append(control)

    def _design(self, w: np.ndarray, q: np.ndarray, t0: float) -> np.ndarray:
        """Columns of the sines at frequencies w at rows q: their angle, -sin(w t) / w^2 and
        -cos(w t) / w^2 (the double integral; the discrete step's difference from it is
        O(w dt) relative, and its part linear in t is the start columns')."""
        t = t0 + q * self.dt
        w = np.asarray(w, dtype=float)
        wt = np.outer(t, w)
        return np.concatenate([-np.sin(wt), -np.cos(wt)], axis=1) / np.concatenate([w, w]) ** 2

    def fit(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray] | None:
        """(c, w, a, b): d(t) = c + sum a_i sin(w_i t) + b_i cos(w_i t), rad/s^2; None
        while fewer than 20 ticks are measured."""
        k = len(self.theta) - 1  # the angle of tick k is the newest; predictions 0 .. k-1
        n = min(self.ticks, k - 1, len(self.predicted))
        if n < 20:
            return None
        j0 = k - n
        th = np.asarray(self.theta[j0 : k + 1])
        pred = np.asarray(self.predicted[j0:k])
        dt = self.dt
        q = np.arange(0, n + 1, self.stride)
        if q[-1] != n:
            q = np.append(q, n)
        y = (th - dt**2 * double_sum(pred))[q]
        columns = [np.ones(len(q)), q * dt, dt**2 * double_sum(np.ones(n))[q]]
        if self.gains_too:
            # The model's errors proportional to its control term g_hat (v + phi_hat) (a
            # wrong mass) and to the velocity (a wrong damping), the velocity of each tick
            # read from the angle: omega_i = (theta_i - theta_{i-1}) / dt on the step.
            control = np.asarray(self.control[j0:k])
            omega = np.diff(np.asarray(self.theta[j0 - 1 : k])) / dt
            columns += [dt**2 * double_sum(control)[q], dt**2 * double_sum(omega)[q]]
        base = np.stack(columns, axis=1)
        nb = base.shape[1]
        t0 = j0 * dt
        chosen = self._frequencies(base, y, q, t0)
        cols = np.hstack([base, self._design(np.array(chosen), q, t0)]) if chosen else base
        coef = np.linalg.lstsq(cols, y, rcond=None)[0]
        self.gain, self.damping = (float(coef[3]), float(coef[4])) if self.gains_too else (0, 0)
        m = len(chosen)
        sin_cos = coef[nb:].reshape(2, m) if m else np.zeros((2, 0))
        c, w, a, b = float(coef[2]), np.array(chosen), sin_cos[0], sin_cos[1]
        # Held to what the window showed (with a quarter more): an extrapolated sine the
        # window saw too little of to pin down never predicts more than was seen.
        seen = _disturbance((c, w, a, b))(t0 + dt * np.arange(0, n, self.stride))
        self.limit = 1.25 * float(np.max(np.abs(seen)))
        return c, w, a, b

    def _frequencies(
        self, base: np.ndarray, y: np.ndarray, q: np.ndarray, t0: float
    ) -> list[float]:
        """The sines' frequencies (rad/s): every set of up to `sines` grid frequencies
        (pairs at least `PAIR_GAP` grid steps apart) tried at once on the residual of the base
        columns; the best kept if it removes `keep` of the residual of one fewer, then each
        refined by a parabola through its grid neighbours, the others held."""
        if self.sines == 0:
            return []
        f = len(FREQUENCIES)
        span = q[-1] * self.dt
        # A sine is told from the start angle, velocity and constant only over at least
        # half its period: the frequencies below pi / span are not tried.
        usable = FREQUENCIES >= math.pi / span
        if usable.sum() <= PAIR_GAP:
            return []
        grid = self._design(FREQUENCIES, q, t0)
        qb, _ = np.linalg.qr(base)
        ry = y - qb @ (qb.T @ y)
        rg = grid - qb @ (qb.T @ grid)
        gram, rhs, yy = rg.T @ rg, rg.T @ ry, float(ry @ ry)

        def solve(sets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """Residual sum of squares with the sines of each row of `sets` (grid indices),
            and their coefficients (sin of each, then cos of each)."""
            idx = np.concatenate([sets, sets + f], axis=1)
            m = gram[idx[:, :, None], idx[:, None, :]]
            r = rhs[idx]
            m = m + 1e-12 * np.trace(m, axis1=1, axis2=2)[:, None, None] * np.eye(idx.shape[1])
            sol = np.linalg.solve(m, r[:, :, None])[:, :, 0]
            return yy - np.einsum("ij,ij->i", r, sol), sol

        def rss(sets: np.ndarray) -> np.ndarray:
            return solve(sets)[0]

        best: list[int] = []
        best_rss = yy
        singles = np.flatnonzero(usable)[:, None]
        r1 = np.full(f, np.inf)
        r1[singles[:, 0]] = rss(singles)
        i = int(np.argmin(r1))
        # The coefficients of the regression on the residuals are the full regression's.
        amplitude = float(np.hypot(*solve(np.array([[i]]))[1][0]))
        if best_rss - r1[i] > self.keep * best_rss and amplitude >= self.floor:
            best, best_rss = [i], float(r1[i])
            if self.sines >= 2:
                ii, jj = np.triu_indices(f, PAIR_GAP)
                ii, jj = ii[usable[ii]], jj[usable[ii]]
                pairs = np.stack([ii, jj], axis=1)
                r2 = rss(pairs)
                p = int(np.argmin(r2))
                # Only the relative test: two close frequencies look like one sine over
                # a short window (what is left is tiny) and part only beyond it.
                if best_rss - r2[p] > self.keep * best_rss:
                    best, best_rss = [int(ii[p]), int(jj[p])], float(r2[p])
        out = []
        for slot, i in enumerate(best):
            if i == 0 or i == f - 1 or not usable[i - 1]:
                out.append(float(FREQUENCIES[i]))
                continue
            others = [j for s2, j in enumerate(best) if s2 != slot]
            sets = np.array([[k, *others] for k in (i - 1, i, i + 1)])
            out.append(_refine(FREQUENCIES, np.concatenate([np.full(i - 1, np.inf),
                                                            rss(sets)]), i))  # fmt: skip
        return out

    def predict(self, t: np.ndarray) -> np.ndarray | None:
        """d at times t (s), rad/s^2, from a fit on the window up to now; None before one."""
        got = self.fit()
        return None if got is None else np.clip(_disturbance(got)(t), -self.limit, self.limit)


def _disturbance(fit: tuple[float, np.ndarray, np.ndarray, np.ndarray]) -> Any:
    """d(t) of a fit (c, w, a, b): c + sum a_i sin(w_i t) + b_i cos(w_i t), rad/s^2."""
    c, w, a, b = fit

    def d(t: np.ndarray) -> np.ndarray:
        wt = np.outer(np.asarray(t, dtype=float), w)
        return c + np.sin(wt) @ a + np.cos(wt) @ b

    return d


#: The most relative error of the model's control term the plan's torque bound takes in.
GAIN_MOST = 0.5


def _with_damping(d: Any, damping: float, omega: np.ndarray, dt: float) -> Any:
    """d(t) plus damping x the plan's velocity at t (0 where nothing is planned)."""
    w = np.nan_to_num(omega, nan=0.0)

    def out(t: np.ndarray) -> np.ndarray:
        k = np.clip(np.round(np.asarray(t) / dt).astype(int), 0, len(w) - 1)
        return d(t) + damping * w[k]

    return out


def _rss(cols: np.ndarray, y: np.ndarray) -> float:
    coef, *_ = np.linalg.lstsq(cols, y, rcond=None)
    r = y - cols @ coef
    return float(r @ r)


def _refine(grid: np.ndarray, rss: np.ndarray, i: int) -> float:
    """The frequency at the minimum of a parabola through grid point i and its neighbours
    (on log frequency), or grid[i] at an end."""
    if i == 0 or i == len(grid) - 1 or not np.isfinite(rss[i - 1 : i + 2]).all():
        return float(grid[i])
    x = np.log(grid[i - 1 : i + 2])
    y = rss[i - 1 : i + 2]
    den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
    a = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
    b = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0]) + x[0] ** 2 * (y[1] - y[2])) / den
    if not a > 0:
        return float(grid[i])
    return float(np.exp(np.clip(-b / (2 * a), x[0], x[2])))


class AFSMCPlan(Law):
    """The AFSMC (eq. 20) tracking a plan made on the identified network (see the module).

    One hinge runs on Python floats; n hinges on one arm's (1, n) arrays: the plan is then
    the n-joint MPC's problem on the network's coupled model x_ddot = f_hat + G_hat u under
    each joint's bound, the receding plan's disturbance estimate one `AngleFit` per joint
    (on the coupled prediction, so that the plan's model and the fit's agree on what the
    other joints' torques do), and the inner law the n-joint AFSMC.

    Attributes:
        plan: the plan at every tick, as it stands.
        offline_plan: the first (offline) plan, kept.
        plan_times: s, the wall time of every plan since reset (the offline one first).
        margins: N m, the margin of every receding plan (a float; (n,) on n joints).
        fits: (t, fit) of every angle fit a receding plan used: (c, w, a, b)
            (`AngleFit.fit`), or on n joints a list of one per joint.
        offsets: (t, rad/s^2 at each interval: (N,), or (N, n)) the disturbance each of
            those plans held.
        fit_times: s, the wall time of every angle fit (all joints').
        failures: plans IPOPT did not finish.
    """

    name = "afsmc_plan"
    #: What a failed plan leaves the inner loop with, as a run's reason says it.
    FALLBACK = "the inner AFSMC tracked the last plan that solved"

    @property
    def solves(self) -> int:
        """The plans since reset (the offline one first)."""
        return len(getattr(self, "plan_times", ()))

    def __init__(
        self,
        gains: PlanGains,
        afsmc: AFSMCGains,
        estimator: Any,
        reference: ReferenceSpec,
        duration: float,
        name: str = "afsmc_plan",
        u_max: Any = None,
        coupled: bool = False,
        step: float | None = None,
    ):
        """Args:
        gains: the plan's settings.
        afsmc: the inner AFSMC's gains (`PlanGains.inner_gains` of the scenario's
            [controller.afsmc]).
        estimator: the identified network (`NumpyEstimator`): the inner law's model and
            the plan's, with its learned saturation level a as the plan's torque bound.
        reference: the known reference.
        duration: s, the run's length.
        u_max: N m, the plan's torque bound (a float, or (n,) on n joints); the network's
            learned levels when None (an estimator without them, such as a model of the
            arm, must be given it).
        coupled: the inner AFSMC on the network's full input matrix (`AFSMC(coupled=True)`,
            n > 1 joints only).
        step: s, the Euler step of the plan's optimal control problem (`Planner`); the
            control tick when None (the single hinge's). The plan is rolled out at every
            tick either way.

        Raises:
            ValueError: `coupled` on one joint, or a u_max that is not one per joint.
        """
        self.gains = gains
        self.estimator = estimator
        self.reference = reference
        self.duration = float(duration)
        self.arm_joints = nj = int(getattr(estimator, "joints", 1))
        if coupled and nj == 1:
            raise ValueError("afsmc_plan's coupled inner law needs n > 1 joints; one has g_hat")
        self.inner = AFSMC(afsmc, estimator, "afsmc", coupled=coupled)
        self.u_max: Any
        if nj == 1:
            self.u_max = float(estimator.a if u_max is None else u_max)
        else:
            bound = np.asarray(estimator.levels if u_max is None else u_max, dtype=float)
            if bound.shape != (nj,):
                raise ValueError(f"afsmc_plan's u_max must be {nj} numbers, got {bound.shape}")
            self.u_max = bound
        self.name = name
        self.step_s = step
        self._planner: Planner | None = None

    def reset(self, n: Any, dt: float, ops: ops_mod.Ops = ops_mod.ARRAY) -> None:
        """Start a run: one arm, on its (1, n) arrays (`n` the shape (1, joints)); each plan
        is an optimal control problem.

        Raises:
            ValueError: a batch, the wrong flavour or number of joints, or a rate that is
                not a whole multiple of dt.
        """
        nj = self.arm_joints
        shape = (n, 1) if isinstance(n, int) else (int(n[0]), int(n[1]))
        if isinstance(n, int) or shape != (1, nj):
            raise ValueError(
                f"afsmc_plan runs one arm of its network's {nj} hinges on (1, n) arrays; it "
                f"has no batch path, got {n} on {getattr(ops, 'name', ops)} ops"
            )
        super().reset(n, dt, ops)
        self._planner = planner = _planner(self.estimator, self.u_max, self.reference,
                                           self.duration, dt, self.gains,
                                           self.step_s)  # fmt: skip
        for solver in (planner.offline, planner.receding):
            if solver is not None:
                solver.reset((1, nj), dt, ops)  # no warm start carried over
        self.inner.reset((1, nj), dt, ops)
        ticks = round(self.duration / dt) + 2
        self.plan = Plan(ticks, nj)
        self.offline_plan = Plan(ticks, nj)
        self._replan_ticks = round(self.gains.replan / dt)
        self._replan_intervals = round(self.gains.replan / self.gains.rate)
        self._k = 0
        self._need = np.zeros(nj)  # N m, the most |v| - a since the last plan, per joint
        self._receding_started = False
        # v_FA and its square summed over the ticks since the last plan, per joint.
        self._v_fa_sum, self._v_fa_sq, self._v_fa_n = np.zeros(nj), np.zeros(nj), 0
        g = self.gains
        self.angle_fits: list[AngleFit] = []
        if g.mode == "receding" and g.disturbance and g.disturbance_model != "v_fa":
            sines = g.disturbance_sines if g.disturbance_model == "sine" else 0
            stride = max(1, round(0.01 / dt))  # an angle every 10 ms
            # One fit per joint: each joint's angle against its coupled prediction.
            self.angle_fits = [
                AngleFit(dt, g.disturbance_window, sines, stride,
                         floor=g.disturbance_floor, gains_too=g.disturbance_gains)
                for _ in range(nj)
            ]  # fmt: skip
        self.plan_times: list[float] = []
        self.margins: list[Any] = []
        self.fits: list[tuple[float, Any]] = []
        # (t, the disturbance the receding plan made at t holds over its horizon, rad/s^2).
        self.offsets: list[tuple[float, np.ndarray]] = []
        self.fit_times: list[float] = []  # s, the wall time of each angle fit
        self.failures = 0

    def _margin(self) -> np.ndarray:
        """N m, the torque left to the inner loop at each joint, (n,)."""
        g = self.gains
        if g.margin_mode == "fixed":
            return np.full(self.arm_joints, g.margin)
        return np.minimum(np.maximum(g.margin, self._need), g.margin_max)

    def _out(self, x: np.ndarray) -> Any:
        """A per-joint (n,) value as the planner takes it: a float on one joint."""
        return float(x[0]) if self.arm_joints == 1 else x

    def _replan_estimate(self) -> tuple[np.ndarray, np.ndarray, Any]:
        """(v_fa (n,), margin (n,), predicted or None): the receding plan's disturbance
        estimate and the torque it leaves to the inner loop, from measurements only."""
        g, planner, nj = self.gains, self._planner, self.arm_joints
        assert planner is not None
        t = self._k * self.dt
        margin = self._margin()
        v_fa = np.ravel(np.asarray(self.inner.v_fa, dtype=float)).copy()
        if self._v_fa_n:
            mean = self._v_fa_sum / self._v_fa_n
            std = np.sqrt(np.maximum(self._v_fa_sq / self._v_fa_n - mean * mean, 0.0))
            if g.disturbance_mean:
                v_fa = mean
            if g.disturbance_gate > 0:
                # v_FA wanders more than it holds a value: noise, not a disturbance.
                v_fa = np.where(np.abs(mean) <= g.disturbance_gate * std, 0.0, v_fa)
        if not g.disturbance:
            v_fa = np.zeros(nj)
        self._v_fa_sum, self._v_fa_sq, self._v_fa_n = np.zeros(nj), np.zeros(nj), 0
        fits = self.angle_fits
        if not fits:
            return v_fa, margin, None
        started = time.perf_counter()
        got = [fit.fit() for fit in fits]
        self.fit_times.append(time.perf_counter() - started)
        if got[0] is None:  # every joint's fit has as many ticks
            return np.zeros(nj), margin, None
        # Held to what the window showed, and to what the torque can do (g_hat a): no fit
        # makes the plan fight more than the arm can.
        g_hat = np.ravel(np.asarray(self.inner.g_hat, dtype=float))
        lim = np.minimum([fit.limit for fit in fits], np.abs(g_hat) * planner.u_max)
        ds = [_disturbance(x) for x in got if x is not None]
        if g.disturbance_gains:
            # The control term's error as a torque bound: the true arm moves as the model
            # does under (1 + gain) u, so the plan may use (1 + gain) a; the velocity's,
            # along the plan as it stands.
            gain = np.clip([fit.gain for fit in fits], -GAIN_MOST, GAIN_MOST)
            margin = margin - gain * planner.u_max
            omega = self.plan.omega.reshape(len(self.plan.omega), nj)
            ds = [_with_damping(d, fit.damping, omega[:, i], self.dt)
                  for i, (d, fit) in enumerate(zip(ds, fits, strict=True))]  # fmt: skip
        if nj == 1:
            d0, l0 = ds[0], float(lim[0])
            predicted = lambda tt: np.clip(d0(tt), -l0, l0)  # noqa: E731
        else:

            def predicted(tt: np.ndarray) -> np.ndarray:
                return np.stack(
                    [np.clip(d(tt), -li, li) for d, li in zip(ds, lim, strict=True)], axis=1
                )

        ahead = g.rate * (np.arange(round(g.horizon / g.rate)) + 0.5)
        self.offsets.append((t, predicted(t + ahead)))
        self.fits.append((t, got[0] if nj == 1 else got))
        return v_fa, margin, predicted

    def _coupled_prediction(self, theta: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        """The inner law's x_ddot_hat* of this tick on the network's coupled model, f_hat +
        G_hat (v + phi_hat), and its control term, rad/s^2, (n,) each. The decentralised
        law predicts with G_hat's diagonal; the plan's model has the whole matrix."""
        inner = self.inner
        f_hat = np.ravel(np.asarray(inner.f_hat, dtype=float))
        if inner.coupled:
            pred = np.ravel(np.asarray(inner.predicted, dtype=float))
            return pred, pred - f_hat
        # v + phi_hat as the inner law applied it: its prediction is f_hat + g_hat (v + phi).
        applied = (np.asarray(inner.predicted, dtype=float) - inner.f_hat) / inner.g_hat
        G = self.estimator.input_matrix(np.asarray(theta), np.asarray(omega), inner.ops)
        control = np.ravel(apply_input(None, G, applied))
        return f_hat + control, control

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        """The inner AFSMC's command, N m, on the plan's x_d, x_d_dot and x_d_ddot at this
        tick (a float on one joint, (1, n) on n)."""
        k, planner, g, nj = self._k, self._planner, self.gains, self.arm_joints
        assert planner is not None
        t = k * self.dt
        fits = self.angle_fits
        th: Any = np.ravel(theta)
        om: Any = np.ravel(omega)
        if nj == 1:
            # The one-joint planner takes floats.
            th, om = float(th[0]), float(om[0])
        for fit, x in zip(fits, np.ravel(theta).tolist(), strict=False):
            fit.push_angle(x)
        if k == 0:
            # No measurement of the inner loop's need yet: the floor (or the fixed margin).
            u0 = 0.0 if nj == 1 else np.zeros(nj)
            ok, rows, u = planner.plan(planner.offline, t, th, om, u_now=u0, margin=g.margin)
            self.plan_times.append(planner.offline.solve_times[-1])
            self.failures += not ok
            self.plan.write(0, rows, u)
            self.offline_plan.write(0, rows, u)
        elif planner.receding is not None and k % self._replan_ticks == 0:
            v_fa, margin, predicted = self._replan_estimate()
            shift = self._replan_intervals if self._receding_started else 1
            ok, rows, u = planner.plan(
                planner.receding, t, th, om,
                u_now=self._out(np.atleast_1d(self.plan.u[k - 1])), v_fa=self._out(v_fa),
                predicted=predicted, decay=g.disturbance_decay, margin=self._out(margin),
                shift=shift,
            )  # fmt: skip
            self._receding_started = True
            self.plan_times.append(planner.receding.solve_times[-1])
            self.margins.append(self._out(margin))
            self._need = np.zeros(nj)
            if ok:
                self.plan.write(k, rows, u)
            else:
                self.failures += 1
        p, inner = self.plan, self.inner
        if k < len(p.theta) and np.isfinite(p.theta[k]).all():
            kk = slice(k, k + 1)
            v = inner.step(theta, omega, acc, p.theta[kk], p.omega[kk], p.acc[kk])
            # The torque the inner loop asked for beyond what the actuator gives.
            self._need = np.maximum(self._need, np.abs(np.ravel(v)) - planner.u_max)
        else:
            # Past the plan (a run longer than the duration it was built for): x_d itself.
            v = inner.step(theta, omega, acc, xd, xd_dot, xd_ddot)
        if fits:
            if nj == 1:
                predicted = float(np.ravel(inner.predicted)[0])
                fits[0].push_prediction(predicted, predicted - float(np.ravel(inner.f_hat)[0]))
            else:
                pred, control = self._coupled_prediction(theta, omega)
                for fit, a, b in zip(fits, pred.tolist(), control.tolist(), strict=True):
                    fit.push_prediction(a, b)
        v_fa = np.ravel(np.asarray(inner.v_fa, dtype=float))
        self._v_fa_sum += v_fa
        self._v_fa_sq += v_fa**2
        self._v_fa_n += 1
        self.s, self.v_fa, self.f_hat, self.g_hat = inner.s, inner.v_fa, inner.f_hat, inner.g_hat
        self._k = k + 1
        return np.array(v, dtype=float).reshape(1, nj)
