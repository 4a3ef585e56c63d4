"""The few operations the laws use, on (B, n) arrays two ways (and on casadi symbols).

Every law, estimator and the fuzzy map is written once against this interface. `ARRAY`
and `NUMPY` run B arms on numpy arrays of shape (B, n), n hinges each (or (B,)): one arm
is B = 1 and one hinge n = 1. Every operation is elementwise, so the joint axis changes
nothing of an entry's arithmetic and a (B, 1) run has the bits of a (B,) one. One arm's
loop runs a law through a step generated from its own on `ARRAY` (`control.specialise`),
Python floats entry by entry with `ARRAY`'s bits.
Each operation is an attribute of the flavour's instance (not a method), so
that a law reads it as cheaply as a local.

The two array flavours differ only in their transcendental functions (tanh, erf, cos):

- `ARRAY` takes libm's, which `math` uses, entry by entry (`libm`): bit for bit one arm's
  generated step, at about 100 us for 256 entries. A batch run on it gives each arm's single-arm
  trace exactly (tests/test_sweep.py checks this to 1e-9, in fact bit for bit).
- `NUMPY` takes numpy's own tanh and cos and scipy's erf, about 2, 6 and 4 us for 256
  entries, and computes a layer of tanh units as one (H, B) array (its heads summed unit
  by unit, in order, so that an arm's bits do not depend on the size of its batch, nor
  on where in it the arm sits). Numpy's tanh and scipy's erf differ from libm's in the
  last bit on about a quarter and a tenth of the entries (numpy's cos is libm's here).
  Batches run on it by default (`closed_loop.core.run_batch`: the sweeps and the episode
  statistics).

How far `NUMPY` drifts from `ARRAY`, measured: a batch on it against `simulate` of each
arm alone (libm's), every batched law, 3 to 4 arms each.
A last-bit difference of tanh or erf enters at the first tick; a sliding mode that
chatters, switching erf(s / eps) on a thin layer, amplifies it into another switching
sequence, while a smooth one damps it:

- default gains (eps = 0.05 rad/s, K = 3), the trained network or the true model, 10 s,
  and the test variants (noise, substeps, payload, mismatch): traces within 5e-16 rad,
  every metric within 1e-13 relative;
- the untrained network (nnsmc_no_de), which chatters with the default gains: traces
  part by up to 8e-5 rad and the command by up to 64 N m at single ticks; IAE 6e-5, ISE
  3e-5, ITAE 2e-4 relative, the share of saturated ticks by up to 0.014 (7 ticks of 500),
  the control's total variation by up to 11%;
- chattering gains (eps = 1e-4, K = 30, with and without 0.05 rad/s velocity noise), 4 s:
  traces part by up to 1e-3 rad; IAE by up to 4.6e-3, ISE 1.4e-4, ITAE 3.6e-2, the RMS
  and max error after 1 s 6e-2 relative, the saturated share 5e-3; t_reach and t_settle
  did not move in any run.

`NUMPY_TOLERANCE` states the bounds a batch is held to (tests/test_sweep.py), a margin
above these: IAE and ISE 1e-2 relative, ITAE 0.1, the errors after 1 s 0.2, the total
variation 0.3, max |u| 1e-9, the saturated share 0.03 absolute, t_reach 10 ms and t_settle
0.5 s (one more excursion out of the 0.01 rad band would move it by a whole stretch);
and where nothing chatters, IAE to `NUMPY_SMOOTH_RTOL` = 1e-9. `ARRAY` keeps the bit for
bit agreement for whoever needs it (`run_batch(..., ops=ops.ARRAY)`).

Both array flavours give a machine's own bits: numpy picks its SIMD kernels by CPU, so a
`NUMPY` chunk of a sweep is reproducible on one kind of CPU, not across kinds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: Entries up to which an array is cheaper to handle as a list of floats than through a
#: numpy call (one arm's (1, n) numbers, n <= 7: about 1 us a numpy call, 0.1 us an entry).
SMALL = 16


def libm(fn: Callable[[float], float]) -> Callable[[Any], np.ndarray]:
    """`fn` (a `math` function) applied to every entry of an array, bit for bit as on floats."""
    ufunc = np.frompyfunc(fn, 1, 1)

    def apply(x: Any) -> np.ndarray:
        if isinstance(x, np.ndarray) and x.size <= SMALL:
            # The same function on the same floats, through a list.
            return np.array([fn(v) for v in x.ravel().tolist()]).reshape(x.shape)
        return np.asarray(ufunc(x), dtype=np.float64)

    return apply


def _external(fn: Callable[..., Any], *args: Any, floats: Any = None) -> Any:
    return fn(*args)


class Weights(tuple):  # type: ignore[type-arg]
    """Per-unit weights of a layer: a tuple of floats (what `ARRAY` reads unit by unit) that also
    holds them as an (H, 1) column, `col` (what the batch path broadcasts)."""

    col: np.ndarray

    def __new__(cls, values: Any) -> Weights:
        self = super().__new__(cls, (float(v) for v in values))
        self.col = np.array(self, dtype=np.float64).reshape(-1, 1)
        self.col.flags.writeable = False
        return self


def tanh_layer_of(tanh: Callable[[Any], Any]) -> Callable[..., list[Any]]:
    """The layer tanh(p x + q y + r) of H units, unit by unit with `tanh`: a list of H."""

    def tanh_layer(p: Weights, q: Weights, r: Weights, x: Any, y: Any) -> list[Any]:
        return [tanh(pj * x + qj * y + rj) for pj, qj, rj in zip(p, q, r, strict=True)]

    return tanh_layer


def weighted_sum(c: Any, w: Weights, z: Any) -> Any:
    """c + sum_j w_j z_j, added unit by unit in order (z as `tanh_layer` returns it)."""
    for wj, zj in zip(w, z, strict=True):
        c = c + wj * zj
    return c


def _numpy_tanh_layer(p: Weights, q: Weights, r: Weights, x: Any, y: Any) -> np.ndarray:
    # All H units at once: (H, 1, ...) columns against the states ((B,) or (B, n)), an
    # (H, B) or (H, B, n) array.
    pad = max(np.ndim(x), np.ndim(y), 1) - 1
    if pad:
        shape = (-1, 1) + (1,) * pad
        return np.tanh(p.col.reshape(shape) * x + q.col.reshape(shape) * y + r.col.reshape(shape))
    return np.tanh(p.col * x + q.col * y + r.col)


def _numpy_weighted_sum(c: Any, w: Weights, z: np.ndarray) -> np.ndarray:
    # Unit by unit, in order, as on floats: a matrix product's order of additions depends
    # on the BLAS kernel, which depends on B, and would make an arm's bits depend on the
    # size of its batch (a sweep's records must not depend on its chunk size).
    for wj, zj in zip(w, z, strict=True):
        c = c + wj * zj
    return c


def _array_clip(x: Any, lo: Any, hi: Any) -> np.ndarray:
    # min(max(x, lo), hi): a NaN stays NaN, and so does a -0.0.
    return np.minimum(np.maximum(x, lo), hi)


def _array_all(x: Any) -> bool:
    if isinstance(x, np.ndarray) and x.size <= SMALL:
        return all(x.ravel().tolist())
    return bool(np.asarray(x).all())


def _array_any(x: Any) -> bool:
    if isinstance(x, np.ndarray) and x.size <= SMALL:
        return any(x.ravel().tolist())
    return bool(np.asarray(x).any())


def _full_array(n: Any, value: float) -> np.ndarray:
    return np.full(n, value, dtype=np.float64)


def _zeros_array(n: Any) -> np.ndarray:
    return np.zeros(n)


def _falses_array(n: Any) -> np.ndarray:
    return np.zeros(n, dtype=bool)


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
            self.erf = self._first_erf
            self.tanh = np.tanh
            self.cos = np.cos
        self.abs: Callable[[Any], Any] = np.abs
        self.clip: Callable[[Any, Any, Any], Any] = _array_clip
        self.where: Callable[[Any, Any, Any], Any] = np.where
        self.maximum: Callable[[Any, Any], Any] = np.maximum
        self.minimum: Callable[[Any, Any], Any] = np.minimum
        self.any: Callable[[Any], bool] = _array_any
        self.all: Callable[[Any], bool] = _array_all
        self.full: Callable[[Any, float], Any] = _full_array
        self.zeros: Callable[[Any], Any] = _zeros_array
        self.falses: Callable[[Any], Any] = _falses_array
        # A layer of tanh units: unit by unit as on floats (the same bits), or all units
        # in one (H, B) array with the heads summed unit by unit.
        self.tanh_layer: Callable[..., Any] = (
            tanh_layer_of(self.tanh) if exact else _numpy_tanh_layer
        )
        self.weighted_sum: Callable[..., Any] = weighted_sum if exact else _numpy_weighted_sum
        self.external: Callable[..., Any] = _external

    def _first_erf(self, x: Any) -> Any:
        # scipy.special costs a quarter of a second to import: only a batch that calls erf
        # pays it, and from then on the attribute is scipy's ufunc itself.
        import scipy.special

        self.erf = scipy.special.erf
        return self.erf(x)


#: How closely a run on `NUMPY` gives `ARRAY`'s metrics (`closed_loop.metrics`),
#: whatever the law and gains, chattering included: relative for the integrals, the
#: errors after 1 s, max |u| and the control's total variation, absolute for the share of
#: saturated ticks and for t_reach and t_settle (s). The measurements behind each bound
#: are in the module docstring; tests/test_sweep.py holds the batch to them.
NUMPY_TOLERANCE = {
    "iae": 1e-2,
    "ise": 1e-2,
    "itae": 1e-1,
    "rms_error_after_1s": 2e-1,
    "max_error_after_1s": 2e-1,
    "max_abs_u": 1e-9,
    "control_tv": 3e-1,
    "saturation_fraction": 0.03,
    "t_reach": 0.01,
    "t_settle": 0.5,
}
#: The metrics of NUMPY_TOLERANCE held absolutely, not relatively.
NUMPY_ABSOLUTE = ("saturation_fraction", "t_reach", "t_settle")
#: Where no sliding mode chatters (the default gains, a trained network), NUMPY gives the
#: IAE on `ARRAY` to this (relative; measured 1e-15).
NUMPY_SMOOTH_RTOL = 1e-9


#: B arms with libm's transcendentals: each arm's bits whatever the batch.
ARRAY = _Array(exact=True)
#: B arms with numpy's transcendentals: the fast batch (see the module docstring).
NUMPY = _Array(exact=False)
Ops = _Array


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
        self.tanh_layer = tanh_layer_of(ca.tanh)
        self.weighted_sum = weighted_sum


class _SymbolicArray:
    """casadi scalars held in numpy object arrays of shape (B, n): an estimator's (B, n)
    form (the n-joint network) evaluated into expressions, entry by entry (the MPC on n
    joints)."""

    scalar = False
    exact = True
    name = "symbolic array"

    def __init__(self) -> None:
        one = symbolic()  # the scalar flavour's operations, applied entry by entry
        self.tanh, self.cos, self.erf, self.abs = (
            np.frompyfunc(f, 1, 1) for f in (one.tanh, one.cos, one.erf, one.abs)
        )
        self.maximum, self.minimum = (
            np.frompyfunc(one.maximum, 2, 1),
            np.frompyfunc(one.minimum, 2, 1),
        )
        self.where, self.clip = np.frompyfunc(one.where, 3, 1), np.frompyfunc(one.clip, 3, 1)


_SYMBOLIC: list[_Symbolic] = []
_SYMBOLIC_ARRAY: list[_SymbolicArray] = []


def symbolic() -> _Symbolic:
    """The casadi flavour, built on first use so that casadi is imported only when needed."""
    if not _SYMBOLIC:
        _SYMBOLIC.append(_Symbolic())
    return _SYMBOLIC[0]


def symbolic_array() -> _SymbolicArray:
    """The casadi flavour on (B, n) object arrays, built on first use like `symbolic`."""
    if not _SYMBOLIC_ARRAY:
        _SYMBOLIC_ARRAY.append(_SymbolicArray())
    return _SYMBOLIC_ARRAY[0]
