"""Scenarios: what to run, read from TOML and checked."""

from arm_control.scenario.spec import *  # noqa: F401,F403
from arm_control.scenario.spec import load  # noqa: F401
