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
from arm_control.optimal.mpc import MPC, EstimatorModel, MPCGains
from arm_control.signals.reference import ReferenceSpec


class Plan:
    """The plan at the control rate: theta_p, omega_p, x_ddot_p and u_p at every tick.

    Attributes:
        theta, omega, acc, u: (T,) arrays, NaN where nothing was planned.
    """

    def __init__(self, ticks: int):
        self.theta = np.full(ticks, np.nan)
        self.omega = np.full(ticks, np.nan)
        self.acc = np.full(ticks, np.nan)
        self.u = np.full(ticks, np.nan)

    def write(self, k: int, rows: np.ndarray, u: np.ndarray) -> None:
        """Ticks k, k + 1, ... from a rollout's rows (theta, omega, acc) and controls u."""
        n = min(len(self.theta) - k, len(u))
        if n <= 0:
            return
        self.theta[k : k + n] = rows[:n, 0]
        self.omega[k : k + n] = rows[:n, 1]
        self.acc[k : k + n] = rows[:n, 2]
        self.u[k : k + n] = u[:n]


class Planner:
    """Plans on a prediction model: the MPC's problem over the whole run or a horizon.

    Args:
        model: the network with its learned saturation level (`mpc.network_model`).
        reference: the known reference.
        duration: s, the run's length (the offline plan covers it).
        dt: s, the control interval (the plan's substep, so its rollout has every tick).
        gains: the settings.
    """

    def __init__(
        self,
        model: EstimatorModel,
        reference: ReferenceSpec,
        duration: float,
        dt: float,
        gains: PlanGains,
    ):
        self.gains = gains
        self.u_max = float(model.u_max)
        self.dt = dt
        substeps = whole_intervals(gains.rate, dt, "PlanGains.rate (as a multiple of control_dt)")
        self.ticks_per_interval = substeps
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
        self.offline = MPC(model, reference, offline)
        self.receding: MPC | None = None
        if gains.mode == "receding":
            receding = dataclasses.replace(common, horizon=gains.horizon, max_iter=gains.max_iter)
            self.receding = MPC(model, reference, receding)

    def plan(
        self,
        solver: MPC,
        t: float,
        theta: float,
        omega: float,
        *,
        u_now: float,
        v_fa: float = 0.0,
        predicted: Any = None,
        decay: float = 0.0,
        margin: float = 0.0,
        shift: int = 1,
    ) -> tuple[bool, np.ndarray, np.ndarray]:
        """One plan from the measured (theta, omega) at t.

        Args:
            solver: `offline` or `receding`.
            u_now: N m, the plan's control held now (the smoothness term's start).
            v_fa: rad/s^2, the disturbance estimate held over the plan.
            predicted: a function of time (s, (N,)) giving the disturbance estimate,
                rad/s^2, at each interval's middle; replaces v_fa when given.
            decay: s, the estimate's weight decays as exp(-tau / decay) over the plan; 0: held.
            margin: N m, the torque left to the inner loop: the plan's bound is a - margin.
            shift: intervals since this solver's last plan (its warm start).

        Returns:
            (solved, rows, u): the rollout's (theta, omega, acc) at every tick and the
            control of every tick.
        """
        n = solver.gains.intervals
        if predicted is not None:
            offset = np.asarray(predicted(t + solver.gains.rate * (np.arange(n) + 0.5)), float)
        else:
            offset = np.full(n, float(v_fa))
        if decay > 0:
            offset *= np.exp(-solver.gains.rate * np.arange(n) / decay)
        solver._u = u_now
        ok = solver.solve(t, theta, omega, offset=offset, u_max=self.u_max - margin, shift=shift)
        u = solver.plan
        rows = solver.rollout(theta, omega, u, offset)
        return ok, rows, np.repeat(u, self.ticks_per_interval)


#: Planners built in this process, by what they are built from: building the offline
#: problem (thousands of network evaluations expanded into one NLP) costs seconds, and the
#: statistics run many episodes of one network in each worker.
_PLANNERS: dict[str, Planner] = {}


def _planner(
    estimator: Any,
    u_max: float,
    reference: ReferenceSpec,
    duration: float,
    dt: float,
    gains: PlanGains,
) -> Planner:
    """The planner of these inputs, built once per process (keyed by their content)."""
    key = hashlib.sha256(
        pickle.dumps((estimator, u_max, reference, duration, dt, gains))
    ).hexdigest()
    if key not in _PLANNERS:
        model = EstimatorModel(estimator, u_max)
        _PLANNERS[key] = Planner(model, reference, duration, dt, gains)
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

    Attributes:
        plan: the plan at every tick, as it stands.
        offline_plan: the first (offline) plan, kept.
        plan_times: s, the wall time of every plan since reset (the offline one first).
        margins: N m, the margin of every receding plan.
        fits: (t, (c, w, a, b)) of every angle fit a receding plan used (`AngleFit.fit`).
        offsets: (t, rad/s^2 at each interval) the disturbance each of those plans held.
        fit_times: s, the wall time of every angle fit.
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
        u_max: float | None = None,
    ):
        """Args:
        gains: the plan's settings.
        afsmc: the inner AFSMC's gains (the scenario's [controller.afsmc]).
        estimator: the identified network (`NumpyEstimator`): the inner law's model and
            the plan's, with its learned saturation level a as the plan's torque bound.
        reference: the known reference.
        duration: s, the run's length.
        u_max: N m, the plan's torque bound; the network's learned level a when None (an
            estimator without one, such as a model of the arm, must be given it).
        """
        self.gains = gains
        self.estimator = estimator
        self.reference = reference
        self.duration = float(duration)
        self.inner = AFSMC(afsmc, estimator, "afsmc")
        self.u_max = float(estimator.a if u_max is None else u_max)
        self.name = name
        self._planner: Planner | None = None

    def reset(self, n: int, dt: float, ops: ops_mod.Ops = ops_mod.FLOAT) -> None:
        """Start a run (one arm, on floats: each plan is an optimal control problem).

        Raises:
            ValueError: batch ops, or a rate that is not a whole multiple of dt.
        """
        if not ops.scalar:
            raise ValueError(
                f"afsmc_plan runs one arm on Python floats (ops.FLOAT); it has no batch path, "
                f"got array ops with n = {n}"
            )
        super().reset(n, dt, ops)
        self._planner = planner = _planner(self.estimator, self.u_max, self.reference,
                                           self.duration, dt, self.gains)  # fmt: skip
        for solver in (planner.offline, planner.receding):
            if solver is not None:
                solver.reset(1, dt)  # no warm start carried over from another run
        self.inner.reset(1, dt, ops)
        ticks = round(self.duration / dt) + 2
        self.plan = Plan(ticks)
        self.offline_plan = Plan(ticks)
        self._replan_ticks = round(self.gains.replan / dt)
        self._replan_intervals = round(self.gains.replan / self.gains.rate)
        self._k = 0
        self._need = 0.0  # N m, the most |v| - a since the last plan
        self._receding_started = False
        # v_FA and its square summed over the ticks since the last plan.
        self._v_fa_sum, self._v_fa_sq, self._v_fa_n = 0.0, 0.0, 0
        g = self.gains
        self.fit: AngleFit | None = None
        if g.mode == "receding" and g.disturbance and g.disturbance_model != "v_fa":
            sines = g.disturbance_sines if g.disturbance_model == "sine" else 0
            stride = max(1, round(0.01 / dt))  # an angle every 10 ms
            self.fit = AngleFit(
                dt, g.disturbance_window, sines, stride,
                floor=g.disturbance_floor, gains_too=g.disturbance_gains,
            )  # fmt: skip
        self.plan_times: list[float] = []
        self.margins: list[float] = []
        self.fits: list[tuple[float, tuple[float, np.ndarray, np.ndarray, np.ndarray]]] = []
        # (t, the disturbance the receding plan made at t holds over its horizon, rad/s^2).
        self.offsets: list[tuple[float, np.ndarray]] = []
        self.fit_times: list[float] = []  # s, the wall time of each angle fit
        self.failures = 0

    def _margin(self) -> float:
        g = self.gains
        if g.margin_mode == "fixed":
            return g.margin
        return min(max(g.margin, self._need), g.margin_max)

    def step(
        self, theta: float, omega: float, acc: float, xd: float, xd_dot: float, xd_ddot: float
    ) -> float:
        """The inner AFSMC's command, N m, on the plan's x_d, x_d_dot and x_d_ddot at this tick."""
        k, planner, g = self._k, self._planner, self.gains
        assert planner is not None
        t = k * self.dt
        fit = self.fit
        if fit is not None:
            fit.push_angle(theta)
        if k == 0:
            # No measurement of the inner loop's need yet: the floor (or the fixed margin).
            margin = g.margin
            ok, rows, u = planner.plan(planner.offline, t, theta, omega, u_now=0.0, margin=margin)
            self.plan_times.append(planner.offline.solve_times[-1])
            self.failures += not ok
            self.plan.write(0, rows, u)
            self.offline_plan.write(0, rows, u)
        elif planner.receding is not None and k % self._replan_ticks == 0:
            margin = self._margin()
            v_fa = float(self.inner.v_fa)
            if self._v_fa_n:
                mean = self._v_fa_sum / self._v_fa_n
                std = math.sqrt(max(self._v_fa_sq / self._v_fa_n - mean * mean, 0.0))
                if g.disturbance_mean:
                    v_fa = mean
                if g.disturbance_gate > 0 and abs(mean) <= g.disturbance_gate * std:
                    # v_FA wanders more than it holds a value: noise, not a disturbance.
                    v_fa = 0.0
            v_fa = v_fa if g.disturbance else 0.0
            self._v_fa_sum, self._v_fa_sq, self._v_fa_n = 0.0, 0.0, 0
            shift = self._replan_intervals if self._receding_started else 1
            predicted = None
            if fit is not None:
                started = time.perf_counter()
                got = fit.fit()
                self.fit_times.append(time.perf_counter() - started)
                if got is not None:
                    # Held to what the window showed, and to what the torque can do
                    # (g_hat a): no fit makes the plan fight more than the arm can.
                    lim = min(fit.limit, abs(float(self.inner.g_hat)) * planner.u_max)
                    d = _disturbance(got)
                    if g.disturbance_gains:
                        # The control term's error as a torque bound: the true arm moves
                        # as the model does under (1 + gain) u, so the plan may use
                        # (1 + gain) a; the velocity's, along the plan as it stands.
                        gain = min(max(fit.gain, -GAIN_MOST), GAIN_MOST)
                        margin -= gain * planner.u_max
                        d = _with_damping(d, fit.damping, self.plan.omega, self.dt)
                    predicted = lambda tt: np.clip(d(tt), -lim, lim)  # noqa: E731
                    ahead = g.rate * (np.arange(round(g.horizon / g.rate)) + 0.5)
                    self.offsets.append((t, predicted(t + ahead)))
                    self.fits.append((t, got))
                else:
                    v_fa = 0.0
            ok, rows, u = planner.plan(
                planner.receding, t, theta, omega,
                u_now=float(self.plan.u[k - 1]), v_fa=v_fa, predicted=predicted,
                decay=g.disturbance_decay, margin=margin, shift=shift,
            )  # fmt: skip
            self._receding_started = True
            self.plan_times.append(planner.receding.solve_times[-1])
            self.margins.append(margin)
            self._need = 0.0
            if ok:
                self.plan.write(k, rows, u)
            else:
                self.failures += 1
        p = self.plan
        if k < len(p.theta) and math.isfinite(p.theta[k]):
            v = self.inner.step(theta, omega, acc, p.theta[k], p.omega[k], p.acc[k])
            # The torque the inner loop asked for beyond what the actuator gives.
            self._need = max(self._need, abs(v) - planner.u_max)
        else:
            # Past the plan (a run longer than the duration it was built for): x_d itself.
            v = self.inner.step(theta, omega, acc, xd, xd_dot, xd_ddot)
        inner = self.inner
        if fit is not None:
            fit.push_prediction(float(inner.predicted), float(inner.predicted - inner.f_hat))
        self._v_fa_sum += float(inner.v_fa)
        self._v_fa_sq += float(inner.v_fa) ** 2
        self._v_fa_n += 1
        self.s, self.v_fa, self.f_hat, self.g_hat = inner.s, inner.v_fa, inner.f_hat, inner.g_hat
        self._k = k + 1
        return float(v)
