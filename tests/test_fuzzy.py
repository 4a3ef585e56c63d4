"""The Table I fuzzy map against values computed by hand."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from arm_control.control import fuzzy


def test_memberships_at_the_corners():
    w = 2.0
    e = np.array([-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0])
    mu_n, mu_zo, mu_p = fuzzy.memberships(e, w)
    assert_allclose(mu_n, [1, 1, 0.5, 0, 0, 0, 0])
    assert_allclose(mu_zo, [0, 0, 0.5, 1, 0.5, 0, 0])
    assert_allclose(mu_p, [0, 0, 0, 0, 0.5, 1, 1])
    assert_allclose(mu_n + mu_zo + mu_p, 1.0)


def test_centroid_output_by_hand():
    # At e = w/2: N fires 0, ZO 0.5, P 0.5; centroid (0 * 0.5 + 1 * 0.5) / 1 = 0.5.
    w = 2.0
    e = np.array([-10.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 10.0])
    assert_allclose(fuzzy.infer(e, w), [-1, -1, -0.5, -0.25, 0, 0.25, 0.5, 1, 1], atol=1e-15)


def test_scalar_path_equals_array_path():
    e = np.linspace(-3, 3, 61)
    arr = fuzzy.infer(e, 1.3)
    scal = [fuzzy.infer(float(x), 1.3) for x in e]
    assert_allclose(arr, scal, rtol=0, atol=0)


def test_width_must_be_positive():
    with pytest.raises(ValueError, match="width"):
        fuzzy.memberships(np.zeros(1), 0.0)
