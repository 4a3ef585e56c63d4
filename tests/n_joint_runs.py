"""Runs of the n-joint arms for the tests of the outputs, from scripts/n_joint_pictures.py:
a PD with gravity compensation stepped in MuJoCo, as (T, n) arrays and as a Trace of the
n-joint contract (until the n-joint loop lands, a Trace without today's (T,) check)."""

from __future__ import annotations

from pathlib import Path

import script_module

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
TWO_LINK = MODELS / "two_link_scene.xml"
SEVEN_LINK = MODELS / "seven_link_scene.xml"

pictures = script_module.load("n_joint_pictures")

pd_run = pictures.pd_run
as_trace = pictures.as_trace
PdRun = pictures.PdRun
