"""The physical limit on an n-hinge arm: the least IAE any held-torque controller can reach.

On a zero-order-hold grid of `control_dt`, the torques u_k (n,) with tau_min <= u_k <=
tau_max are chosen, knowing everything (the model, the reference, the start), to minimise

    IAE = sum_k sum_i h |q_i(t_k) - r_i(t_k)|    over every physics step k of the horizon,

with the error measured at the start of each physics step (as the loop measures it before
each tick at 1 kHz). Direct multiple shooting: the state (q, v) at each grid node is a
variable, tied to the next by the casadi transcription of MuJoCo's Euler step
(`plant.rigid_body`, exact to rounding); |e| is smoothed by slacks s >= e, s >= -e, and
IPOPT (through casadi) solves the NLP. `replay` steps MuJoCo itself with the held torques
and measures the IAE the same way, which checks the transcription end to end.

Not wired to the command line. A Ctrl-C or SIGTERM stops a solve within one IPOPT iteration
(`interrupts`: the signal is recorded, an iteration callback polls it, and it is raised after).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import casadi as ca
import mujoco
import numpy as np
import numpy.typing as npt

from arm_control import checks, interrupts, sizes
from arm_control.errors import ModelError, OptionError
from arm_control.plant import rigid_body as rb

#: MuJoCo's warnings of a bad state, which it resets (as `closed_loop.engines.BAD_WARNINGS`).
_BAD_WARNINGS = range(
    int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADCTRL) + 1
)


@dataclass(frozen=True)
class JointSines:
    """A sine per joint: r_i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i).

    Attributes:
        amplitude: (n,) rad.
        frequency: (n,) rad/s.
        phase: (n,) rad.
        offset: (n,) rad.
    """

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]
    offset: tuple[float, ...]

    def __post_init__(self) -> None:
        sizes = {len(self.amplitude), len(self.frequency), len(self.phase), len(self.offset)}
        if len(sizes) != 1:
            raise OptionError(
                "amplitude, frequency, phase and offset must have one value per joint"
            )
        for name in ("amplitude", "frequency", "phase", "offset"):
            checks.numbers(getattr(self, name), name, error=OptionError)

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.amplitude)

    def __call__(self, t: npt.ArrayLike) -> np.ndarray:
        """r(t), rad: shape (len(t), n)."""
        ts = np.asarray(t, dtype=float).reshape(-1, 1)
        a, w, p, o = (
            np.asarray(x)[None, :]
            for x in (self.amplitude, self.frequency, self.phase, self.offset)
        )
        return o + a * np.sin(w * ts + p)


class JointReference(Protocol):
    """A signal per joint: `n`, and values (len(t), n) at times t (s)."""

    @property
    def n(self) -> int: ...

    def __call__(self, t: npt.ArrayLike) -> np.ndarray: ...


def _disturbance_at(d: JointReference | None, t: np.ndarray, n: int) -> np.ndarray:
    """The disturbance (len(t), n) at times t, N m; zeros where there is none."""
    if d is None:
        return np.zeros((len(t), n))
    if d.n != n:
        raise OptionError(f"the disturbance has {d.n} joints, the arm {n}")
    return np.asarray(d(t), dtype=float).reshape(len(t), n)


@dataclass(frozen=True)
class BoundN:
    """The solved limit.

    Attributes:
        iae: the optimum's IAE summed over the joints, rad s: its torques rolled out through
            the transcription, errors taken as they are.
        iae_per_joint: (n,) the same per joint, rad s.
        ise_per_joint: (n,) the optimum's ISE per joint, rad^2 s (not what it minimises).
        objective: the NLP's objective at the optimum, the slacks' sum, rad s: above iae
            by IPOPT's tolerance on s >= |e|.
        u: (N, n) the held joint torques, N m, one row per grid interval.
        q_nodes: (N + 1, n) the joint angles at the grid nodes, rad.
        status: IPOPT's return status; success whether it converged.
        iterations: IPOPT's iteration count.
        solve_s: wall time of the solve (building excluded), s.
        build_s: wall time of building the NLP, s.
    """

    iae: float
    iae_per_joint: np.ndarray
    ise_per_joint: np.ndarray
    objective: float
    u: np.ndarray
    q_nodes: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_s: float
    build_s: float
    sizes: dict[str, int] = field(default_factory=dict)


def _steps_per_interval(tree: rb.HingeTree, control_dt: float) -> int:
    m = round(control_dt / tree.timestep)
    if m < 1 or abs(m * tree.timestep - control_dt) > 1e-9 * control_dt:
        raise OptionError(
            f"control_dt {control_dt} s must be a whole number of timesteps ({tree.timestep} s)"
        )
    return m


def interval_function(tree: rb.HingeTree, steps: int, every: int = 1) -> ca.Function:
    """(x, u, r, d) -> (x_next, e): one grid interval of `steps` Euler steps with u held.

    x = (q, v) (2n,) at the interval's start, u (n,) N m, r (n, steps) the reference at
    the start of each physics step, d (n, steps) the disturbance torque of each physics
    step (MuJoCo's `qfrc_applied`, added to the motors' torque); e (n, steps / every) =
    q - r before every `every`-th step (the control clock's ticks, where the loop measures).
    """
    n = tree.n
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
    r, d = ca.SX.sym("r", n, steps), ca.SX.sym("d", n, steps)
    q, v = x[:n], x[n:]
    errors = []
    for k in range(steps):
        if k % every == 0:
            errors.append(q - r[:, k])
        q, v = rb.euler_step(tree, q, v, u + d[:, k])
    return ca.Function("interval", [x, u, r, d], [ca.vertcat(q, v), ca.horzcat(*errors)])


class _Shooting:
    """The segments of the horizon: `first`'s interval function on segments 0 .. cut - 1
    and `after`'s (another arm: a payload) from `cut` on; one function if `after` is None.
    The reference and disturbance columns of each segment follow its place."""

    def __init__(self, first: ca.Function, segments: int, after: ca.Function | None = None,
                 cut: int | None = None):  # fmt: skip
        self.first, self.segments = first, segments
        self.cut = segments if after is None or cut is None else min(cut, segments)
        self.after = after

    def _parts(self) -> list[tuple[ca.Function, int, int]]:
        parts = [(self.first, 0, self.cut)]
        if self.after is not None and self.cut < self.segments:
            parts.append((self.after, self.cut, self.segments))
        return [(f, lo, hi) for f, lo, hi in parts if hi > lo]

    def _columns(self, lo: int, hi: int, a: Any, per: int) -> Any:
        return a[:, lo * per : hi * per]

    def map(self, xs: Any, held: Any, r: Any, d: Any) -> tuple[Any, Any]:
        """(x_next, e) of every segment shot from its own node xs[:, j]."""
        per = r.shape[1] // self.segments
        outs = [
            f.map(hi - lo)(xs[:, lo:hi], held[:, lo:hi], self._columns(lo, hi, r, per),
                           self._columns(lo, hi, d, per))
            for f, lo, hi in self._parts()
        ]  # fmt: skip
        return ca.horzcat(*[o[0] for o in outs]), ca.horzcat(*[o[1] for o in outs])

    def roll(self, x0: Any, held: Any, r: Any, d: Any) -> tuple[np.ndarray, np.ndarray]:
        """The nodes after each segment and the errors, rolled out from x0 (numbers)."""
        per = r.shape[1] // self.segments
        xs, es, x = [], [], x0
        for f, lo, hi in self._parts():
            xk, ek = f.mapaccum(hi - lo)(x, held[:, lo:hi], self._columns(lo, hi, r, per),
                                         self._columns(lo, hi, d, per))  # fmt: skip
            xs.append(np.asarray(xk))
            es.append(np.asarray(ek))
            x = xs[-1][:, -1]
        return np.hstack(xs), np.hstack(es)


def _check(model: mujoco.MjModel, reference: JointReference, horizon: float, control_dt: float,
           q0: np.ndarray, v0: np.ndarray) -> rb.HingeTree:  # fmt: skip
    tree = rb.hinge_tree(model)
    rb.require_euler(model)
    if reference.n != tree.n:
        raise OptionError(f"the reference has {reference.n} joints, the arm {tree.n}")
    checks.number(horizon, "horizon", above=0, unit="s", error=OptionError)
    checks.number(control_dt, "control_dt", above=0, unit="s", error=OptionError)
    if q0.shape != (tree.n,) or v0.shape != (tree.n,):
        raise OptionError(f"q0 and v0 must have {tree.n} values each")
    if not np.all(np.isfinite(tree.tau_min)) or not np.all(np.isfinite(tree.tau_max)):
        bad = [j for j, lo, hi in zip(tree.joints, tree.tau_min, tree.tau_max, strict=True)
               if not (math.isfinite(lo) and math.isfinite(hi))]  # fmt: skip
        raise ModelError(f"the motors of {', '.join(bad)} have no torque limit (ctrlrange)")
    return tree


def solve(
    model: mujoco.MjModel,
    reference: JointReference,
    *,
    horizon: float,
    control_dt: float,
    q0: npt.ArrayLike,
    v0: npt.ArrayLike | None = None,
    disturbance: JointReference | None = None,
    measure_every: int = 1,
    u_guess: npt.ArrayLike | None = None,
    x_guess: npt.ArrayLike | None = None,
    payload: tuple[int, mujoco.MjModel] | None = None,
    nodes_per_interval: int = 1,
    expand: bool = False,
    ipopt_options: dict[str, Any] | None = None,
) -> BoundN:
    """The least IAE over held torques within the motors' limits, by multiple shooting.

    Args:
        model: a compiled motor-driven hinge tree (`plant.rigid_body.hinge_tree`), Euler.
        reference: r(t) per joint (a `JointSines`, or any `JointReference`).
        horizon: s, a whole number of control intervals.
        control_dt: s, the hold of each torque, a whole number of physics steps.
        q0, v0: (n,) the start, rad and rad/s (v0 defaults to rest).
        disturbance: the torque added at each joint at each physics step, N m, which the
            limit knows in advance (None: none).
        measure_every: the error is measured before every this many physics steps (the
            physics steps of one control tick), each sample weighing that many steps'
            time, as the loop's IAE weighs its ticks; a divisor of each node's steps.
        u_guess: (N, n) a start for the torques (default: zero), N m.
        x_guess: (N + 1, 2 n) a start for (q, v) at the grid nodes (default: the guessed
            torques rolled out from the start); the first row is replaced by the start.
        payload: (k, model_after): from grid interval k on, the arm is `model_after` (the
            same tree with other link masses: a payload landing at interval k's start).
        nodes_per_interval: shooting nodes per control interval, a divisor of its physics
            steps: 1 ties the nodes by a whole interval's steps; more nodes make more
            variables but smaller functions, whose exact Hessians are cheaper (the bench
            measures which is faster for each n).
        expand: build the whole NLP as one SX graph (casadi's `expand`) before deriving
            it. Measured by scripts/bench_bound_n.py --full on this shared machine: for
            n = 7 IPOPT's solve gets 1.5 to 1.7 times faster and the building 30 to 60
            times slower; for n <= 2 it does not pay. It may where one NLP is solved many
            times.
        ipopt_options: passed to IPOPT over the defaults (quiet, tol 1e-10).

    Returns:
        The optimum, with IPOPT's status.

    Raises:
        ModelError, OptionError: naming what is wrong.
    """
    q0a = np.asarray(q0, dtype=float).reshape(-1)
    v0a = np.zeros_like(q0a) if v0 is None else np.asarray(v0, dtype=float).reshape(-1)
    tree = _check(model, reference, horizon, control_dt, q0a, v0a)
    t_build = time.perf_counter()
    n, steps = tree.n, _steps_per_interval(tree, control_dt)
    intervals = round(horizon / control_dt)
    if intervals < 1 or abs(intervals * control_dt - horizon) > 1e-9 * horizon:
        raise OptionError(
            f"horizon {horizon} s must be a whole number of control_dt {control_dt} s"
        )
    if (
        isinstance(nodes_per_interval, bool)
        or not isinstance(nodes_per_interval, int)
        or nodes_per_interval < 1
        or steps % nodes_per_interval
    ):
        raise OptionError(
            f"nodes_per_interval must divide the {steps} physics steps of an interval, "
            f"got {nodes_per_interval!r}"
        )
    h, c = tree.timestep, nodes_per_interval
    segments, seg_steps = intervals * c, steps // c
    m = measure_every
    if isinstance(m, bool) or not isinstance(m, int) or m < 1 or seg_steps % m:
        raise OptionError(
            f"measure_every must divide the {seg_steps} physics steps of a node, got {m!r}"
        )
    check_size(n, intervals, steps, c, m)
    # r for segment j is columns j*seg_steps .. (j+1)*seg_steps of the (n, N*steps) matrix.
    t_steps = np.arange(intervals * steps) * h
    r_all = ca.DM(reference(t_steps).T)
    d_all = ca.DM(_disturbance_at(disturbance, t_steps, n).T)
    segment = _Shooting(interval_function(tree, seg_steps, m), segments)
    if payload is not None:
        k, after = payload
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= intervals:
            raise OptionError(f"the payload's interval must be 0 .. {intervals}, got {k!r}")
        tree_after = rb.hinge_tree(after)
        if tree_after.joints != tree.joints or tree_after.timestep != tree.timestep:
            raise ModelError("the payload's model must be the same hinge tree and timestep")
        segment = _Shooting(segment.first, segments, interval_function(tree_after, seg_steps, m),
                            k * c)  # fmt: skip

    nx = 2 * n
    n_x, n_u, n_s = nx * (segments + 1), n * intervals, n * (steps // m) * intervals
    w = ca.MX.sym("w", n_x + n_u + n_s)
    xs = ca.reshape(w[:n_x], nx, segments + 1)
    us = ca.reshape(w[n_x : n_x + n_u], n, intervals)
    ss = ca.reshape(w[n_x + n_u :], n, (steps // m) * intervals)
    # Each interval's torque, held over its c segments.
    held = ca.kron(us, ca.DM.ones(1, c))
    x_next, e = segment.map(xs[:, :-1], held, r_all, d_all)
    g = ca.vertcat(ca.vec(xs[:, 1:] - x_next), ca.vec(ss - e), ca.vec(ss + e))
    objective = m * h * ca.sum1(ca.vec(ss))
    # bound_relax_factor 0: IPOPT otherwise lets u pass its bounds by 1e-8 relative, which
    # MuJoCo's ctrl clamp then cuts off, and the replay drifts by about 1e-6.
    options: dict[str, Any] = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.tol": 1e-10,
        # Measured on the two-link arm over 3 s: 107 iterations against 245 with the
        # monotone barrier, the optimum within 1e-6 relative.
        "ipopt.mu_strategy": "adaptive",
        "ipopt.sb": "yes",
        "ipopt.bound_relax_factor": 0.0,
    }
    for key, value in (ipopt_options or {}).items():
        options[key if key.startswith("ipopt.") else f"ipopt.{key}"] = value
    nlp: dict[str, Any] = {"x": w, "f": objective, "g": g}
    # SIGINT and SIGTERM stop IPOPT at its next iteration (see `interrupts`); the callback
    # lives in `stop` as long as the solver.
    stop = interrupts.ipopt_stop(int(w.shape[0]), int(g.shape[0]))
    options |= stop
    options["expand"] = bool(expand)
    solver = ca.nlpsol("bound_n", "ipopt", nlp, options)

    x0 = np.concatenate([q0a, v0a])
    lbw = np.full(n_x + n_u + n_s, -np.inf)
    ubw = np.full(n_x + n_u + n_s, np.inf)
    lbw[:nx], ubw[:nx] = x0, x0
    lbw[n_x : n_x + n_u] = np.tile(tree.tau_min, intervals)
    ubw[n_x : n_x + n_u] = np.tile(tree.tau_max, intervals)
    lbw[n_x + n_u :] = 0.0
    lbg = np.zeros(g.shape[0])
    ubg = np.concatenate([np.zeros(nx * segments), np.full(2 * n_s, np.inf)])

    # The start: the guessed torques rolled out through the transcription, the slacks at |e|.
    u0 = np.zeros((intervals, n)) if u_guess is None else np.asarray(u_guess, dtype=float)
    if u0.shape != (intervals, n):
        raise OptionError(f"u_guess must have shape ({intervals}, {n}), got {u0.shape}")
    u0 = np.clip(u0, tree.tau_min, tree.tau_max)
    roll = segment.roll
    if x_guess is None:
        x_roll, e_roll = roll(x0, np.repeat(u0, c, axis=0).T, r_all, d_all)
        x_nodes = np.column_stack([x0, np.asarray(x_roll)])
    else:
        # The nodes where the guess puts them (x_0 the start): each segment is shot from
        # its own node, so the start need not be a trajectory.
        x_nodes = np.asarray(x_guess, dtype=float).reshape(segments + 1, nx).T.copy()
        x_nodes[:, 0] = x0
        _, e_roll = segment.map(x_nodes[:, :-1], np.repeat(u0, c, axis=0).T, r_all, d_all)
    w0 = np.concatenate([
        x_nodes.ravel(order="F"),
        u0.ravel(),
        np.abs(np.asarray(e_roll)).ravel(order="F") + 1e-6,
    ])  # fmt: skip
    build_s = time.perf_counter() - t_build

    t0 = time.perf_counter()
    # Raised as KeyboardInterrupt (the CLI's Terminated for SIGTERM) once IPOPT returned.
    with interrupts.held():
        sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    solve_s = time.perf_counter() - t0
    stats = solver.stats()
    wopt = np.asarray(sol["x"]).ravel()
    # Within the limits to the last bit, as MuJoCo's ctrl clamp will hold them.
    u_opt = np.clip(wopt[n_x : n_x + n_u].reshape(intervals, n), tree.tau_min, tree.tau_max)
    q_nodes = wopt[:n_x].reshape(segments + 1, nx)[::c, :n]
    _, e_opt = roll(x0, np.repeat(u_opt, c, axis=0).T, r_all, d_all)
    e_opt = np.asarray(e_opt)
    per_joint = m * h * np.abs(e_opt).sum(axis=1)
    return BoundN(
        iae=float(per_joint.sum()),
        iae_per_joint=per_joint,
        ise_per_joint=m * h * (e_opt**2).sum(axis=1),
        objective=float(sol["f"]),
        u=u_opt,
        q_nodes=q_nodes,
        status=str(stats["return_status"]),
        success=bool(stats["success"]),
        iterations=int(stats["iter_count"]),
        solve_s=solve_s,
        build_s=build_s,
        sizes={
            "variables": int(w.shape[0]),
            "constraints": int(g.shape[0]),
            "intervals": intervals,
            "steps_per_interval": steps,
            "nodes_per_interval": c,
        },  # fmt: skip
    )


def replay(
    model: mujoco.MjModel,
    reference: JointReference,
    u: npt.ArrayLike,
    *,
    control_dt: float,
    q0: npt.ArrayLike,
    v0: npt.ArrayLike | None = None,
    disturbance: JointReference | None = None,
    measure_every: int = 1,
    trajectory: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    """The IAE per joint (rad s) of held torques u (N, n) stepped by MuJoCo itself (mj_step),
    the error measured at the start of every physics step as `solve` measures it (every
    `measure_every`-th step). A dict passed as `trajectory` receives the measured times
    "t" (K,), angles "q" (K, n) and reference "r" (K, n).

    Raises:
        ModelError: if a constraint (a joint limit) acts during the replay, where the
            transcription does not hold.
    """
    tree = rb.hinge_tree(model)
    ua = np.asarray(u, dtype=float)
    steps = _steps_per_interval(tree, control_dt)
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(q0, dtype=float)
    data.qvel[:] = 0.0 if v0 is None else np.asarray(v0, dtype=float)
    act = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in tree.actuators]
    t_steps = np.arange(ua.shape[0] * steps) * tree.timestep
    r = reference(t_steps)
    d = _disturbance_at(disturbance, t_steps, tree.n)
    dofs = np.array([model.jnt_dofadr[model.joint(j).id] for j in tree.joints])
    iae = np.zeros(tree.n)
    measured = []
    k = 0
    for row in ua:
        data.ctrl[act] = row / tree.torque_per_ctrl
        for _ in range(steps):
            if k % measure_every == 0:
                iae += measure_every * tree.timestep * np.abs(data.qpos - r[k])
                if trajectory is not None:
                    measured.append(data.qpos.copy())
            data.qfrc_applied[dofs] = d[k]
            mujoco.mj_step(model, data)
            if data.nefc:
                raise ModelError(f"a constraint acts at t = {data.time:.4f} s in the replay")
            if any(data.warning[i].number for i in _BAD_WARNINGS):
                # MuJoCo reset a bad state: the IAE after it would be the reset arm's.
                raise ModelError(
                    f"MuJoCo flagged a bad state at t = {k * tree.timestep:.4f} s in the "
                    "replay and reset it"
                )
            k += 1
    if trajectory is not None:
        trajectory["t"] = t_steps[::measure_every]
        trajectory["q"] = np.array(measured)
        trajectory["r"] = r[::measure_every]
    return iae


#: s, the IPOPT iteration above which `of_arms` solves in a worker that Ctrl-C kills (a
#: signal is otherwise seen between iterations only, and must stop a solve within 2 s).
ISOLATE_ABOVE_S = 0.5


#: Bytes of the transcription per NLP variable (casadi's graph, IPOPT's Jacobian, Hessian
#: and factorisation): measured 5.3 to 6.3 KB a variable on 2 to 4 hinges at 100 to 1600
#: intervals (234 MiB at 1600 intervals of two links), with a margin.
BYTES_PER_VARIABLE = 8 << 10


def variables(n: int, intervals: int, steps: int, nodes: int = 1, every: int = 1) -> int:
    """The NLP variables of an n-hinge limit: each node's state, each interval's torque,
    each measured step's slack (as `solve` lays them out)."""
    return 2 * n * (intervals * nodes + 1) + n * intervals + n * (steps // every) * intervals


def check_size(n: int, intervals: int, steps: int, nodes: int = 1, every: int = 1) -> None:
    """Refuse a limit whose transcription cannot fit in memory, before it is built.

    Raises:
        OptionError: naming the intervals, the variables and the estimate (`sizes`).
    """
    count = variables(n, intervals, steps, nodes, every)
    sizes.refuse_past(
        f"the {n}-hinge limit's problem of {intervals} intervals x {steps} physics steps "
        f"({count} variables)",
        BYTES_PER_VARIABLE * float(count),
        "shorten the duration, or use a coarser --grid-dt",
    )


def iteration_s(n: int, intervals: int) -> float:
    """The time of one IPOPT iteration of an n-hinge limit over `intervals` intervals of
    10 physics steps, s, estimated from scripts/bench_bound_n.py on this 2-core VM
    (64 us, 246 us and 22 ms an interval for n = 1, 2 and 7: about 64 us n^3)."""
    return 64e-6 * n**3 * intervals


#: The default grid of the limit's held torques, s (as the single hinge's, `bound`).
DEFAULT_GRID_DT = 0.01


@dataclass(frozen=True)
class Signal:
    """A scenario's per-joint signal (the reference or the disturbance) as a `JointReference`."""

    fn: Callable[[np.ndarray], np.ndarray]
    n: int

    def __call__(self, t: npt.ArrayLike) -> np.ndarray:
        return np.asarray(self.fn(np.asarray(t, dtype=float).reshape(-1)), dtype=float)


@dataclass(frozen=True)
class ScenarioBound:
    """The limit of a scenario on an n-hinge arm, with its replay through MuJoCo.

    Attributes:
        scenario: the scenario's name.
        joints: the hinges, in dof order.
        grid_dt: the hold of each torque, s.
        result: the solve.
        replay_iae_per_joint: (n,) the optimum's torques stepped by MuJoCo itself, rad s;
            None if the solve failed.
        trajectory: the replay's "t", "q" and "r" on the control clock (empty if failed).
        warm_start: how the solve started: "inverse dynamics" (the reference's torques,
            clipped) or "zero".
    """

    scenario: str
    joints: tuple[str, ...]
    grid_dt: float
    result: BoundN
    replay_iae_per_joint: np.ndarray | None
    warm_start: str
    trajectory: dict[str, np.ndarray] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of `arm-control bound` on n joints: totals, per joint, and the solve."""
        r, ok = self.result, self.result.success
        rp = self.replay_iae_per_joint

        def listed(a: np.ndarray | None) -> list[float] | None:
            return None if a is None or not ok else [float(x) for x in a]

        return {
            "n_joints": len(self.joints),
            "joints": list(self.joints),
            "status": "ok" if ok else "failed",
            "message": r.status,
            "iae": float(r.iae) if ok else None,
            "ise": float(r.ise_per_joint.sum()) if ok else None,
            "replay_iae": float(rp.sum()) if rp is not None and ok else None,
            "rms_error_after_1s": self._rms_after_1s() if ok else None,
            "iae_per_joint": listed(r.iae_per_joint),
            "ise_per_joint": listed(r.ise_per_joint),
            "replay_iae_per_joint": listed(rp),
            "grid_dt": self.grid_dt,
            "solve_s": r.solve_s,
            "build_s": r.build_s,
            "iterations": r.iterations,
            "warm_start": self.warm_start,
            "sizes": dict(r.sizes),
            **self.band_times(),
        }

    def _rms_after_1s(self) -> float | None:
        """The replay's RMS error after 1 s, rad: the worst joint's, as `metrics.aggregate`."""
        tr = self.trajectory
        if not tr:
            return None
        late = np.asarray(tr["t"]) >= 1.0
        e = np.asarray(tr["q"]) - np.asarray(tr["r"])
        return float(np.sqrt(np.mean(e[late] ** 2, axis=0)).max()) if late.any() else None

    def band_times(self) -> dict[str, float | None]:
        """t_reach, t_settle and t_leave of the replay's worst joint (`metrics.band_times`
        of max_i |e_i|); None each where the solve failed."""
        from arm_control.closed_loop.metrics import band_times

        tr = self.trajectory
        if not self.result.success or not tr:
            return {"t_reach": None, "t_settle": None, "t_leave": None}
        t = np.asarray(tr["t"])
        worst = np.abs(np.asarray(tr["q"]) - np.asarray(tr["r"])).max(axis=1)
        duration = float(t[-1] + (t[1] - t[0])) if len(t) > 1 else 0.0
        return band_times(t, worst, duration)


def inverse_dynamics_guess(
    model: mujoco.MjModel,
    reference: Any,
    disturbance: JointReference | None,
    times: np.ndarray,
) -> np.ndarray:
    """The motors' torques (len(times), n) that would make the arm follow the reference at
    `times` (mj_inverse along it, the disturbance taken off), clipped to the limits: the
    solve's warm start. `reference(t)` gives (x_d, x_d_dot, x_d_ddot), each (len(t), n)."""
    tree = rb.hinge_tree(model)
    data = mujoco.MjData(model)
    x, xd, xdd = (np.asarray(a, dtype=float) for a in reference(times))
    d = _disturbance_at(disturbance, times, tree.n)
    tau = np.empty((len(times), tree.n))
    for k in range(len(times)):
        data.qpos[:], data.qvel[:], data.qacc[:] = x[k], xd[k], xdd[k]
        mujoco.mj_inverse(model, data)
        tau[k] = data.qfrc_inverse - d[k]
    return np.clip(tau, tree.tau_min, tree.tau_max)


def reference_start(
    model: mujoco.MjModel,
    reference: Any,
    disturbance: JointReference | None,
    intervals: int,
    grid_dt: float,
    nodes_per_interval: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """`solve`'s start on the reference: (u_guess, x_guess), the torques of its inverse
    dynamics (`inverse_dynamics_guess`) and the shooting nodes at (r, r').

    Measured on two_link.toml over 10 s: 84 iterations from here against 327 from the
    guessed torques rolled out from the initial state, which drift far from the reference
    once they saturate. `reference(t)` gives (x_d, x_d_dot, x_d_ddot), each (len(t), n).
    """
    x, xd, _ = reference(
        np.arange(intervals * nodes_per_interval + 1) * (grid_dt / nodes_per_interval)
    )
    u = inverse_dynamics_guess(model, reference, disturbance, np.arange(intervals) * grid_dt)
    return u, np.hstack([x, xd])


def of_scenario(
    scenario: Any, grid_dt: float | None = None, *, warm_start: bool = True
) -> ScenarioBound:
    """Solve the limit of a scenario on its n-hinge MuJoCo arm, and replay it through the
    project's closed loop: `of_arms` of the scenario's own arm."""
    from arm_control.closed_loop.arms import Arms

    return of_arms(scenario, Arms.of(scenario), grid_dt, warm_start=warm_start)


def of_arms(
    scenario: Any, arms: Any, grid_dt: float | None = None, *, warm_start: bool = True
) -> ScenarioBound:
    """Solve the limit of one arm of `arms` (an `closed_loop.arms.Arms` of one) on the
    scenario's n-hinge MuJoCo model, and replay it through the project's closed loop.

    The limit knows that arm's truth: its link masses and damping (`engines.own_plant`),
    its start, its disturbance torques (summed as the loop sums them) and its payload on
    the last link (at the tick the loop lands it, `arms.plan`); and the scenario's
    reference. It measures the error on the control clock, as the loop does. The replay
    plays the held torques back through `closed_loop.core.simulate` (`OpenLoop`), so it
    meets MuJoCo as every controller does. A failed solve is returned with IPOPT's status,
    not raised.

    Args:
        scenario: a `Scenario` whose plant is a MuJoCo hinge tree.
        arms: the arm (one), as a run of it would be given.
        grid_dt: the hold of each torque, s, a whole number of control ticks; None for
            DEFAULT_GRID_DT rounded to a multiple of control_dt.
        warm_start: start from the reference's inverse dynamics, the nodes on the
            reference (else from zero torque rolled out).

    Raises:
        OptionError, ModelError: naming what the limit cannot take (an analytic plant, a
            grid that is not a whole number of ticks, a payload off the grid).
    """
    if scenario.plant.kind != "mujoco":
        raise OptionError(
            f"the n-joint limit steps the MuJoCo arm; the scenario's plant is "
            f'{scenario.plant.kind!r} (set [plant] kind = "mujoco")'
        )
    if len(arms) != 1:
        raise OptionError(f"the limit is one arm's; got {len(arms)}")
    n = scenario.arm.n_joints
    dt = scenario.run.control_dt
    if grid_dt is None:
        grid_dt = dt * max(1, round(DEFAULT_GRID_DT / dt))
    checks.number(grid_dt, "--grid-dt", above=0, unit="s", error=OptionError)
    ticks_per_hold = round(grid_dt / dt)
    if ticks_per_hold < 1 or abs(ticks_per_hold * dt - grid_dt) > 1e-9 * grid_dt:
        raise OptionError(f"--grid-dt {grid_dt} s must be a whole number of control_dt {dt} s")
    horizon = scenario.run.duration
    intervals = round(horizon / grid_dt)
    if intervals < 1 or abs(intervals * grid_dt - horizon) > 1e-9 * horizon:
        raise OptionError(
            f"the duration {horizon} s must be a whole number of --grid-dt {grid_dt} s"
        )
    # Before a worker is started for it: the refusal is then one line here.
    check_size(n, intervals, ticks_per_hold * scenario.steps_per_tick, 1, scenario.steps_per_tick)
    if iteration_s(n, intervals) > ISOLATE_ABOVE_S:
        # A signal reaches IPOPT between iterations only: a long one is solved in a worker
        # that Ctrl-C kills (there, this runs on).
        from arm_control.optimal import solves

        return solves.isolated(of_arms_here, scenario, arms, grid_dt, warm_start)  # type: ignore[no-any-return]
    return of_arms_here(scenario, arms, grid_dt, warm_start)


def of_arms_here(scenario: Any, arms: Any, grid_dt: float, warm_start: bool) -> ScenarioBound:
    """`of_arms` in this process, its arguments checked (a pool's task)."""
    from arm_control.closed_loop import arms as arms_mod
    from arm_control.closed_loop import engines
    from arm_control.plant.mujoco_arm import MujocoArm
    from arm_control.signals import disturbance as disturbance_mod
    from arm_control.signals import reference as reference_mod

    plant = engines.own_plant(scenario, arms)
    assert isinstance(plant, MujocoArm)
    model = plant.model
    n, joints = plant.n_joints, tuple(plant.joint_names)
    dt = scenario.run.control_dt
    ticks_per_hold = round(grid_dt / dt)
    every = round(dt / plant.timestep)
    spec = scenario.reference
    ref = Signal(lambda t: reference_mod.evaluate(spec, t, n)[0], n)
    # The loop's plan of this run: where the payload lands, and whether any torque acts.
    p = arms_mod.plan(scenario, arms, channels=0)

    def torques(t: np.ndarray) -> np.ndarray:
        out = np.zeros((len(t), n))
        for d in arms.disturbances[0]:  # summed as `arms.plan` sums them
            out += disturbance_mod.torque(d, t, n)
        return out

    tau = Signal(torques, n) if p.tau is not None else None
    q0, v0 = arms.theta0[0].astype(float), arms.omega0[0].astype(float)
    horizon = scenario.run.duration
    intervals = round(horizon / grid_dt)
    payload = None
    if p.payload_tick < p.ticks:
        if p.payload_tick % ticks_per_hold:
            raise OptionError(
                f"the payload lands at tick {p.payload_tick}, inside a {grid_dt} s hold of "
                f"the limit's grid; give a --grid-dt that divides its time"
            )
        after = arms_mod.Arms(
            mass_scale=engines.payload_scales(arms.mass_scale, p.payload_scale),
            damping_scale=arms.damping_scale, theta0=arms.theta0, omega0=arms.omega0,
            disturbances=arms.disturbances, noise_seeds=arms.noise_seeds,
        )  # fmt: skip
        heavier = engines.own_plant(scenario, after)
        assert isinstance(heavier, MujocoArm)
        payload = (p.payload_tick // ticks_per_hold, heavier.model)
    u_guess = x_guess = None
    if warm_start:
        u_guess, x_guess = reference_start(
            model, lambda t: reference_mod.evaluate(spec, t, n), tau, intervals, grid_dt
        )
    res = solve(
        model, ref, horizon=horizon, control_dt=grid_dt, q0=q0, v0=v0,
        disturbance=tau, measure_every=every, u_guess=u_guess, x_guess=x_guess,
        payload=payload,
    )  # fmt: skip
    replayed, trajectory = None, dict[str, np.ndarray]()
    if res.success:
        replayed, trajectory = replay_loop(scenario, arms, res.u, ticks_per_hold)
    return ScenarioBound(
        scenario=scenario.name,
        joints=joints,
        grid_dt=grid_dt,
        result=res,
        replay_iae_per_joint=replayed,
        warm_start="inverse dynamics" if warm_start else "zero",
        trajectory=trajectory,
    )


def replay_loop(
    scenario: Any, arms: Any, u: np.ndarray, hold: int
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Held torques u (N, n) played back through the project's closed loop (`OpenLoop` in
    `closed_loop.core.simulate`, on the arm of `arms`): the IAE per joint, rad s, and the
    trajectory "t", "q", "r" on the control clock."""
    from arm_control.closed_loop.core import simulate
    from arm_control.closed_loop.metrics import of_trace_per_joint
    from arm_control.control.openloop import OpenLoop

    trace = simulate(scenario, OpenLoop(u, hold), arm=arms)
    iae = [j["iae"] for j in of_trace_per_joint(trace)]
    q = trace.theta.reshape(len(trace.t), -1)
    r = trace.theta_d.reshape(len(trace.t), -1)
    return np.asarray(iae, dtype=float), {"t": trace.t, "q": q, "r": r}


@dataclass(frozen=True)
class EpisodeProblem:
    """The limit of one episode of an n-hinge scenario: the scenario and that episode's arm
    (`Episodes.arms`), with the grid. `key` is its content key, `summary` solves it (a
    pool's task) into what the statistics read."""

    scenario: Any
    arms: Any
    grid_dt: float | None = None

    def key(self) -> str:
        """A sha256 of everything the solve depends on: the scenario (`Scenario.content`:
        bar its file paths, with its MJCF's content), the arm's numbers and the grid."""
        import hashlib
        import json

        a = self.arms
        text = json.dumps(
            {
                "format": "bound_n/1",
                "scenario": self.scenario.content(),
                "arm": {
                    k: np.asarray(getattr(a, k)).tolist()
                    for k in ("mass_scale", "damping_scale", "theta0", "omega0", "payload_scale")
                }
                | {"disturbances": [[repr(s) for s in specs] for specs in a.disturbances]},
                "grid_dt": self.grid_dt,
            },
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(text.encode()).hexdigest()

    def summary(self) -> dict[str, Any]:
        """Solve it: the keys of `bound.bound_summary` (key, status, message, iae,
        t_reach, t_settle, t_leave, iterations, solve_s, cpu_s), and the IAE per joint."""
        cpu = time.process_time()
        b = of_arms(self.scenario, self.arms, self.grid_dt)
        d = b.to_dict()
        return {
            "key": self.key(),
            "status": d["status"],
            "message": d["message"],
            "iae": d["iae"],
            "iae_per_joint": d["iae_per_joint"],
            "replay_iae": d["replay_iae"],
            "iterations": d["iterations"],
            "solve_s": d["solve_s"],
            "cpu_s": time.process_time() - cpu,
            "t_reach": d["t_reach"],
            "t_settle": d["t_settle"],
            "t_leave": d["t_leave"],
        }
