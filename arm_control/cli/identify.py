"""`arm-control identify`: the network of eq. (9) fitted by differential evolution, on n joints."""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_control import checks, files
from arm_control.cli import common
from arm_control.errors import OptionError
from arm_control.identification import weights
from arm_control.identification.excitation import ExcitationOptions
from arm_control.identification.fit import (
    MODES,
    Identification,
    IdentifyOptions,
    identify,
    weights_metadata,
)


@dataclass(frozen=True)
class IdentifyCommand:
    """What `identify` was asked for: the options of the search and the outputs."""

    scenario: str | None
    options: IdentifyOptions
    out: Path | None
    json: Path | None
    plot: Path | None
    compare_modes: bool
    force: bool
    quiet: bool
    closed_loop: str | None = None  # the first controller of the closed-loop rounds
    rounds: int = 1

    def outputs(self) -> list[files.Output | None]:
        return [
            None if self.out is None else files.Output("--out", self.out, (".safetensors",), True),
            common.json_output("--json", str(self.json) if self.json else None),
            common.figure_output("--plot", str(self.plot) if self.plot else None),
        ]


def configure(parser: argparse.ArgumentParser) -> None:
    d = IdentifyOptions()
    parser.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: the shipped paper.toml)"
    )
    parser.add_argument("--out", metavar="FILE", help="write the weights here (.safetensors)")
    parser.add_argument(
        "--mode",
        choices=MODES,
        default=d.mode,
        help="hybrid: DE on the hidden layer, heads by least squares; "
        "faithful: DE on every weight (default: %(default)s)",
    )
    parser.add_argument(
        "--generations",
        type=int,
        default=d.generations,
        metavar="N",
        help="DE generations (default: %(default)s)",
    )
    parser.add_argument(
        "--population",
        type=int,
        default=d.population,
        metavar="N",
        help="DE population NP (default: %(default)s)",
    )
    parser.add_argument(
        "--seed", type=int, default=d.seed, metavar="N", help="seed (default: %(default)s)"
    )
    parser.add_argument(
        "--F", type=float, default=d.F, help="DE scale factor (default: %(default)s)"
    )
    parser.add_argument(
        "--C", type=float, default=d.C, help="DE crossover rate (default: %(default)s)"
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=d.noise,
        metavar="SIGMA",
        help="rad/s RMS noise on omega; the acceleration is then differentiated "
        "from it (default: 0, the simulator's acceleration)",
    )
    parser.add_argument(
        "--patience",
        type=int,
        default=d.patience,
        metavar="N",
        help="stop after N generations without improvement (default: never)",
    )
    parser.add_argument(
        "--hidden",
        type=int,
        default=d.hidden,
        metavar="H",
        help="tanh units of the network's hidden layer (default: %(default)s)",
    )
    parser.add_argument(
        "--rollouts",
        type=int,
        default=d.excitation.rollouts,
        metavar="N",
        help="excitation rollouts (default: %(default)s)",
    )
    parser.add_argument(
        "--stride",
        type=int,
        default=d.excitation.stride,
        metavar="N",
        help="training keeps every N-th sample of a rollout (default: %(default)s)",
    )
    parser.add_argument(
        "--path-rollouts",
        type=int,
        default=d.excitation.path_rollouts,
        metavar="N",
        help="extra rollouts started near the reference, where the controller goes "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--closed-loop",
        metavar="CONTROLLER",
        help="then run CONTROLLER on the network, add the states it visits to the path and "
        "identify again (needs --path-rollouts; e.g. mpc)",
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=1,
        metavar="N",
        help="closed-loop rounds, each on the network of the one before (default: %(default)s)",
    )
    parser.add_argument(
        "--compare-modes",
        action="store_true",
        help="also run the other mode on the same data and report it",
    )
    parser.add_argument(
        "--json", metavar="FILE", help="write the report as JSON (.json; - for stdout)"
    )
    parser.add_argument(
        "--plot", metavar="FILE", help="write the identification plot (PNG, PDF, SVG)"
    )
    parser.add_argument(
        "--force", action="store_true", help="replace an existing --out weights file"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _excitation(rollouts: int, stride: int, path_rollouts: int = 0) -> ExcitationOptions:
    """The excitation of `IdentifyOptions` with the rollouts and stride asked for.

    Raises:
        OptionError: one out of range, in one line.
    """
    try:
        return dataclasses.replace(
            IdentifyOptions().excitation,
            rollouts=rollouts,
            stride=stride,
            path_rollouts=path_rollouts,
        )
    except ValueError as exc:
        # The option's own spelling: "ExcitationOptions.path_rollouts" is --path-rollouts.
        text = re.sub(
            r"ExcitationOptions\.(\w+)", lambda m: "--" + m[1].replace("_", "-"), str(exc)
        )
        raise OptionError(text) from None


def options(args: argparse.Namespace) -> IdentifyCommand:
    return IdentifyCommand(
        scenario=args.scenario,
        options=IdentifyOptions(
            mode=args.mode,
            generations=args.generations,
            population=args.population,
            F=args.F,
            C=args.C,
            seed=args.seed,
            noise=args.noise,
            patience=args.patience,
            hidden=args.hidden,
            excitation=_excitation(args.rollouts, args.stride, args.path_rollouts),
        ),
        out=common.path_or_none(args.out),
        json=common.path_or_none(args.json),
        plot=common.path_or_none(args.plot),
        compare_modes=args.compare_modes,
        closed_loop=args.closed_loop,
        rounds=args.rounds,
        force=args.force,
        quiet=args.quiet,
    )


def _g(x: Any, spec: str) -> str:
    """A figure of the summary line; an en dash for one that is missing or not finite (a
    network whose normal equations were singular has no error, not "nan")."""
    if x is None or not math.isfinite(x):
        return common.MISSING
    return format(x, spec)


def _line(ident: Identification) -> str:
    """One run's summary: the figures of eq. (9)'s model, each joint's for n joints."""
    m = ident.metrics
    per = m["metrics_per_joint"]
    levels = ", ".join(_g(a, ".4g") for a in per["level"])

    def fig(key: str) -> str:
        if len(per[key]) == 1:
            return _g(m[key], ".3g")
        return "[" + ", ".join(_g(x, ".3g") for x in per[key]) + "]"

    joints = "" if len(per["level"]) == 1 else f" over {', '.join(m['joints'])}"
    return (
        f"{ident.options.mode}{joints}: nmse_heldout {fig('nmse_heldout')}, "
        f"f_rel_rmse {fig('f_rel_rmse')}, "
        f"g_rel_rmse {fig('g_rel_rmse')}, phi_rmse/umax {fig('phi_rmse_over_umax')}, "
        + (
            f"along the reference f_rel_rmse {fig('f_rel_rmse_path')} and G_rel_rmse "
            f"{fig('G_rel_rmse_path')}, "
            if "f_rel_rmse_path" in per
            else ""
        )
        + f"a {levels} N m, {ident.result.generations} generations x NP "
        f"{ident.options.population}, {ident.wall_s:.1f} s"
    )


def _rounds(
    cmd: IdentifyCommand,
    sc: Any,
    first: Identification,
    report: dict[str, Any],
    progress: Any,
    say: Callable[[str], None],
) -> Identification:
    """The closed-loop rounds after the first identification; returns the last one whose
    network --out holds (an interrupted round's search is reported, not saved). The
    report's top level becomes that identification's, the first's is kept under
    closed_loop.first."""
    assert cmd.closed_loop is not None
    from arm_control.experiments import refine

    loop: dict[str, Any] = {"controller": cmd.closed_loop, "first": first.summary(), "rounds": []}
    report["closed_loop"] = loop
    kept = first

    def done(r: Any) -> None:
        nonlocal kept
        kept = r.identification
        k = len(loop["rounds"]) + 1
        loop["rounds"].append(r.summary())
        if cmd.out is not None:
            meta = weights_metadata(kept, sc)
            meta["closed_loop"] = {"controller": cmd.closed_loop, "rounds": k}
            weights.save(cmd.out, kept.network, meta, replace=True)
        report.update(kept.summary())
        if cmd.json:
            common.write_json(cmd.json, report)
        say(
            f"round {k}: {cmd.closed_loop} on the network before ran {r.trace.status} "
            f"(IAE {_g(loop['rounds'][-1]['run_iae'], '.5g')} rad s); {r.visited} of its "
            f"states added to the path; {_line(kept)}"
        )

    say(f"closed-loop rounds: {cmd.rounds} of {cmd.closed_loop}, each on the network before")
    try:
        made = refine.refine(sc, first, cmd.closed_loop, cmd.rounds, output=progress, done=done)
    except KeyboardInterrupt:
        # In a run, or before a search had a member: nothing of the round to report.
        _stop_rounds(cmd, report, {"status": "interrupted", "saved": False})
        raise
    if made and made[-1].identification.interrupted:
        # Its best member so far is reported, not saved: --out keeps the round before's.
        _stop_rounds(cmd, report, {**made[-1].summary(), "saved": False})
        raise KeyboardInterrupt
    return kept


def _stop_rounds(cmd: IdentifyCommand, report: dict[str, Any], last: dict[str, Any]) -> None:
    """After a signal in a closed-loop round: the round in the JSON, the plot named as not
    written (as after an interrupted first search)."""
    with files.signals_held():
        report["closed_loop"]["rounds"].append(last)
        report["closed_loop"]["interrupted"] = True
        not_written = [f"--plot {cmd.plot}"] if cmd.plot else []
        report["not_written"] = not_written
        if cmd.json:
            common.write_json(cmd.json, report)
    if not_written:
        print(
            f"arm-control identify: not written after the interrupt: {', '.join(not_written)}",
            file=sys.stderr,
        )


def run(cmd: IdentifyCommand) -> int:
    files.check(cmd.outputs(), force=cmd.force)
    sc = common.load_scenario(cmd.scenario)
    # DE draws its bar on a terminal only: in a log file it would be a wall of redraws.
    progress = None if cmd.quiet or not common.on_terminal() else sys.stderr
    say: Callable[[str], None] = (lambda s: None) if cmd.quiet else print
    # As simulate does: the scenario, and a sign that the search has begun.
    say(common.header(sc))
    if cmd.closed_loop is not None:
        from arm_control.experiments import refine

        # Refused before the first search, not after it.
        refine.check_controller(cmd.closed_loop, cmd.options)
        checks.integer(cmd.rounds, "--rounds", minimum=1, error=OptionError)
    ident = identify(sc, cmd.options, output=progress)
    report: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_path": sc.path,
        "weights": str(cmd.out) if cmd.out else None,
        **ident.summary(),
        "not_written": [],
    }
    # Each output is written as soon as it exists, so that a later failure or Ctrl-C
    # loses nothing already produced. After a Ctrl-C in the search the outputs of the best
    # network so far are written (its status says "interrupted"), then the interrupt goes on.
    if cmd.out is not None:
        # Without --force, checked again now: a file that appeared meanwhile is kept.
        weights.save(cmd.out, ident.network, weights_metadata(ident, sc), replace=cmd.force)
        say(f"wrote {cmd.out}")
    if cmd.closed_loop is not None and not ident.interrupted:
        if cmd.json:
            common.write_json(cmd.json, report)
        say(_line(ident))
        ident = _rounds(cmd, sc, ident, report, progress, say)
        said = True
    else:
        said = False
    poor = weights.poor_reason(weights_metadata(ident, sc), sc)
    if poor is not None:
        # Said here, where it can be mended; compare refuses such a network unless told.
        warnings.warn(
            f"the network {poor}; more generations, more rollouts, or the arm's contacts off "
            "(contype and conaffinity 0) may help",
            weights.WeightsWarning,
            stacklevel=1,
        )
    if cmd.json:
        common.write_json(cmd.json, report)
    if not said:
        say(_line(ident))
    runs: list[Identification] = [ident]
    if cmd.compare_modes and not ident.interrupted:
        other = dataclasses.replace(cmd.options, mode=MODES[1 - MODES.index(cmd.options.mode)])
        second = identify(sc, other, data=ident.data, output=progress)
        runs.append(second)
        report["other_mode"] = second.summary()
        if cmd.json:
            common.write_json(cmd.json, report)
        say(_line(second))
    # The plot takes seconds (matplotlib's import alone, under load), more than an exit
    # after a signal may: an interrupted search is not drawn, and a Ctrl-C while it is
    # drawn stops there. The JSON then lists it under not_written.
    interrupted = any(r.interrupted for r in runs)
    cut: KeyboardInterrupt | None = None
    not_written: list[str] = []
    if cmd.plot and interrupted:
        not_written.append(f"--plot {cmd.plot}")
    elif cmd.plot:
        from arm_control.outputs import plots

        try:
            plots.plot_identification(cmd.plot, runs)
        except KeyboardInterrupt as exc:
            cut = exc
            not_written.append(f"--plot {cmd.plot}")
        else:
            say(f"wrote {cmd.plot}")
    if cmd.json and not_written:
        with files.signals_held():
            report["not_written"] = not_written
            common.write_json(cmd.json, report)
    if cmd.json:
        say(f"wrote {cmd.json}")
    if not_written:
        print(
            f"arm-control identify: not written after the interrupt: {', '.join(not_written)}",
            file=sys.stderr,
        )
    if cut is not None:
        raise cut
    if interrupted:
        raise KeyboardInterrupt
    return 0


def main(args: argparse.Namespace) -> int:
    return run(options(args))
