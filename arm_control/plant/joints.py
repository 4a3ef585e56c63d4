"""Per-joint values: one number for every joint, or one per joint, resolved once against n."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: How a per-joint value may be written: one number, or one number per joint.
PerJoint = float | tuple[float, ...]


def per_joint(value: Any, n: int, key: str, joints: Sequence[str] = ()) -> np.ndarray:
    """`value` (a number, or n numbers in dof order) as an (n,) float array.

    Args:
        value: a number (the same for every joint) or a sequence of n numbers.
        n: the arm's number of hinges.
        key: the value's name, as the message shows it (e.g. "[reference] amplitude").
        joints: the hinges' names, for the message.

    Raises:
        ValueError: one line naming `key` and n, when a sequence is not n long.
    """
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        names = f" ({', '.join(joints)})" if joints else ""
        raise ValueError(
            f"{key} has {a.size} values; the arm has n = {n} hinge{'s' if n != 1 else ''}"
            f"{names}: give one number for every joint or {n}"
        )
    return a.copy()


def values(value: Any) -> np.ndarray:
    """Every number of a per-joint value, flat, for the range checks of a spec."""
    return np.atleast_1d(np.asarray(value, dtype=np.float64))


def normalise(spec: Any) -> None:
    """Turn the per-joint fields (`spec.PER_JOINT`) of a frozen spec that hold a list or an
    array into tuples of floats, in place, so that specs stay hashable and compare by value."""
    for key in getattr(spec, "PER_JOINT", ()):
        v = getattr(spec, key)
        if isinstance(v, (list, tuple, np.ndarray)):
            object.__setattr__(spec, key, tuple(float(x) for x in np.asarray(v).ravel()))
