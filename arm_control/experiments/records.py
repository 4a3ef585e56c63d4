"""Records read back from a resume file, checked against a declared schema, never trusted.

A resume file (a sweep's results, a comparison's checkpoint) is one JSON record per line.
Each kind of record declares its schema: every key it must have, and for each a check of
its value (a type, a range, finiteness, one of a set, or a nested schema). A record that
lacks a key, has one the schema does not know, or has a value outside its range is refused
in one line naming the file's line. What identifies a record (the scenario's content hash,
the seed, the controller, the episode and its drawn parameters) is then compared with what
the run would draw (`check_identity`), so a record of another run is refused too.

To add a field to a record kind, add it to the kind's schema: nothing else reads it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from arm_control import checks
from arm_control.closed_loop import metrics as metrics_mod
from arm_control.errors import OptionError

if TYPE_CHECKING:
    from arm_control.scenario.spec import Scenario

#: Bytes of one episode record held in memory (parsed JSON, measured 2.7 kB a record).
RECORD_BYTES = 3_000
#: The longest line a resume file may have: a record of a seven-hinge arm is about
#: 1.3 kB of JSON, a single hinge's about 0.8 kB, so this is ten times the largest.
MAX_LINE_BYTES = 16 << 10
#: How deeply a line may nest lists and objects: a record holds objects (metrics,
#: parameters) that hold lists (one value per joint), three levels.
MAX_DEPTH = 8

#: A check of one value: None if it is good, else what is wrong ("must be a finite number in
#: [0, 1], got -1", as `checks.problem` words it).
Check = Callable[[Any], "str | None"]


def number(lo: float | None = None, hi: float | None = None, *, null: bool = False) -> Check:
    """A finite number in [lo, hi] (or null when `null`)."""

    def check(v: Any) -> str | None:
        return None if v is None and null else checks.problem(v, minimum=lo, maximum=hi)

    return check


def per_joint(inner: Check) -> Check:
    """A value `inner` accepts, or a non-empty list of them (one per joint of an n-hinge arm)."""

    def check(v: Any) -> str | None:
        if isinstance(v, list):
            if not v:
                return "[] is not a value per joint"
            for x in v:
                why = inner(x)
                if why is not None:
                    return why
            return None
        return inner(v)

    return check


def integer(lo: int, hi: int) -> Check:
    """An integer in [lo, hi)."""

    def check(v: Any) -> str | None:
        return checks.problem(v, minimum=lo, maximum=hi - 1, integer=True)

    return check


def one_of(values: Iterable[Any]) -> Check:
    """One of `values`."""
    allowed = tuple(values)

    def check(v: Any) -> str | None:
        if any(v == a and type(v) is type(a) for a in allowed):
            return None
        return f"{v!r} is not one of {', '.join(map(repr, allowed))}"

    return check


def text(*, null: bool = False) -> Check:
    """A string (or null when `null`)."""

    def check(v: Any) -> str | None:
        if v is None and null:
            return None
        return None if isinstance(v, str) else f"{v!r} is not a string"

    return check


def read_lines(
    path: Path, what: str, records: int, prefix: str = "--resume"
) -> tuple[list[Any], int]:
    """The lines of a resume file, each parsed as JSON, and the byte length of its whole
    lines (a last line without its newline, torn by an interruption, is left out).

    The file is checked before it is read: it must be a regular file of at most
    (`records` + 1) x MAX_LINE_BYTES bytes (the records the run can hold, and the
    header), so a file of another size is refused without reading it into memory.

    Args:
        path: the file.
        what: what it is, for messages ("sweep results file", "comparison checkpoint").
        records: the most records the run can hold.
        prefix: what starts each message.

    Raises:
        OptionError: "<prefix>: <path>: ..." naming what is wrong (missing, a folder, not
            a regular file, too large, a line too long or nested too deeply, or not JSON),
            in one line.
    """
    import stat

    where = f"{prefix}: {path}"
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            raise OptionError(
                f"{where}: is a link to {os.readlink(path)}, which does not exist"
            ) from None
        raise OptionError(f"{where}: does not exist; run without --resume to start") from None
    except OSError as exc:
        raise OptionError(f"{where}: cannot be read ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise OptionError(f"{where}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = "a named pipe" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        raise OptionError(f"{where}: is {kind}, not a {what} (a regular file)")
    cap = (records + 1) * MAX_LINE_BYTES
    if st.st_size > cap:
        raise OptionError(
            f"{where}: {st.st_size} bytes, more than the {cap} bytes a {what} of {records} "
            f"records may have ({MAX_LINE_BYTES} bytes a line); not read"
        )
    try:
        with open(path, "rb") as f:
            data = f.read(cap + 1)
    except OSError as exc:
        raise OptionError(f"{where}: cannot be read ({exc.strerror})") from None
    good = data.rfind(b"\n") + 1
    out = []
    for number, raw in enumerate(data[:good].split(b"\n")[:-1], start=1):
        if len(raw) > MAX_LINE_BYTES:
            raise OptionError(
                f"{where} line {number}: {len(raw)} bytes, more than the {MAX_LINE_BYTES} "
                "bytes a line may have"
            )
        try:
            value = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise OptionError(f"{where} line {number}: not JSON; this is not a {what}") from None
        except RecursionError:
            value = None
            depth = MAX_DEPTH + 1
        else:
            depth = _depth(value)
        if depth > MAX_DEPTH:
            raise OptionError(
                f"{where} line {number}: nested more than {MAX_DEPTH} levels deep; no record is"
            )
        out.append(value)
    return out, good


def _depth(value: Any) -> int:
    """How deeply `value` nests lists and dicts (0 for a number or string), without
    recursion, stopping past MAX_DEPTH."""
    deepest = 0
    todo = [(value, 0)]
    while todo:
        v, d = todo.pop()
        if isinstance(v, (list, dict)):
            d += 1
            deepest = max(deepest, d)
            if d <= MAX_DEPTH:
                todo.extend((x, d) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


@dataclass(frozen=True)
class Schema:
    """The keys of one kind of record and the check of each value."""

    kind: str
    fields: Mapping[str, Check]

    def problem(self, record: Any) -> str | None:
        """What is wrong with `record`, or None."""
        if not isinstance(record, dict):
            return f"is not {self.kind}"
        missing = [k for k in self.fields if k not in record]
        if missing:
            return f"{self.kind} lacks {', '.join(missing)}"
        extra = [k for k in record if k not in self.fields]
        if extra:
            return f"{self.kind} has keys no such record has: {', '.join(map(str, extra))}"
        for key, check in self.fields.items():
            why = check(record[key])
            if why is not None:
                return f"{key} {why}"
        return None

    def as_check(self) -> Check:
        """This schema as the check of a nested value."""

        def check(v: Any) -> str | None:
            why = self.problem(v)
            return None if why is None else f"({why})"

        return check


def check(record: Any, schema: Schema, where: str) -> None:
    """Refuse `record` unless it matches `schema`.

    Raises:
        OptionError: "<where>: <what is wrong>", where names the file and line.
    """
    why = schema.problem(record)
    if why is not None:
        raise OptionError(f"{where}: {why}")


def check_identity(record: dict[str, Any], expected: Mapping[str, Any], where: str) -> None:
    """Refuse `record` unless each key of `expected` holds exactly the expected value
    (what this run would draw: the scenario's hash, the seed, the parameters).

    Raises:
        OptionError: naming the first key that differs, with both values.
    """
    for key, want in expected.items():
        got = record.get(key)
        name = key
        # Name the innermost value that differs, e.g. params.mass_scale.
        while isinstance(got, dict) and isinstance(want, dict) and got != want:
            inner = next((k for k in want if got.get(k) != want[k]), None)
            if inner is None:
                break
            name, got, want = f"{name}.{inner}", got.get(inner), want[inner]
        if got != want:
            raise OptionError(
                f"{where}: {name} is {got!r}, but this run has {want!r}; the record belongs "
                "to another run"
            )


def scenario_hash(scenario: Scenario) -> str:
    """A hash of what decides a scenario's episodes, bar the duration (checked on its own).

    The scenario's tables without its file path and run duration and seed (the sweep draws
    its own seeds), and the arm's constants read from the MJCF (an arm of n > 1 hinges:
    the sha256 of its MJCF files).
    """
    d = scenario.content()
    d["run"].pop("duration", None)
    d["run"].pop("seed", None)
    text = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def metrics_schema(duration: float) -> Schema:
    """The metrics of one run of `duration` s (`metrics.compute`): errors and times are
    finite and non-negative, times within the run, the saturation a fraction."""
    nonneg = number(0.0, null=True)
    within = number(0.0, duration * (1 + 1e-9), null=True)
    fields: dict[str, Check] = {k: nonneg for k in metrics_mod.METRIC_KEYS}
    fields |= {"t_reach": within, "t_settle": within}
    fields["saturation_fraction"] = number(0.0, 1.0, null=True)
    return Schema("the metrics", fields)


#: How far a record's number may pass a bound below: the rounding of a sum of ticks.
PHYSICS_RTOL = 1e-9


@dataclass(frozen=True)
class Limits:
    """What physics allows in the metrics of one run of a scenario (`physics_problem`).

    Attributes:
        duration: the run's length, s.
        control_dt: the control tick, s.
        umax: the saturation of each joint, N m, one per joint: no applied torque is larger.
        error: the largest |e| of each joint at a recorded tick, rad: the angle is within
            `DIVERGED_ANGLE` (an arm beyond it is stopped before its tick is recorded), and
            the reference within its envelope, so |e| <= DIVERGED_ANGLE + max |reference|.
    """

    duration: float
    control_dt: float
    umax: tuple[float, ...]
    error: tuple[float, ...]

    @classmethod
    def of(cls, scenario: Scenario) -> Limits:
        """The limits of `scenario`'s runs."""
        from arm_control.closed_loop.core import DIVERGED_ANGLE
        from arm_control.signals import reference

        arm = scenario.arm
        lo, hi = reference.envelope(scenario.reference, arm.n_joints)
        peak = [max(abs(float(a)), abs(float(b))) for a, b in zip(lo, hi, strict=True)]
        return cls(
            duration=float(scenario.run.duration),
            control_dt=float(scenario.run.control_dt),
            umax=tuple(float(u) for u in arm.umax_per_joint),
            error=tuple(DIVERGED_ANGLE + p for p in peak),
        )

    @property
    def span(self) -> float:
        """The time the ticks of a run cover, s: at most duration + half a tick (the ticks
        are duration / control_dt, rounded)."""
        return self.duration + self.control_dt


def _over(value: Any, bound: float) -> bool:
    return value is not None and value > bound * (1 + PHYSICS_RTOL) + 1e-300


def physics_problem(m: dict[str, Any], limits: Limits) -> str | None:
    """What in a run's metrics (`metrics.compute`, summed or worst over the joints) no
    run can have, or None. Each bound holds for every run, diverged or not:

    - max_abs_u <= the largest umax: the applied torque is saturated;
    - iae <= span x sum of the joints' largest |e|, ise <= span x sum of their squares,
      max_error_after_1s <= the largest |e|, rms_error_after_1s <= max_error_after_1s;
    - itae <= duration x iae (every tick's t is within the run);
    - control_tv <= 2 x the sum of umax / control_dt (u moves at most 2 umax a tick);
    - t_settle is not before t_reach, and there is no t_settle without a t_reach (the
      arm settles inside the band it reached);
    - the two "after 1 s" metrics are both null (a run shorter than 1 s) or neither.

    Args:
        m: the metrics, already checked by `metrics_schema` (finite, non-negative or null).
        limits: the scenario's.
    """
    umax, error = max(limits.umax), limits.error
    bounds = {
        "max_abs_u": (umax, f"the saturation umax {umax:g} N m"),
        "iae": (limits.span * sum(error), f"{limits.span:g} s x |e| <= {sum(error):g} rad"),
        "ise": (
            limits.span * sum(e * e for e in error),
            f"{limits.span:g} s x e^2 <= {sum(e * e for e in error):g} rad^2",
        ),
        "max_error_after_1s": (max(error), f"|e| <= {max(error):g} rad at a recorded tick"),
        "control_tv": (
            2 * sum(limits.umax) / limits.control_dt,
            f"2 umax a tick of {limits.control_dt:g} s",
        ),
    }
    for key, (bound, why) in bounds.items():
        if _over(m.get(key), bound):
            return f"metrics.{key} {m[key]!r} is more than {bound:g}, what physics allows ({why})"
    if m.get("iae") is not None and _over(m.get("itae"), limits.duration * m["iae"]):
        return (
            f"metrics.itae {m['itae']!r} is more than duration x iae = "
            f"{limits.duration * m['iae']:g}; no run has that"
        )
    rms, peak = m.get("rms_error_after_1s"), m.get("max_error_after_1s")
    if (rms is None) != (peak is None):
        return "metrics.rms_error_after_1s and max_error_after_1s are null together or not at all"
    if peak is not None and _over(rms, peak):
        return f"metrics.rms_error_after_1s {rms!r} is more than max_error_after_1s {peak!r}"
    reach, settle = m.get("t_reach"), m.get("t_settle")
    if settle is not None and reach is None:
        return f"metrics.t_settle {settle!r} without a t_reach: the arm settles where it reached"
    if settle is not None and settle < reach:
        return f"metrics.t_settle {settle!r} is before t_reach {reach!r}"
    return None


def check_physics(record: dict[str, Any], limits: Limits, where: str) -> None:
    """Refuse an episode record that no run can have: its metrics (`physics_problem`),
    and its status against its other fields: a finished ("ok") run has an IAE, and where
    the record says when and why it diverged (a sweep's), "ok" has neither and
    "diverged" both, within the run.

    Raises:
        OptionError: "<where>: <what is wrong>".
    """
    why = physics_problem(record["metrics"], limits)
    status = record["status"]
    if why is None and status == "ok" and record["metrics"].get("iae") is None:
        why = "a finished (ok) episode without its iae"
    if why is None and "t_diverged" in record:
        t, reason = record["t_diverged"], record.get("reason")
        if status == "ok" and (t is not None or reason is not None):
            why = f"an ok episode with a t_diverged ({t!r}) or reason ({reason!r})"
        elif status == "diverged" and (t is None or reason is None):
            why = "a diverged episode without its t_diverged and reason"
        elif t is not None:
            late = [k for k in ("t_reach", "t_settle") if _over(record["metrics"].get(k), t)]
            if late:
                why = f"metrics.{late[0]} is after t_diverged {t!r}, when the run stopped"
    if why is not None:
        raise OptionError(f"{where}: {why}")


def check_bound(record: dict[str, Any], limits: Limits, where: str) -> None:
    """Refuse an own-bound record no solve gives (`bound_problem`).

    Raises:
        OptionError: "<where>: <what is wrong>".
    """
    why = bound_problem(record, limits)
    if why is not None:
        raise OptionError(f"{where}: {why}")


def bound_problem(record: dict[str, Any], limits: Limits) -> str | None:
    """What in an own bound's summary no solve gives, or None: an "ok" one has an IAE
    within the runs' bound (`physics_problem`'s), its times are ordered (t_reach <=
    t_settle, t_reach < t_leave, t_leave < t_settle: it leaves the band after reaching it
    and before settling in it), and t_leave and t_settle come only after a t_reach.

    Args:
        record: a summary whose fields passed their schema (numbers finite, in range).
        limits: the scenario's.
    """
    iae, reach = record["iae"], record["t_reach"]
    settle, leave = record["t_settle"], record["t_leave"]
    most = limits.span * sum(limits.error)
    if record["status"] == "ok" and iae is None:
        return "an ok bound without its iae"
    if record["status"] == "ok" and _over(iae, most):
        return f"iae {iae!r} is more than {most:g}, what physics allows"
    if reach is None and (settle is not None or leave is not None):
        return "a t_settle or t_leave without a t_reach"
    if settle is not None and settle < reach:
        return f"t_settle {settle!r} is before t_reach {reach!r}"
    if leave is not None and leave <= reach:
        return f"t_leave {leave!r} is not after t_reach {reach!r}"
    if leave is not None and settle is not None and settle <= leave:
        return f"t_settle {settle!r} is not after t_leave {leave!r}"
    return None


def bound_schema(duration: float) -> Schema:
    """The fields of an own bound's summary (`bound.bound_summary`) a resume reads."""
    num = number(0.0, null=True)
    t = number(0.0, duration, null=True)
    return Schema(
        "the bound",
        {
            "key": text(),
            "status": one_of(["ok", "failed"]),
            "message": text(),
            "iae": num,
            "t_reach": t,
            "t_settle": t,
            "t_leave": t,
            "iterations": integer(-1, 10**9),
            "solve_s": num,
            "cpu_s": num,
        },
    )


def cached_problem(kind: str, value: dict[str, Any], limits: Limits) -> str | None:
    """What in a solve-cache entry no solve gives, or None: the cache is a file like a
    resume file, read back and checked, never trusted (a bad entry is solved again).

    Args:
        kind: "record" (an episode of a law that runs one arm at a time: the MPC) or
            "bound" (an episode's own bound).
        value: the entry.
        limits: the scenario's.
    """
    if kind == "record":
        schema = Schema(
            "the cached record",
            {
                "episode": integer(0, 2**63),
                # "failed": an MPC or afsmc_plan run whose solves failed, as compare's own.
                "status": one_of(["ok", "diverged", "failed"]),
                "metrics": metrics_schema(limits.duration).as_check(),
            },
        )
        why = schema.problem(value)
        if why is None:
            why = physics_problem(value["metrics"], limits)
        if why is None and value["status"] == "ok" and value["metrics"]["iae"] is None:
            why = "a finished (ok) episode without its iae"
        return why
    fields = bound_schema(limits.duration).fields
    # A summary holds more (an n-hinge bound's per-joint IAE): only these are read back.
    why = Schema("the cached bound", fields).problem({k: value.get(k) for k in fields})
    return why if why is not None else bound_problem(value, limits)


def params_schema() -> Schema:
    """An episode's drawn parameters (`episodes.Episodes.params`): the scales and the
    initial angle a number, or a list of n for an arm of n > 1 hinges."""
    return Schema(
        "the parameters",
        {
            "mass_scale": per_joint(number()),
            "damping_scale": per_joint(number()),
            "theta0": per_joint(number()),
            "dist_amplitude": number(),
            "dist_omega": number(),
            "noise_seed": integer(0, 2**63),
            "payload_scale": number(0.0),
        },
    )


__all__ = [
    "MAX_DEPTH",
    "MAX_LINE_BYTES",
    "RECORD_BYTES",
    "PHYSICS_RTOL",
    "Check",
    "Limits",
    "Schema",
    "check",
    "bound_problem",
    "bound_schema",
    "cached_problem",
    "check_bound",
    "check_physics",
    "check_identity",
    "integer",
    "metrics_schema",
    "number",
    "one_of",
    "params_schema",
    "physics_problem",
    "read_lines",
    "scenario_hash",
    "text",
]
