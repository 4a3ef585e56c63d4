"""The one closed loop: a law at a fixed control rate with a zero-order hold, on any plant.

One run steps B arms (B = 1 for `simulate`, B episodes for `run_batch`) through the ticks
k = 0 .. ticks - 1 at t_k = k control_dt. At each tick, for every engine alike:

1. The measurement: theta and omega of the arm at t_k, and the acceleration paired with
   the previous tick, i.e. MuJoCo's `qacc` of the first physics step of tick k - 1, which
   is the acceleration at the state and command the law predicted from at tick k - 1 (with
   several physics steps per tick, the `qacc` left at the end of a tick belongs to its
   last step, a different state). With velocity noise the sensor model (`signals.sensor`)
   adds the noise and differences the measured velocity instead.
2. The divergence rules: theta NaN or beyond 100 rad ends an arm before its law runs; a
   command NaN, infinite or beyond 1e10 in actuator units (which MuJoCo would zero with a
   warning) ends it after; so does MuJoCo flagging a bad state or resetting its clock. A
   lost arm (`LOST_RULE`: the tracking error beyond pi rad at one joint for 0.5 s) is
   diverged too, its run cut at the tick that broke the rule, found from the record once
   the run is over (it costs the loop nothing).
3. The law's step, on (B, n) arrays: a batch of B arms, or one arm as a batch of one (a
   single hinge is n = 1). The same code everywhere (`control.ops`): `ops.NUMPY` by
   default for a batch, `ops.ARRAY` for libm's bits; one arm runs on `ops.ARRAY`, through a
   step generated from the law's own over its (1, n) numbers' entries where the law's step
   traces (`specialise.install`), with the same bits.
4. The zero-order hold: the command is held over the tick's physics steps, each with its
   own disturbance torque.
5. The record: u is the joint torque applied over the tick (actuator force x gear, after
   the saturation), in N m like v and umax.

A payload multiplies each arm's mass by that arm's own factor from its tick on (a single
hinge: every body the hinge moves; n hinges: the last link), and the law is told each
arm's true constants after it (only the oracle listens): the ArmParams of eq. (30) for
one hinge, the new link mass scales (B, n) for n. The engines in
`engines` only step the physics; everything above is here.
"""

from __future__ import annotations

import contextlib
import gc
import itertools
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_control.closed_loop import engines
from arm_control.closed_loop.arms import Arms, Plan, plan
from arm_control.closed_loop.engines import control_callback  # noqa: F401  (re-exported)
from arm_control.closed_loop.trace import Trace
from arm_control.control import specialise
from arm_control.control.law import Law
from arm_control.control.ops import ARRAY, NUMPY, Ops
from arm_control.scenario import spec
from arm_control.scenario.arm import Plant
from arm_control.scenario.spec import Scenario
from arm_control.signals.sensor import Sensor

DIVERGED_ANGLE = spec.DIVERGED_ANGLE  # rad: beyond this |theta| an arm is diverged
MAX_CTRL = 1e10  # actuator units: MuJoCo zeroes a larger |ctrl| (mjMAXVAL) with a warning

THETA_RULE = "theta not finite or beyond 100 rad"
COMMAND_RULE = "command not finite or beyond 1e10 in actuator units"
#: A lost arm: the tracking error beyond LOST_ERROR at one joint over LOST_TIME on end. An
#: arm that has turned half a revolution away from its reference and stays there is not
#: tracking, whatever its IAE; such a run is "diverged", cut where the rule broke.
LOST_ERROR = math.pi  # rad
LOST_TIME = 0.5  # s
LOST_RULE = "tracking error beyond pi rad for 0.5 s"


def solve_counts(law: Law) -> tuple[int, int]:
    """(solves run, solves failed) of a law that optimises at its ticks (the MPC,
    afsmc_plan: `solves` and `failures`), (0, 0) for any other."""
    return int(getattr(law, "solves", 0) or 0), int(getattr(law, "failures", 0) or 0)


def lost_tick(error: Any, dt: float) -> int | None:
    """The tick at which an arm's run breaks the lost-arm rule, or None.

    Args:
        error: the arm's tracking error theta - theta_d at each tick, rad, (ticks,) or
            (ticks, n).
        dt: the control interval, s.

    Returns:
        k such that at some joint |error| > LOST_ERROR at every tick of the LOST_TIME
        (rounded to ticks) ending at tick k, the first such k; None if there is none.
    """
    e = np.asarray(error, dtype=float)
    hold = max(1, round(LOST_TIME / dt))
    if e.ndim == 0 or e.shape[0] < hold:
        return None  # too short to hold (a run cut at its start has no tick at all)
    beyond = (np.abs(e.reshape(e.shape[0], -1)) > LOST_ERROR).astype(np.int64)
    # The ticks beyond the band in each window of `hold` ticks, from a running count.
    count = np.cumsum(beyond, axis=0)
    window = count[hold - 1 :] - np.vstack(
        [np.zeros((1, beyond.shape[1]), np.int64), count[:-hold]]
    )
    full = np.flatnonzero((window == hold).any(axis=1))
    return int(full[0]) + hold - 1 if full.size else None


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) during a run: `trace` holds every tick simulated until then."""

    def __init__(self, trace: Any):
        super().__init__("interrupted")
        self.trace = trace


class Health:
    """Which arms are still running, and when and why the others stopped."""

    def __init__(self, n: int, ticks: int):
        self.n = n
        self.alive = np.ones(n, dtype=bool)
        self.any_dead = False
        self.done = np.full(n, ticks, dtype=np.int64)  # ticks that belong to each arm's run
        self.reason: list[str | None] = [None] * n

    def kill(self, mask: Any, k: int, why: str) -> bool:
        """Stop the arms in `mask` (a bool, (B,) bools, or (B, n): an arm stops if any of
        its joints is hit) at tick k; True if none is left."""
        m: np.ndarray = np.asarray(mask, dtype=bool)
        if m.ndim == 2:
            m = np.asarray(m.any(axis=1))
        hit = m.reshape(-1) & self.alive
        for b in np.flatnonzero(hit):
            self.done[b], self.reason[b] = k, why
        self.alive &= ~hit
        self.any_dead = self.any_dead or bool(hit.any())
        return not self.alive.any()

    def mask(self, *values: Any) -> tuple[Any, ...]:
        """The values ((B,) or (B, n)) with the stopped arms' entries zeroed, so no NaN
        reaches a law."""
        return tuple(np.where(self._alive_like(v), v, 0.0) for v in values)

    def _alive_like(self, v: Any) -> np.ndarray:
        return self.alive[:, None] if np.ndim(v) == 2 else self.alive


class ArrayRecorder:
    """B arms' ticks in preallocated (ticks, B, joints) arrays; `full` also keeps the
    telemetry."""

    def __init__(self, ticks: int, n: int, full: bool = False, joints: int = 1):
        names = ["theta", "omega", "v", "u"] + (["s", "v_fa", "f_hat", "g_hat"] if full else [])
        self.arrays = {name: np.full((ticks, n, joints), np.nan) for name in names}
        self.t = np.full(ticks, np.nan)
        self.full = full
        self.ticks_done = 0
        self.record = self._recorder()

    def _recorder(self) -> Callable[..., None]:
        # The arrays bound once: a tick's stores are then item assignments only (no
        # attribute or dict look-ups, which cost as much as the stores on one arm).
        a, ct, full = self.arrays, self.t, self.full
        cth, com, cv = a["theta"], a["omega"], a["v"]
        cs, cfa, cf, cg = (a[k] for k in ("s", "v_fa", "f_hat", "g_hat")) if full else (cv,) * 4

        def record(k: int, t: float, theta: Any, omega: Any, v: Any, law: Law) -> None:
            ct[k] = t
            cth[k] = theta
            com[k] = omega
            cv[k] = v
            if full:
                cs[k] = law.s
                cfa[k] = law.v_fa
                cf[k] = law.f_hat
                cg[k] = law.g_hat
            self.ticks_done = k + 1

        return record


class RowRecorder:
    """One arm's ticks (`engines.MujocoSingle`, `engines.AnalyticStepper`): each tick's rows
    stored by tick into preallocated lists, made into (ticks, n) arrays once at the end.

    A store into a list by index is the cheapest write Python has. With `tuples` the law
    runs a generated step on its (1, n) numbers as nested tuples of floats, which the
    engine hands it: one hinge's rows are stored as their floats, n hinges' as their
    n-tuples (kept by reference; a row that is an array, where the law's own step ran, is
    converted at the end). Without, the law runs its own step on (1, n) arrays, and each
    row is stored as its floats at its tick (an array the law might change in place is
    never kept).

    Attributes:
        tuples: whether the engine hands the law nested tuples.
        u: the joint torques of each tick, N m, NaN until the engine stores them.
        ticks: the ticks recorded.
    """

    ROW = ("t", "theta", "omega", "v", "s", "v_fa", "f_hat", "g_hat")

    def __init__(self, ticks: int, joints: int, tuples: bool = True):
        self.joints, self.tuples = joints, tuples
        self.columns: list[list[Any]] = [[math.nan] * ticks for _ in self.ROW]
        self.u: list[Any] = [math.nan if joints == 1 else (math.nan,) * joints] * ticks
        self.done = [0]
        self.record = self._recorder()

    def _recorder(self) -> Callable[..., None]:
        ct, cth, com, cv, cs, cfa, cf, cg = self.columns
        done = self.done
        if not self.tuples:
            row: Callable[[Any], Any] = _float if self.joints == 1 else _floats

            def record_own(k: int, t: float, theta: Any, omega: Any, v: Any, law: Law) -> None:
                ct[k] = t
                cth[k] = row(theta)
                com[k] = row(omega)
                cv[k] = row(v)
                cs[k] = row(law.s)
                cfa[k] = row(law.v_fa)
                cf[k] = row(law.f_hat)
                cg[k] = row(law.g_hat)
                done[0] = k + 1

            return record_own
        if self.joints == 1:

            def record_1(k: int, t: float, theta: Any, omega: Any, v: Any, law: Law) -> None:
                ct[k] = t
                cth[k] = theta[0][0]
                com[k] = omega[0][0]
                cv[k] = v[0][0]
                cs[k] = law.s[0][0]
                cfa[k] = law.v_fa[0][0]
                cf[k] = law.f_hat[0][0]
                cg[k] = law.g_hat[0][0]
                done[0] = k + 1

            return record_1

        def record(k: int, t: float, theta: Any, omega: Any, v: Any, law: Law) -> None:
            ct[k] = t
            cth[k] = theta[0]
            com[k] = omega[0]
            cv[k] = v[0]
            cs[k] = law.s[0]
            cfa[k] = law.v_fa[0]
            cf[k] = law.f_hat[0]
            cg[k] = law.g_hat[0]
            done[0] = k + 1

        return record

    def store_u(self, k: int, u: np.ndarray) -> None:
        """The joint torques u ((n,), N m) of tick k."""
        self.u[k] = _float(u) if self.joints == 1 else _floats(u)

    @property
    def ticks(self) -> int:
        return self.done[0]

    def times(self) -> np.ndarray:
        """The clock at each recorded tick, s."""
        return np.fromiter(self.columns[0], np.float64, self.ticks)

    def channels(self) -> dict[str, np.ndarray]:
        n, joints = self.ticks, self.joints

        def rows(col: list[Any]) -> np.ndarray:
            head = col[:n]
            if joints > 1:
                head = [r if type(r) is tuple else _floats(r) for r in head]
                entries: Any = itertools.chain.from_iterable(head)
            else:
                entries = [r if isinstance(r, float) else _float(r) for r in head]
            return np.fromiter(entries, np.float64, count=n * joints).reshape(n, joints)

        out = {name: rows(col) for name, col in zip(self.ROW[1:], self.columns[1:], strict=True)}
        out["t"] = self.times()
        out["u"] = rows(self.u)
        return out


def _float(x: Any) -> float:
    """One hinge's number (a (1, 1) array or nested tuple, or a float) as a float."""
    return float(np.ravel(np.asarray(x, dtype=np.float64))[0])


def _floats(x: Any) -> tuple[float, ...]:
    """One arm's (1, n) numbers as a tuple of n floats."""
    return tuple(np.ravel(np.asarray(x, dtype=np.float64)).tolist())


def _entries(x: Any) -> Any:
    """One arm's (1, n) numbers (an array, or nested tuples) as a sequence of n floats."""
    if isinstance(x, tuple):
        return x[0]
    return (x.ravel() if isinstance(x, np.ndarray) else np.ravel(x)).tolist()


def _within(limit: Any, one_arm: bool) -> Callable[[Any], Any]:
    """|x| <= limit entry by entry (False for NaN) on arrays: True when every entry is
    within, else the (B, n) mask. One arm's (1, n) numbers are checked on their floats (a
    fraction of the cost of numpy's elementwise operations on n entries)."""

    def mask(x: Any) -> Any:
        return np.abs(np.asarray(x)) <= limit

    if not one_arm:
        return mask
    if np.ndim(limit) == 0:
        bound = float(limit)

        def within_all(x: Any) -> Any:
            for a in _entries(x):
                if not abs(a) <= bound:
                    return mask(x)
            return True

        return within_all
    bounds = np.ravel(limit).tolist()

    def within(x: Any) -> Any:
        values = _entries(x)
        for a, b in zip(values, bounds, strict=True):
            if not abs(a) <= b:
                return mask(x)
        return True

    return within


def make_control(
    plan_: Plan,
    law: Law,
    o: Ops,
    health: Health,
    record: Callable[..., None],
    gear: Any,
    tuples: bool = False,
) -> Callable[[int, float, Any, Any, Any], Any]:
    """The body of every tick, for a batch and for one arm alike (see the module docstring).

    `gear` (joint torque per unit of ctrl, N m; (n,) for n hinges) sets the command limit
    MAX_CTRL x gear. With `tuples` (one arm whose law runs a generated step on
    arrays) the reference goes to the law as (1, n) nested tuples of floats.

    Returns:
        control(k, t, theta, omega, acc) -> the command v (N m at the joint), or None when
        no arm is left running. Stopped arms of a batch get the command 0.
    """
    refs = (plan_.xd, plan_.xd_dot, plan_.xd_ddot)
    if tuples and plan_.joints == 1:
        # One hinge's generated step: each tick's reference made a (1, 1) row at its tick.
        x, x_dot, x_ddot = (r[:, 0].tolist() for r in refs)
        return _one_arm_control(law, record, sensor_of(plan_, True), health, x, x_dot, x_ddot, gear)
    # Each tick's reference as a (1, n) row, the shape of one arm's states, for which
    # numpy's elementwise operations cost half of a broadcast (n,) row's.
    xd: Any
    xd_dot: Any
    xd_ddot: Any
    xd, xd_dot, xd_ddot = (r[:, None, :] for r in refs)
    if tuples:
        with _no_gc():  # tens of thousands of tuples, which the collector tracks
            xd, xd_dot, xd_ddot = (
                list(zip(map(tuple, r[:, 0].tolist()))) for r in (xd, xd_dot, xd_ddot)
            )
    measure = sensor_of(plan_, tuples)
    if tuples:
        return _one_arm_control(law, record, measure, health, xd, xd_dot, xd_ddot, gear)
    all_ = o.all
    limit_theta = DIVERGED_ANGLE
    limit_v = MAX_CTRL * np.abs(gear) if np.ndim(gear) else MAX_CTRL * abs(gear)
    theta_within = _within(limit_theta, health.n == 1)
    v_within = _within(limit_v, health.n == 1)

    def control(k: int, t: float, theta: Any, omega: Any, acc: Any) -> Any:
        if measure is not None:
            omega, acc = measure(k, omega, acc)
        # False for NaN too.
        ok = theta_within(theta)
        if ok is not True and not all_(ok):
            if health.kill(np.logical_not(ok), k, THETA_RULE):
                return None
        if health.any_dead:
            theta, omega, acc = health.mask(theta, omega, acc)
        # Looked up at every tick: on floats the law's generated step replaces itself as
        # it grows (`control.specialise`).
        v = law.step(theta, omega, acc, xd[k], xd_dot[k], xd_ddot[k])
        ok = v_within(v)
        if ok is not True and not all_(ok):
            if health.kill(np.logical_not(ok), k, COMMAND_RULE):
                return None
            v = np.where(ok, v, 0.0)
        if health.any_dead:
            (v,) = health.mask(v)
        record(k, t, theta, omega, v, law)
        return v

    return control


def sensor_of(plan_: Plan, tuples: bool) -> Callable[..., Any] | None:
    """The plan's noisy measurement of (omega, acc) at tick k, or None without noise; on
    one arm's nested tuples (`tuples`) it returns arrays."""
    noise = plan_.noise
    if noise is not None and noise.ndim == 2:
        noise = noise[:, :, None]  # one hinge: (ticks, B, 1)
    sensor = Sensor(noise, plan_.dt)
    if not sensor.noisy:
        return None
    noisy = sensor.measure
    if not tuples:
        return noisy

    def measure(k: int, omega: Any, acc: Any) -> tuple[Any, Any]:
        # The sensor adds its noise to arrays.
        return noisy(k, np.asarray(omega), np.asarray(acc))

    return measure


def _one_arm_control(
    law: Law,
    record: Callable[..., None],
    measure: Callable[..., tuple[Any, Any]] | None,
    health: Health,
    xd: list[Any],
    xd_dot: list[Any],
    xd_ddot: list[Any],
    gear: Any,
) -> Callable[[int, float, Any, Any, Any], Any]:
    """`make_control`'s tick for one arm whose law runs a generated step on its (1, n)
    numbers as nested tuples of floats: the same rules, checked on the floats. One hinge's
    reference comes as floats, made (1, 1) rows at each tick."""
    limit_theta = DIVERGED_ANGLE
    limits_v = (MAX_CTRL * np.abs(np.ravel(gear))).tolist()
    if len(limits_v) == 1:
        (limit_1,) = limits_v

        def control_1(k: int, t: float, theta: Any, omega: Any, acc: Any) -> Any:
            # One hinge: the same rules on its one entry, without the loops.
            if measure is not None:
                omega, acc = measure(k, omega, acc)
            if not abs(theta[0][0]) <= limit_theta:
                health.kill(True, k, THETA_RULE)
                return None
            v = law.step(theta, omega, acc, ((xd[k],),), ((xd_dot[k],),), ((xd_ddot[k],),))
            if not abs(v[0][0]) <= limit_1:
                health.kill(True, k, COMMAND_RULE)
                return None
            record(k, t, theta, omega, v, law)
            return v

        return control_1

    def control(k: int, t: float, theta: Any, omega: Any, acc: Any) -> Any:
        if measure is not None:
            omega, acc = measure(k, omega, acc)
        for a in theta[0]:
            if not abs(a) <= limit_theta:  # False for NaN too
                health.kill(True, k, THETA_RULE)
                return None
        v = law.step(theta, omega, acc, xd[k], xd_dot[k], xd_ddot[k])
        for a, lim in zip(v[0], limits_v, strict=True):
            if not abs(a) <= lim:
                health.kill(True, k, COMMAND_RULE)
                return None
        record(k, t, theta, omega, v, law)
        return v

    return control


@dataclass(frozen=True)
class BatchTrace:
    """B arms' runs from one batch: per tick, arm and joint, arrays (ticks, B, n).

    Rows at or after an arm's `done` tick are not part of its run.
    """

    controller: str
    scenario: Scenario
    arms: Arms
    umax: Any  # N m at each joint: a float for one hinge, (n,) for n
    t: np.ndarray  # (ticks,) s, the clock at each tick
    theta_d: np.ndarray  # (ticks, n) rad
    channels: dict[str, np.ndarray]  # theta, omega, v, u (and the telemetry if recorded)
    done: np.ndarray  # (B,) int, ticks that belong to each arm's run
    reason: list[str | None]  # why each arm stopped, None if it finished
    status: list[str]  # "ok", "diverged" or "interrupted", per arm
    wall_s: float  # s, the stepping loop's wall time
    physics_steps: int  # physics steps per arm the loop took

    def __getattr__(self, name: str) -> np.ndarray:
        channels = self.__dict__.get("channels", {})
        if name in channels:
            return channels[name]
        raise AttributeError(name)

    @property
    def error(self) -> np.ndarray:
        """e = theta - theta_d, rad, (ticks, B, n)."""
        return self.channels["theta"] - self.theta_d[:, None, :]

    def arm(self, b: int) -> Trace:
        """Arm b's run as a single-arm Trace (NaN where a channel was not recorded)."""
        d = int(self.done[b])
        ch = {k: v[:d, b] for k, v in self.channels.items()}
        nan = np.full((d, self.theta_d.shape[1]), np.nan)
        return Trace(
            controller=self.controller,
            scenario=self.scenario,
            umax=self.umax,
            status=self.status[b],
            t_diverged=d * self.scenario.run.control_dt if self.reason[b] else None,
            reason=self.reason[b],
            steps=d * self.scenario.steps_per_tick,
            wall_s=self.wall_s,
            t=self.t[:d],
            theta=ch["theta"],
            omega=ch["omega"],
            theta_d=self.theta_d[:d],
            error=ch["theta"] - self.theta_d[:d],
            v=ch["v"],
            u=ch["u"],
            s=ch.get("s", nan),
            v_fa=ch.get("v_fa", nan),
            f_hat=ch.get("f_hat", nan),
            g_hat=ch.get("g_hat", nan),
            tau_dist=nan,
        )


def _chunks(p: Plan, every: int | None = None) -> list[tuple[int, int]]:
    """Tick ranges between progress reports (every `every` ticks, default a hundredth of
    the run) and the payload's tick."""
    report = max(1, every if every else p.ticks // 100)
    cuts = {*range(0, p.ticks, report), p.ticks}
    if p.has_payload:
        cuts.add(p.payload_tick)
    bounds = sorted(cuts)
    return list(zip(bounds[:-1], bounds[1:], strict=True))


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """Python's cyclic garbage collector off for the block (as it was before, after it).

    A stretch of ticks keeps each tick's numbers, tuples that the collector tracks, and
    otherwise makes none that live: with the collector on, its passes over the process's
    objects (torch's and rerun's, once imported) took up to two thirds of one arm's
    stepping. Nothing a tick makes is a cycle, so nothing waits for the collector; what a
    law's step might leave in one is collected after the block.
    """
    import os

    mode = os.environ.get("GCMODE", "disable")
    if mode == "none":
        yield
        return
    if mode == "freeze":
        gc.freeze()
        try:
            yield
        finally:
            gc.unfreeze()
        return
    enabled = gc.isenabled()
    try:
        # Inside the try: a signal raised just after it cannot leave the collector off.
        gc.disable()
        yield
    finally:
        if enabled:
            gc.enable()


def _run(
    p: Plan,
    engine: engines.Engine,
    law: Law,
    health: Health,
    progress: Callable[[float], None] | None,
    every: int | None = None,
) -> tuple[int, bool, float]:
    """Step the engine through the plan's ticks; returns (ticks done, interrupted, wall s).

    Python's cyclic garbage collector is off while the engine steps (`_no_gc`).
    """
    start = time.perf_counter()
    done, interrupted = 0, False
    try:
        for lo, hi in _chunks(p, every):
            if lo == p.payload_tick:
                after = engine.scale_mass(p.payload_scale)
                law.on_plant_change(after)
                # A generated float step holds the law's old constants.
                specialise.refresh(law)
            with _no_gc():
                done = engine.advance(lo, hi)
            if done < hi:
                break
            if progress is not None:
                progress(hi / p.ticks)
    except KeyboardInterrupt:
        interrupted = True
        done = engine.ticks_done()
    return done, interrupted, time.perf_counter() - start


def simulate(
    scenario: Scenario,
    law: Law,
    *,
    plant: Plant | None = None,
    arm: Arms | None = None,
    progress: Callable[[float], None] | None = None,
    progress_ticks: int | None = None,
) -> Trace:
    """Run `law` on the scenario's plant (MuJoCo or analytic) for the scenario's duration.

    On the MuJoCo arm the law runs inside MuJoCo's control callback, on the arm's (1, n)
    numbers, one hinge too (`ops.ARRAY`: each arm's bits; a step generated from the law's
    over the arrays' entries where it traces). A run
    that breaks a divergence rule stops there with status "diverged"; the trace holds every
    tick simulated until then.

    Args:
        scenario: what to run.
        law: the controller; it is reset here.
        plant: the plant, or None to build the scenario's (or the arm's).
        arm: one arm of a batch (`Arms` of length 1) to run instead of the scenario's own:
            its scales, initial state, disturbances and noise seed.
        progress: called now and then with the fraction done.
        progress_ticks: call it every this many ticks (default: a hundredth of the run);
            the live viewer draws a frame there.

    Returns:
        The trace.

    Raises:
        Interrupted: on Ctrl-C, carrying the trace of what was simulated (status
            "interrupted").
        OptionError: the run is too large to allocate.
    """
    arms = Arms.of(scenario) if arm is None else arm
    if len(arms) != 1:
        raise ValueError(f"simulate runs one arm, got {len(arms)}; use run_batch")
    p = plan(scenario, arms)
    n = arms.joints
    if plant is None:
        plant = engines.own_plant(scenario, arms)
    health = Health(1, p.ticks)
    rec: Any
    o: Ops
    shape: Any
    o, shape = ARRAY, (1, n)
    law.reset(shape, p.dt, o)
    tuples = specialise.install(law, ((1, n),) * 6)
    rec = RowRecorder(p.ticks, n, tuples)
    control = make_control(p, law, o, health, rec.record, scenario.arm.gears, tuples)
    engine = engines.single(plant, p, arms, control, rec)
    try:
        done, interrupted, wall = _run(p, engine, law, health, progress, progress_ticks)
    finally:
        specialise.settle(law)
    # A Ctrl-C while the record is settled and the trace made (milliseconds) must not
    # lose the run: the trace is made again, and the run counts as interrupted.
    while True:
        try:
            trace = _trace_of(p, plant, law, scenario, engine, rec, health, done, wall, interrupted)
            break
        except KeyboardInterrupt:
            interrupted = True
    if interrupted:
        raise Interrupted(trace)
    return trace


def _trace_of(
    p: Plan,
    plant: Plant,
    law: Law,
    scenario: Scenario,
    engine: Any,
    rec: Any,
    health: Health,
    done: int,
    wall: float,
    interrupted: bool,
) -> Trace:
    """The trace of a single-arm run: the engine's record settled, cut to the ticks run."""
    done = engine.finish(done, health)
    with _no_gc():
        ch = rec.channels()
    n = min(done, len(ch["t"]))
    xd = p.reference_arrays()[:n]
    reason = health.reason[0]
    if reason is None:
        k = lost_tick(ch["theta"][:n].reshape(xd.shape) - xd, p.dt)
        if k is not None:  # the run ends with the tick that broke the rule
            n, reason, xd = k + 1, LOST_RULE, xd[: k + 1]
    status = "diverged" if reason else ("interrupted" if interrupted else "ok")
    solves, failed = solve_counts(law)
    if failed and status == "ok":
        # A controller whose solver failed applied its fallback: said, and never "ok".
        status = "failed"
        reason = f"{failed} of {solves} solves failed; {getattr(law, 'FALLBACK', 'its fallback')}"
    tau = p.tau[:: p.n_sub, 0][:n] if p.tau is not None else np.zeros_like(xd)
    trace = Trace(
        controller=law.name,
        scenario=scenario,
        umax=float(plant.params.umax) if p.joints == 1 else np.asarray(plant.umax, float),  # type: ignore[union-attr]
        status=status,
        t_diverged=n * p.dt if reason else None,
        reason=reason,
        steps=n * p.n_sub,
        wall_s=wall,
        t=ch["t"][:n],
        theta=ch["theta"][:n],
        omega=ch["omega"][:n],
        theta_d=xd,
        error=ch["theta"][:n].reshape(xd.shape) - xd,
        v=ch["v"][:n],
        u=ch["u"][:n],
        s=ch["s"][:n],
        v_fa=ch["v_fa"][:n],
        f_hat=ch["f_hat"][:n],
        g_hat=ch["g_hat"][:n],
        tau_dist=tau,
        solves=solves,
        failed_solves=failed,
    )
    return trace


def run_batch(
    scenario: Scenario,
    law: Law,
    arms: Arms,
    *,
    threads: int = 0,
    full: bool = False,
    progress: Callable[[float], None] | None = None,
    ops: Ops = NUMPY,
) -> BatchTrace:
    """Run `law` on B arms at once, stepped together by `mujoco.batch`.

    The same loop as `simulate` (see the module docstring) on (B, n) arrays. With
    `ops.ARRAY` arm b of the result is, bit for bit, `simulate` of its own single-arm
    scenario; with `ops.NUMPY` (the default, several times faster) it is that run to the
    tolerance measured and stated in `control.ops`.

    Args:
        scenario: the run; each arm's scales, initial state, disturbance and noise seed
            come from `arms` instead.
        law: the controller, built for these arms; it is reset here.
        arms: the B arms.
        threads: the batch's threads, 0 for all cores.
        full: also record s, v_fa, f_hat and g_hat (4 more (ticks, B, n) arrays).
        progress: called now and then with the fraction done.
        ops: the array flavour, `ops.NUMPY` or `ops.ARRAY`.

    Raises:
        Interrupted: on Ctrl-C, carrying the BatchTrace of what was simulated.
        OptionError: the scenario's plant is not the MuJoCo arm, or the run is too large.
    """
    B, n = len(arms), arms.joints
    p = plan(scenario, arms, channels=8 if full else 4)
    health = Health(B, p.ticks)
    rec = ArrayRecorder(p.ticks, B, full, n)
    law.reset((B, n), p.dt, ops)
    control = make_control(p, law, ops, health, rec.record, scenario.arm.gears)
    engine = engines.batch(scenario, p, arms, control, rec, threads, health)
    done, interrupted, wall = _run(p, engine, law, health, progress)
    engine.finish(done, health)
    if interrupted:
        for b in np.flatnonzero(health.alive):
            health.done[b] = min(int(health.done[b]), done)
    xd = p.reference_arrays()
    theta = rec.arrays["theta"]
    for arm in range(B):
        if health.reason[arm] is None:
            m = int(health.done[arm])
            k = lost_tick(theta[:m, arm] - xd[:m].reshape(theta[:m, arm].shape), p.dt)
            if k is not None:
                health.done[arm], health.reason[arm] = k + 1, LOST_RULE
    status = ["diverged" if r else ("interrupted" if interrupted else "ok") for r in health.reason]
    trace = BatchTrace(
        controller=law.name,
        scenario=scenario,
        arms=arms,
        umax=float(scenario.umax) if n == 1 else np.asarray(scenario.arm.umax_per_joint, float),
        t=rec.t,
        theta_d=p.reference_arrays(),
        channels=rec.arrays,
        done=health.done,
        reason=health.reason,
        status=status,
        wall_s=wall,
        physics_steps=done * p.n_sub,
    )
    if interrupted:
        raise Interrupted(trace)
    return trace
