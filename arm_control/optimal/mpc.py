"""Nonlinear model predictive control whose prediction model is the identified network."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from arm_control import checks, interrupts, sizes
from arm_control.control import ops as ops_mod
from arm_control.control.gains import MPCGains  # noqa: F401  (re-exported)
from arm_control.control.law import Law
from arm_control.control.smc import SMCGains, sliding_surface
from arm_control.optimal import solves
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

#: Steps per piece of a rollout at finer substeps than the prediction's (afsmc_plan's on n
#: joints, at every tick).
ROLLOUT_CHUNK = 500

# IPOPT returns these when it stopped at a point it accepts as a solution.
_SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: The most steps of the MPC's SQP (`MPCGains.solver` "sqp") from each warm start. Measured
#: (docs/method.md, "The MPC"; CPU per solve, IAE against IPOPT's exact solves): 1 step, two
#: links 3.5 ms, 0.2 % lower IAE, seven links 14 ms, 1.9 % higher; 2 steps, 6.0 ms, 0.45 %
#: lower, and 27 ms, 0.65 % higher; 3 steps, 6.6 ms, 0.07 % higher, and 40 ms, 0.7 % higher.
SQP_STEPS = 2

# sqpmethod returns these when its last QP solved: converged, or out of steps.
_SQP_STEPPED = ("Solve_Succeeded", "Maximum_Iterations_Exceeded")


class PredictionModel(Protocol):
    """x_ddot = f(q, qd) + G(q, qd) u with |u_i| <= u_max_i: what the MPC predicts with.

    On one joint `fg` takes Python floats (and gives floats) or casadi symbols (and gives
    expressions); on n joints, (1, n) arrays (telemetry). `dynamics` gives the casadi
    expressions of any n.
    """

    @property
    def joints(self) -> int:
        """n, the joints predicted."""
        ...

    @property
    def u_max(self) -> Any:
        """N m at each joint: the input bound of the optimal control problem (a float for
        one joint, (n,) for n)."""
        ...

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        """f (rad/s^2) and g (rad/s^2 per N m) at (theta, omega)."""
        ...

    def dynamics(self, q: Any, qd: Any) -> tuple[Any, Any]:
        """f (n, 1) and the input matrix G (n, n) as casadi expressions of the columns
        q, qd (n, 1)."""
        ...


class EstimatorModel:
    """Any estimator of f and g (eq. 9) as the MPC's prediction model, with an input bound.

    The estimator's own equations are evaluated on casadi symbols to build the optimal
    control problem and on numbers for telemetry: one definition of the model for the MPC
    and for every other law. One joint: `fg` on `ops.symbolic()`, G = g. n joints: the
    estimator's (B, n) form on `ops.symbolic_array()`, G its full `input_matrix` (the
    network's M^-1, coupling included).

    Args:
        estimator: e.g. the identified network (`NumpyEstimator`) or `ModelEstimator`.
        u_max: the input bound, N m at the joint: a number for one joint, n numbers for n.
    """

    def __init__(self, estimator: Any, u_max: Any):
        bound = checks.numbers(u_max, "u_max", above=0)
        self.estimator = estimator
        self.joints = len(bound)
        self.u_max: Any = float(bound[0]) if self.joints == 1 else bound

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        """f and g at one arm's (1, n) numbers, or at one joint's casadi symbols."""
        o = ops_mod.ARRAY if isinstance(theta, np.ndarray) else ops_mod.symbolic()
        return self.estimator.fg(theta, omega, o)

    def dynamics(self, q: Any, qd: Any) -> tuple[Any, Any]:
        import casadi as ca

        if self.joints == 1:
            return self.fg(q[0], qd[0])
        o = ops_mod.symbolic_array()
        rows = [np.array([[q[i] for i in range(self.joints)]], dtype=object),
                np.array([[qd[i] for i in range(self.joints)]], dtype=object)]  # fmt: skip
        f, _ = self.estimator.fg(*rows, o)
        G = self.estimator.input_matrix(*rows, o)
        n = self.joints
        return (
            ca.vertcat(*[f[0, i] for i in range(n)]),
            ca.vertcat(*[ca.horzcat(*[G[0, i, j] for j in range(n)]) for i in range(n)]),
        )


class LevelledEstimator(Protocol):
    """An estimator with learned saturation levels (N m), as the identified network is:
    `a` for one joint, `levels` (n,) for n."""

    joints: int
    levels: np.ndarray

    def fg(self, theta: Any, omega: Any, o: Any) -> tuple[Any, Any]: ...


def network_model(est: LevelledEstimator, umax: Any = None) -> EstimatorModel:
    """The identified network as the prediction model, bounded by its learned levels a_i:
    within |u_i| <= a_i the network's phi_hat is 0, so x_ddot_hat = f_hat + G_hat u. On n
    joints the bound is also kept within the motors' `umax` (n,), so that |u_i| <= umax_i
    whatever the network learned; one joint keeps its level alone."""
    if est.joints == 1:
        return EstimatorModel(est, float(est.levels[0]))
    levels = np.asarray(est.levels, dtype=float)
    if umax is not None:
        levels = np.minimum(levels, np.asarray(umax, dtype=float))
    return EstimatorModel(est, levels)


class RigidModel:
    """The true rigid body of an n-hinge MJCF as the MPC's prediction model (a reference
    for what the network's model costs): f = M^-1 (-b - D qd), G = M^-1
    (`plant.rigid_body`), bounded by the motors' limits.

    Args:
        model: the compiled MjModel of a motor-driven hinge tree (its true masses).
    """

    def __init__(self, model: Any):
        import casadi as ca

        from arm_control.plant import rigid_body as rb

        self.tree = rb.hinge_tree(model)
        self.joints = self.tree.n
        self.u_max: Any = np.minimum(-self.tree.tau_min, self.tree.tau_max)
        q, qd = ca.SX.sym("q", self.joints), ca.SX.sym("qd", self.joints)
        f, G = self.dynamics(q, qd)
        self._fg = ca.Function("fg", [q, qd], [f, ca.diag(G)])

    def dynamics(self, q: Any, qd: Any) -> tuple[Any, Any]:
        import casadi as ca

        from arm_control.plant import rigid_body as rb

        n = self.joints
        f = rb.forward_dynamics(self.tree, q, qd, ca.DM.zeros(n, 1))
        G = ca.solve(rb.mass_matrix(self.tree, q), ca.DM.eye(n))
        return f, G

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        f, g = self._fg(np.ravel(theta), np.ravel(omega))
        return np.asarray(f).reshape(1, -1), np.asarray(g).reshape(1, -1)


def arm_model(params: ArmParams) -> EstimatorModel:
    """The true arm of eq. (30) (physical gain) as the prediction model, bounded by umax."""
    from arm_control.control.estimators import ModelEstimator

    return EstimatorModel(ModelEstimator(params), float(params.umax))


class MPC(Law):
    """Nonlinear MPC on a prediction model of n joints, re-solved every `gains.rate` seconds.

    At t_k, with the measured state x_k = (q, qd), it solves

        min  sum_{j=1..N} rate sum_i S_ij + w_du sum_{j=0..N-1} |u_j - u_{j-1}|^2
        s.t. X_0 = x_k,  X_{j+1} = F(X_j, u_j),  |u_ij| <= u_max_i,
             S_ij >= q_ij - x_d,i(t_k + j rate),  S_ij >= -(q_ij - x_d,i(t_k + j rate)),

    an IAE over the horizon and the joints made smooth by the slacks S_ij (u_{-1} is the
    command held now), by multiple shooting. F is `substeps` steps of h = rate /
    substeps of the semi-implicit Euler that MuJoCo's Euler integrator takes (IPOPT with
    the exact Hessian, IPOPT with the cost's alone, or a Gauss-Newton SQP of at most
    `sqp_steps` steps from each warm start: `MPCGains.solver`), with the damping
    implicit:

        qd' = qd + K h (f + G u),   q' = q + h qd',   K = (I - h df/dqd)^-1,

    K evaluated once per solve at x_k (on one joint 1 / (1 - h df/domega), -d/I's share
    on a damped arm). u_0 is then held until the next solve. A failed solve falls back on
    the warm start's first control.

    It runs one arm on its (1, n) arrays, n = 1 too (the MPC has no batch path).

    Attributes:
        joints: n.
        solve_times: s, the wall time of every solve since reset.
        solve_cpu_times: s, the process's CPU time of every solve since reset (on a shared
            machine the wall time also counts waiting for a core).
        iterations: the solver's iterations (the SQP's steps) of every solve since reset.
        failures: solves the solver did not finish (an SQP stopped at its budget of steps
            is finished), since reset.
    """

    name = "mpc"
    #: What a failed solve leaves the arm with, as a run's reason says it.
    FALLBACK = "each applied the last good plan shifted to its tick (zero torque before any)"

    @property
    def solves(self) -> int:
        """The solves since reset."""
        return len(self.solve_times)

    def __init__(
        self,
        model: PredictionModel,
        reference: ReferenceSpec,
        gains: MPCGains | None = None,
        surface: SMCGains | None = None,
        symbolic: str | None = None,
        sqp_steps: int = 0,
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
            symbolic: "SX" or "MX", the problem's graph; None: by its size (SX_NODES).
                afsmc_plan's n-joint problems are built over MX: the n-joint network
                expanded into SX took nlpsol 8.6 s for 200 nodes on two links, in C,
                where no signal is handled.
            sqp_steps: with `gains.solver` "sqp", the most SQP steps from each warm start
                (1: one QP a tick, the real-time iteration); 0: SQP_STEPS.
        """
        checks.integer(sqp_steps, "sqp_steps", minimum=0)
        #: The SQP's steps from each warm start (read with solver "sqp" only).
        self.sqp_steps = sqp_steps or SQP_STEPS
        self.model = model
        self.surface_c = (surface if surface is not None else SMCGains()).c
        self.reference = reference
        self.gains = gains if gains is not None else MPCGains()
        self.joints = int(model.joints)
        self.u_max = model.u_max
        self._bound = np.atleast_1d(np.asarray(model.u_max, dtype=float))
        n, m = self.gains.intervals, self.gains.substeps
        sizes.refuse_past(
            f"the MPC's horizon of {n} intervals x {m} substeps",
            BYTES_PER_NODE * n * (m + 1) * self.joints,
            "shorten [controller.mpc] horizon, or lengthen its rate",
        )
        if symbolic not in (None, "SX", "MX"):
            raise ValueError(f"symbolic must be 'SX', 'MX' or None, got {symbolic!r}")
        self._symbolic_asked = symbolic
        #: "ipopt" or "gauss_newton": IPOPT's Hessian (`MPCGains.solver`).
        self.solver = self.gains.solver
        # Built with the signals held: casadi polls Python's signals inside its own calls
        # (nlpsol's build above all), where a Ctrl-C's KeyboardInterrupt is swallowed and
        # the build returns as if none came. afsmc_plan builds its plans when the run starts,
        # and a Ctrl-C in that build was lost 1 time in 30 (the run went on to its end).
        # Held, it is acted on once the build returned.
        with interrupts.held():
            self._build()
        self.solve_times: list[float] = []
        self.solve_cpu_times: list[float] = []
        self.iterations: list[int] = []
        self.failures = 0
        # The warm start: the last plan shifted by one interval, with its multipliers.
        self._guess: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._plan = np.empty((0, self.joints))

    def _build(self) -> None:
        # casadi is imported here, so that reading a scenario's [controller.mpc] is cheap.
        import casadi as ca

        gains, model, nj = self.gains, self.model, self.joints
        n, m = gains.intervals, gains.substeps
        h = gains.rate / m
        x = ca.SX.sym("x", 2 * nj)
        u = ca.SX.sym("u", nj)
        # K = (I - h df/dqd)^-1, fixed over one solve; d (rad/s^2) an acceleration added to
        # the model's (0 for the MPC).
        kappa = ca.SX.sym("kappa", nj, nj)
        d = ca.SX.sym("d", nj)
        q, qd = x[:nj], x[nj:]
        f, G = model.dynamics(q, qd)
        self._jacobian = ca.Function("df_dqd", [x], [ca.jacobian(f, qd)])
        self._h = h
        acc = f + ca.mtimes(G, u) + d
        omega = qd + ca.mtimes(kappa, h * acc)
        # One semi-implicit Euler step of h: the (q, qd) after it and its acceleration.
        self._substep = ca.Function(
            "step", [x, u, kappa, d], [ca.vertcat(q + h * omega, omega), ca.mtimes(kappa, acc)]
        )
        xs = x
        for _ in range(m):
            xs = self._substep(xs, u, kappa, d)[0]
        self._interval = ca.Function("F", [x, u, kappa, d], [xs])
        self._rollouts: dict[Any, Any] = {}  # the substep accumulated over J steps, by J
        self._fine: dict[int, Any] = {}  # `_step_at` of the rollouts at other substeps
        interval = self._interval.map(n)

        # Small problems on SX: the mapped interval is expanded into one scalar graph, whose
        # derivatives evaluate fastest. Large ones on MX: the map stays one call node, whose
        # derivatives casadi builds from the interval's once, so that building stays cheap
        # (expanded, afsmc_plan's offline plan of 1000 x 10 substeps took 8 to 20 s in
        # nlpsol, in C, where no signal is handled; over MX under 0.1 s). See SX_NODES.
        asked = self._symbolic_asked
        small = n * m * nj <= SX_NODES if asked is None else asked == "SX"
        sym: Any = ca.SX if small else ca.MX  # one type for the stubs
        self._symbolic = sym.__name__
        X = sym.sym("X", 2 * nj, n + 1)
        U = sym.sym("U", nj, n)
        S = sym.sym("S", nj, n)
        # The parameters: x_k, the reference at nodes 1..N, K, the command held now and
        # the acceleration offset of each interval.
        sizes_p = (2 * nj, nj * n, nj * nj, nj, nj * n)
        P = sym.sym("P", sum(sizes_p))
        cut = np.cumsum((0,) + sizes_p)
        x_k = P[cut[0] : cut[1]]
        ref = ca.reshape(P[cut[1] : cut[2]], nj, n)
        kappa_p = ca.reshape(P[cut[2] : cut[3]], nj, nj)
        u_prev = P[cut[3] : cut[4]]
        offset = ca.reshape(P[cut[4] : cut[5]], nj, n)
        e = X[:nj, 1:] - ref
        du = ca.horzcat(U[:, 0] - u_prev, U[:, 1:] - U[:, :-1])
        cost = gains.rate * ca.sum2(ca.sum1(S)) + gains.du_weight * ca.sumsqr(du)
        constraints = ca.vertcat(
            X[:, 0] - x_k,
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
        nx = 2 * nj * (n + 1)
        nw, ng = nx + 2 * nj * n, 2 * nj + 4 * nj * n
        extra: dict[str, Any] = {}
        if self.solver in ("gauss_newton", "sqp"):
            # The cost's own Hessian alone (constant: the du term; the slacks are linear),
            # the constraints' curvature (the network's second derivatives) dropped: on
            # seven links an IPOPT iteration then costs about 11 ms of CPU rather than 28,
            # for more iterations, but some solves no longer converge in max_iter (2 of 25
            # there, 19 of 500 on two links: docs/method.md, "The MPC"). IPOPT takes the
            # upper triangle, sqpmethod the whole matrix.
            w = nlp["x"]
            lam_f, lam_g = sym.sym("lam_f"), sym.sym("lam_g", ng)
            hess = lam_f * ca.hessian(cost, w)[0]
            upper = self.solver == "gauss_newton"
            extra["hess_lag"] = ca.Function(
                "nlp_hess_l", [w, P, lam_f, lam_g], [ca.triu(hess) if upper else hess],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x" if upper else "hess_gamma_x_x"],
            )  # fmt: skip
        # The solver stops at its next iteration on Ctrl-C or SIGTERM (see `interrupts`),
        # and the SQP's at its budget of steps. The callback must outlive the solver, which
        # holds no Python reference to it.
        self._stop = interrupts.ipopt_stop(nw, ng, int(P.shape[0]))
        solves.one_blas_thread()
        if self.solver == "sqp":
            # Each QP by PIQP (a sparse interior point): the QP here is nearly a linear
            # programme (the slacks enter the cost linearly), on which OSQP (ADMM) and
            # casadi's active-set qrqp took seconds a solve on seven links and failed.
            self._solver = ca.nlpsol("mpc", "sqpmethod", nlp, {
                "qpsol": "piqp",
                "qpsol_options": {"piqp": {"verbose": False}, "error_on_fail": False},
                "max_iter": gains.max_iter, "tol_pr": gains.tol, "tol_du": gains.tol,
                "print_header": False, "print_iteration": False, "print_status": False,
                "print_time": False, "error_on_fail": False, **self._stop, **extra,
            })  # fmt: skip
        else:
            self._solver = ca.nlpsol(
                "mpc", "ipopt", nlp, {"ipopt": ipopt, "print_time": False, **self._stop, **extra}
            )
        inf = np.full(nj * n, np.inf)
        bound = np.tile(self._bound, n)
        self._lbx = np.r_[np.full(nx, -np.inf), -bound, -inf]
        self._ubx = np.r_[np.full(nx, np.inf), bound, inf]
        self._lbg = np.zeros(ng)
        self._ubg = np.r_[np.zeros(2 * nj + 2 * nj * n), inf, inf]
        self._n, self._nx = n, nx

    def _kappa(self, x: np.ndarray, h: float | None = None) -> np.ndarray:
        """K = (I - h df/dqd)^-1 at the state x (2n,), (n, n); h the prediction's step
        unless given."""
        J = np.asarray(self._jacobian(x), dtype=np.float64).reshape(self.joints, self.joints)
        # One joint: 1 / (1 - h df/domega) to the bit (LAPACK's inverse of a 1 x 1 divides).
        return np.linalg.inv(np.eye(self.joints) - (self._h if h is None else h) * J)

    def _step_at(self, h: float) -> Any:
        """The prediction's semi-implicit Euler step (`_substep`) at another step h (s)."""
        import casadi as ca

        nj = self.joints
        x, u = ca.SX.sym("x", 2 * nj), ca.SX.sym("u", nj)
        kappa, d = ca.SX.sym("kappa", nj, nj), ca.SX.sym("d", nj)
        q, qd = x[:nj], x[nj:]
        f, G = self.model.dynamics(q, qd)
        acc = f + ca.mtimes(G, u) + d
        omega = qd + ca.mtimes(kappa, h * acc)
        return ca.Function(
            "step", [x, u, kappa, d], [ca.vertcat(q + h * omega, omega), ca.mtimes(kappa, acc)]
        )

    def reset(self, n: Any, dt: float, ops: ops_mod.Ops = ops_mod.ARRAY) -> None:
        """Start a run at control interval `dt` (s): one arm, on (1, n) arrays (`n` the
        shape (1, joints)).

        Raises:
            ValueError: more than one arm, the wrong number of joints or the wrong
                flavour, or `gains.rate` is not a whole multiple of dt.
        """
        shape = (n, 1) if isinstance(n, int) else (int(n[0]), int(n[1]))
        if isinstance(n, int) or shape != (1, self.joints):
            raise ValueError(
                f"the MPC runs one arm of its model's {self.joints} joint(s) on (1, n) "
                f"arrays; got {n} on {ops.name}"
            )
        super().reset(n, dt, ops)
        ratio = self.gains.rate / dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(
                f"MPCGains.rate = {self.gains.rate!r} s must be a whole multiple of dt = {dt!r} s"
            )
        self._ticks_per_solve = round(ratio)
        self._k = 0
        self._u: Any = np.zeros((1, self.joints))
        self._guess = self._lam_x = self._lam_g = None
        self._plan = np.empty((0, self.joints))
        self.solve_times, self.solve_cpu_times, self.iterations = [], [], []
        self.failures = 0

    @property
    def plan(self) -> np.ndarray:
        """u_0 .. u_{N-1}, N m: the controls planned from the latest solve's time on, (N,)
        for one joint, (N, n) for n.

        After a failed solve, the last good plan shifted to now. Empty before any plan.
        """
        return (self._plan[:, 0] if self.joints == 1 else self._plan).copy()

    def _state(self, theta: Any, omega: Any) -> np.ndarray:
        return np.concatenate([np.ravel(theta), np.ravel(omega)]).astype(np.float64)

    def predict(self, theta: Any, omega: Any, u: Any) -> np.ndarray:
        """The model's prediction from (theta, omega) under controls u held one interval each.

        Args:
            theta: rad, a float or (n,).
            omega: rad/s, likewise.
            u: N m, (J,) for one joint or (J, n): one control per interval of `gains.rate`.

        Returns:
            (J + 1, 2 n): (q, qd) at the nodes, the first the given state.
        """
        x = self._state(theta, omega)
        kappa = self._kappa(x)
        out = [x]
        for uj in np.asarray(u, dtype=np.float64).reshape(-1, self.joints):
            x = np.asarray(self._interval(x, uj, kappa, np.zeros(self.joints))).ravel()
            out.append(x)
        return np.array(out)

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        """The command v, N m, (1, n): u_0 of the latest solve, held between solves.

        `acc` and `xd_ddot` are not used; `xd` and `xd_dot` only for the telemetry s.
        """
        if self._k % self._ticks_per_solve == 0:
            self._solve(self._k * self.dt, theta, omega)
        self._k += 1
        self.f_hat, self.g_hat = self.model.fg(theta, omega)
        self.s = sliding_surface(theta - xd, omega - xd_dot, self.surface_c)
        return self._u.copy()

    def _solve(self, t: float, theta: Any, omega: Any) -> None:
        self.solve(t, theta, omega)

    def solve(
        self,
        t: float,
        theta: Any,
        omega: Any,
        *,
        offset: np.ndarray | None = None,
        u_max: Any = None,
        shift: int = 1,
    ) -> bool:
        """Solve the horizon from (theta, omega) at t; `plan` is then its controls.

        Args:
            t: s, the time of the state.
            theta, omega: rad, rad/s: the state the horizon starts from (floats, or (n,)).
            offset: rad/s^2, (N,) for one joint or (N, n): an acceleration added to the
                model's in each interval (a disturbance estimate); zeros when None.
            u_max: N m, the input bound of this solve (at most the model's, per joint); the
                model's when None.
            shift: intervals between this solve and the last, for the warm start.

        Returns:
            Whether the solver solved it (else the last good plan, shifted, stands).
        """
        # Every casadi call with signals held: a signal stops IPOPT at its next iteration
        # and is raised once the solve returned (a handler raising inside casadi turns
        # into a failed solve or a SystemError).
        with interrupts.held():
            return self._solve_held(t, theta, omega, offset, u_max, shift)

    def _solve_held(
        self,
        t: float,
        theta: Any,
        omega: Any,
        offset: np.ndarray | None,
        u_max: Any,
        shift: int,
    ) -> bool:
        n, nx, nj = self._n, self._nx, self.joints
        rate = self.gains.rate
        bound = self._bound if u_max is None else np.minimum(u_max, self._bound)
        bounds = np.tile(bound, n)
        self._lbx[nx : nx + nj * n], self._ubx[nx : nx + nj * n] = -bounds, bounds
        d = np.zeros(nj * n) if offset is None else np.asarray(offset, dtype=np.float64).ravel()
        # (N, n): row j the reference at node j + 1, so that its ravel is the (n, N) vec.
        ref = reference_mod.evaluate(self.reference, t + rate * np.arange(1, n + 1), nj)[0]
        x0 = self._state(theta, omega)
        u_held = np.ravel(self._u).astype(np.float64)
        p = np.r_[x0, ref.ravel(), self._kappa(x0).ravel(order="F"), u_held, d]
        args: dict[str, Any] = {
            "p": p,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        warm = self._guess is not None and self.gains.warm_start
        if warm:
            assert self._guess is not None
            guess = self._guess.copy()
            guess[nx : nx + nj * n] = np.clip(guess[nx : nx + nj * n], -bounds, bounds)
            args |= {"x0": guess, "lam_x0": self._lam_x, "lam_g0": self._lam_g}
        else:
            # Cold: the state held where it is, no torque, the slacks at the errors.
            args["x0"] = np.r_[np.tile(x0, n + 1), np.zeros(nj * n), np.abs(x0[:nj] - ref).ravel()]
        # The SQP applies its last iterate, as the real-time iteration does: at most
        # sqp_steps steps from a warm start, max_iter from a cold one (a cold solve
        # run to convergence failed in its 50 steps 18 times in 500 on two links, and its
        # fallback of zero torque cost 6.6 times the IAE). Only a failed QP fails it.
        stop = self._stop["iteration_callback"]
        stop.arm(self.sqp_steps if self.solver == "sqp" and warm else None)
        started, started_cpu = time.perf_counter(), time.process_time()
        sol = self._solver(**args)
        stats = self._solver.stats()
        steps = int(stats["iter_count"])
        status = stats["return_status"]
        if self.solver == "sqp":
            solved = status in _SQP_STEPPED or stop.stopped_at_budget()
        else:
            solved = status in _SOLVED
        self.solve_times.append(time.perf_counter() - started)
        self.solve_cpu_times.append(time.process_time() - started_cpu)
        self.iterations.append(steps)
        w = self._guess
        if solved:
            w = np.asarray(sol["x"]).ravel()
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
        else:
            self.failures += 1
        if w is None:
            return False
        # The plan solved now, or after a failure the last good plan shifted once more per
        # failure, so that its first control is the one planned for now.
        self._plan = np.clip(w[nx : nx + nj * n].reshape(n, nj), -bound, bound)
        self._u = self._plan[:1].copy()
        self._guess = _shift(w, n, shift, nj)
        assert self._lam_x is not None and self._lam_g is not None
        self._lam_x = _shift(self._lam_x, n, shift, nj)
        self._lam_g = _shift_constraints(self._lam_g, n, shift, nj)
        return solved

    def rollout(
        self,
        theta: Any,
        omega: Any,
        u: np.ndarray,
        offset: np.ndarray | None = None,
        substeps: int | None = None,
    ) -> np.ndarray:
        """The model's states and accelerations at every substep under controls u.

        Args:
            theta, omega: rad, rad/s: the start (floats, or (n,)).
            u: N m, (J,) for one joint or (J, n): one control per interval of `gains.rate`.
            offset: rad/s^2, like u: the acceleration offset of each interval; zeros if None.
            substeps: Euler steps per interval of the rollout (the same step, finer: e.g.
                one per control tick); `gains.substeps` when None.

        Returns:
            (J substeps + 1, 3 n): q, qd and the acceleration taken from each node (the
            last row's acceleration repeats the one before it).
        """
        nj = self.joints
        m = self.gains.substeps if substeps is None else substeps
        u = np.repeat(np.asarray(u, dtype=np.float64).reshape(-1, nj), m, axis=0)
        d = (
            np.zeros_like(u)
            if offset is None
            else np.repeat(np.asarray(offset, float).reshape(-1, nj), m, axis=0)
        )
        x0 = self._state(theta, omega)
        if m == self.gains.substeps:
            kappa = self._kappa(x0)
            steps = self._rollouts.get(len(u))
            if steps is None:
                steps = self._rollouts[len(u)] = self._substep.mapaccum(len(u))
            xs, acc = steps(x0, u.T, kappa, d.T)
            xs, acc = np.asarray(xs), np.asarray(acc)
        else:
            h = self.gains.rate / m
            kappa = self._kappa(x0, h)
            if m not in self._fine:
                self._fine[m] = self._step_at(h)
            # In pieces of ROLLOUT_CHUNK steps: a signal waits for one piece (milliseconds)
            # rather than for a whole run's 10000 ticks (a second in C on two links).
            parts, x = [], x0
            for a in range(0, len(u), ROLLOUT_CHUNK):
                b = min(a + ROLLOUT_CHUNK, len(u))
                key = (m, b - a)
                if key not in self._rollouts:
                    self._rollouts[key] = self._fine[m].mapaccum(b - a)
                xs_c, acc_c = self._rollouts[key](x, u[a:b].T, kappa, d[a:b].T)
                parts.append((np.asarray(xs_c), np.asarray(acc_c)))
                x = parts[-1][0][:, -1]
            xs = np.concatenate([q for q, _ in parts], axis=1)
            acc = np.concatenate([a_ for _, a_ in parts], axis=1)
        out = np.empty((len(u) + 1, 3 * nj))
        out[0, : 2 * nj] = x0
        out[1:, : 2 * nj] = xs.T
        out[:-1, 2 * nj :] = acc.T
        out[-1, 2 * nj :] = acc[:, -1]
        return out


def _shift_rows(v: np.ndarray, width: int, k: int = 1) -> np.ndarray:
    """Blocks of `width` entries moved k blocks earlier, the last block repeated."""
    blocks = v.reshape(-1, width)
    k = min(k, len(blocks) - 1)
    return np.concatenate([blocks[k:], np.repeat(blocks[-1:], k, axis=0)]).ravel()


def _shift(w: np.ndarray, n: int, k: int = 1, joints: int = 1) -> np.ndarray:
    """The decision vector [X (2 n_j (N + 1)), U (n_j N), S (n_j N)] (or its bound
    multipliers) k intervals later: what was planned for t_k + k rate becomes the plan for
    now."""
    nx = 2 * joints * (n + 1)
    nu = joints * n
    return np.concatenate(
        [_shift_rows(w[:nx], 2 * joints, k), _shift_rows(w[nx : nx + nu], joints, k),
         _shift_rows(w[nx + nu :], joints, k)]
    )  # fmt: skip


def _shift_constraints(lam: np.ndarray, n: int, k: int = 1, joints: int = 1) -> np.ndarray:
    """The constraint multipliers [x_0 (2 n_j), dynamics (2 n_j N), S - e (n_j N), S + e
    (n_j N)] shifted likewise; the initial-state ones stay."""
    a, b = 2 * joints, 2 * joints * (n + 1)
    c = b + joints * n
    return np.concatenate(
        [
            # The initial-state multipliers are kept: a guess, as good as any at this size.
            lam[:a],
            _shift_rows(lam[a:b], 2 * joints, k),
            _shift_rows(lam[b:c], joints, k),
            _shift_rows(lam[c:], joints, k),
        ]
    )
