"""One way to check a number: finite, never a bool, in its range, and whole where it must be.

Every range check of the package goes through `number`, `integer` or `numbers` (or, where
what is wrong is collected rather than raised, `problem`, which they all use), so that
bad input fails the same way everywhere, in one line naming what is wrong:

    checks.number(dt, "dt", above=0)       # dt must be a finite number > 0, got 0
    checks.integer(n, "hold", minimum=1)  # hold must be an integer >= 1, got 0.5
    checks.numbers(umax, "umax", above=0, error=ModelError)
                                          # umax[1] must be a finite number > 0, got -2.0

The caller names the exception (`error=`): ValueError for a dataclass's fields, the
package's own `ScenarioError`, `OptionError` or `ModelError` where the caller raises those.
"""

from __future__ import annotations

import math
import numbers as _numbers
from collections.abc import Callable
from typing import Any

import numpy as np

#: What the check raises: an exception class, or anything that makes one of a message.
Error = Callable[[str], Exception]


def _show(v: float) -> str:
    """A bound as short as it reads back exactly: 0, 1e-06, 0.1 (and 1.0000001 in full)."""
    if isinstance(v, _numbers.Integral):
        return str(int(v))
    short = f"{v:g}"
    return short if float(short) == v else repr(float(v))


def _range(
    minimum: float | None, maximum: float | None, above: float | None, below: float | None
) -> str:
    """The range as the message writes it: " > 0", " >= 1", " in (0, 2]", " in [0, 4]", ""."""
    low = ("(", ">", above) if above is not None else ("[", ">=", minimum)
    high = (")", "<", below) if below is not None else ("]", "<=", maximum)
    if low[2] is not None and high[2] is not None:
        return f" in {low[0]}{_show(low[2])}, {_show(high[2])}{high[0]}"
    for _, relation, bound in (low, high):
        if bound is not None:
            return f" {relation} {_show(bound)}"
    return ""


def _in_range(
    v: Any, minimum: float | None, maximum: float | None, above: float | None, below: float | None
) -> Any:
    """Whether v (a number, or an array of them, entry by entry) lies in the bounds given."""
    ok = v == v  # True (an array of them), NaN aside: it is in no range
    if minimum is not None:
        ok = ok & (v >= minimum)
    if maximum is not None:
        ok = ok & (v <= maximum)
    if above is not None:
        ok = ok & (v > above)
    if below is not None:
        ok = ok & (v < below)
    return ok


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def problem(
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    below: float | None = None,
    integer: bool = False,
    unit: str = "",
) -> str | None:
    """What is wrong with `value` ("must be a finite number > 0, got -1"), or None.

    The one test behind `number` and `integer`, for callers that collect what is wrong
    rather than raise (the resume files' schemas, `experiments.records`).
    """
    if integer:
        ok = isinstance(value, _numbers.Integral) and not _is_bool(value)
        ok = ok and _in_range(int(value), minimum, maximum, above, below)
        kind = "an integer"
    else:
        try:
            f = float(value) if isinstance(value, _numbers.Real) and not _is_bool(value) else None
        except OverflowError:  # an int too large for a float
            f = None
        ok = f is not None and math.isfinite(f) and _in_range(f, minimum, maximum, above, below)
        kind = "a finite number"
    if ok:
        return None
    unit = f" {unit}" if unit else ""
    got = "null" if value is None else repr(value)
    return f"must be {kind}{_range(minimum, maximum, above, below)}{unit}, got {got}"


def number(
    value: Any,
    what: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    below: float | None = None,
    unit: str = "",
    error: Error = ValueError,
) -> float:
    """`value` as a float, if it is a finite real number (not a bool) in the range.

    Args:
        value: what to check.
        what: its name, as the message shows it ("PlanGains.rate", "[run] duration").
        minimum, maximum: inclusive bounds (value >= minimum, value <= maximum).
        above, below: strict bounds (value > above, value < below).
        unit: the bounds' unit, for the message ("rad/s").
        error: the exception to raise, made from the one-line message.

    Raises:
        `error`: "<what> must be a finite number <range> <unit>, got <value>".
    """
    why = problem(value, minimum=minimum, maximum=maximum, above=above, below=below, unit=unit)
    if why is not None:
        raise error(f"{what} {why}")
    return float(value)


def integer(
    value: Any,
    what: str,
    *,
    minimum: int | None = None,
    maximum: int | None = None,
    error: Error = ValueError,
) -> int:
    """`value` as an int, if it is an integer (a Python or numpy int, not a bool, not a
    float such as 3.0) in [minimum, maximum].

    Raises:
        `error`: "<what> must be an integer <range>, got <value>".
    """
    why = problem(value, minimum=minimum, maximum=maximum, integer=True)
    if why is not None:
        raise error(f"{what} {why}")
    return int(value)


def numbers(
    value: Any,
    what: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    below: float | None = None,
    unit: str = "",
    error: Error = ValueError,
) -> np.ndarray:
    """`value` (a number, or a sequence or array of them, such as one per joint) as a flat
    float array, if every entry passes `number`.

    Raises:
        `error`: naming the first bad entry, "<what>[i] must be a finite number <range>,
            got <entry>" (or "<what> ..." for a single number).
    """
    bounds = {"minimum": minimum, "maximum": maximum, "above": above, "below": below}
    if isinstance(value, np.ndarray) and value.size and value.dtype.kind in "iuf":
        # A batch's (B,) arrays: one vectorised test; the loop below only to name the entry.
        flat = value.astype(np.float64).ravel()
        if np.isfinite(flat).all() and _in_range(flat, minimum, maximum, above, below).all():
            return flat
    if isinstance(value, np.ndarray):
        value = value.ravel().tolist()  # numpy bools become bools, and are refused
    if isinstance(value, (list, tuple)):
        if not value:
            raise error(f"{what} must be one or more finite numbers, got {value!r}")
        return np.array(
            [
                number(v, f"{what}[{i}]", **bounds, unit=unit, error=error)
                for i, v in enumerate(value)
            ],
            dtype=np.float64,
        )
    return np.array([number(value, what, **bounds, unit=unit, error=error)])


def printable(text: str) -> str:
    """`text` with every control character escaped (a line break as \\n, ESC as \\x1b), so
    that a name or path the user gave prints as one line and cannot drive the terminal."""
    # repr escapes exactly the characters that are not printable.
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
