"""Elementwise operations in two flavours, so one law serves a batch and a single arm.

`ARRAY` works on numpy arrays of shape (B,); `SCALAR` on Python floats, which is several
times faster for B = 1 inside MuJoCo's control callback. PD, SMC and the oracle are written
once against this small interface; the AFSMC spells its float path out (laws.py).

Transcendental functions of arrays go through `libm`, entry by entry: numpy's and scipy's
own tanh, cos and erf differ from libm's (which `math` uses) in the last bit, a chattering
sliding mode amplifies that past 1e-9 within a second, and the batch must give the single
arm's trace.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def _np_where(cond: Any, a: Any, b: Any) -> Any:
    return np.where(cond, a, b)


def libm(fn: Callable[[float], float]) -> Callable[[Any], np.ndarray]:
    """`fn` (a `math` function) applied to every entry of an array, bit for bit as on floats."""
    ufunc = np.frompyfunc(fn, 1, 1)

    def apply(x: Any) -> np.ndarray:
        return np.asarray(ufunc(x), dtype=np.float64)

    return apply


erf = libm(math.erf)
cos = libm(math.cos)
tanh = libm(math.tanh)


class _ArrayOps:
    scalar = False
    erf = staticmethod(erf)
    where = staticmethod(_np_where)
    abs = staticmethod(np.abs)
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
    abs = staticmethod(abs)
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
FLOAT = SCALAR
