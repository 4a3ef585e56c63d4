"""Shared fixtures: no MuJoCo control callback may outlive a test."""

from __future__ import annotations

import os

import matplotlib
import mujoco
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True)
def no_control_callback_left():
    assert mujoco.get_mjcb_control() is None, "a control callback was installed before the test"
    yield
    assert mujoco.get_mjcb_control() is None, "the test left a control callback installed"
