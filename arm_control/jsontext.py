"""JSON as the package writes it: strict (no NaN or Infinity tokens, which are not JSON),
every number that is not finite mapped to null on purpose.

A non-finite number in a result means a figure that does not exist (a ratio to zero, a
median time of episodes most of which never reached the band); null is what every reader
of the package's JSON already takes for "no such figure" (a t_reach that never happened).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def nulled(value: Any) -> Any:
    """`value` with every float (numpy's too) that is NaN or infinite replaced by None,
    through dicts, lists and tuples (tuples become lists, as JSON has them) and arrays."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: nulled(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [nulled(v) for v in value]
    if isinstance(value, np.ndarray):
        return nulled(value.tolist())
    if isinstance(value, np.floating):
        return nulled(float(value))
    if isinstance(value, np.integer):
        return int(value)
    return value


def dumps(value: Any, **options: Any) -> str:
    """`json.dumps` of `nulled(value)` with allow_nan=False: strict JSON, always."""
    return json.dumps(nulled(value), allow_nan=False, **options)


__all__ = ["dumps", "nulled"]
