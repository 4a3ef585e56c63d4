"""`arm-control compare`: the ladder on every scenario, into one folder: tables, figures, .rrd."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from arm_control import files
from arm_control.cli import common
from arm_control.experiments import factory
from arm_control.experiments.compare import CompareOptions, Comparison, compare
from arm_control.experiments.factory import LADDER
from arm_control.experiments.ladder import SCENARIOS
from arm_control.outputs import report

DEFAULT_OUT = Path("runs") / "compare"


@dataclass(frozen=True)
class CompareCommand:
    """What `compare` (and `demo`) was asked for."""

    options: CompareOptions
    scenario: str | None = None
    weights: str | None = None
    force_weights: bool = False
    out_dir: Path = DEFAULT_OUT
    json: Path | None = None
    duration: float | None = None
    seed: int | None = None
    rrd: bool = True
    quiet: bool = False
    force: bool = False  # replace an existing results folder


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="FILE", help="the base scenario (default: paper.toml)")
    p.add_argument(
        "--scenarios",
        default=",".join(SCENARIOS),
        metavar="A,B",
        help=f"which variants (default: all of {', '.join(SCENARIOS)})",
    )
    p.add_argument(
        "--controllers",
        default=",".join(LADDER),
        metavar="A,B",
        help=f"which controllers (default: {', '.join(LADDER)})",
    )
    p.add_argument("--weights", metavar="FILE", help="network weights (default: the shipped ones)")
    p.add_argument(
        "--force-weights",
        action="store_true",
        help="accept weights identified on another arm, with a warning",
    )
    p.add_argument("--ablation", action="store_true", help="also run the ablation of the AFSMC")
    p.add_argument("--json", metavar="FILE", help="also write the JSON here (.json)")
    p.add_argument(
        "--out-dir",
        metavar="DIR",
        default=str(DEFAULT_OUT),
        help=f"the results folder, written as a whole (default: {DEFAULT_OUT})",
    )
    p.add_argument(
        "--force", action="store_true", help="replace an existing results folder (and --json)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--seed", type=int, metavar="N", help="override [run] seed")
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def split(text: str) -> tuple[str, ...]:
    """A comma-separated option as a tuple of names."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def options(args: argparse.Namespace) -> CompareCommand:
    return CompareCommand(
        options=CompareOptions(
            scenarios=split(args.scenarios),
            controllers=split(args.controllers),
            ablation=args.ablation,
        ),
        scenario=args.scenario,
        weights=args.weights,
        force_weights=args.force_weights,
        out_dir=Path(args.out_dir),
        json=common.path_or_none(args.json),
        duration=args.duration,
        seed=args.seed,
        rrd=not args.no_rrd,
        quiet=args.quiet,
        force=args.force,
    )


def write_folder(cmp: Comparison, folder: Path, rrd: bool) -> list[str]:
    """Everything of a comparison into `folder`: JSON, figures, recording and report."""
    from arm_control.outputs import plots

    written = [common.write_json(folder / "metrics.json", cmp.result)]
    written += plots.write_compare_figures(cmp.runs, folder)
    traces = [tr for row in cmp.runs.values() for tr in row.values()]
    if rrd and traces:
        from arm_control.outputs import recording

        written.append(recording.write_rrd(folder / "compare.rrd", traces))
    figures = [p.name for p in written if p.suffix == ".png"]
    written.append(
        files.write_text(folder / "report.md", report.report_markdown(cmp.result, figures))
    )
    return [p.name for p in written]


def run(cmd: CompareCommand) -> tuple[Comparison, list[Path]]:
    """Everything `compare` does; returns the comparison and the files written.

    The folder is written as a whole: into a staging folder that replaces `out_dir` when
    everything is written. After Ctrl-C the finished runs are written the same way and
    marked interrupted, then the interrupt goes on.
    """
    json_out = common.json_output("--json", str(cmd.json) if cmd.json else None, costly=True)
    folder = files.Output("--out-dir", cmd.out_dir, kind="folder", costly=True)
    files.check([folder, json_out], force=cmd.force)
    base = common.load_scenario(cmd.scenario, cmd.duration, cmd.seed)
    names = list(cmd.options.controllers)
    models = factory.Models.load(
        base, names, weights=cmd.weights, force=cmd.force_weights, ablation=cmd.options.ablation
    )
    print(common.header(base))
    bar = common.progress(cmd.options.runs, cmd.quiet, "compare")
    try:
        cmp = compare(base, models, cmd.options, on_run=lambda s, c: bar.update(1))
    finally:
        bar.close()
    with files.staged_folder(cmd.out_dir, force=True) as stage:
        names_written = write_folder(cmp, stage, cmd.rrd)
    written = [cmd.out_dir / n for n in names_written]
    if cmd.json:
        written.append(common.write_json(cmd.json, cmp.result))
    return cmp, written


def main(args: argparse.Namespace) -> int:
    cmp, written = run(options(args))
    result = cmp.result
    print(report.markdown_table(result["scenarios"]))
    if "ablation" in result:
        print()
        print(report.markdown_table(result["ablation"], first="variant"))
    print()
    print(report.claims_markdown(result["claims"]))
    print()
    for p in written:
        print(f"wrote {p}")
    if cmp.interrupted:
        raise KeyboardInterrupt
    return 0
