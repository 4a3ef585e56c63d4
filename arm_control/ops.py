"""Elementwise operations in two flavours, so one law serves a batch and a single arm.

`ARRAY` works on numpy arrays of shape (B,); `SCALAR` on Python floats, which is several
times faster for B = 1 inside MuJoCo's control callback. The laws are written once
against this small interface, so the single-arm path is the same code as the batch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _np_where(cond: Any, a: Any, b: Any) -> Any:
    return np.where(cond, a, b)


_libm_erf = np.frompyfunc(math.erf, 1, 1)


def _exact_erf(x: Any) -> Any:
    # libm's erf entry by entry, as math.erf: scipy's differs from it in the last bit, which
    # a chattering sliding mode amplifies, and the batch must give the single arm's trace.
    return np.asarray(_libm_erf(x), dtype=np.float64)


class _ArrayOps:
    scalar = False
    erf = staticmethod(_exact_erf)
    where = staticmethod(_np_where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    abs = staticmethod(np.abs)
    cos = staticmethod(np.cos)
    tanh = staticmethod(np.tanh)
    all = staticmethod(np.all)
    any = staticmethod(np.any)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        return np.clip(x, lo, hi)

    @staticmethod
    def zeros(n: int) -> Any:
        return np.zeros(n)

    @staticmethod
    def full(n: int, value: float) -> Any:
        return np.full(n, value)


def _where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


class _ScalarOps:
    scalar = True
    erf = staticmethod(math.erf)
    where = staticmethod(_where)
    minimum = staticmethod(min)
    maximum = staticmethod(max)
    abs = staticmethod(abs)
    cos = staticmethod(math.cos)
    tanh = staticmethod(math.tanh)
    all = staticmethod(bool)
    any = staticmethod(bool)
    clip = staticmethod(_clip)

    @staticmethod
    def zeros(n: int) -> float:
        return 0.0

    @staticmethod
    def full(n: int, value: float) -> float:
        return value


ARRAY = _ArrayOps()
SCALAR = _ScalarOps()
Ops = _ArrayOps | _ScalarOps


def of(x: Any) -> Ops:
    """SCALAR for a Python float, ARRAY for anything else."""
    return SCALAR if isinstance(x, float) else ARRAY
