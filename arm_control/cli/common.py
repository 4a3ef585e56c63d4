"""What the commands share: loading a scenario with its overrides, progress, JSON, a header."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from arm_control import files
from arm_control.errors import OptionError
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario


def load_scenario(
    path: str | None, duration: float | None = None, seed: int | None = None
) -> Scenario:
    """The scenario file (None: the shipped default) with --duration and --seed, checked.

    Raises:
        ScenarioError, ModelError: the file or its MJCF is wrong.
        OptionError: an override out of range.
    """
    sc = scenario_mod.load(path)
    changes: dict[str, Any] = {}
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise OptionError(f"--duration must be a finite number > 0, got {duration}")
        changes["duration"] = duration
    if seed is not None:
        if seed < 0:
            raise OptionError(f"--seed must be >= 0, got {seed}")
        changes["seed"] = seed
    return sc.replace(run=changes) if changes else sc


def header(sc: Scenario) -> str:
    """One line naming the scenario and where its saturation and timestep came from."""
    arm = sc.arm
    return (
        f"scenario {sc.name}: umax {arm.umax:g} N m ({arm.umax_source}), timestep "
        f"{arm.timestep:g} s ({arm.timestep_source}), control_dt {sc.run.control_dt:g} s, "
        f"gear {arm.gear:g}, {sc.run.duration:g} s, seed {sc.run.seed}"
    )


def path_or_none(value: str | None) -> Path | None:
    return Path(value) if value else None


def json_output(option: str, value: str | None, costly: bool = False) -> files.Output | None:
    """The Output of a JSON file option, or None if it was not given."""
    return None if not value else files.Output(option, Path(value), (".json",), costly)


def figure_output(option: str, value: str | None) -> files.Output | None:
    """The Output of a figure option (PNG, PDF or SVG), or None if it was not given."""
    return None if not value else files.Output(option, Path(value), files.FIGURE_SUFFIXES)


def write_json(path: Path, data: Any) -> Path:
    """JSON with two-space indentation, written atomically."""
    return files.write_text(path, json.dumps(data, indent=2, allow_nan=True) + "\n")


def progress(total: int, quiet: bool, desc: str, unit: str = "run") -> Any:
    """A tqdm bar on stderr, off when quiet or when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=quiet or not sys.stderr.isatty(),
        file=sys.stderr,
        leave=False,
    )
