"""What the commands share: loading a scenario with its overrides, progress, JSON, a header."""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path
from typing import Any

from arm_control import api, files, jsontext
from arm_control.errors import OptionError
from arm_control.plant.contacts import Contacts
from arm_control.scenario.spec import Scenario


def load_scenario(
    path: str | None, duration: float | None = None, seed: int | None = None
) -> Scenario:
    """The scenario file (None: the shipped default) with --duration and --seed, checked.

    Raises:
        ScenarioError, ModelError: the file or its MJCF is wrong.
        OptionError: an override out of range.
    """
    return api.load_scenario(path, duration=duration, seed=seed)


def header(sc: Scenario) -> str:
    """One line naming the scenario and where its saturation and timestep came from."""
    from arm_control.checks import printable

    arm = sc.arm
    touch = ""
    if arm.contacts:
        # Contacts change what the network learns and what the laws face, and the limit's
        # rigid-body dynamics have none: said on every command's first line.
        touch = f"; warning: {Contacts(arm.contacts).message()}"
    name = printable(sc.name)  # a Scenario built in code may hold any name
    if arm.n_joints > 1:
        limits = ", ".join(
            f"{j} {u:g}" for j, u in zip(arm.joints, arm.umax_per_joint, strict=True)
        )
        return (
            f"scenario {name}: {arm.n_joints} hinges, umax {limits} N m ({arm.umax_source}), "
            f"timestep {arm.timestep:g} s ({arm.timestep_source}), control_dt "
            f"{sc.run.control_dt:g} s, {sc.run.duration:g} s, seed {sc.run.seed}"
        ) + touch
    line = (
        f"scenario {name}: umax {arm.umax:g} N m ({arm.umax_source}), timestep "
        f"{arm.timestep:g} s ({arm.timestep_source}), control_dt {sc.run.control_dt:g} s, "
        f"gear {arm.gear:g}, {sc.run.duration:g} s, seed {sc.run.seed}"
    )
    mjcf = arm.mjcf_umax
    if arm.umax_source != "mjcf" and mjcf is not None and abs(arm.umax - mjcf) > 1e-9 * mjcf:
        # A copied scenario's [plant] umax silently beating an edited ctrlrange is the
        # usual surprise with one's own arm.
        line += (
            f"; warning: [plant] umax {arm.umax:g} N m overrides the model's ctrlrange x gear "
            f"{mjcf:g} N m"
        )
    return line + touch


#: The unit of each column the tables print ("" for a count or a status).
UNITS = {
    "iae": "rad s", "ise": "rad^2 s", "itae": "rad s^2", "rms_error_after_1s": "rad",
    "max_error_after_1s": "rad", "t_reach": "s", "t_settle": "s", "saturation_fraction": "share",
    "max_abs_u": "N m", "control_tv": "N m/s", "iae_mean": "rad s", "iae_median": "rad s",
    "iae_p95": "rad s", "iae_worst": "rad s", "reach_fraction": "share",
    "diverged_fraction": "share", "us_per_arm_step": "us", "replay_iae": "rad s",
    "iae_over_bound": "x limit",
}  # fmt: skip
#: What a table shows for a value that does not exist (a band never reached: t_reach null).
MISSING = "\u2013"


#: The columns that hold the time of an event, "never" where it did not happen.
TIMES = ("t_reach", "t_settle")


def cell(value: Any, time: bool = False) -> str:
    """One table cell: floats to 4 significant digits; None (and a number that is not
    finite: a figure that does not exist) as an en dash, or "never" for a `time`."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "never" if time else MISSING
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def table(first: str, columns: tuple[str, ...], rows: dict[str, list[Any]]) -> str:
    """A plain-text table: a header line, a line of units under it, then one line per row."""
    lines = [[first, *columns], ["", *(UNITS.get(c, "") for c in columns)]]
    lines += [
        [name, *(cell(v, c in TIMES) for c, v in zip(columns, values, strict=True))]
        for name, values in rows.items()
    ]
    widths = [max(len(line[i]) for line in lines) for i in range(len(columns) + 1)]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in lines
    )


def path_or_none(value: str | None) -> Path | None:
    return Path(value) if value else None


#: The JSON option's value that means stdout (`--json -`).
STDOUT = "-"
#: The last JSON document meant for stdout; written once, when the command ends.
_stdout_json: list[Any] = []


def json_output(option: str, value: str | None, costly: bool = False) -> files.Output | None:
    """The Output of a JSON file option, or None if it was not given or is stdout."""
    if not value or value == STDOUT:
        return None
    return files.Output(option, Path(value), (".json",), costly)


def flush_stdout_json(stream: Any) -> None:
    """Write the JSON kept for stdout, if any (cli.main calls this when a command ends, so
    that a command that writes its JSON twice, as identify and an interrupted sweep do,
    still gives one document)."""
    if _stdout_json:
        data = _stdout_json.pop()
        _stdout_json.clear()
        stream.write(jsontext.dumps(data, indent=2) + "\n")


def figure_output(option: str, value: str | None) -> files.Output | None:
    """The Output of a figure option (PNG, PDF or SVG), or None if it was not given."""
    return None if not value else files.Output(option, Path(value), files.FIGURE_SUFFIXES)


def write_json(path: Path, data: Any) -> Path:
    """JSON with two-space indentation, written atomically (`-`: kept for stdout)."""
    if str(path) == STDOUT:
        _stdout_json[:] = [data]
        return Path("<stdout>")
    return files.write_text(path, jsontext.dumps(data, indent=2) + "\n")


def on_terminal() -> bool:
    """Whether stderr is a terminal: progress bars are drawn only there."""
    return sys.stderr.isatty()


def progress(total: int, quiet: bool, desc: str, unit: str = "run") -> Any:
    """A tqdm bar on stderr, off when quiet or when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=quiet or not on_terminal(),
        file=sys.stderr,
        leave=False,
    )


def add_weights_options(
    p: argparse.ArgumentParser, *, partial: bool = False, poor: bool = False
) -> None:
    """--weights and --force-weights, and where the command checks them, the options that
    accept weights of an interrupted identification (`partial`) or a poor fit (`poor`)."""
    p.add_argument("--weights", metavar="FILE", help="network weights (default: the shipped ones)")
    p.add_argument(
        "--force-weights",
        action="store_true",
        help="accept weights identified on another arm, with a warning",
    )
    if partial:
        p.add_argument(
            "--allow-partial-weights",
            action="store_true",
            help="use weights whose identification was interrupted (their metadata says "
            "so), with a warning",
        )
    if poor:
        p.add_argument(
            "--allow-poor-weights",
            action="store_true",
            help="use weights that fit the arm poorly (held-out NMSE above 0.2, or a learned "
            "torque limit 20%% off the arm's), with a warning",
        )


def add_cache_options(p: argparse.ArgumentParser, what: str) -> None:
    """--cache DIR and --no-cache, the same on every command that solves limits."""
    p.add_argument(
        "--cache",
        metavar="DIR",
        help=f"the cache of {what}, each limit's starts included (default: $ARM_CONTROL_CACHE, "
        "else $XDG_CACHE_HOME/arm-control or ~/.cache/arm-control)",
    )
    p.add_argument("--no-cache", action="store_true", help="solve everything afresh, keep nothing")


def cache_of(args: argparse.Namespace) -> str | None:
    """The cache folder the options name: --cache, none with --no-cache, else the default
    (or none, with one warning, where the default cannot be written: a read-only $HOME)."""

    if args.no_cache:
        if args.cache:
            raise OptionError("--cache and --no-cache contradict each other; give one")
        return None
    if not args.cache:
        return default_cache()
    folder = Path(args.cache)
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"--cache {folder}: exists and is not a folder")
    return str(folder)


def default_cache() -> str | None:
    """The default cache folder (`solves.default_cache_dir`), or None with one warning
    where it cannot be written: the run goes on without a cache, as with --no-cache."""
    from arm_control.optimal import solves

    folder = solves.default_cache_dir()
    why = files.unusable_folder(folder)
    if why is None:
        return str(folder)
    warnings.warn(
        f"the default cache {folder} cannot be used ({why}); running without a cache "
        "(name one with --cache DIR)",
        stacklevel=2,
    )
    return None
