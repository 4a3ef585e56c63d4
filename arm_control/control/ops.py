"""The few operations the laws use, in two flavours: Python floats (one arm) and (B,) arrays.

Every law, estimator and the fuzzy map is written once against this interface. `FLOAT`
runs one arm on Python floats, several times faster than numpy on one element inside
MuJoCo's 1 kHz control callback; `ARRAY` runs B arms on numpy arrays of shape (B,).

The transcendental functions of `ARRAY` go through libm entry by entry (`libm`): numpy's
and scipy's own tanh, cos and erf differ from libm's, which `math` uses, in the last bit,
a chattering sliding mode amplifies that past 1e-9 within a second, and the batch must
give the single arm's trace.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def libm(fn: Callable[[float], float]) -> Callable[[Any], np.ndarray]:
    """`fn` (a `math` function) applied to every entry of an array, bit for bit as on floats."""
    ufunc = np.frompyfunc(fn, 1, 1)

    def apply(x: Any) -> np.ndarray:
        return np.asarray(ufunc(x), dtype=np.float64)

    return apply


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


def _where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def _maximum(a: float, b: float) -> float:
    return a if a > b else b


def _minimum(a: float, b: float) -> float:
    return a if a < b else b


class _Float:
    """One arm: Python floats in, Python floats out."""

    scalar = True
    erf = staticmethod(math.erf)
    tanh = staticmethod(math.tanh)
    cos = staticmethod(math.cos)
    abs = staticmethod(abs)
    clip = staticmethod(_clip)
    where = staticmethod(_where)
    maximum = staticmethod(_maximum)
    minimum = staticmethod(_minimum)
    any = staticmethod(bool)
    all = staticmethod(bool)

    @staticmethod
    def full(n: int, value: float) -> float:
        return float(value)

    @staticmethod
    def zeros(n: int) -> float:
        return 0.0

    @staticmethod
    def falses(n: int) -> bool:
        return False


class _Array:
    """B arms: numpy arrays (B,) in, arrays (B,) out."""

    scalar = False
    erf = staticmethod(libm(math.erf))
    tanh = staticmethod(libm(math.tanh))
    cos = staticmethod(libm(math.cos))
    abs = staticmethod(np.abs)
    clip = staticmethod(np.clip)
    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)
    any = staticmethod(np.any)
    all = staticmethod(np.all)

    @staticmethod
    def full(n: int, value: float) -> np.ndarray:
        return np.full(n, value, dtype=np.float64)

    @staticmethod
    def zeros(n: int) -> np.ndarray:
        return np.zeros(n)

    @staticmethod
    def falses(n: int) -> np.ndarray:
        return np.zeros(n, dtype=bool)


FLOAT = _Float()
ARRAY = _Array()
Ops = _Float | _Array


class _Symbolic:
    """casadi expressions: the same equations, differentiated and optimised (the MPC)."""

    scalar = True

    def __init__(self) -> None:
        import casadi as ca

        self.tanh, self.cos, self.erf, self.abs = ca.tanh, ca.cos, ca.erf, ca.fabs
        self.maximum, self.minimum, self.where = ca.fmax, ca.fmin, ca.if_else

        def clip(x: Any, lo: Any, hi: Any) -> Any:
            return ca.fmin(ca.fmax(x, lo), hi)

        self.clip = clip


_SYMBOLIC: list[_Symbolic] = []


def symbolic() -> _Symbolic:
    """The casadi flavour, built on first use so that casadi is imported only when needed."""
    if not _SYMBOLIC:
        _SYMBOLIC.append(_Symbolic())
    return _SYMBOLIC[0]
