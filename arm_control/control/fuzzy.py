"""The fuzzy map of Table I: memberships N, ZO, P on e_m and the rules N->N, ZO->ZO, P->P."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

# Centroids of the output sets N, ZO and P on the normalised output universe [-1, 1].
OUTPUT_CENTROIDS = (-1.0, 0.0, 1.0)


def memberships(e: npt.ArrayLike, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Degrees of N, ZO and P for input e.

    N is 1 for e <= -width and falls linearly to 0 at e = 0; ZO is a triangle that peaks
    at e = 0 and reaches 0 at +-width; P mirrors N. They sum to 1 everywhere.

    Args:
        e: the input, e_m in rad/s^2, any shape.
        width: the half-width of ZO, rad/s^2, > 0.

    Returns:
        (mu_N, mu_ZO, mu_P), each of e's shape, in [0, 1].
    """
    if not width > 0:
        raise ValueError(f"fuzzy width must be > 0, got {width!r}")
    x = np.asarray(e, dtype=float) / width
    mu_n = np.clip(-x, 0.0, 1.0)
    mu_p = np.clip(x, 0.0, 1.0)
    mu_zo = np.clip(1.0 - np.abs(x), 0.0, 1.0)
    return mu_n, mu_zo, mu_p


def infer(e: Any, width: float) -> Any:
    """F(e_m): Table I with product implication, sum aggregation and centroid defuzzification.

    With product implication each output set is scaled by its rule's firing degree; the
    centroid of their sum is then exactly the firing-weighted mean of the sets' centroids,
    sum_i mu_i c_i / sum_i mu_i, for output sets of equal area. The result is a smooth
    sign function in [-1, 1] (with these memberships, clip(e / width, -1, 1)).

    Args:
        e: e_m, rad/s^2, any shape.
        width: the half-width of ZO, rad/s^2.

    Returns:
        F(e) of e's shape (a float for a float), in [-1, 1].
    """
    mu_n: Any
    mu_zo: Any
    mu_p: Any
    if isinstance(e, float):
        # The same memberships as memberships(), spelt out for a Python float.
        x = e / width
        mu_n = 0.0 if x >= 0.0 else (1.0 if x <= -1.0 else -x)
        mu_p = 0.0 if x <= 0.0 else (1.0 if x >= 1.0 else x)
        mu_zo = 1.0 - mu_n - mu_p
    else:
        mu_n, mu_zo, mu_p = memberships(e, width)
    c_n, c_zo, c_p = OUTPUT_CENTROIDS
    return (c_n * mu_n + c_zo * mu_zo + c_p * mu_p) / (mu_n + mu_zo + mu_p)
