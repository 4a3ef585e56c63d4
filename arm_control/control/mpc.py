"""Nonlinear model predictive control whose prediction model is the identified network."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from arm_control import interrupts, sizes
from arm_control.control import ops as ops_mod
from arm_control.control.gains import MPCGains  # noqa: F401  (re-exported)
from arm_control.control.law import Law
from arm_control.control.smc import SMCGains, sliding_surface
from arm_control.signals import reference as reference_mod
from arm_control.signals.reference import ReferenceSpec

if TYPE_CHECKING:
    from arm_control.plant.params import ArmParams

#: Bytes per interval and substep of the horizon, casadi's graph and IPOPT's work space:
#: measured 48 MB at 500 intervals and 123 MB at 2000, with 4 substeps (15 kB each, and
#: as much again per interval).
BYTES_PER_NODE = 15_000

#: The most intervals x substeps whose problem is built over SX: expanded into one scalar
#: graph, the fastest solves, but nlpsol's build grows with the graph (0.5 s at 300 nodes,
#: 2 s at 1500 and 15 s at 10000 on a loaded machine) and runs in C, where no signal is
#: handled. Larger horizons are built over MX, in under 0.1 s at any of these sizes.
SX_NODES = 500

# IPOPT returns these when it stopped at a point it accepts as a solution.
_SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class PredictionModel(Protocol):
    """x_ddot = f(theta, omega) + g(theta, omega) u with |u| <= u_max: what the MPC predicts with.

    `fg` takes Python floats (and gives floats) or casadi symbols (and gives expressions).
    """

    @property
    def u_max(self) -> float:
        """N m at the joint: the input bound of the optimal control problem."""
        ...

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        """f (rad/s^2) and g (rad/s^2 per N m) at (theta, omega)."""
        ...


class EstimatorModel:
    """Any estimator of f and g (eq. 9) as the MPC's prediction model, with an input bound.

    The estimator's own `fg` is evaluated on casadi symbols (`ops.symbolic()`) to build the
    optimal control problem and on floats for telemetry: one definition of the model for
    the MPC and for every other law.

    Args:
        estimator: e.g. the identified network (`NumpyEstimator`) or `ModelEstimator`.
        u_max: the input bound, N m at the joint.
    """

    def __init__(self, estimator: Any, u_max: float):
        if not (isinstance(u_max, (int, float)) and math.isfinite(u_max) and u_max > 0):
            raise ValueError(f"u_max must be a finite number > 0, got {u_max!r}")
        self.estimator = estimator
        self.u_max = float(u_max)

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        o = ops_mod.FLOAT if isinstance(theta, float) else ops_mod.symbolic()
        return self.estimator.fg(theta, omega, o)


class LevelledEstimator(Protocol):
    """An estimator with a learned saturation level `a` (N m), as the identified network is."""

    a: float

    def fg(self, theta: Any, omega: Any, o: Any) -> tuple[Any, Any]: ...


def network_model(est: LevelledEstimator) -> EstimatorModel:
    """The identified network as the prediction model, bounded by its learned level a:
    within |u| <= a the network's phi_hat is 0, so x_ddot_hat = f_hat + g_hat u."""
    return EstimatorModel(est, est.a)


def arm_model(params: ArmParams) -> EstimatorModel:
    """The true arm of eq. (30) (physical gain) as the prediction model, bounded by umax."""
    from arm_control.control.estimators import ModelEstimator

    return EstimatorModel(ModelEstimator(params), float(params.umax))


class MPC(Law):
    """Nonlinear MPC on a prediction model, re-solved every `gains.rate` seconds.

    At t_k, with the measured state x_k = (theta, omega), it solves

        min  sum_{j=1..N} rate S_j + w_du sum_{j=0..N-1} (u_j - u_{j-1})^2
        s.t. X_0 = x_k,  X_{j+1} = F(X_j, u_j),  |u_j| <= u_max,
             S_j >= theta_j - x_d(t_k + j rate),  S_j >= -(theta_j - x_d(t_k + j rate)),

    an IAE over the horizon made smooth by the slacks S_j (u_{-1} is the command held
    now), by multiple shooting with IPOPT. F is `substeps` steps of h = rate / substeps of
    the semi-implicit Euler that MuJoCo's Euler integrator takes, with the damping implicit:

        omega' = omega + h (f + g u) / (1 - h df/domega),   theta' = theta + h omega'.

    df/domega (-d/I on a damped arm) is evaluated once per solve at x_k. u_0 is then held
    until the next solve. A failed solve falls back on the warm start's first control.

    Attributes:
        solve_times: s, the wall time of every solve since reset.
        solve_cpu_times: s, the process's CPU time of every solve since reset (on a shared
            machine the wall time also counts waiting for a core).
        iterations: IPOPT's iterations of every solve since reset.
        failures: solves IPOPT did not finish, since reset.
    """

    name = "mpc"

    def __init__(
        self,
        model: PredictionModel,
        reference: ReferenceSpec,
        gains: MPCGains | None = None,
        surface: SMCGains | None = None,
    ):
        """Build the optimal control problem once (about half a second).

        Raises:
            OptionError: the horizon is too long to fit in memory (before anything is built).

        Args:
            model: what the MPC predicts with: `network_model(est)` or `arm_model(params)`.
            reference: the reference, evaluated over the horizon at each solve.
            gains: the settings; `MPCGains()` when None.
            surface: the gains whose c the telemetry s = c e + e_dot (`smc.sliding_surface`)
                has, so that the MPC reports the surface the other laws report: the
                scenario's [controller.smc]; `SMCGains()` when None. The MPC never uses s.
        """
        self.model = model
        self.surface_c = (surface if surface is not None else SMCGains()).c
        self.reference = reference
        self.gains = gains if gains is not None else MPCGains()
        self.u_max = float(model.u_max)
        n, m = self.gains.intervals, self.gains.substeps
        sizes.refuse_past(
            f"the MPC's horizon of {n} intervals x {m} substeps",
            BYTES_PER_NODE * n * (m + 1),
            "shorten [controller.mpc] horizon, or lengthen its rate",
        )
        self._build()
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
        self.iterations: list[int] = []
        self.failures = 0
        # The warm start: the last plan shifted by one interval, with its multipliers.
        self._guess: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._plan = np.empty(0)

    def _build(self) -> None:
        # casadi is imported here, so that reading a scenario's [controller.mpc] is cheap.
        import casadi as ca

        gains, model = self.gains, self.model
        n, m = gains.intervals, gains.substeps
        h = gains.rate / m
        x = ca.SX.sym("x", 2)
        u = ca.SX.sym("u")
        kappa = ca.SX.sym("kappa")  # 1 / (1 - h df/domega), fixed over one solve
        d = ca.SX.sym("d")  # rad/s^2, an acceleration added to the model's (0 for the MPC)
        f, g = model.fg(x[0], x[1])
        self._kappa = ca.Function("kappa", [x], [1.0 / (1.0 - h * ca.jacobian(f, x[1]))])
        omega = x[1] + h * (f + g * u + d) * kappa
        # One semi-implicit Euler step of h: the (theta, omega) after it and its acceleration.
        self._substep = ca.Function(
            "step", [x, u, kappa, d], [ca.vertcat(x[0] + h * omega, omega), (f + g * u + d) * kappa]
        )
        xs = x
        for _ in range(m):
            xs = self._substep(xs, u, kappa, d)[0]
        self._interval = ca.Function("F", [x, u, kappa, d], [xs])
        self._rollouts: dict[int, Any] = {}  # the substep accumulated over J steps, by J
        interval = self._interval.map(n)

        # Small problems on SX: the mapped interval is expanded into one scalar graph, whose
        # derivatives evaluate fastest. Large ones on MX: the map stays one call node, whose
        # derivatives casadi builds from the interval's once, so that building stays cheap
        # (expanded, afsmc_plan's offline plan of 1000 x 10 substeps took 8 to 20 s in
        # nlpsol, in C, where no signal is handled; over MX under 0.1 s). See SX_NODES.
        sym: Any = ca.SX if n * m <= SX_NODES else ca.MX  # one type for the stubs
        self._symbolic = sym.__name__
        X = sym.sym("X", 2, n + 1)
        U = sym.sym("U", 1, n)
        S = sym.sym("S", 1, n)
        # The parameters: x_k, the reference at nodes 1..N, kappa, the command held now and
        # the acceleration offset of each interval.
        P = sym.sym("P", 2 + n + 2 + n)
        ref, kappa_p, u_prev = P[2 : 2 + n].T, P[2 + n], P[3 + n]
        offset = P[4 + n :].T
        e = X[0, 1:] - ref
        du = ca.horzcat(U[0, 0] - u_prev, U[0, 1:] - U[0, :-1])
        cost = gains.rate * ca.sum2(S) + gains.du_weight * ca.sumsqr(du)
        constraints = ca.vertcat(
            X[:, 0] - P[:2],
            ca.vec(X[:, 1:] - interval(X[:, :-1], U, ca.repmat(kappa_p, 1, n), offset)),
            ca.vec(S - e),
            ca.vec(S + e),
        )
        nlp = {
            "x": ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(S)),
            "p": P,
            "f": cost,
            "g": constraints,
        }
        ipopt: dict[str, Any] = {
            "max_iter": gains.max_iter,
            "tol": gains.tol,
            "mu_strategy": "adaptive",
            # |u| <= u_max must hold exactly: IPOPT relaxes bounds by 1e-8 by default.
            "bound_relax_factor": 0.0,
            "print_level": 0,
            "sb": "yes",
        }
        if gains.warm_start:
            # Start near the optimum with a small barrier and primal and dual iterates kept
            # where the warm start puts them, rather than pushed into the interior.
            ipopt |= {
                "warm_start_init_point": "yes",
                "mu_init": 1e-4,
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
            }
        # IPOPT stops at its next iteration on Ctrl-C or SIGTERM (see `interrupts`).
        # The callback must outlive the solver, which holds no Python reference to it.
        self._stop = interrupts.ipopt_stop(4 * n + 2, 2 + 4 * n, 2 * n + 4)
        self._solver = ca.nlpsol(
            "mpc", "ipopt", nlp, {"ipopt": ipopt, "print_time": False, **self._stop}
        )
        nx = 2 * (n + 1)
        inf = np.full(n, np.inf)
        self._lbx = np.r_[np.full(nx, -np.inf), np.full(n, -self.u_max), -inf]
        self._ubx = np.r_[np.full(nx, np.inf), np.full(n, self.u_max), inf]
        self._lbg = np.zeros(2 + 4 * n)
        self._ubg = np.r_[np.zeros(2 + 2 * n), inf, inf]
        self._n, self._nx = n, nx

    def reset(self, n: int, dt: float, ops: ops_mod.Ops = ops_mod.FLOAT) -> None:
        """Start a run at control interval `dt` (s): one arm, on Python floats.

        Raises:
            ValueError: batch ops, or `gains.rate` is not a whole multiple of dt.
        """
        if not ops.scalar:
            raise ValueError(
                f"the MPC runs one arm on Python floats (ops.FLOAT); it has no batch path, "
                f"got array ops with n = {n}"
            )
        super().reset(n, dt, ops)
        ratio = self.gains.rate / dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"MPCGains.rate = {self.gains.rate!r} s must be a whole multiple of dt = {dt!r} s"
            )
        self._ticks_per_solve = round(ratio)
        self._k = 0
        self._u = 0.0
        self._guess = self._lam_x = self._lam_g = None
        self._plan = np.empty(0)
        self.solve_times, self.solve_cpu_times, self.iterations = [], [], []
        self.failures = 0

    @property
    def plan(self) -> np.ndarray:
        """u_0 .. u_{N-1}, N m: the controls planned from the latest solve's time on, (N,).

        After a failed solve, the last good plan shifted to now. Empty before any plan.
        """
        return self._plan.copy()

    def predict(self, theta: float, omega: float, u: Any) -> np.ndarray:
        """The model's prediction from (theta, omega) under controls u held one interval each.

        Args:
            theta: rad.
            omega: rad/s.
            u: N m, (J,), one control per interval of `gains.rate`.

        Returns:
            (J + 1, 2): (theta, omega) at the nodes, the first the given state.
        """
        x = np.array([theta, omega], dtype=np.float64)
        kappa = float(self._kappa(x))
        out = [x]
        for uj in np.asarray(u, dtype=np.float64).ravel():
            x = np.asarray(self._interval(x, uj, kappa, 0.0)).ravel()
            out.append(x)
        return np.array(out)

    def step(
        self, theta: float, omega: float, acc: float, xd: float, xd_dot: float, xd_ddot: float
    ) -> float:
        """The command v, N m: u_0 of the latest solve, held between solves.

        `acc` and `xd_ddot` are not used; `xd` and `xd_dot` only for the telemetry s.
        """
        if self._k % self._ticks_per_solve == 0:
            self._solve(self._k * self.dt, theta, omega)
        self._k += 1
        self.f_hat, self.g_hat = self.model.fg(theta, omega)
        self.s = sliding_surface(theta - xd, omega - xd_dot, self.surface_c)
        return self._u

    def _solve(self, t: float, theta: float, omega: float) -> None:
        self.solve(t, theta, omega)

    def solve(
        self,
        t: float,
        theta: float,
        omega: float,
        *,
        offset: np.ndarray | None = None,
        u_max: float | None = None,
        shift: int = 1,
    ) -> bool:
        """Solve the horizon from (theta, omega) at t; `plan` is then its controls.

        Args:
            t: s, the time of the state.
            theta, omega: rad, rad/s: the state the horizon starts from.
            offset: rad/s^2, (N,): an acceleration added to the model's in each interval
                (a disturbance estimate); zeros when None.
            u_max: N m, the input bound of this solve (at most the model's); the model's
                when None.
            shift: intervals between this solve and the last, for the warm start.

        Returns:
            Whether IPOPT solved it (else the last good plan, shifted, stands).
        """
        # Every casadi call with signals held: a signal stops IPOPT at its next iteration
        # and is raised once the solve returned (a handler raising inside casadi turns
        # into a failed solve or a SystemError).
        with interrupts.held():
            return self._solve_held(t, theta, omega, offset, u_max, shift)

    def _solve_held(
        self,
        t: float,
        theta: float,
        omega: float,
        offset: np.ndarray | None,
        u_max: float | None,
        shift: int,
    ) -> bool:
        n, nx = self._n, self._nx
        rate = self.gains.rate
        bound = self.u_max if u_max is None else min(float(u_max), self.u_max)
        self._lbx[nx : nx + n], self._ubx[nx : nx + n] = -bound, bound
        d = np.zeros(n) if offset is None else np.asarray(offset, dtype=np.float64)
        ref = reference_mod.evaluate(self.reference, t + rate * np.arange(1, n + 1))[0]
        x0 = np.array([theta, omega])
        p = np.r_[x0, ref, float(self._kappa(x0)), self._u, d]
        args: dict[str, Any] = {
            "p": p,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if self._guess is not None and self.gains.warm_start:
            guess = self._guess.copy()
            guess[nx : nx + n] = np.clip(guess[nx : nx + n], -bound, bound)
            args |= {"x0": guess, "lam_x0": self._lam_x, "lam_g0": self._lam_g}
        else:
            # Cold: the state held where it is, no torque, the slacks at the errors.
            args["x0"] = np.r_[np.tile(x0, n + 1), np.zeros(n), np.abs(theta - ref)]
        started, started_cpu = time.perf_counter(), time.process_time()
        sol = self._solver(**args)
        self.solve_times.append(time.perf_counter() - started)
        self.solve_cpu_times.append(time.process_time() - started_cpu)
        stats = self._solver.stats()
        self.iterations.append(int(stats["iter_count"]))
        if stats["return_status"] in _SOLVED:
            w = np.asarray(sol["x"]).ravel()
            self._plan = np.clip(w[nx : nx + n], -bound, bound)
            self._u = float(self._plan[0])
            self._guess = _shift(w, n, shift)
            self._lam_x = _shift(np.asarray(sol["lam_x"]).ravel(), n, shift)
            self._lam_g = _shift_constraints(np.asarray(sol["lam_g"]).ravel(), n, shift)
            return True
        self.failures += 1
        if self._guess is not None:
            # The last good plan, shifted once more per failure, so that its first
            # control is the one planned for now.
            self._plan = np.clip(self._guess[nx : nx + n], -bound, bound)
            self._u = float(self._plan[0])
            self._guess = _shift(self._guess, n, shift)
            assert self._lam_x is not None and self._lam_g is not None
            self._lam_x = _shift(self._lam_x, n, shift)
            self._lam_g = _shift_constraints(self._lam_g, n, shift)
        return False

    def rollout(
        self, theta: float, omega: float, u: np.ndarray, offset: np.ndarray | None = None
    ) -> np.ndarray:
        """The model's states and accelerations at every substep under controls u.

        Args:
            theta, omega: rad, rad/s: the start.
            u: N m, (J,), one control per interval of `gains.rate`.
            offset: rad/s^2, (J,): the acceleration offset of each interval; zeros if None.

        Returns:
            (J substeps + 1, 3): theta, omega and the acceleration taken from each node (the
            last row's acceleration repeats the one before it).
        """
        m = self.gains.substeps
        u = np.repeat(np.asarray(u, dtype=np.float64).ravel(), m)
        d = np.zeros(len(u)) if offset is None else np.repeat(np.asarray(offset, float), m)
        x0 = np.array([theta, omega])
        kappa = float(self._kappa(x0))
        steps = self._rollouts.get(len(u))
        if steps is None:
            steps = self._rollouts[len(u)] = self._substep.mapaccum(len(u))
        xs, acc = steps(x0, u[None, :], kappa, d[None, :])
        xs, acc = np.asarray(xs), np.asarray(acc).ravel()
        out = np.empty((len(u) + 1, 3))
        out[0, :2] = x0
        out[1:, :2] = xs.T
        out[:-1, 2] = acc
        out[-1, 2] = acc[-1]
        return out


def _shift_rows(v: np.ndarray, width: int, k: int = 1) -> np.ndarray:
    """Blocks of `width` entries moved k blocks earlier, the last block repeated."""
    blocks = v.reshape(-1, width)
    k = min(k, len(blocks) - 1)
    return np.concatenate([blocks[k:], np.repeat(blocks[-1:], k, axis=0)]).ravel()


def _shift(w: np.ndarray, n: int, k: int = 1) -> np.ndarray:
    """The decision vector [X (2 (N + 1)), U (N), S (N)] (or its bound multipliers) k
    intervals later: what was planned for t_k + k rate becomes the plan for now."""
    nx = 2 * (n + 1)
    return np.concatenate(
        [_shift_rows(w[:nx], 2, k), _shift_rows(w[nx : nx + n], 1, k),
         _shift_rows(w[nx + n :], 1, k)]
    )  # fmt: skip


def _shift_constraints(lam: np.ndarray, n: int, k: int = 1) -> np.ndarray:
    """The constraint multipliers [x_0 (2), dynamics (2 N), S - e (N), S + e (N)] shifted
    likewise; the initial-state ones stay."""
    return np.concatenate(
        [
            # The initial-state multipliers are kept: a guess, as good as any at this size.
            lam[:2],
            _shift_rows(lam[2 : 2 + 2 * n], 2, k),
            _shift_rows(lam[2 + 2 * n : 2 + 3 * n], 1, k),
            _shift_rows(lam[2 + 3 * n :], 1, k),
        ]
    )
