"""Shared fixtures: no MuJoCo control callback may outlive a test, and no test writes here."""

from __future__ import annotations

import os

# MuJoCo picks its GL backend once, when it is imported: set EGL (offscreen) before that.
os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import matplotlib  # noqa: E402
import mujoco  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis.database import DirectoryBasedExampleDatabase  # noqa: E402

matplotlib.use("Agg")

#: Hypothesis keeps every failing example it finds here, in the checkout (the tests run in
#: scratch folders, where its default `.hypothesis` would be lost). Committed, it makes CI
#: replay each example found on any machine before it draws new ones.
EXAMPLES = DirectoryBasedExampleDatabase(Path(__file__).parent / "data" / "hypothesis")
settings.register_profile("arm_control", database=EXAMPLES)
settings.load_profile("arm_control")
_SUPPRESS = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
# The property tests' profiles (tests/test_properties.py picks one by HYPOTHESIS_PROFILE).
settings.register_profile(
    "ci", max_examples=25, deadline=None, suppress_health_check=_SUPPRESS, database=EXAMPLES
)
settings.register_profile(
    "slow", max_examples=250, deadline=None, suppress_health_check=_SUPPRESS, database=EXAMPLES
)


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
    # The solve cache too: a test never reads what another test (or the user) solved.
    monkeypatch.setenv("ARM_CONTROL_CACHE", str(tmp_path_factory.mktemp("cache")))


class Interrupter:
    """`owner.name` replaced by a wrapper that raises KeyboardInterrupt at its n-th call
    (a Ctrl-C in the middle of a run) and otherwise calls the real one."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, owner: object, name: str, n: int):
        self.monkeypatch, self.owner, self.name = monkeypatch, owner, name
        self.real = getattr(owner, name)
        self.calls = 0

        def interrupted(*args: object, **kw: object) -> object:
            self.calls += 1
            if self.calls == n:
                raise KeyboardInterrupt
            return self.real(*args, **kw)

        monkeypatch.setattr(owner, name, interrupted)

    def restore(self) -> None:
        """Put the real function back (for the resume that follows)."""
        self.monkeypatch.setattr(self.owner, self.name, self.real)


@pytest.fixture
def interrupt_at(monkeypatch):
    """interrupt_at(owner, name, n): an Interrupter on owner.name, undone after the test."""
    return lambda owner, name, n: Interrupter(monkeypatch, owner, name, n)
