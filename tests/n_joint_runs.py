"""Runs of the n-joint arms for the tests of the outputs, from scripts/n_joint_pictures.py:
a PD with gravity compensation stepped in MuJoCo, as (T, n) arrays and as a Trace of the
n-joint contract (until the n-joint loop lands, a Trace without today's (T,) check)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
TWO_LINK = MODELS / "two_link_scene.xml"
SEVEN_LINK = MODELS / "seven_link_scene.xml"

_spec = importlib.util.spec_from_file_location(
    "n_joint_pictures", ROOT / "scripts" / "n_joint_pictures.py"
)
assert _spec is not None and _spec.loader is not None
pictures = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = pictures  # its dataclasses look their module up there
_spec.loader.exec_module(pictures)

pd_run = pictures.pd_run
as_trace = pictures.as_trace
PdRun = pictures.PdRun
