"""Shared fixtures: no MuJoCo control callback may outlive a test, and no test writes here."""

from __future__ import annotations

import os

# MuJoCo picks its GL backend once, when it is imported: set EGL (offscreen) before that.
os.environ.setdefault("MUJOCO_GL", "egl")

import matplotlib  # noqa: E402
import mujoco  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")


@pytest.fixture(autouse=True)
def no_control_callback_left():
    assert mujoco.get_mjcb_control() is None, "a control callback was installed before the test"
    yield
    assert mujoco.get_mjcb_control() is None, "the test left a control callback installed"


@pytest.fixture(autouse=True)
def in_a_scratch_folder(tmp_path_factory, monkeypatch):
    """Every test runs in a folder of its own, so that nothing it writes by a relative path
    (runs/, MuJoCo's MUJOCO_LOG.TXT) lands in the checkout."""
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
