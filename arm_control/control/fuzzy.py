"""The fuzzy map F of Table I: memberships N, ZO, P on e_m and the rules N->N, ZO->ZO, P->P."""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_control import checks
from arm_control.control.gains import INFERENCES  # noqa: F401  (re-exported)
from arm_control.control.ops import ARRAY, Ops

#: Centroids of the output sets N, ZO and P: triangles of half-width 1 on [-2, 2].
OUTPUT_CENTROIDS = (-1.0, 0.0, 1.0)
#: The output universe of the Mamdani inference, sampled as scikit-fuzzy samples its own.
MAMDANI_UNIVERSE = np.linspace(-2.0, 2.0, 801)


def memberships(e: Any, width: Any, o: Ops = ARRAY) -> tuple[Any, Any, Any]:
    """Degrees of N, ZO and P for the input e (Table I).

    N is 1 for e <= -width and falls linearly to 0 at e = 0; ZO is a triangle that peaks
    at e = 0 and reaches 0 at +-width; P mirrors N. They sum to 1 everywhere.

    Args:
        e: the input, e_m in rad/s^2, a float or an array.
        width: the half-width of ZO, rad/s^2, > 0: a float, or one per joint ((n,)).
        o: the number flavour.

    Returns:
        (mu_N, mu_ZO, mu_P), each of e's kind, in [0, 1].
    """
    # One comparison a tick (per joint: an (n,) width); checks words the refusal.
    if not (np.all(width > 0) if isinstance(width, np.ndarray) else width > 0):
        checks.numbers(width, "fuzzy width", above=0)
    x = e / width
    mu_n = o.clip(-x, 0.0, 1.0)
    mu_p = o.clip(x, 0.0, 1.0)
    return mu_n, 1.0 - mu_n - mu_p, mu_p


def infer(e: Any, width: float, o: Ops = ARRAY) -> Any:
    """F(e_m): Table I with product implication, sum aggregation and centroid defuzzification.

    With product implication each output set is scaled by its rule's firing degree; the
    centroid of their sum is then exactly the firing-weighted mean of the sets' centroids,
    sum_i mu_i c_i / sum_i mu_i, since the output sets have equal areas. The result is a
    smooth sign function in [-1, 1]; with these memberships it equals clip(e / width, -1, 1).

    Args:
        e: e_m, rad/s^2, a float or an array.
        width: the half-width of ZO, rad/s^2.
        o: the number flavour.

    Returns:
        F(e), of e's kind, in [-1, 1].
    """
    mu_n, mu_zo, mu_p = memberships(e, width, o)
    c_n, c_zo, c_p = OUTPUT_CENTROIDS
    return (c_n * mu_n + c_zo * mu_zo + c_p * mu_p) / (mu_n + mu_zo + mu_p)


def _mamdani_array(e: np.ndarray, width: float) -> np.ndarray:
    """Mamdani's F on an array: min implication, max aggregation, centroid (see `mamdani`)."""
    e = np.asarray(e, dtype=np.float64)
    mu = memberships(e, width, ARRAY)
    y = MAMDANI_UNIVERSE
    agg = np.zeros((*e.shape, y.size))
    for degree, centre in zip(mu, OUTPUT_CENTROIDS, strict=True):
        shape = np.clip(1.0 - np.abs(y - centre), 0.0, 1.0)
        agg = np.maximum(agg, np.minimum(np.asarray(degree)[..., None], shape))
    # The trapezoidal rule over the sampled universe; the memberships sum to 1, so some
    # rule always fires and the area is never zero.
    area = np.trapezoid(agg, y, axis=-1)
    return np.asarray(np.trapezoid(agg * y, y, axis=-1) / area)


def mamdani(e: Any, width: float, o: Ops = ARRAY) -> Any:
    """F(e_m): Table I with Mamdani's min implication, max aggregation and centroid.

    Each output set (a triangle of half-width 1 at the centroids -1, 0, 1) is clipped at
    its rule's firing degree, the clipped sets are joined by their maximum, and F is the
    centroid of that shape over the universe [-2, 2] (801 samples, the trapezoidal rule).
    It is a smooth sign function in [-1, 1] like `infer`, but not the same one: at
    e = width / 4 it gives 0.289 where `infer` gives 0.25.

    Defined once, on arrays.
    """
    return _mamdani_array(e, width)


def inference(name: str) -> Any:
    """The F of an inference method's name (one of INFERENCES)."""
    if name == "product":
        return infer
    if name == "mamdani":
        return mamdani
    raise ValueError(f"fuzzy inference must be one of {', '.join(INFERENCES)}, got {name!r}")
