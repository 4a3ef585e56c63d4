"""The few operations the laws use, in three flavours: Python floats, and (B,) arrays two ways.

Every law, estimator and the fuzzy map is written once against this interface. `FLOAT`
runs one arm on Python floats, several times faster than numpy on one element inside
MuJoCo's 1 kHz control callback; `ARRAY` and `NUMPY` run B arms on numpy arrays of
shape (B,). Each operation is an attribute of the flavour's instance (not a method), so
that a law reads it as cheaply as a local.

The two array flavours differ only in their transcendental functions (tanh, erf, cos):

- `ARRAY` takes libm's, which `math` uses, entry by entry (`libm`): bit for bit the float
  path, at about 100 us for 256 entries. A batch run on it gives each arm's single-arm
  trace exactly (tests/test_sweep.py checks this to 1e-9, in fact bit for bit).
- `NUMPY` takes numpy's own tanh and cos and scipy's erf, about 2, 5 and 4 us for 256
  entries. Numpy's tanh and scipy's erf differ from libm's in the last bit on about a
  quarter and a tenth of the entries; numpy's cos is libm's. The batched sweep runs on it
  (`closed_loop.core.run_batch`'s default).

How far `NUMPY` drifts from the float path, measured (`tests/test_sweep.py`): a last-bit
difference enters at the first tick, and a sliding mode, whose erf(s / eps) switches on
the same s, amplifies it. On the default arm (eps = 0.05) the traces stay within about
1e-12 rad of each other over 10 s and the metrics within 1e-12 relative. A chattering run
(eps = 1e-4, K = 30, velocity noise 0.05 rad/s) is the worst measured: the traces part
by up to about 1e-4 rad, while IAE, ISE, max |u| and the saturated fraction of the run
stay within 1e-5 relative, since they average over the whole run. The tolerance the
tests hold `NUMPY` to, on every metric of `metrics.compute`, is therefore 1e-4 relative
(plus 1e-9 absolute), with the bit-for-bit agreement of `ARRAY` checked beside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.special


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


def _full_float(n: int, value: float) -> float:
    return float(value)


def _zeros_float(n: int) -> float:
    return 0.0


def _falses_float(n: int) -> bool:
    return False


def _array_clip(x: Any, lo: Any, hi: Any) -> np.ndarray:
    # min(max(x, lo), hi), as the float path's clip: a NaN stays NaN, and so does a -0.0.
    return np.minimum(np.maximum(x, lo), hi)


def _array_all(x: Any) -> bool:
    return bool(np.asarray(x).all())


def _array_any(x: Any) -> bool:
    return bool(np.asarray(x).any())


def _full_array(n: int, value: float) -> np.ndarray:
    return np.full(n, value, dtype=np.float64)


def _zeros_array(n: int) -> np.ndarray:
    return np.zeros(n)


def _falses_array(n: int) -> np.ndarray:
    return np.zeros(n, dtype=bool)


class _Float:
    """One arm: Python floats in, Python floats out."""

    scalar = True
    name = "float"

    def __init__(self) -> None:
        self.erf: Callable[[Any], Any] = math.erf
        self.tanh: Callable[[Any], Any] = math.tanh
        self.cos: Callable[[Any], Any] = math.cos
        self.abs: Callable[[Any], Any] = abs
        self.clip: Callable[[Any, Any, Any], Any] = _clip
        self.where: Callable[[Any, Any, Any], Any] = _where
        self.maximum: Callable[[Any, Any], Any] = _maximum
        self.minimum: Callable[[Any, Any], Any] = _minimum
        self.any: Callable[[Any], bool] = bool
        self.all: Callable[[Any], bool] = bool
        self.full: Callable[[int, float], Any] = _full_float
        self.zeros: Callable[[int], Any] = _zeros_float
        self.falses: Callable[[int], Any] = _falses_float


class _Array:
    """B arms: numpy arrays (B,) in, arrays (B,) out; libm's or numpy's transcendentals."""

    scalar = False

    def __init__(self, exact: bool) -> None:
        self.exact = exact
        self.name = "array" if exact else "numpy"
        if exact:
            self.erf: Callable[[Any], Any] = libm(math.erf)
            self.tanh: Callable[[Any], Any] = libm(math.tanh)
            self.cos: Callable[[Any], Any] = libm(math.cos)
        else:
            self.erf = scipy.special.erf
            self.tanh = np.tanh
            self.cos = np.cos
        self.abs: Callable[[Any], Any] = np.abs
        self.clip: Callable[[Any, Any, Any], Any] = _array_clip
        self.where: Callable[[Any, Any, Any], Any] = np.where
        self.maximum: Callable[[Any, Any], Any] = np.maximum
        self.minimum: Callable[[Any, Any], Any] = np.minimum
        self.any: Callable[[Any], bool] = _array_any
        self.all: Callable[[Any], bool] = _array_all
        self.full: Callable[[int, float], Any] = _full_array
        self.zeros: Callable[[int], Any] = _zeros_array
        self.falses: Callable[[int], Any] = _falses_array


FLOAT = _Float()
#: B arms with libm's transcendentals: bit for bit the float path.
ARRAY = _Array(exact=True)
#: B arms with numpy's transcendentals: the fast batch (see the module docstring).
NUMPY = _Array(exact=False)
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
