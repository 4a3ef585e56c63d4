"""The single hinge's physical limit: the least IAE found for held torques on the true arm.

The problem in physical units (`BoundProblem`), its transcription of one physics step per
integrator (`physics_step`) and its replay; the NLP and the starts are `bound_n`'s, which
serves every number of hinges.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import casadi as ca
import mujoco
import numpy as np
import numpy.typing as npt

from arm_control import checks, interrupts, sizes
from arm_control.closed_loop import metrics
from arm_control.errors import OptionError
from arm_control.optimal import bound_n
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.params import ArmParams, drift, input_gain, saturate
from arm_control.signals import disturbance as disturbance_mod
from arm_control.signals import reference as reference_mod
from arm_control.signals.disturbance import DisturbanceSpec
from arm_control.signals.reference import ReferenceSpec

if TYPE_CHECKING:
    from arm_control.scenario.spec import Scenario

#: The version of the transcription in every cache key: bump it when a change of this module
#: changes what a solve returns, so that no stale cached bound is read.
KEY_FORMAT = 2

#: The default control grid of the bound, s: converged to 1e-3 of the 1 ms optimum.
DEFAULT_GRID_DT = 0.01

#: The integrators the transcription knows, named as MuJoCo's MJCF names them, lower case.
INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")

_MJ_INTEGRATORS = {
    mujoco.mjtIntegrator.mjINT_EULER: "euler",
    mujoco.mjtIntegrator.mjINT_IMPLICITFAST: "implicitfast",
    mujoco.mjtIntegrator.mjINT_IMPLICIT: "implicit",
    mujoco.mjtIntegrator.mjINT_RK4: "rk4",
}


@dataclass(frozen=True)
class BoundProblem:
    """Everything the bound needs, in physical units.

    The plant is the true arm, I theta_ddot = -d theta_dot - m g l cos(theta) + u + tau_dist,
    with |u| <= params.umax held over each interval of `grid_dt`, stepped as MuJoCo steps it
    with `integrator` and `timestep`. The error is measured at every control tick
    t_k = k control_dt, k = 0 .. ticks - 1, before the tick, as the project's loop does.

    Attributes:
        params: the true arm (mass, length, inertia, damping, gravity, umax).
        timestep: s, the physics timestep h.
        control_dt: s, the loop's control period: the clock the IAE is measured on; a whole
            multiple of `timestep`.
        grid_dt: s, the interval over which the optimal u is held; a whole multiple of
            `control_dt`. The bound at grid_dt = control_dt is the limit of a controller at
            the loop's rate; coarser grids give a slightly larger value, fast.
        duration: s, a whole multiple of `grid_dt`.
        theta0: rad, theta at t = 0.
        omega0: rad/s, theta_dot at t = 0.
        reference: x_d(t).
        disturbance: tau_dist(t), N m at the joint, evaluated at every physics step time j h.
        extra_disturbances: more torques added to `disturbance` (an episode's own sine).
        integrator: "euler", "implicitfast", "implicit" or "rk4" (see `integrator_name`).
        payload_scale: the true mass, inertia and m g l are multiplied by this from the first
            control tick at or after `payload_time` on, as the loop lands a payload.
        payload_time: s, when the payload lands (inf: never).
    """

    params: ArmParams = field(default_factory=ArmParams)
    timestep: float = 0.001  # s, h
    control_dt: float = 0.001  # s
    grid_dt: float = 0.01  # s
    duration: float = 10.0  # s
    theta0: float = math.pi / 20  # rad
    omega0: float = 0.0  # rad/s
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    integrator: str = "euler"
    payload_scale: float = 1.0  # true mass after payload_time / before it
    payload_time: float = math.inf  # s
    extra_disturbances: tuple[DisturbanceSpec, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.params, ArmParams):
            raise OptionError(f"BoundProblem.params must be an ArmParams, got {self.params!r}")
        if not isinstance(self.reference, ReferenceSpec):
            raise OptionError(
                f"BoundProblem.reference must be a ReferenceSpec, got {self.reference!r}"
            )
        if not isinstance(self.disturbance, DisturbanceSpec):
            raise OptionError(
                f"BoundProblem.disturbance must be a DisturbanceSpec, got {self.disturbance!r}"
            )
        if not all(isinstance(d, DisturbanceSpec) for d in self.extra_disturbances):
            raise OptionError("BoundProblem.extra_disturbances must hold DisturbanceSpecs")
        for name in ("timestep", "control_dt", "grid_dt", "duration", "payload_scale"):
            checks.number(getattr(self, name), f"BoundProblem.{name}", above=0, error=OptionError)
        for name in ("theta0", "omega0"):
            checks.number(getattr(self, name), f"BoundProblem.{name}", error=OptionError)
        if self.payload_time != math.inf:  # inf: never
            checks.number(self.payload_time, "BoundProblem.payload_time", minimum=0,
                          error=OptionError)  # fmt: skip
        if self.integrator not in INTEGRATORS:
            raise OptionError(
                f"BoundProblem.integrator must be one of {', '.join(INTEGRATORS)}, "
                f"got {self.integrator!r}"
            )
        _ratio(self.control_dt, self.timestep, "control_dt", "timestep")
        _ratio(self.grid_dt, self.control_dt, "grid_dt", "control_dt")
        _ratio(self.duration, self.grid_dt, "duration", "grid_dt")

    def torque(self, t: npt.ArrayLike) -> np.ndarray:
        """tau_dist at times t, N m: `disturbance` and every extra one, summed."""
        out = disturbance_mod.torque(self.disturbance, t)
        for d in self.extra_disturbances:
            out = out + disturbance_mod.torque(d, t)
        return out

    def key(self) -> str:
        """A sha256 of everything the solve depends on: the content key of a cached bound."""
        d = dataclasses.asdict(self)
        d["format"] = KEY_FORMAT
        text = json.dumps(d, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per control tick."""
        return _ratio(self.control_dt, self.timestep, "control_dt", "timestep")

    @property
    def ticks_per_interval(self) -> int:
        """Control ticks per grid interval."""
        return _ratio(self.grid_dt, self.control_dt, "grid_dt", "control_dt")

    @property
    def intervals(self) -> int:
        """Grid intervals N: the number of values of u."""
        return _ratio(self.duration, self.grid_dt, "duration", "grid_dt")

    @property
    def ticks(self) -> int:
        """Control ticks over the duration."""
        return self.intervals * self.ticks_per_interval

    @property
    def payload_tick(self) -> int:
        """The control tick at which the payload lands (beyond `ticks` if never), as the loop."""
        if self.payload_scale == 1.0 or not self.payload_time < self.duration:
            return self.ticks + 1
        return int(math.ceil(self.payload_time / self.control_dt - 1e-9))


@dataclass(frozen=True)
class BoundResult:
    """The optimal open-loop u and its trajectory on the transcribed plant.

    iae, ise, theta and error come from rolling `u` out through the same transcription the
    optimiser used, so they are those of `u` even where the solve failed (then they are what
    that u reaches, not a bound).

    Attributes:
        status: "ok" if IPOPT converged, else "failed".
        message: IPOPT's return status, e.g. "Solve_Succeeded", "Maximum_Iterations_Exceeded".
        iae: rad s, sum_k |e(t_k)| control_dt over the control ticks.
        ise: rad^2 s, sum_k e(t_k)^2 control_dt.
        rms_error_after_1s: rad, RMS of e over the ticks with t >= 1 s (NaN if none).
        objective: rad s, the optimiser's value of sum_k (a_k + b_k) control_dt (see solve;
            equals iae at the optimum, to the tolerance).
        grid_dt: s, the interval u is held over.
        solve_s: s, wall time of building and solving.
        cpu_s: s, this process's CPU time for the same (the wall time on a shared machine
            overstates the cost).
        iterations: IPOPT's iteration count.
        u: N m, (N,), the joint torque over each grid interval.
        t: s, (ticks,), the control tick times.
        theta: rad, (ticks,), theta at each tick, before it.
        error: rad, (ticks,), e = theta - theta_d at each tick.
    """

    status: str
    message: str
    iae: float
    ise: float
    rms_error_after_1s: float
    objective: float
    grid_dt: float
    solve_s: float
    cpu_s: float
    iterations: int
    u: np.ndarray = field(repr=False)
    t: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    error: np.ndarray = field(repr=False)
    starts: tuple[dict[str, Any], ...] = ()


def _ratio(a: float, b: float, name_a: str, name_b: str) -> int:
    """a / b as a whole number >= 1, or an OptionError naming both fields."""
    r = a / b
    n = int(round(r))
    if n < 1 or abs(r - n) > 1e-6 * max(1.0, r):
        raise OptionError(
            f"BoundProblem.{name_a} = {a!r} is not a whole multiple of {name_b} = {b!r}"
        )
    return n


def integrator_name(model: mujoco.MjModel) -> str:
    """The name in INTEGRATORS of the model's `opt.integrator`.

    Raises:
        OptionError: for an integrator the transcription does not know.
    """
    name = _MJ_INTEGRATORS.get(mujoco.mjtIntegrator(int(model.opt.integrator)))
    if name is None:
        raise OptionError(
            f"integrator {mujoco.mjtIntegrator(int(model.opt.integrator)).name} is not "
            f"transcribed; known: {', '.join(INTEGRATORS)}"
        )
    return name


def physics_step(
    q: Any, v: Any, u: Any, tau: Any, inertia: Any, mgl: Any, damping: Any, h: float,
    integrator: str,
) -> tuple[Any, Any]:  # fmt: skip
    """One physics step of the arm as MuJoCo takes it, on floats or casadi symbols.

    With f(x) of eq. (30) (`plant.params.drift`, the one definition) and g = 1/I:
    Euler, implicitfast and implicit (the same for a 1-DoF hinge with joint damping only,
    since MuJoCo treats the damping implicitly and there are no Coriolis terms):
        a = (I f(q, v) + u + tau) / (I + h d),  v' = v + h a,  q' = q + h v';
    RK4: the classic explicit four-stage step of q'' = f(q, q') + (u + tau) / I, with u and
    tau held over the step.

    Args:
        q: rad, theta before the step.
        v: rad/s, theta_dot before the step.
        u: N m, joint torque of the motor.
        tau: N m, the disturbance torque.
        inertia: kg m^2, I about the hinge.
        mgl: N m, m g l.
        damping: N m s/rad, d (a float or a symbol).
        h: s, the timestep.
        integrator: one of INTEGRATORS.

    Returns:
        (q', v') after the step.
    """
    # The arm's constants as drift() reads them; inertia and m g l may be symbols (payload).
    arm: Any = SimpleNamespace(inertia=inertia, gravity_torque=mgl, damping=damping)
    cos = math.cos if isinstance(q, float) else ca.cos
    if integrator == "rk4":
        # The analytic plant's own RK4 step (eq. 30 with g = 1/I), on symbols or floats.
        plant = AnalyticArm(arm, "physical", timestep=h, cos=cos)  # type: ignore[arg-type]
        return plant.rk4(q, v, u, tau, h)
    a = (inertia * drift(arm, q, v, cos) + u + tau) / (inertia + h * damping)
    v_next = v + h * a
    return q + h * v_next, v_next


def _structure(problem: BoundProblem) -> tuple[Any, ...]:
    """What the transcription's symbols depend on; everything else is a numeric parameter."""
    return (problem.timestep, problem.steps_per_tick, problem.ticks_per_interval,
            problem.intervals, problem.integrator)  # fmt: skip


def interval_function(problem: BoundProblem) -> ca.Function:
    """The casadi Function of one grid interval: (x, u, p) -> (x_next, e).

    x = [theta, theta_dot] at the interval's start; u the torque held over it; p the
    interval's known signals and the arm's constants, stacked as [tau_dist per physics step
    (M); inertia I per physics step (M); m g l per physics step (M); theta_d per control
    tick (T); damping d (1)], so that one Function (and one solver) serves every arm of a
    grid. e (T,) is theta - theta_d at each of the interval's ticks, before the tick; x_next
    the state after its M physics steps.
    """
    return _interval_function(
        problem.timestep, problem.steps_per_tick, problem.ticks_per_interval, problem.integrator
    )


_FUNCTIONS: dict[tuple[Any, ...], ca.Function] = {}


def _interval_function(h: float, n_sub: int, n_tick: int, integrator: str) -> ca.Function:
    key = (h, n_sub, n_tick, integrator)
    if key in _FUNCTIONS:
        return _FUNCTIONS[key]
    m_steps = n_sub * n_tick
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    p = ca.SX.sym("p", 3 * m_steps + n_tick + 1)
    tau, inertia = p[:m_steps], p[m_steps : 2 * m_steps]
    mgl, xd, damping = p[2 * m_steps : 3 * m_steps], p[3 * m_steps : -1], p[-1]
    q, v = x[0], x[1]
    errors = []
    for j in range(m_steps):
        if j % n_sub == 0:
            errors.append(q - xd[j // n_sub])
        q, v = physics_step(
            q, v, u, tau[j], inertia[j], mgl[j], damping, h, integrator,
        )  # fmt: skip
    f = ca.Function("interval", [x, u, p], [ca.vertcat(q, v), ca.vertcat(*errors)])
    _FUNCTIONS[key] = f
    return f


def _signals(problem: BoundProblem) -> tuple[np.ndarray, np.ndarray]:
    """The tick times (ticks,) and the per-interval parameter matrix (3M + T + 1, N)."""
    prm = problem.params
    n, n_sub = problem.intervals, problem.steps_per_tick
    ticks = problem.ticks
    t_ticks = np.arange(ticks) * problem.control_dt
    t_steps = np.arange(ticks * n_sub) * problem.timestep
    tau = problem.torque(t_steps)
    scale = np.ones(ticks * n_sub)
    scale[problem.payload_tick * n_sub :] = problem.payload_scale
    xd = reference_mod.evaluate(problem.reference, t_ticks)[0]
    # Column j holds interval j's samples: reshape row-major into (N, per interval), then
    # transpose.
    p = np.vstack([
        tau.reshape(n, -1).T,
        (prm.inertia * scale).reshape(n, -1).T,
        (prm.gravity_torque * scale).reshape(n, -1).T,
        xd.reshape(n, -1).T,
        np.full((1, n), prm.damping),
    ])  # fmt: skip
    return t_ticks, p


def rollout(problem: BoundProblem, u: npt.ArrayLike) -> dict[str, np.ndarray | float]:
    """u rolled out through the transcription, from (theta0, omega0).

    Args:
        problem: the problem.
        u: N m, (N,), the torque per grid interval (not clipped here).

    Returns:
        t (ticks,) s, theta (ticks,) rad, error (ticks,) rad, and iae (rad s), ise (rad^2 s)
        and rms_error_after_1s (rad) on the control clock.
    """
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.shape != (problem.intervals,):
        raise OptionError(f"u must have {problem.intervals} values, one per interval; got {u.size}")
    t, p = _signals(problem)
    return _rollout(problem, interval_function(problem), t, p, u)


def _rollout(
    problem: BoundProblem, f: ca.Function, t: np.ndarray, p: np.ndarray, u: np.ndarray
) -> dict[str, Any]:
    x0 = np.array([problem.theta0, problem.omega0])
    # mapaccum chains the intervals: each one's x_next is the next one's x.
    xs, es = f.mapaccum(problem.intervals)(x0, u.reshape(1, -1), p)
    xs = np.asarray(xs)
    error = np.asarray(es).T.reshape(-1)  # column j holds interval j's ticks in order
    xd = reference_mod.evaluate(problem.reference, t)[0]
    out: dict[str, Any] = {
        "t": t,
        "theta": error + xd,
        "error": error,
        "x_nodes": np.hstack([x0[:, None], xs]),  # (2, N + 1), the state at each grid node
    }
    out.update(_metrics(problem, t, error, u))
    return out


def _metrics(problem: BoundProblem, t: np.ndarray, error: np.ndarray, u: np.ndarray) -> dict:
    """iae, ise and rms_error_after_1s as the loop's metrics define them (NaN for None)."""
    u_ticks = np.repeat(u, problem.ticks_per_interval)
    m = metrics.compute(t, error, u_ticks, u_ticks, problem.params.umax, problem.duration)
    return {k: math.nan if m[k] is None else m[k] for k in ("iae", "ise", "rms_error_after_1s")}


def resample(result: BoundResult, problem: BoundProblem) -> np.ndarray:
    """A result's u on the problem's grid: the value held at each new interval's start.

    From a coarser grid whose grid_dt is a multiple of the new one this is exact: the same
    torque history, so the same trajectory.
    """
    starts = np.arange(problem.intervals) * problem.grid_dt
    idx = np.floor(starts / result.grid_dt + 1e-9).astype(int)
    return result.u[np.clip(idx, 0, len(result.u) - 1)]


def solve(
    problem: BoundProblem,
    *,
    warm_start: BoundResult | npt.ArrayLike | None = None,
    max_iter: int = 3000,
    tol: float = 1e-8,
    ipopt_options: dict[str, Any] | None = None,
    starts: Sequence[str | bound_n.Start] | None = None,
    cache: Any = None,
) -> BoundResult:
    """The least IAE found over every u with |u| <= umax held over the grid.

    Direct multiple shooting: the state at each grid node is a variable, each interval is
    `interval_function`'s M physics steps, and the IAE is made smooth by splitting each
    tick's error into slacks a_k, b_k >= 0 with e_k = a_k - b_k (at the optimum one of them
    is zero, so a_k + b_k = |e_k|):
        min  sum_k (a_k + b_k) control_dt
        s.t. x_{j+1} = F(x_j, u_j, p_j),  x_0 = (theta0, omega0),  e_k(x_j, u_j) = a_k - b_k,
             a_k, b_k >= 0,  |u_j| <= umax.
    The split form has the same optimum as s_k >= |e_k| with two inequalities, with equalities
    and simple bounds only, and took 25 to 30% less CPU time. Solved by casadi's IPOPT (MUMPS)
    with the exact Hessian. A solve that does not converge returns status "failed" with
    IPOPT's reason; it does not raise.

    Args:
        problem: the problem.
        warm_start: a BoundResult (on any grid; its u is resampled to this one) or u (N,),
            N m, to start from. Its states are rolled out, so the start is feasible. None starts
            from the clipped inverse dynamics of the reference with the states on it.
        max_iter: IPOPT's iteration limit.
        tol: IPOPT's convergence tolerance.
        ipopt_options: more IPOPT options, overriding the defaults.
        starts: solve from each of these and keep the best (`bound_n.pick`): "reference"
            (warm_start None's start), "bang-bang" (`Transcription.bang_bang`), or a
            `bound_n.Start` (a controller's torques, (N, 1)); warm_start is then ignored.
            None: warm_start's start alone.
        cache: a `solves.Cache` keeping each start's solve (`bound_n.StartMemo`): a start
            solved before on the same problem and options is read back, not solved.

    Returns:
        The result; see BoundResult. Its `starts` lists every start's outcome.

    Raises:
        OptionError: for a bad option or warm start.
        KeyboardInterrupt: SIGINT or SIGTERM; IPOPT stopped at its next iteration.
    """
    # Every casadi call with signals held, and the interrupt raised once the solver
    # returned: a handler raising inside casadi would turn it into a failed solve or a
    # SystemError. An interrupted bound is no bound, so nothing is returned.
    with interrupts.held():
        return _solve(problem, warm_start, max_iter, tol, ipopt_options, starts, cache)


#: Bytes per tick of the bound's problem (casadi's graph, IPOPT and MUMPS): measured 33 MB
#: for 5 s and 102 MB for 20 s on the 10 ms grid with 1 ms ticks (4.6 kB a tick).
BYTES_PER_TICK = 5_000


def _solve(
    problem: BoundProblem,
    warm_start: BoundResult | npt.ArrayLike | None,
    max_iter: int,
    tol: float,
    ipopt_options: dict[str, Any] | None,
    starts: Sequence[str | bound_n.Start] | None = None,
    cache: Any = None,
) -> BoundResult:
    checks.integer(max_iter, "max_iter", minimum=0, error=OptionError)
    checks.number(tol, "tol", above=0, error=OptionError)
    ticks = problem.intervals * (problem.ticks_per_interval + 1)
    sizes.refuse_past(
        f"the bound's problem of {problem.intervals} intervals x "
        f"{problem.ticks_per_interval} ticks",
        BYTES_PER_TICK * ticks,
        "shorten the duration, or use a coarser --grid-dt or a longer control_dt",
    )
    start, cpu_start = time.perf_counter(), time.process_time()
    prm = problem.params
    t, p = _signals(problem)
    options = {**bound_n.IPOPT_OPTIONS, "max_iter": max_iter, "tol": tol, **(ipopt_options or {})}
    nlp = _transcription(problem, options)
    x0 = np.array([problem.theta0, problem.omega0])
    runs: list[bound_n.Start] = []
    for start_ in [warm_start] if starts is None else starts:
        if isinstance(start_, bound_n.Start) and start_.u is not None:
            u = np.asarray(start_.u, dtype=float).reshape(-1)
            if u.shape != (problem.intervals,):
                raise OptionError(
                    f"the start {start_.name!r} must have {problem.intervals} torques, one "
                    f"per interval; got {u.size}"
                )
            runs.append(bound_n.Start(start_.name, u, start_.nodes))
        elif isinstance(start_, bound_n.Start) or (
            isinstance(start_, str) and start_ == "bang-bang"
        ):
            t_nodes = np.arange(problem.intervals) * problem.grid_dt
            xd, xd_dot, _ = reference_mod.evaluate(problem.reference, t_nodes)
            u = nlp.bang_bang(x0, p, -prm.umax, prm.umax, xd[:, None], xd_dot[:, None])
            runs.append(bound_n.Start("bang-bang", u.reshape(-1)))
        elif starts is not None and not (isinstance(start_, str) and start_ == "reference"):
            raise OptionError(f"unknown start {start_!r}: reference, bang-bang or a Start")
        else:
            u0, nodes = _initial_guess(
                problem, nlp, t, p, None if starts is not None else warm_start
            )
            name = "reference" if starts is not None or warm_start is None else "given"
            runs.append(bound_n.Start(name, u0, nodes))
    base = bound_n.digest("one hinge", problem.key(), repr(sorted(options.items())))
    memo = bound_n.StartMemo(cache, base)
    prepared = [(run, np.asarray(run.u, dtype=float).reshape(-1, 1), run.nodes) for run in runs]
    # An interrupt stops the sweep; it is raised by solve's held block.
    found = bound_n.solve_starts(
        memo, nlp, x0, p, -prm.umax, prm.umax, prepared, interrupts.pending
    )
    if not found:  # interrupted before a start ran: no bound (the signal is raised on)
        raise KeyboardInterrupt
    sol = bound_n.pick(found)[1]
    u_opt = sol.u.reshape(-1)
    roll = _rollout(problem, nlp.shooting.first, t, p, u_opt)
    return BoundResult(
        status="ok" if sol.success else "failed",
        message=sol.status,
        iae=roll["iae"],
        ise=roll["ise"],
        rms_error_after_1s=roll["rms_error_after_1s"],
        objective=sol.objective,
        grid_dt=problem.grid_dt,
        solve_s=time.perf_counter() - start,
        cpu_s=time.process_time() - cpu_start,
        iterations=sol.iterations,
        u=u_opt,
        t=t,
        theta=roll["theta"],
        error=roll["error"],
        starts=tuple(bound_n.start_records(found)),
    )


#: The NLPs built, by structure and options: the symbols and derivatives are built once per
#: process and grid (about 2 s), and every arm, start and disturbance of that grid is only
#: a new numeric parameter.
_TRANSCRIPTIONS: dict[tuple[Any, ...], bound_n.Transcription] = {}


def _transcription(problem: BoundProblem, options: dict[str, Any]) -> bound_n.Transcription:
    """The n-hinge limit's NLP (`bound_n.Transcription`) of one hinge with the problem's
    interval function, the signals and the arm a parameter p; one node per grid interval.
    The graph is expanded to scalar operations (casadi's `expand`), which halved the time
    per iteration here."""
    key = (_structure(problem), json.dumps(options, sort_keys=True, default=repr))
    if key not in _TRANSCRIPTIONS:
        shooting = bound_n.Shooting(interval_function(problem), problem.intervals)
        _TRANSCRIPTIONS[key] = bound_n.Transcription(
            shooting, 1, problem.intervals, 1, problem.control_dt, options, expand=True
        )
    return _TRANSCRIPTIONS[key]


def _initial_guess(
    problem: BoundProblem,
    nlp: bound_n.Transcription,
    t: np.ndarray,
    p: np.ndarray,
    warm_start: BoundResult | npt.ArrayLike | None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """The start: u0 (N,) and the nodes (2, N + 1), or None for u0 rolled out."""
    prm, n = problem.params, problem.intervals
    if warm_start is None:
        # The torque that tracks the reference exactly, eq. (30) solved for u, (xdd - f) / g
        # less the disturbance, held at each interval's start and clipped; the nodes on
        # the reference itself, which multiple shooting allows though this start is not
        # feasible.
        t_nodes = np.arange(n) * problem.grid_dt
        xd, xd_dot, xd_ddot = reference_mod.evaluate(problem.reference, t_nodes)
        f0 = drift(prm, xd, xd_dot, np.cos)
        g0 = input_gain(prm, xd, xd_dot, "physical")
        u0 = saturate((xd_ddot - f0) / g0 - problem.torque(t_nodes), prm.umax, np.clip)
        nodes = np.vstack([xd, xd_dot])
        nodes[:, 0] = problem.theta0, problem.omega0
        return u0, np.column_stack([nodes, nodes[:, -1]])
    if isinstance(warm_start, BoundResult):
        u0 = resample(warm_start, problem)
    else:
        u0 = np.asarray(warm_start, dtype=float).reshape(-1)
        if u0.shape != (n,):
            raise OptionError(f"warm_start must have {n} values, one per interval; got {u0.size}")
    return saturate(u0, prm.umax, np.clip), None


def solve_refined(
    problem: BoundProblem, grids: tuple[float, ...] = (0.01, 0.005, 0.002), **options: Any
) -> list[BoundResult]:
    """The bound on each grid in turn, coarse to fine, each warm-started from the one before.

    The values shrink towards the limit at the finest grid; their differences show how far
    the finest is from converged.

    Args:
        problem: the problem; its grid_dt is replaced by each of `grids`.
        grids: s, grid_dt values, coarse to fine.
        **options: passed on to solve().

    Returns:
        One result per grid, in order.
    """
    results: list[BoundResult] = []
    for g in grids:
        sub = dataclasses.replace(problem, grid_dt=g)
        results.append(solve(sub, warm_start=results[-1] if results else None, **options))
    return results


def problem_of(scenario: Scenario, grid_dt: float | None = None) -> BoundProblem:
    """The bound's problem for a scenario: its true arm (mismatch and payload included),
    reference, disturbance, initial state, clocks and integrator, read from its MJCF.

    Args:
        scenario: the scenario.
        grid_dt: the control grid of the optimisation, s; None for DEFAULT_GRID_DT
            rounded to a multiple of the scenario's control_dt.

    Raises:
        OptionError: a grid or integrator the bound cannot take.
    """
    arm = scenario.arm
    dt = scenario.run.control_dt
    if grid_dt is None:
        grid_dt = dt * max(1, round(DEFAULT_GRID_DT / dt))
    p = scenario.plant
    return BoundProblem(
        params=arm.nominal.scaled(p.mass_scale, p.damping_scale),
        timestep=arm.timestep,
        control_dt=dt,
        grid_dt=grid_dt,
        duration=scenario.run.duration,
        theta0=scenario.single("initial", "theta"),
        omega0=scenario.single("initial", "omega"),
        reference=scenario.reference,
        disturbance=scenario.disturbance,
        integrator=arm.integrator,
        payload_scale=scenario.payload.mass_scale,
        payload_time=scenario.payload.time,
    )


def replay(scenario: Scenario, problem: BoundProblem, u: npt.ArrayLike) -> dict[str, Any]:
    """u applied open loop through the project's one closed loop, on the scenario's plant.

    The torques are played back by `control.openloop.OpenLoop`, each held over its grid
    interval; the loop applies the disturbance at every physics step and the payload at its
    tick, and measures the error on the control clock. So the replay checks the bound's
    transcription against MuJoCo (or the analytic plant) as every controller meets it.

    Returns:
        iae (rad s), ise (rad^2 s), rms_error_after_1s (rad); t, theta, error (ticks,).

    Raises:
        OptionError: u has not one value per grid interval.
    """
    from arm_control.closed_loop.core import simulate
    from arm_control.control.openloop import OpenLoop

    u = np.asarray(u, dtype=float).reshape(-1)
    if u.shape != (problem.intervals,):
        raise OptionError(f"u must have {problem.intervals} values, one per interval; got {u.size}")
    trace = simulate(scenario, OpenLoop(u, problem.ticks_per_interval))
    m = metrics.of_trace(trace)
    return {
        "t": trace.t,
        "theta": trace.theta[:, 0],
        "error": trace.error[:, 0],
        "iae": m["iae"],
        "ise": m["ise"],
        "rms_error_after_1s": m["rms_error_after_1s"],
        "status": trace.status,
    }


def solution_dict(result: BoundResult, *, replay_iae: float | None = None) -> dict[str, Any]:
    """The result's scalars for a JSON output (NaN becomes None), with the bound's own
    t_reach, t_settle and t_leave (`metrics.band_times`)."""

    def num(x: float) -> float | None:
        return None if x is None or not math.isfinite(x) else float(x)

    duration = float(result.t[-1] + (result.t[1] - result.t[0])) if len(result.t) > 1 else 0.0
    return {
        **metrics.band_times(result.t, result.error, duration),
        "status": result.status,
        "iae": num(result.iae),
        "ise": num(result.ise),
        "rms_error_after_1s": num(result.rms_error_after_1s),
        "replay_iae": num(replay_iae) if replay_iae is not None else None,
        "objective": num(result.objective),
        "grid_dt": result.grid_dt,
        "solve_s": result.solve_s,
        "iterations": result.iterations,
        "message": result.message,
        **bound_n.starts_dict(result.starts),
    }


__all__ = [
    "INTEGRATORS",
    "BoundProblem",
    "BoundResult",
    "integrator_name",
    "physics_step",
    "interval_function",
    "rollout",
    "resample",
    "solve",
    "solve_refined",
    "replay",
    "solution_dict",
]


@dataclass(frozen=True)
class Bound:
    """The physical limit of one scenario: the solution and its replay."""

    scenario_name: str
    problem: BoundProblem
    result: BoundResult
    replay: dict[str, Any] | None  # None when the solve failed

    def to_dict(self) -> dict[str, Any]:
        """The JSON keys: status, iae, ise, rms_error_after_1s, replay_iae, grid_dt, solve_s,
        and the solver's message, objective and iterations."""
        rp = None if self.replay is None else self.replay["iae"]
        return solution_dict(self.result, replay_iae=rp)


def bound_of(
    scenario: Scenario,
    grid_dt: float | None = None,
    torques: dict[str, np.ndarray] | None = None,
    cache: Any = None,
) -> Bound:
    """Solve the scenario's physical limit from every start and replay the best through the
    closed loop.

    The starts: `bound_n.DEFAULT_STARTS` and each controller's torques of `torques` (by
    name, (N, 1) on the limit's grid, `bound_n.grid_torques`), each kept in `cache` (a
    `solves.Cache`, or None), so that `bound` and `compare` never solve one start twice. A
    failed solve is returned with status "failed" and IPOPT's reason, not raised. An arm of
    n > 1 hinges gets `bound_n.of_scenario`, whose `to_dict` has the same keys (and each per
    joint).
    """
    if scenario.arm.n_joints > 1:
        return bound_n.of_scenario(scenario, grid_dt, torques=torques, cache=cache)  # type: ignore[return-value]
    problem = problem_of(scenario, grid_dt)
    all_starts: list[str | bound_n.Start] = [
        *bound_n.DEFAULT_STARTS,
        *bound_n.controller_starts(torques),
    ]
    result = solve(problem, starts=all_starts, cache=cache)
    rp = replay(scenario, problem, result.u) if result.status == "ok" else None
    return Bound(scenario.name, problem, result, rp)


def episode_problem(
    scenario: Scenario, episodes: Any, b: int, grid_dt: float | None = None
) -> BoundProblem:
    """The bound's problem of episode b of `episodes` (an `experiments.episodes.Episodes`):
    the scenario's problem with the episode's arm, initial angle, disturbances and payload
    (the scenario's payload mass_scale times the episode's factor, at the scenario's time),
    all of which the bound knows. An arm of n > 1 hinges gets a `bound_n.EpisodeProblem`
    (per-link masses, per-joint damping and start, the payload on the last link), which
    `bound_summary` solves alike."""
    if scenario.arm.n_joints > 1:
        return bound_n.EpisodeProblem(  # type: ignore[return-value]
            scenario, episodes.subset([b]).arms(scenario), grid_dt
        )
    prob = problem_of(scenario, grid_dt)
    p = scenario.plant
    specs = episodes.disturbances(scenario, b)
    return dataclasses.replace(
        prob,
        params=scenario.arm.nominal.scaled(
            p.mass_scale * float(episodes.mass_scale[b]),
            p.damping_scale * float(episodes.damping_scale[b]),
        ),
        theta0=float(episodes.theta0[b]),
        disturbance=specs[0],
        extra_disturbances=tuple(specs[1:]),
        payload_scale=prob.payload_scale * float(episodes.payload_scale[b]),
    )


def summary_key(problem: BoundProblem, torques: dict[str, np.ndarray] | None = None) -> str:
    """The content key of `bound_summary(problem, torques)`: the problem's and its starts'."""
    if not isinstance(problem, BoundProblem):
        return problem.summary_key(torques)  # type: ignore[no-any-return]
    return bound_n.starts_key(problem.key(), torques)


def bound_summary(
    problem: BoundProblem, torques: dict[str, np.ndarray] | None = None, cache: Any = None
) -> dict[str, Any]:
    """Solve one problem from every start (as `bound_of`) and keep what the statistics
    read: JSON-ready, for the cache.

    Keys: key (`summary_key`), status, message, iae, t_reach, t_settle, t_leave,
    iterations, solve_s and cpu_s (the solve's wall and CPU time where it ran), and the
    starts (`bound_n.starts_dict`); an n-hinge episode's (`bound_n.EpisodeProblem.summary`)
    also iae_per_joint. Each start is kept in `cache` (`bound_n.StartMemo`).
    """
    if not isinstance(problem, BoundProblem):
        return problem.summary(torques, cache)  # type: ignore[no-any-return]
    all_starts: list[str | bound_n.Start] = [
        *bound_n.DEFAULT_STARTS,
        *bound_n.controller_starts(torques),
    ]
    r = solve(problem, starts=all_starts, cache=cache)
    out = {
        "key": summary_key(problem, torques),
        "status": r.status,
        "message": r.message,
        "iae": None if not math.isfinite(r.iae) else float(r.iae),
        "iterations": r.iterations,
        "solve_s": r.solve_s,
        "cpu_s": r.cpu_s,
        **bound_n.starts_dict(r.starts),
    }
    out.update(metrics.band_times(r.t, r.error, problem.duration))
    return out
