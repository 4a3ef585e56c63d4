"""The physical limit, one solver for any number of hinges: the least IAE found for held torques.

On a zero-order-hold grid of `control_dt`, the torques u_k (n,) with tau_min <= u_k <=
tau_max are chosen, knowing everything (the model, the reference, the start), to minimise

    IAE = sum_k sum_i h |q_i(t_k) - r_i(t_k)|    over every physics step k of the horizon,

with the error measured at the start of each physics step (as the loop measures it before
each tick at 1 kHz). `Transcription` is the one NLP, for n = 1 .. 7: direct multiple
shooting, the state at each grid node a variable, tied to the next by an interval function
(here the casadi transcription of MuJoCo's Euler step, `plant.rigid_body`, exact to
rounding; for the single hinge `optimal.bound`'s, with its integrators and the analytic
plant); |e| split into two non-negative slacks; IPOPT (through casadi) solves it. `replay`
steps MuJoCo itself with the held torques and measures the IAE the same way, which checks
the transcription end to end.

The problem is not convex. So every limit is solved from several starts (`Start`: the
reference's inverse dynamics, a bang-bang law and, in a comparison, each controller's own
torques of the episode), the NLP built once, and the least IAE found is kept. It is an
upper bound on the true limit (a better local optimum may exist), so a controller's ratio
to it is a lower bound on its true ratio.

A Ctrl-C or SIGTERM stops a solve within one IPOPT iteration and between starts
(`interrupts`: the signal is recorded, an iteration callback polls it, and it is raised
after); the command line solves in a worker that a signal kills at once (`solves.isolated`).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import casadi as ca
import mujoco
import numpy as np
import numpy.typing as npt

from arm_control import checks, interrupts, sizes
from arm_control.errors import ModelError, OptionError
from arm_control.optimal import compiled, solves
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
        sizes: the NLP's variables and constraints, the grid's intervals and steps.
        starts: every start's outcome (`start_records`), the best first.
        compiled: whether IPOPT's derivatives were compiled (`COMPILE`).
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
    starts: tuple[dict[str, Any], ...] = ()
    compiled: bool = False


#: IPOPT's options of every limit. The adaptive barrier update: on the single hinge 20 to
#: 30% less CPU time than the monotone one for as many iterations; on the two-link arm over
#: 3 s 107 iterations against 245, the optimum within 1e-6 relative. bound_relax_factor 0:
#: IPOPT otherwise lets u pass its bounds by 1e-8 relative, which MuJoCo's ctrl clamp then
#: cuts off (the replay drifted by 1e-6, the IAE by 2e-6 rad s). `sb` silences the banner.
IPOPT_OPTIONS: dict[str, Any] = {
    "mu_strategy": "adaptive",
    "bound_relax_factor": 0.0,
    "print_level": 0,
    "sb": "yes",
}

#: 1/s, the slope of the bang-bang start's sliding surface (`Transcription.bang_bang`): an
#: error decays in about 0.1 s once on it.
BANG_BANG_RATE = 10.0

#: Starts whose limits agree within this, relative, count as agreeing (`agreement`).
AGREE_REL = 1e-6

#: The iteration budget of every start after the first (`solve_starts`): this many times
#: the first start's iterations, and at least START_BUDGET_MIN. Measured on a new two-link
#: arm (docs/limit.md, "The starts' budget"): the reference start converged in 38 to 48
#: iterations, the controllers' and bang-bang starts in 87 to 1,965 (27 to 783 s each),
#: and none of those past 150 iterations ended below the reference's optimum.
START_BUDGET_FACTOR = 3
START_BUDGET_MIN = 100

#: The status of a start stopped at its iteration budget: not converged, so not a limit
#: (`pick`), and listed as such.
BUDGET_STATUS = "Stopped_At_Start_Budget"

#: The status of a converged solve whose torques, rolled out from the start through the
#: transcription, track worse than its own nodes do (`ROLLOUT_RTOL`): the arm amplifies
#: IPOPT's gaps of 1e-10 between the nodes, open loop, until the rollout leaves the
#: optimum. Measured on seven links over 10 s (docs/limit.md): the nodes' IAE 0.0078 rad s,
#: the rollout's 11.1, which a limit must never stand for. Not a limit (`pick`).
ROLLOUT_STATUS = "Rollout_Diverged"

#: What a limit's record says of a diverged rollout.
ROLLOUT_MESSAGE = (
    f"{ROLLOUT_STATUS}: the optimum's torques, rolled out open loop from the start, leave "
    "its nodes (the arm amplifies the solver's gaps between them), so no limit was found "
    "over this horizon; a shorter one may have one"
)

#: A converged solve whose rolled-out IAE exceeds its objective (the nodes' slacks, which
#: sit at or above |e|) by more than this, relative, has a diverged rollout. Where the
#: rollout holds, the two agree to about 1e-9 (tests/test_bound_n.py: 1e-6).
ROLLOUT_RTOL = 1e-6


def rollout_checked(status: str, success: bool, iae: float, objective: float) -> tuple[str, bool]:
    """(status, success) of a solve whose torques rolled out give `iae` and whose nodes give
    `objective`: ROLLOUT_STATUS, not converged, where a converged solve's rollout exceeds
    its objective by more than ROLLOUT_RTOL (a solve read from the cache is checked too)."""
    if success and not iae <= objective * (1 + ROLLOUT_RTOL):
        return ROLLOUT_STATUS, False
    return status, success


@dataclass(frozen=True)
class Start:
    """A start of the limit's solve.

    Attributes:
        name: what it is: "reference" (the reference's inverse dynamics, the nodes on the
            reference), "bang-bang", or a controller's name (its applied torques).
        u: (N, n_u) the torques per grid interval, N m (clipped into the limits); None for
            the bang-bang law's (`Transcription.bang_bang`), run by the solve.
        nodes: (segments + 1, nx) the shooting nodes, or None for u rolled out (a feasible
            start).
    """

    name: str
    u: np.ndarray | None
    nodes: np.ndarray | None = None


def pick(found: list[tuple[Start, Solution]]) -> tuple[Start, Solution]:
    """The best of the solves: the least IAE of those IPOPT converged, else the first."""
    ok = [f for f in found if f[1].success and math.isfinite(f[1].iae)]
    if not ok:
        return found[0]
    return min(ok, key=lambda f: f[1].iae)


def start_records(found: list[tuple[Start, Solution]]) -> list[dict[str, Any]]:
    """Each start's name, IAE (rad s), IPOPT status, success, iterations and whether it was
    read from the cache (`StartMemo`), the best
    first (`pick`'s order: converged by IAE, then the rest as they ran)."""
    if not found:  # interrupted before a start ran (a thread's `request_stop`)
        raise KeyboardInterrupt
    best = pick(found)[1]
    order = sorted(range(len(found)), key=lambda i: (
        found[i][1] is not best, not found[i][1].success, found[i][1].iae, i))  # fmt: skip
    return [
        {"name": found[i][0].name, "iae": found[i][1].iae, "status": found[i][1].status,
         "success": found[i][1].success, "iterations": found[i][1].iterations,
         "cached": found[i][1].cached}
        for i in order
    ]  # fmt: skip


def agreement(starts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The spread of a multi-start limit: `starts_agree`, how many converged starts found
    the best IAE within AGREE_REL relative (the best included), `starts_worst_iae`, the
    largest IAE a converged start ended at (rad s), and `starts_n`, how many ran."""
    ok = [s["iae"] for s in starts if s.get("success") and s.get("iae") is not None]
    if not ok:
        return {"starts_n": len(starts), "starts_agree": 0, "starts_worst_iae": None}
    best = min(ok)
    return {
        "starts_n": len(starts),
        "starts_agree": sum(x <= best * (1 + AGREE_REL) + 1e-300 for x in ok),
        "starts_worst_iae": max(ok),
    }


def starts_dict(starts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The JSON of a multi-start limit's starts: `starts`, each start's name, iae (rad s,
    None if not finite), IPOPT status and iterations, the best first; and `agreement`'s
    spread."""

    def num(x: Any) -> float | None:
        return None if x is None or not math.isfinite(x) else float(x)

    listed = [{"name": s["name"], "iae": num(s["iae"]), "status": s["status"],
               "iterations": s.get("iterations")} for s in starts]  # fmt: skip
    spread = agreement(starts)
    spread["starts_worst_iae"] = num(spread["starts_worst_iae"])
    return {"starts": listed, **spread}


#: The starts every limit is solved from; a comparison adds each controller's torques.
DEFAULT_STARTS = ("reference", "bang-bang")


def controller_starts(torques: dict[str, np.ndarray] | None) -> list[Start]:
    """A start per controller: its applied torques on the limit's grid (N, n), by name.
    Controllers whose torques are the same to the bit (the SMC and the oracle on a
    single hinge's nominal arm) are one start, named "smc+oracle": the same solve."""
    names: list[str] = []
    arrays: list[np.ndarray] = []
    for name, u in sorted((torques or {}).items()):
        a = np.asarray(u, dtype=float)
        same = next((i for i, b in enumerate(arrays) if np.array_equal(a, b)), None)
        if same is None:
            names.append(name)
            arrays.append(a)
        else:
            names[same] = f"{names[same]}+{name}"
    return [Start(name, a) for name, a in zip(names, arrays, strict=True)]


def starts_key(key: str, torques: dict[str, np.ndarray] | None) -> str:
    """The content key of a multi-start limit: the problem's `key`, the default starts and
    each controller start's torques (to the bit)."""
    import hashlib

    h = hashlib.sha256(f"{key}|multi-start/2|{','.join(DEFAULT_STARTS)}".encode())
    for name, u in sorted((torques or {}).items()):
        h.update(f"|{name}:".encode())
        h.update(np.ascontiguousarray(u, dtype=float).tobytes())
    return h.hexdigest()


#: The format of a start's cache entry (`StartMemo`): bump it whenever the transcription,
#: its options' meaning or an entry's content changes, so that no older solve is read back.
START_FORMAT = "start/1"


def digest(*parts: Any) -> str:
    """The sha256 of strings and arrays (each array's shape and float64 bytes)."""
    import hashlib

    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, str):
            h.update(f"|s{len(part)}:{part}".encode())
        else:
            a = np.ascontiguousarray(part, dtype="<f8")
            h.update(f"|a{a.shape}:".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def model_digest(model: mujoco.MjModel) -> str:
    """The sha256 of a compiled model's MJB bytes: everything the transcription reads of it."""
    import hashlib

    buf = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return hashlib.sha256(buf.tobytes()).hexdigest()


class StartMemo:
    """Each start's solve of a limit, kept in the content-keyed cache (kind "start"), so
    that no start is solved twice: `compare` after `bound` solves only its controllers'
    starts, `bound` after `compare` none, and a comparison after a `tune` (new controller
    torques, the same episodes) only the new controllers' starts.

    A start's key is the NLP's (`base`: the model, the grid, the solver and its options,
    START_FORMAT) and the start's own numbers to the bit (x0, the signals p, the torque
    bounds, its torques and nodes). The entry holds the optimum's torques to the bit
    (base64 of float64) and IPOPT's status, objective and iterations. A start read back is
    rolled out through the transcription as a solved one is, so it gives the same IAE to
    the last bit. A solve a signal cut short, or one IPOPT could not start, is not kept.
    """

    def __init__(self, cache: Any, base: str):
        """`cache`: a `solves.Cache` (or None: nothing kept); `base`: the NLP's key."""
        self.cache, self.base = cache, base
        #: Starts read back, and solved, by this memo.
        self.hits = 0
        self.solved = 0

    def key(self, x0: np.ndarray, p: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            u0: np.ndarray, nodes: np.ndarray | None,
            budget: int | None = None) -> str:  # fmt: skip
        """The content key of one start's solve (a budget is part of it: a solve stopped at
        one budget is not another budget's)."""
        rolled = "rolled" if nodes is None else "nodes"
        extra = () if budget is None else (f"budget {int(budget)}",)
        return digest(START_FORMAT, self.base, x0, p, lo, hi, u0, rolled,
                       np.zeros(0) if nodes is None else nodes, *extra)  # fmt: skip

    def solve(self, nlp: Transcription, x0: np.ndarray, p: np.ndarray, lo: Any, hi: Any,
              u0: np.ndarray, nodes: np.ndarray | None,
              budget: int | None = None) -> Solution:  # fmt: skip
        """`nlp.solve(x0, p, lo, hi, u0, nodes, budget)`, or its cached outcome rolled out."""
        import base64

        x0a = np.asarray(x0, dtype=float).reshape(-1)
        lo_a = np.broadcast_to(np.asarray(lo, dtype=float), (nlp.n_u,))
        hi_a = np.broadcast_to(np.asarray(hi, dtype=float), (nlp.n_u,))
        key = self.key(x0a, p, lo_a, hi_a, u0, nodes, budget)
        got = None if self.cache is None else self.cache.get("start", key)
        shape = (nlp.intervals, nlp.n_u)
        try:
            if got is not None:
                raw = base64.b64decode(str(got["u"]), validate=True)
                u = np.frombuffer(raw, dtype="<f8").astype(float).reshape(shape)
                status, success = str(got["status"]), bool(got["success"])
                iterations = int(got["iterations"])
                objective = math.nan if got["objective"] is None else float(got["objective"])
                if not (np.all(np.isfinite(u)) and np.all((lo_a <= u) & (u <= hi_a))):
                    raise ValueError("torques off their bounds")
                rolled, errors = nlp.roll(x0a, u, p)
                self.hits += 1
                iae = nlp.weight * float(np.abs(errors).sum())
                status, success = rollout_checked(status, success, iae, objective)
                return Solution(
                    u=u, nodes=rolled, errors=errors, iae=iae, objective=objective,
                    status=status, success=success, iterations=iterations, solve_s=0.0,
                    cached=True,
                )  # fmt: skip
        except (KeyError, TypeError, ValueError):  # a damaged entry: solved again
            pass
        sol = nlp.solve(x0a, p, lo_a, hi_a, u0, nodes, budget)
        self.solved += 1
        cut = interrupts.pending() or sol.status in ("User_Requested_Stop", "unknown")
        if self.cache is not None and not cut and not sol.status.startswith("error"):
            u_bytes = np.ascontiguousarray(sol.u, dtype="<f8").tobytes()
            self.cache.put("start", key, {
                "format": START_FORMAT, "u": base64.b64encode(u_bytes).decode(),
                "status": sol.status, "success": sol.success, "iterations": sol.iterations,
                "objective": sol.objective if math.isfinite(sol.objective) else None,
                "solve_s": sol.solve_s,
            })  # fmt: skip
        return sol


def solve_starts(memo: StartMemo, nlp: Transcription, x0: np.ndarray, p: np.ndarray,
                 lo: Any, hi: Any, runs: Iterable[tuple[Start, np.ndarray, np.ndarray | None]],
                 stopped: Callable[[], bool]) -> list[tuple[Start, Solution]]:  # fmt: skip
    """Each start's solve (`memo.solve`), in order, until `stopped()`: runs are (start,
    its torques (N, n_u), its nodes or None for the torques rolled out).

    The first start runs to convergence. Each later one is stopped at an iteration
    budget (START_BUDGET_FACTOR times the first's iterations, at least START_BUDGET_MIN),
    since a start far from the reference can wander for thousands of iterations, unless
    it is a feasible start (nodes None) whose own torques already track better than the
    best limit found so far: that one runs to convergence, so the limit is at most the
    IAE of every controller whose torques started it.
    """
    found: list[tuple[Start, Solution]] = []
    lo_a = np.broadcast_to(np.asarray(lo, dtype=float), (nlp.n_u,))
    hi_a = np.broadcast_to(np.asarray(hi, dtype=float), (nlp.n_u,))
    budget: int | None = None
    for start, u, nodes in runs:
        if stopped():
            break
        limit = budget  # None until the first start has run
        if limit is not None and nodes is None:
            ok = [f.iae for _, f in found if f.success and math.isfinite(f.iae)]
            _, errors = nlp.roll(x0, np.clip(np.asarray(u, dtype=float).reshape(
                nlp.intervals, nlp.n_u), lo_a, hi_a), p)  # fmt: skip
            if not ok or nlp.weight * float(np.abs(errors).sum()) < min(ok):
                limit = None
        sol = memo.solve(nlp, x0, p, lo, hi, u, nodes, limit)
        found.append((start, sol))
        if len(found) == 1:
            budget = max(START_BUDGET_MIN, START_BUDGET_FACTOR * max(sol.iterations, 0))
    return found


def grid_torques(u: np.ndarray, hold: int, intervals: int) -> np.ndarray | None:
    """A run's applied torques per tick (ticks, n) as held torques on the limit's grid
    (intervals, n): each interval's mean over its `hold` ticks; None for a run cut short."""
    a = np.asarray(u, dtype=float).reshape(len(u), -1)
    if len(a) < hold * intervals or not np.all(np.isfinite(a[: hold * intervals])):
        return None
    return a[: hold * intervals].reshape(intervals, hold, -1).mean(axis=1)


def _steps_per_interval(tree: rb.HingeTree, control_dt: float) -> int:
    m = round(control_dt / tree.timestep)
    if m < 1 or abs(m * tree.timestep - control_dt) > 1e-9 * control_dt:
        raise OptionError(
            f"control_dt {control_dt} s must be a whole number of timesteps ({tree.timestep} s)"
        )
    return m


#: The form of the rigid-body dynamics the limit differentiates (`rigid_body.ALGORITHMS`),
#: or "auto": for each arm, the lighter of CRBA and the articulated-body algorithm in each
#: hinge's frame (`dynamics_of`). Measured by scripts/bench_dynamics.py (docs/limit.md): on
#: the seven-link arm, whose frames are aligned with its axes, the Hessian of a segment's
#: Lagrangian is 48,860 instructions in the hinges' frames against CRBA's 110,827, and the
#: limit's solve faster at the same optimum; on a random arm whose frames are all turned,
#: 643,192 against CRBA's 522,809. Read when an interval function is built, and part of
#: the limit's cache keys.
DYNAMICS = "auto"

#: Whether the limit's derivatives are compiled to machine code (`optimal.compiled`):
#: "auto" where the NLP is large enough for the compiling to pay (COMPILE_FROM) and a C
#: compiler is found, "always" where one is found, "never". $ARM_CONTROL_COMPILE, where it
#: is set, overrides it (in every process: a pool's workers read it too). The compiled
#: solve gives the same bits as the interpreted one, so it is not part of the cache keys.
COMPILE = "auto"

#: "auto" compiles from this many instructions of casadi's virtual machine per evaluation of
#: the NLP (shooting segments x the instructions of one segment's function). Measured
#: (docs/limit.md): compiling the seven-link segment's own derivatives takes 20 to 31 CPU-s
#: and saves about 0.35 ms of every segment's Hessian and Jacobian at each of some 35 to 50
#: IPOPT iterations (casadi's: 35 to 67 s and 1.3 ms), so it pays from about 1,500 segments
#: (1.5 s); the seven-link segment is 2,100 instructions. On two links over 10 s (1,000
#: segments of 1,300) it saves about 2 CPU-s for 6.6 of compiling, so it does not.
COMPILE_FROM = 3_000_000

#: How IPOPT's first and second derivatives are formed: "segments", each shooting
#: segment's constraint Jacobian and Lagrangian Hessian derived in SX once
#: (`segment_derivatives`) and placed into the NLP's sparse matrices by index
#: (`Transcription.segment_derivative_functions`); "casadi", casadi's own automatic
#: differentiation through the map of segments; "auto", segments from three hinges on.
#: Measured (docs/limit.md, "The segments' own derivatives"): on seven links, whose
#: segments are one physics step, the solve over 0.2 s takes 3.6 CPU-s against 11.8 at
#: the same iterations (the Hessian 1.9 against 7.1, the Jacobian 0.8 against 3.5:
#: casadi's reverse-then-forward passes over the map cost several times the SX Hessian's
#: own instructions); on two links over 10 s (segments of ten steps) 7.9 against 7.7, and
#: on one hinge as much, so those keep casadi's, and their limits the same bits. The
#: optimum moves by rounding only (4e-12 relative on two links), so the form is part of
#: the cache keys.
DERIVATIVES = "auto"


def derivatives_of(n: int) -> str:
    """The form of the limit's derivatives on n hinges (`DERIVATIVES`)."""
    if DERIVATIVES not in ("auto", "segments", "casadi"):
        raise OptionError(f"bound_n.DERIVATIVES must be auto, segments or casadi, "
                          f"got {DERIVATIVES!r}")  # fmt: skip
    if DERIVATIVES != "auto":
        return DERIVATIVES
    return "segments" if n >= 3 else "casadi"


def segment_derivatives(segment: ca.Function) -> tuple[ca.Function, ca.Function]:
    """One segment's derivatives as SX Functions of its own inputs, z = (x, u):

    - (x, u, p) -> vec of d(x_next, e)/dz, dense ((nx + ne) x (nx + nu));
    - (x, u, p, l_x, l_e) -> vec of the Hessian over z of -l_x . x_next + l_e . e, dense:
      the segment's share of the Lagrangian of the constraints x_next' - x_next = 0 and
      e - a + b = 0 (the rest is linear, the objective too).
    """
    x, u, p = segment.sx_in()
    x_next, e = segment.call([x, u, p])
    z = ca.vertcat(x, u)
    jac = ca.densify(ca.jacobian(ca.vertcat(x_next, e), z))
    lx, le = ca.SX.sym("l_x", x_next.numel()), ca.SX.sym("l_e", e.numel())
    hess = ca.densify(ca.hessian(-ca.dot(lx, x_next) + ca.dot(le, e), z)[0])
    return (ca.Function(f"{segment.name()}_jac", [x, u, p], [ca.vec(jac)]),
            ca.Function(f"{segment.name()}_hess", [x, u, p, lx, le], [ca.vec(hess)]))  # fmt: skip


def _sparse(rows: np.ndarray, cols: np.ndarray, values: Any, shape: tuple[int, int]) -> Any:
    """The MX matrix of these entries (no two at one place), casadi's column-major order."""
    order = np.lexsort((rows, cols))
    sp = ca.Sparsity.triplet(shape[0], shape[1], rows[order].tolist(), cols[order].tolist())
    if sp.nnz() != len(rows):
        raise AssertionError("two entries at one place")  # a defect of the index arithmetic
    return ca.MX(sp, values[order.tolist()])


#: The forms "auto" chooses between.
AUTO_FORMS = ("crba", "aba_local")


def dynamics_of(tree: rb.HingeTree) -> str:
    """The form the limit differentiates on this arm: `DYNAMICS`, or where it is "auto" the
    one of AUTO_FORMS whose Euler step has the fewest casadi instructions (the step's size
    ranks the forms as their Lagrangian Hessians do on every arm benched: two links, seven
    links and a turned three-link arm), the first on a tie."""
    if DYNAMICS != "auto":
        return DYNAMICS
    sizes = [rb.step_function(tree, algorithm=a).n_instructions() for a in AUTO_FORMS]
    return AUTO_FORMS[sizes.index(min(sizes))]


def interval_function(tree: rb.HingeTree, steps: int, every: int = 1,
                      algorithm: str | None = None) -> ca.Function:  # fmt: skip
    """(x, u, p) -> (x_next, e): one grid interval of `steps` Euler steps with u held.

    x = (q, v) (2n,) at the interval's start, u (n,) N m, p = [vec(r); vec(d)] with r
    (n, steps) the reference at the start of each physics step and d (n, steps) the
    disturbance torque of each physics step (MuJoCo's `qfrc_applied`, added to the motors'
    torque); e = vec of (n, steps / every), q - r before every `every`-th step (the control
    clock's ticks, where the loop measures), joint by joint within a tick. `algorithm` is
    the dynamics' form (default: `dynamics_of(tree)`).
    """
    form = dynamics_of(tree) if algorithm is None else algorithm
    n = tree.n
    x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
    p = ca.SX.sym("p", 2 * n * steps)
    r, d = ca.reshape(p[: n * steps], n, steps), ca.reshape(p[n * steps :], n, steps)
    q, v = x[:n], x[n:]
    errors = []
    for k in range(steps):
        if k % every == 0:
            errors.append(q - r[:, k])
        q, v = rb.euler_step(tree, q, v, u + d[:, k], algorithm=form)
    return ca.Function("interval", [x, u, p], [ca.vertcat(q, v), ca.vec(ca.horzcat(*errors))])


class Shooting:
    """The segments of the horizon: `first`'s interval function on segments 0 .. cut - 1
    and `after`'s (another arm: a payload) from `cut` on; one function if `after` is None.

    Both map (x, u, p) -> (x_next, e) as `interval_function`'s, p being the segment's
    column of known signals (and, for the single hinge, the arm's constants).
    """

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

    def map(self, xs: Any, held: Any, p: Any) -> tuple[Any, Any]:
        """(x_next, e) of every segment shot from its own node xs[:, j], p (np, segments)."""
        outs = [
            f.map(hi - lo, "serial")(xs[:, lo:hi], held[:, lo:hi], p[:, lo:hi])
            for f, lo, hi in self._parts()
        ]
        return ca.horzcat(*[o[0] for o in outs]), ca.horzcat(*[o[1] for o in outs])

    def roll(self, x0: Any, held: Any, p: Any) -> tuple[np.ndarray, np.ndarray]:
        """The nodes after each segment (nx, segments) and the errors (ne, segments),
        rolled out from x0 (numbers): each segment starts where the one before ended."""
        xs, es, x = [], [], x0
        for f, lo, hi in self._parts():
            xk, ek = f.mapaccum(hi - lo)(x, held[:, lo:hi], p[:, lo:hi])
            xs.append(np.asarray(xk))
            es.append(np.asarray(ek))
            x = xs[-1][:, -1]
        return np.hstack(xs), np.hstack(es)


@dataclass(frozen=True)
class Solution:
    """One solve of a `Transcription` from one start.

    Attributes:
        u: (N, n_u) the held torques, N m, clipped into their bounds.
        nodes: (nx, segments + 1) the shooting nodes at the optimum.
        errors: (ne, segments) e of `u` rolled out from the start through the transcription.
        iae: weight x sum |errors|, rad s: the IAE of u (whether or not IPOPT converged).
        objective: weight x the NLP's objective, rad s (above iae by IPOPT's tolerance).
        status: IPOPT's return status ("error: ..." where it could not start).
        success: whether IPOPT converged.
        iterations: IPOPT's iteration count.
        solve_s: wall time of the solve, s.
    """

    u: np.ndarray
    nodes: np.ndarray
    errors: np.ndarray
    iae: float
    objective: float
    status: str
    success: bool
    iterations: int
    solve_s: float
    cached: bool = False


class Transcription:
    """A limit's NLP, built once and solved from any start and on any parameters.

    Direct multiple shooting over the decision vector w, interval by interval:
    w = [x_j (nx, per segment of the interval); u_j (n_u); a_j; b_j] for each grid interval
    j, then the last node, where e = a - b with a, b >= 0 splits each measured error into
    its positive and negative parts (at the optimum one of them is zero, so a + b = |e|):

        min  sum (a + b)
        s.t. x_{s+1} = F(x_s, u_j, p_s),  x_0 fixed,  e(x_s, u_j, p_s) = a_s - b_s,
             a, b >= 0,  u_lo <= u_j <= u_hi.

    The split form has the same optimum as s >= |e| with two inequalities, with equalities
    and simple bounds only, and took 25 to 30% less CPU time on the single hinge. Keeping
    each interval's variables together keeps the KKT matrix banded. The objective is the
    plain sum, not times the measuring interval: the barrier leaves the zero slack of each
    pair at about mu / (its bound multiplier), and a factor 1e-3 would make those
    multipliers 1000 times smaller and the slacks, so the IAE's error, 1000 times larger.

    Args:
        shooting: the segments' interval functions.
        n_u: torques per interval.
        intervals: grid intervals N (each `nodes` segments, its torque held over them).
        nodes: shooting nodes per interval.
        weight: s, the time each measured error stands for (the IAE is weight sum |e|).
        options: IPOPT's options (without the "ipopt." prefix).
        expand: expand the NLP into one SX graph (casadi's `expand`).
        solver: "ipopt" or "fatrop".
        compile: IPOPT evaluates the Hessian and the constraint Jacobian (and, with
            casadi's derivatives, the gradient) compiled to machine code
            (`optimal.compiled`; ignored without a C compiler or with `expand`): the same
            bits, faster on a large NLP, after a compile of seconds to a minute when the
            solver is built.
        derivatives: "segments" or "casadi" (`DERIVATIVES`; casadi's with `expand` or
            fatrop).
    """

    def __init__(self, shooting: Shooting, n_u: int, intervals: int, nodes: int, weight: float,
                 options: dict[str, Any], expand: bool, solver: str = "ipopt",
                 compile: bool = False, derivatives: str = "casadi"):  # fmt: skip
        f = shooting.first
        self.shooting, self.n_u, self.intervals, self.nodes = shooting, n_u, intervals, nodes
        self.weight = weight
        self.nx, self.ne, self.np = f.size1_in(0), f.size1_out(1), f.size1_in(2)
        c, nx, ne, segs = nodes, self.nx, self.ne, intervals * nodes
        self.segments = segs
        self.rows = rows = c * nx + n_u + 2 * c * ne
        w = ca.MX.sym("w", rows * intervals + nx)
        p = ca.MX.sym("p", self.np * segs)
        block = ca.reshape(w[: rows * intervals], rows, intervals)
        xs = ca.reshape(block[: c * nx, :], nx, segs)
        us = block[c * nx : c * nx + n_u, :]
        a = ca.reshape(block[c * nx + n_u : c * nx + n_u + c * ne, :], ne, segs)
        b = ca.reshape(block[c * nx + n_u + c * ne :, :], ne, segs)
        x_next = ca.horzcat(xs[:, 1:], w[rows * intervals :])
        held = us if c == 1 else ca.kron(us, ca.DM.ones(1, c))
        ps = ca.reshape(p, self.np, segs)
        # Each segment's node, torque and signals (nx, nu, np by segments), for its derivatives.
        self._segment_inputs = (xs, held, ps)
        fx, fe = shooting.map(xs, held, ps)
        # x_next - F: the gap-closing form fatrop's structure detection reads.
        g = ca.vec(ca.vertcat(x_next - fx, fe - a + b))
        objective = ca.sum1(ca.sum2(a + b))
        # A signal stops IPOPT at its next iteration (see `interrupts`); the callback is
        # kept with the solver, as casadi holds no Python reference to it.
        self._stop = interrupts.ipopt_stop(int(w.numel()), int(g.numel()), int(p.numel()))
        self._nlp = {"x": w, "p": p, "f": objective, "g": g}
        self._options, self._expand, self._solver_name = options, bool(expand), solver
        self._compile = bool(compile) and not expand and solver == "ipopt"
        if derivatives not in ("segments", "casadi"):
            raise OptionError(f"derivatives must be segments or casadi, got {derivatives!r}")
        self.derivatives = "casadi" if expand or solver != "ipopt" else derivatives
        #: whether the solver's derivatives were compiled, once it is built.
        self.compiled = False
        self._solver: Any = None
        #: s, the wall time of building the solver (its derivatives), once it is built.
        self.build_s = 0.0
        self.sizes = {"variables": int(w.numel()), "constraints": int(g.numel())}

    @property
    def solver(self) -> Any:
        """casadi's nlpsol, built on first use: deriving the Hessian is the costly part of
        the build (seconds on seven links), and a limit whose starts all come from the cache
        (`StartMemo`) only rolls its torques out."""
        if self._solver is None:
            t0 = time.perf_counter()
            nlp, ng = self._nlp, int(self._nlp["g"].numel())
            solves.one_blas_thread()
            # lam_p (the multipliers' sensitivity to p, an extra pass over 20,000 p on the
            # single hinge) is never read.
            common = {"print_time": False, "error_on_fail": False, "expand": self._expand,
                      "calc_lam_p": False}  # fmt: skip
            if self._solver_name == "fatrop":  # measured against IPOPT only (bench_bound_n)
                fatrop = {"print_level": 0, "tol": self._options.get("tol", 1e-8)}
                self._solver = ca.nlpsol("limit", "fatrop", nlp, {
                    **common, "structure_detection": "auto", "fatrop": fatrop,
                    "equality": [True] * ng})  # fmt: skip
            else:
                opts = {"ipopt": self._options, **common, **self._stop}
                cc = compiled.compiler() if self._compile else None
                if cc is not None:
                    try:
                        opts |= compiled.derivatives(
                            _compiled_derivatives, self.shooting, self.n_u, self.intervals,
                            self.nodes, self.weight, self.derivatives, cc,
                        )  # fmt: skip
                        self.compiled = True
                    except RuntimeError as exc:  # the compiler failed: interpreted instead
                        warnings.warn(f"the limit's derivatives were not compiled ({_last(exc)}); "
                                      "solving them interpreted", stacklevel=2)  # fmt: skip
                if not self.compiled and self.derivatives == "segments":
                    opts |= self.segment_derivative_functions()
                self._solver = ca.nlpsol("limit", "ipopt", nlp, opts)
            self.build_s = time.perf_counter() - t0
        return self._solver

    def segment_derivative_functions(
        self, jit: Callable[[ca.Function], ca.Function] | None = None
    ) -> dict[str, ca.Function]:
        """nlpsol's `jac_g` and `hess_lag` from each segment's own derivatives
        (`segment_derivatives`, each passed through `jit` where given), mapped over the
        segments and placed by index: segment s of interval j, node k, has x_s at
        w[j rows + k nx ...], u_j at w[j rows + c nx ...], its slacks after, and its
        constraints at g[s (nx + ne) ...]. The u-u blocks of an interval's c segments are
        summed."""
        c, nx, ne, nu = self.nodes, self.nx, self.ne, self.n_u
        segs, rows, nz = self.segments, self.rows, self.nx + self.n_u
        w, p, g = self._nlp["x"], self._nlp["p"], self._nlp["g"]
        n_w, n_g = int(w.numel()), int(g.numel())
        xs, held, ps = self._segment_inputs
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        lam = ca.reshape(lam_g, nx + ne, segs)
        jacs, hessians = [], []
        for f, lo, hi in self.shooting._parts():
            jac_f, hess_f = segment_derivatives(f)
            if jit is not None:
                jac_f, hess_f = jit(jac_f), jit(hess_f)
            cols = (xs[:, lo:hi], held[:, lo:hi], ps[:, lo:hi])
            jacs.append(jac_f.map(hi - lo, "serial")(*cols))
            hessians.append(hess_f.map(hi - lo, "serial")(*cols, lam[:nx, lo:hi], lam[nx:, lo:hi]))
        s = np.arange(segs)
        j, k = s // c, s % c
        x_at = j[:, None] * rows + k[:, None] * nx + np.arange(nx)  # (segs, nx)
        z_at = np.hstack([x_at, j[:, None] * rows + c * nx + np.arange(nu)])  # (segs, nz)
        next_at = np.where(k < c - 1, j * rows + (k + 1) * nx, (j + 1) * rows)  # x_{s+1}
        a_at = j[:, None] * rows + c * nx + nu + k[:, None] * ne + np.arange(ne)
        g_at = s * (nx + ne)
        # The Jacobian: rows x_next' - F (-dF/dz, and +1 at x_{s+1}), rows e - a + b (de/dz,
        # -1 at a_s, +1 at b_s). The segment's dense block, entry (r, q) at vec index
        # q (nx + ne) + r, taken row by row.
        r, q = np.meshgrid(np.arange(nx + ne), np.arange(nz), indexing="ij")
        sign = ca.DM(np.where(r < nx, -1.0, 1.0).reshape(-1))
        dense = ca.horzcat(*jacs)[(q * (nx + ne) + r).reshape(-1).tolist(), :]
        ones_x, ones_e = ca.DM.ones(segs * nx), ca.DM.ones(segs * ne)
        jac = _sparse(
            np.concatenate([(g_at[:, None] + r.reshape(-1)).reshape(-1),
                            (g_at[:, None] + np.arange(nx)).reshape(-1),
                            (g_at[:, None] + nx + np.arange(ne)).reshape(-1),
                            (g_at[:, None] + nx + np.arange(ne)).reshape(-1)]),
            np.concatenate([z_at[:, q.reshape(-1)].reshape(-1),
                            (next_at[:, None] + np.arange(nx)).reshape(-1),
                            a_at.reshape(-1), (a_at + c * ne).reshape(-1)]),
            ca.vertcat(ca.vec(dense * ca.repmat(sign, 1, segs)), ones_x, -ones_e, ones_e),
            (n_g, n_w),
        )  # fmt: skip
        # The Hessian's upper triangle: the segment's dense block over z_at (increasing in
        # w), entry (hr, hq) at vec index hq nz + hr, hr <= hq.
        hq, hr = np.meshgrid(np.arange(nz), np.arange(nz), indexing="ij")
        upper = (hr <= hq).reshape(-1)
        h_rows = z_at[:, hr.reshape(-1)[upper]].reshape(-1)
        h_cols = z_at[:, hq.reshape(-1)[upper]].reshape(-1)
        values = ca.vec(ca.horzcat(*hessians)[(hq * nz + hr).reshape(-1)[upper].tolist(), :])
        place = h_rows.astype(np.int64) * n_w + h_cols
        unique, where = np.unique(place, return_inverse=True)
        if len(unique) < len(place):  # the c segments of an interval share its u
            summed = ca.Sparsity.triplet(len(unique), len(place), where.tolist(),
                                         list(range(len(place))))  # fmt: skip
            values = ca.mtimes(ca.DM(summed, 1.0), values)
        else:
            values = values[np.argsort(where).tolist()]
        hess = _sparse(unique // n_w, unique % n_w, values, (n_w, n_w))
        return {
            "jac_g": ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [hess],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }  # fmt: skip

    def held(self, u: np.ndarray) -> np.ndarray:
        """(n_u, segments): each interval's torque on each of its segments."""
        return np.repeat(np.asarray(u, dtype=float).reshape(self.intervals, self.n_u),
                         self.nodes, axis=0).T  # fmt: skip

    def roll(self, x0: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u (N, n_u) rolled out from x0: the nodes (nx, segments + 1) and the errors
        (ne, segments)."""
        xs, es = self.shooting.roll(x0, self.held(u), p)
        return np.column_stack([x0, xs]), es

    def start(self, x0: np.ndarray, p: np.ndarray, u0: np.ndarray,
              nodes: np.ndarray | None) -> np.ndarray:  # fmt: skip
        """w0 of the torques u0 (N, n_u): at the nodes given (nx, segments + 1; each
        segment is shot from its own node, so they need not be a trajectory), else at u0
        rolled out; the slacks a little inside their bounds, with a - b = e."""
        if nodes is None:
            nodes, error = self.roll(x0, u0, p)
        else:
            nodes = np.asarray(nodes, dtype=float).reshape(self.nx, self.segments + 1).copy()
            nodes[:, 0] = x0
            error = np.asarray(self.shooting.map(nodes[:, :-1], self.held(u0), p)[1])
        pos, neg = np.maximum(error, 0.0) + 1e-4, np.maximum(-error, 0.0) + 1e-4
        c, n = self.nodes, self.intervals

        def per_interval(a: np.ndarray) -> np.ndarray:  # (k, segments) -> (c k, N)
            return a.T.reshape(n, -1).T

        block = np.vstack([per_interval(nodes[:, :-1]), u0.reshape(n, self.n_u).T,
                           per_interval(pos), per_interval(neg)])  # fmt: skip
        assert block.shape == (self.rows, n) and c >= 1
        return np.r_[block.T.reshape(-1), nodes[:, -1]]

    def bang_bang(self, x0: npt.ArrayLike, p: np.ndarray, u_lo: npt.ArrayLike,
                  u_hi: npt.ArrayLike, r: np.ndarray, r_dot: np.ndarray,
                  rate: float = BANG_BANG_RATE) -> np.ndarray:  # fmt: skip
        """The torques (N, n_u) of a bang-bang feedback law run on the transcription: at
        each interval's start, each motor at its upper limit where the sliding variable
        sigma = rate (q - r) + (v - r') is below zero, else at its lower one, held over the
        interval. A feasible start far from the reference's inverse dynamics.

        Args:
            x0: (nx,) the start, (q, v).
            p: (np, segments) the signals.
            u_lo, u_hi: (n_u,) the limits, N m.
            r, r_dot: (N, n_u) the reference and its rate at each interval's start.
            rate: 1/s, the sliding surface's slope.
        """
        n = self.n_u
        lo = np.broadcast_to(np.asarray(u_lo, dtype=float), (n,))
        hi = np.broadcast_to(np.asarray(u_hi, dtype=float), (n,))
        x = np.asarray(x0, dtype=float).reshape(-1)
        us = np.empty((self.intervals, n))
        parts = self.shooting._parts()
        for k in range(self.intervals):
            sigma = rate * (x[:n] - r[k]) + (x[n : 2 * n] - r_dot[k])
            us[k] = np.where(sigma > 0, lo, hi)
            for seg in range(k * self.nodes, (k + 1) * self.nodes):
                f = next(f for f, a, b in parts if a <= seg < b)
                x = np.asarray(f(x, us[k], p[:, seg])[0]).reshape(-1)
        return us

    def solve(self, x0: npt.ArrayLike, p: np.ndarray, u_lo: npt.ArrayLike, u_hi: npt.ArrayLike,
              u0: npt.ArrayLike, nodes: np.ndarray | None = None,
              budget: int | None = None) -> Solution:  # fmt: skip
        """Solve from the torques u0 (N, n_u), clipped into [u_lo, u_hi] (each (n_u,)), and
        the nodes given (default: u0 rolled out), with the signals p (np, segments).

        A solve IPOPT could not start is returned with status "error: ...", its start as
        the solution. Call inside `interrupts.held()`: a signal stops IPOPT at its next
        iteration, and is raised when the block ends. `budget`: IPOPT is stopped after this
        many iterations (IPOPT only), and the solve returns BUDGET_STATUS, not converged,
        with its last iterate's torques rolled out.
        """
        x0a = np.asarray(x0, dtype=float).reshape(-1)
        lo = np.broadcast_to(np.asarray(u_lo, dtype=float), (self.n_u,))
        hi = np.broadcast_to(np.asarray(u_hi, dtype=float), (self.n_u,))
        ua = np.clip(np.asarray(u0, dtype=float).reshape(self.intervals, self.n_u), lo, hi)
        w0 = self.start(x0a, p, ua, nodes)
        c, nx, ne, n = self.nodes, self.nx, self.ne, self.intervals
        inf = np.inf
        lbw = np.tile(np.r_[np.full(c * nx, -inf), lo, np.zeros(2 * c * ne)], n)
        ubw = np.tile(np.r_[np.full(c * nx, inf), hi, np.full(2 * c * ne, inf)], n)
        lbw, ubw = np.r_[lbw, np.full(nx, -inf)], np.r_[ubw, np.full(nx, inf)]
        lbw[:nx] = ubw[:nx] = x0a  # IPOPT removes fixed variables from the problem.
        g0 = np.zeros(n * c * (nx + ne))
        solver = self.solver  # built here on first use: not part of the solve's time
        stop = self._stop["iteration_callback"]
        stop.arm(budget)
        t0 = time.perf_counter()
        try:
            sol = solver(x0=w0, p=ca.vec(p), lbx=lbw, ubx=ubw, lbg=g0, ubg=g0)
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            if status == "User_Requested_Stop" and stop.stopped_at_budget():
                status = BUDGET_STATUS
            ok, w = bool(stats.get("success", False)), np.asarray(sol["x"]).reshape(-1)
            if "return_status" not in stats:  # fatrop: 0 is success
                ok = ok or stats.get("return_status", 0) == 0
            objective = float(sol["f"]) * self.weight
            iterations = int(stats.get("iter_count", -1))
        except RuntimeError as exc:  # casadi raises where IPOPT could not even start.
            status = f"error: {str(exc).strip().splitlines()[-1]}"
            ok, w, objective, iterations = False, w0, math.nan, 0
        solve_s = time.perf_counter() - t0
        block = w[: self.rows * n].reshape(n, self.rows).T
        # Within the bounds to the last bit, as MuJoCo's ctrl clamp will hold them.
        u = np.clip(block[c * nx : c * nx + self.n_u, :].T, lo, hi)
        nodes_opt = np.column_stack([block[: c * nx, :].T.reshape(-1, nx).T, w[self.rows * n :]])
        _, errors = self.roll(x0a, u, p)
        iae = self.weight * float(np.abs(errors).sum())
        status, ok = rollout_checked(status, ok, iae, objective)
        return Solution(
            u=u, nodes=nodes_opt, errors=errors, iae=iae, objective=objective, status=status,
            success=ok, iterations=iterations, solve_s=solve_s,
        )  # fmt: skip


def compiles(segments: int, segment: ca.Function) -> bool:
    """Whether a limit of `segments` shooting segments of this function is compiled: by
    $ARM_CONTROL_COMPILE where it is set, else by `COMPILE` (with `COMPILE_FROM`), a C
    compiler permitting."""
    named = os.environ.get(compiled.MODE_ENV)
    mode = named or COMPILE
    if mode not in ("auto", "always", "never"):
        what = f"${compiled.MODE_ENV}" if named else "bound_n.COMPILE"
        raise OptionError(f"{what} must be auto, always or never, got {mode!r}")
    work = segments * segment.n_instructions()
    return mode == "always" or (mode == "auto" and work >= COMPILE_FROM)


def _last(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[-1] if lines else type(exc).__name__


#: The NLP functions of casadi's own derivatives that the solver evaluates, and the nlpsol
#: options that take them.
_NLP_DERIVATIVES = {"nlp_hess_l": "hess_lag", "nlp_jac_g": "jac_g", "nlp_grad_f": "grad_f"}


def _compiled_derivatives(shooting: Shooting, n_u: int, intervals: int, nodes: int,
                          weight: float, derivatives: str, cc: str) -> dict[str, str]:  # fmt: skip
    """In `compiled.derivatives`'s worker: the nlpsol options of the derivatives of the
    `Transcription` of these arguments, serialized, their segments compiled by `cc`."""

    def jit(f: ca.Function) -> ca.Function:
        return compiled.jitted(f, cc)

    if derivatives == "segments":
        built = Transcription(shooting, n_u, intervals, nodes, weight, {}, expand=False,
                              derivatives="segments").segment_derivative_functions(jit)  # fmt: skip
        return {name: f.serialize() for name, f in built.items()}
    after = None if shooting.after is None else jit(shooting.after)
    jitted = Shooting(jit(shooting.first), shooting.segments, after, shooting.cut)
    nlp = Transcription(jitted, n_u, intervals, nodes, weight, {}, expand=False)._nlp
    solver = ca.nlpsol("derivatives", "ipopt", nlp, {"print_time": False, "calc_lam_p": False})
    return {option: solver.get_function(name).serialize()
            for name, option in _NLP_DERIVATIVES.items()}  # fmt: skip


def _columns(a: np.ndarray, segments: int) -> np.ndarray:
    """A signal (T, n) over the physics steps as one column per segment, each the vec
    (column-major, joint fastest) of its (n, T / segments) block."""
    return np.ascontiguousarray(a).reshape(segments, -1).T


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
    starts: Sequence[Start] | None = None,
    solver: str = "ipopt",
    cache: Any = None,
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
        ipopt_options: passed to IPOPT over the defaults (IPOPT_OPTIONS, tol 1e-10).
        starts: solve from each of these (the NLP built once) and keep the best
            (`pick`); u_guess and x_guess are then ignored.
        solver: "ipopt", or "fatrop" (casadi's structure-exploiting interior point, the
            stage structure detected from the layout; measured, not the default: see
            docs/limit.md). A signal stops fatrop only when it returns.
        cache: a `solves.Cache` that keeps each start's solve (`StartMemo`): a start solved
            before, on the same model, grid, signals and options, is read back, not solved.

    Returns:
        The optimum, with IPOPT's status and every start's outcome.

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
    # Segment j's column of p: the reference and the disturbance over its physics steps.
    t_steps = np.arange(intervals * steps) * h
    p = np.vstack([_columns(reference(t_steps), segments),
                   _columns(_disturbance_at(disturbance, t_steps, n), segments)])  # fmt: skip
    # One form for the arm, before and after its payload, and the one its cache keys name.
    form = dynamics_of(tree)
    segment = Shooting(interval_function(tree, seg_steps, m, form), segments)
    if payload is not None:
        k, after = payload
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= intervals:
            raise OptionError(f"the payload's interval must be 0 .. {intervals}, got {k!r}")
        tree_after = rb.hinge_tree(after)
        if tree_after.joints != tree.joints or tree_after.timestep != tree.timestep:
            raise ModelError("the payload's model must be the same hinge tree and timestep")
        after_segment = interval_function(tree_after, seg_steps, m, form)
        segment = Shooting(segment.first, segments, after_segment, k * c)
    options: dict[str, Any] = {**IPOPT_OPTIONS, "tol": 1e-10}
    for key, value in (ipopt_options or {}).items():
        options[key.removeprefix("ipopt.")] = value
    nx = 2 * n
    runs: list[Start] = list(starts or ())
    if not runs:
        u0 = np.zeros((intervals, n)) if u_guess is None else np.asarray(u_guess, dtype=float)
        xg = None if x_guess is None else np.asarray(x_guess, dtype=float)
        runs = [Start("given" if u_guess is not None else "zero", u0, xg)]
    for s in runs:
        if s.u is not None and np.shape(s.u) != (intervals, n):
            raise OptionError(f"u_guess must have shape ({intervals}, {n}), got {np.shape(s.u)}")
    # Raised as KeyboardInterrupt (the CLI's Terminated for SIGTERM) once IPOPT returned,
    # at the latest after the start that was running.
    with interrupts.held() as stopped:
        nlp = Transcription(segment, n, intervals, c, m * h, options, expand, solver,
                            compiles(segments, segment.first), derivatives_of(n))  # fmt: skip
        build_s = time.perf_counter() - t_build
        x0 = np.concatenate([q0a, v0a])
        after_digest = "none" if payload is None else f"{payload[0]}:{model_digest(payload[1])}"
        base = digest(
            "n hinges",
            model_digest(model),
            after_digest,
            repr((intervals, steps, c, m, h, bool(expand), solver, sorted(options.items()))),
            f"dynamics {form}",
            # casadi's derivatives keep the keys they had (one hinge's limits, unchanged).
            *(() if nlp.derivatives == "casadi" else (f"derivatives {nlp.derivatives}",)),
        )
        memo = StartMemo(cache, base)

        def prepared() -> Iterator[tuple[Start, np.ndarray, np.ndarray | None]]:
            for s in runs:  # each start's torques, computed only when it is its turn
                nodes, u = None, s.u
                if s.nodes is not None:
                    nodes = np.asarray(s.nodes, dtype=float).reshape(segments + 1, nx).T
                if u is None:  # the bang-bang law, on the reference and its rate (numeric)
                    t_nodes, dt = np.arange(intervals) * control_dt, 1e-6
                    r_dot = (reference(t_nodes + dt) - reference(t_nodes - dt)) / (2 * dt)
                    u = nlp.bang_bang(x0, p, tree.tau_min, tree.tau_max, reference(t_nodes),
                                      r_dot)  # fmt: skip
                yield s, np.asarray(u, dtype=float), nodes

        found = solve_starts(memo, nlp, x0, p, tree.tau_min, tree.tau_max, prepared(), stopped)
    if not found:  # stopped before a start ran, in a thread (`request_stop`) or a nested block
        raise KeyboardInterrupt
    best = pick(found)[1]
    e = best.errors.reshape(n, -1, order="F")
    per_joint = m * h * np.abs(e).sum(axis=1)
    return BoundN(
        iae=float(per_joint.sum()),
        iae_per_joint=per_joint,
        ise_per_joint=m * h * (e**2).sum(axis=1),
        objective=best.objective,
        u=best.u,
        q_nodes=best.nodes[:, ::c].T[:, :n],
        status=best.status,
        success=best.success,
        iterations=best.iterations,
        solve_s=sum(f.solve_s for _, f in found),
        build_s=build_s + nlp.build_s,
        sizes=nlp.sizes
        | {
            "intervals": intervals,
            "steps_per_interval": steps,
            "nodes_per_interval": c,
        },  # fmt: skip
        starts=tuple(start_records(found)),
        compiled=nlp.compiled,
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


def grid_of(scenario: Any, grid_dt: float | None = None) -> float:
    """The limit's grid, s: grid_dt, or DEFAULT_GRID_DT rounded to a multiple of the
    scenario's control_dt."""
    dt = scenario.run.control_dt
    return float(grid_dt) if grid_dt is not None else dt * max(1, round(DEFAULT_GRID_DT / dt))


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
            "message": ROLLOUT_MESSAGE if r.status == ROLLOUT_STATUS else r.status,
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
            **starts_dict(r.starts),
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
    scenario: Any, grid_dt: float | None = None, *, warm_start: bool = True,
    torques: dict[str, np.ndarray] | None = None, cache: Any = None,
) -> ScenarioBound:  # fmt: skip
    """Solve the limit of a scenario on its n-hinge MuJoCo arm, and replay it through the
    project's closed loop: `of_arms` of the scenario's own arm."""
    from arm_control.closed_loop.arms import Arms

    return of_arms(scenario, Arms.of(scenario), grid_dt, warm_start=warm_start,
                   torques=torques, cache=cache)  # fmt: skip


def of_arms(
    scenario: Any, arms: Any, grid_dt: float | None = None, *, warm_start: bool = True,
    torques: dict[str, np.ndarray] | None = None, cache: Any = None,
) -> ScenarioBound:  # fmt: skip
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
        warm_start: solve from every start: the reference's inverse dynamics with the
            nodes on the reference, the bang-bang law (`Transcription.bang_bang`) and each
            controller's torques of `torques`, and keep the best (else from zero torque
            rolled out, alone).
        torques: controller name -> its applied torques on this grid (N, n), each a start
            (`grid_torques`).
        cache: a `solves.Cache` keeping each start's solve (`StartMemo`), or None.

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
        return solves.isolated(of_arms_here, scenario, arms, grid_dt, warm_start, torques, cache)  # type: ignore[no-any-return]
    return of_arms_here(scenario, arms, grid_dt, warm_start, torques, cache)


def of_arms_here(
    scenario: Any, arms: Any, grid_dt: float, warm_start: bool,
    torques: dict[str, np.ndarray] | None = None, cache: Any = None,
) -> ScenarioBound:  # fmt: skip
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

    def disturbances(t: np.ndarray) -> np.ndarray:
        out = np.zeros((len(t), n))
        for d in arms.disturbances[0]:  # summed as `arms.plan` sums them
            out += disturbance_mod.torque(d, t, n)
        return out

    tau = Signal(disturbances, n) if p.tau is not None else None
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
    starts = None
    if warm_start:
        u_guess, x_guess = reference_start(
            model, lambda t: reference_mod.evaluate(spec, t, n), tau, intervals, grid_dt
        )
        starts = [Start("reference", u_guess, x_guess), Start("bang-bang", None),
                  *controller_starts(torques)]  # fmt: skip
    res = solve(
        model, ref, horizon=horizon, control_dt=grid_dt, q0=q0, v0=v0,
        disturbance=tau, measure_every=every, payload=payload, starts=starts, cache=cache,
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
        bar its file paths, with its MJCF's content; bar its [controller] gains too, which
        the limit never reads: a `tune` that writes them keeps the cached limits, and the
        controllers' starts have keys of their own, `summary_key`), the arm's numbers and
        the grid."""
        import hashlib
        import json

        a = self.arms
        content = self.scenario.content()
        content.pop("controller", None)
        text = json.dumps(
            {
                "format": "bound_n/5",
                "scenario": content,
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

    def summary_key(self, torques: dict[str, np.ndarray] | None = None) -> str:
        """The content key of `summary(torques)`: the problem's and its starts'."""
        return starts_key(self.key(), torques)

    def summary(
        self, torques: dict[str, np.ndarray] | None = None, cache: Any = None
    ) -> dict[str, Any]:
        """Solve it from every start (`of_arms`, with the controllers' `torques`, each
        start kept in `cache`): the keys of `bound.bound_summary` (key, status, message,
        iae, t_reach, t_settle, t_leave, iterations, solve_s, cpu_s, the starts), and the
        IAE per joint."""
        cpu = time.process_time()
        b = of_arms(self.scenario, self.arms, self.grid_dt, torques=torques, cache=cache)
        d = b.to_dict()
        return {
            "key": self.summary_key(torques),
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
            **starts_dict(b.result.starts),
        }
