"""`arm-control compare`: the ladder on every scenario, into one folder: tables, figures, .rrd."""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_control import files, interrupts
from arm_control.cli import common
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.experiments.compare import (
    Checkpoint,
    CompareOptions,
    Comparison,
    check_limit_models,
    compare,
)
from arm_control.experiments.factory import COMPARED, CONTROLLERS
from arm_control.experiments.ladder import SCENARIOS
from arm_control.outputs import report

DEFAULT_OUT = Path("runs") / "compare"
#: The episode records of a statistics run, in its folder.
EPISODES_FILE = "episodes.jsonl"


@dataclass(frozen=True)
class CompareCommand:
    """What `compare` (and `demo`) was asked for."""

    options: CompareOptions
    scenario: str | None = None
    weights: str | None = None
    force_weights: bool = False
    allow_partial_weights: bool = False  # use weights whose identification was interrupted
    allow_poor_weights: bool = False  # use weights that fit the arm poorly
    out_dir: Path = DEFAULT_OUT
    json: Path | None = None
    duration: float | None = None
    seed: int | None = None
    rrd: bool = True
    quiet: bool = False
    force: bool = False  # replace an existing results folder
    # (scenario, controller, t0, t1): a run to render as arm.mp4, from t0 to t1 s.
    video: tuple[str, str, float, float] | None = None
    resume: bool = False  # continue the interrupted statistics in <out_dir>.partial
    figure_format: str = "png"  # png, svg or pdf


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
        default=",".join(COMPARED),
        metavar="A,B",
        help=f"which controllers, of {', '.join(CONTROLLERS)} (default: all but afsmc_plan)",
    )
    common.add_weights_options(p, partial=True, poor=True)
    p.add_argument("--ablation", action="store_true", help="also run the ablation of the AFSMC")
    p.add_argument(
        "--episodes",
        type=int,
        default=0,
        metavar="N",
        help="statistics: every controller, the MPC included, on the same N episodes per "
        "scenario, each against its own physical limit (default: 0)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        metavar="W",
        help="processes for the episodes' bounds and MPC runs (default: 0, one per core)",
    )
    common.add_cache_options(p, "solved limits and MPC episodes")
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="solve the episodes' bounds and MPC runs as Ray tasks: local, auto, "
        "ray://host:port or host:port (the same results)",
    )
    p.add_argument(
        "--no-de-seeds",
        type=int,
        default=0,
        metavar="S",
        help='seeds of each of the three readings of "DE deactivated" (default: 0, skip)',
    )
    p.add_argument("--no-bound", action="store_true", help="skip the physical limit")
    p.add_argument("--grid-dt", type=float, metavar="S", help="the bound's control grid, s")
    p.add_argument("--threads", type=int, default=0, metavar="T", help="batch threads (0: all)")
    p.add_argument("--json", metavar="FILE", help="also write the JSON here (.json; - for stdout)")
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
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted --episodes run from <out-dir>.partial",
    )
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    add_figure_format(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_figure_format(p: argparse.ArgumentParser) -> None:
    """--figure-format, shared by compare and demo."""
    from arm_control.outputs.plots import FORMATS

    p.add_argument(
        "--figure-format",
        choices=FORMATS,
        default="png",
        help="the figures' format: png (shown in report.md), or svg or pdf for papers "
        "(default: png)",
    )


def split(text: str) -> tuple[str, ...]:
    """A comma-separated option as a tuple of names."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def options(args: argparse.Namespace) -> CompareCommand:
    return CompareCommand(
        options=CompareOptions(
            scenarios=split(args.scenarios),
            controllers=split(args.controllers),
            ablation=args.ablation,
            bound=not args.no_bound,
            grid_dt=args.grid_dt,
            episodes=args.episodes,
            no_de_seeds=args.no_de_seeds,
            threads=args.threads,
            workers=args.workers,
            cache=common.cache_of(args),
            cache_optional=not args.cache,
            ray=args.ray,
        ),
        scenario=args.scenario,
        weights=args.weights,
        force_weights=args.force_weights,
        allow_partial_weights=args.allow_partial_weights,
        allow_poor_weights=args.allow_poor_weights,
        out_dir=Path(os.path.normpath(args.out_dir)),
        json=common.path_or_none(args.json),
        duration=args.duration,
        seed=args.seed,
        rrd=not args.no_rrd,
        quiet=args.quiet,
        force=args.force,
        resume=args.resume,
        figure_format=args.figure_format,
    )


def write_folder(
    cmp: Comparison,
    folder: Path,
    rrd: bool,
    video: tuple[str, str, float, float] | None = None,
    fmt: str = "png",
    *,
    figures: bool = True,
) -> list[str]:
    """Everything of a comparison into `folder`: JSON, figures, recording, video, report.

    Without `figures` (an interrupted run, which must end within 2 s) only the JSON, the
    report and the recording are written: what finished, without drawing it.
    """
    written = [common.write_json(folder / "metrics.json", cmp.result)]
    if figures:
        from arm_control.outputs import plots

        written += plots.write_compare_figures(cmp.runs, folder, cmp.result, fmt)
    traces = [tr for row in cmp.runs.values() for tr in row.values()]
    if rrd and traces:
        from arm_control.outputs import recording

        # One recording per scenario, every controller in it: the panels overlay them.
        written.append(recording.write_rrd(folder / "compare.rrd", cmp.runs))
    if video is not None and video[1] in cmp.runs.get(video[0], {}):
        from arm_control.outputs import video as video_mod

        trace = cmp.runs[video[0]][video[1]]
        info = video_mod.render_trace(folder / "arm.mp4", trace, t0=video[2], t1=video[3])
        written.append(info.path)
    # A PDF does not show inline in Markdown; PNG and SVG do.
    shown = [p.name for p in written if p.suffix in (".png", ".svg")]
    written.append(
        files.write_text(folder / "report.md", report.report_markdown(cmp.result, shown))
    )
    return [p.name for p in written]


#: The seconds an interrupted comparison's recording may take (of the 2 s an exit may):
#: past them the `.partial` folder has its JSON and report but no compare.rrd.
PARTIAL_RRD_S = 1.2


def write_partial(cmp: Comparison, folder: Path, rrd: bool) -> list[str]:
    """What an interrupted comparison finished, into `folder` (its `<out>.partial`), within
    the 2 s an exit may take: the JSON and the report first, with the signals held
    (milliseconds), then the recording, which a second signal stops, and so does the end
    of its PARTIAL_RRD_S (it is written whole or not at all). No figures: drawing them
    takes seconds."""
    with files.signals_held():
        written = [common.write_json(folder / "metrics.json", cmp.result).name]
        written.append(_write_report(cmp, folder))
    traces = [tr for row in cmp.runs.values() for tr in row.values()]
    if rrd and traces:
        from arm_control.outputs import recording

        # The exit says interrupted anyway; the runs are in metrics.json.
        with contextlib.suppress(KeyboardInterrupt), interrupts.deadline(PARTIAL_RRD_S):
            written.append(recording.write_rrd(folder / "compare.rrd", cmp.runs).name)
    return written


def _write_report(cmp: Comparison, folder: Path) -> str:
    """report.md of `cmp` into `folder`, showing the figures already there."""
    shown = sorted(p.name for p in folder.iterdir() if p.suffix in (".png", ".svg"))
    files.write_text(folder / "report.md", report.report_markdown(cmp.result, shown))
    return "report.md"


def partial_message(partial: Path, resumable: bool) -> str:
    """The last line's account of an interrupted comparison: where it is, what to do."""
    then = "continue it with --resume" if resumable else "run again to complete it"
    return f"what finished is in {partial}; {then}"


def partial_of(out_dir: Path) -> Path:
    """Where an interrupted comparison leaves what it finished: `<out_dir>.partial`."""
    return out_dir.with_name(out_dir.name + ".partial")


def run(cmd: CompareCommand) -> tuple[Comparison, list[Path]]:
    """Everything `compare` does; returns the comparison and the files written.

    The folder is written as a whole: into a staging folder that replaces `out_dir` when
    everything is written, with the episode records in `episodes.jsonl`. A statistics run
    saves its episode records in `<out_dir>.partial/episodes.jsonl` as it goes; after Ctrl-C
    the finished runs are written into `<out_dir>.partial/`, marked interrupted, leaving any
    earlier `out_dir` as it was, and `--resume` continues from there.
    """
    json_out = common.json_output("--json", str(cmd.json) if cmd.json else None, costly=True)
    folder = files.Output("--out-dir", cmd.out_dir, kind="folder", costly=True)
    files.check([folder, json_out], force=cmd.force)
    partial = partial_of(cmd.out_dir)
    # Removed with --force, and made the results folder on an interrupt: an output too.
    files.add_output(files.Output("--out-dir", partial, kind="folder"))
    checkpoint_file = partial / EPISODES_FILE
    if cmd.resume and not (checkpoint_file.exists() or checkpoint_file.is_symlink()):
        # Only a missing one here: a folder, a device or a file too large is named as such
        # when the checkpoint is read (`records.read_lines`).
        raise OptionError(
            f"--resume: {checkpoint_file} does not exist; nothing to resume (run without --resume)"
        )
    if not cmd.resume and partial.exists() and not cmd.force:
        raise OptionError(
            f"{partial} holds an interrupted comparison; pass --resume to continue it "
            "or --force to start over"
        )
    # The inputs are read (and each checked against the outputs) before anything is removed.
    base = common.load_scenario(cmd.scenario, cmd.duration, cmd.seed)
    names = list(cmd.options.controllers)
    models = factory.Models.load(
        base,
        names,
        weights=cmd.weights,
        force=cmd.force_weights,
        ablation=cmd.options.ablation,
        allow_partial=cmd.allow_partial_weights,
        allow_poor=cmd.allow_poor_weights,
    )
    if cmd.options.bound:
        check_limit_models(base, "pass --no-bound")
    if cmd.options.cache is not None:
        files.not_an_output(cmd.options.cache, "cache folder")
    if not cmd.resume and partial.exists():
        shutil.rmtree(partial)
    checkpoint = None
    if cmd.options.episodes:
        partial.mkdir(parents=True, exist_ok=True)
        checkpoint = Checkpoint(partial / EPISODES_FILE, base, cmd.options, models.note)
        checkpoint.start(resume=cmd.resume)
    if cmd.video is not None:
        from arm_control.outputs import video as video_mod

        # Before the run: a renderer that cannot start is found now, not after it.
        video_mod.check_renderer(base.model_path)
    if cmd.rrd:
        # Imported now (a second), not after an interrupt, which must end within 2 s.
        from arm_control.outputs import recording  # noqa: F401
    print(common.header(base) + models.warning())
    bar = common.progress(cmd.options.work(), cmd.quiet, "compare", unit="run")
    try:
        cmp = compare(base, models, cmd.options, progress=bar.update, checkpoint=checkpoint)
    finally:
        bar.close()
        if checkpoint is not None:
            checkpoint.close()
    if cmp.interrupted:
        partial.mkdir(parents=True, exist_ok=True)
        return cmp, [partial / n for n in write_partial(cmp, partial, cmd.rrd)]
    try:
        # force again at the moment of replacing: results that appeared meanwhile are kept.
        kept = (EPISODES_FILE,)
        with files.staged_folder(cmd.out_dir, force=cmd.force, kept=kept) as stage:
            # The checkpoint first: if the writing is cut, the staging folder becomes
            # <out>.partial, and must still hold it for --resume.
            if checkpoint is not None:
                shutil.copy(checkpoint.path, stage / EPISODES_FILE)
            names_written = write_folder(cmp, stage, cmd.rrd, cmd.video, cmd.figure_format)
            if checkpoint is not None:
                names_written.append(EPISODES_FILE)
    except KeyboardInterrupt:
        # Cut while writing: what the staging folder held went into <out>.partial; its
        # JSON and report say so (the report names the figures that were finished).
        with files.signals_held():
            cmp.result["interrupted"] = True
            common.write_json(partial / "metrics.json", cmp.result)
            _write_report(cmp, partial)
        raise interrupts.Stopped(partial_message(partial, checkpoint is not None)) from None
    shutil.rmtree(partial, ignore_errors=True)
    written = [cmd.out_dir / n for n in names_written]
    if cmd.json:
        written.append(common.write_json(cmd.json, cmp.result))
    return cmp, written


#: The columns of compare's terminal table, one row per scenario and controller.
TERMINAL_COLUMNS = ("status", "iae", "iae_over_bound", "t_reach", "saturation_fraction",
                    "max_abs_u")  # fmt: skip


def terminal_lines(result: dict[str, Any]) -> list[str]:
    """A comparison for the terminal, in the style of every command's (aligned text with
    units; Markdown is report.md's): the one-seed runs, each scenario's limit, and, with
    episodes, the summary against each episode's own limit and the claims by count."""
    rows = {
        f"{s} {c}": [m.get(k) for k in TERMINAL_COLUMNS]
        for s, row in (result.get("scenarios") or {}).items()
        for c, m in row.items()
    }
    lines = [common.table("scenario controller", TERMINAL_COLUMNS, rows)] if rows else []
    for s, row in (result.get("scenarios") or {}).items():
        for c, m in row.items():
            if m.get("status") not in ("ok", None):
                when = m.get("t_diverged")
                at = f" at {when:.2f} s" if isinstance(when, (int, float)) else ""
                why = f": {m['reason']}" if m.get("reason") else ""
                lines.append(f"{c} on {s}: {m['status']}{at}{why}")
    bounds = result.get("bound") or {}
    if bounds:
        limits = ", ".join(
            f"{s} {common.cell(b.get('iae'))}" if b.get("status") == "ok" else f"{s} -"
            for s, b in bounds.items()
        )
        lines.append(f"the physical limit, IAE (rad s): {limits}")
    if result.get("statistics"):
        lines += report.summary_lines(result)
    else:
        lines += report.claims_lines(result)
    return lines


def main(args: argparse.Namespace) -> int:
    cmd = options(args)
    cmp, written = run(cmd)
    print("\n".join(terminal_lines(cmp.result)))
    if not cmp.interrupted:
        print(f"the tables, the claims and the checks are in {cmd.out_dir / 'report.md'}")
    for p in written:
        print(f"wrote {p}")
    if cmp.interrupted:
        raise interrupts.Stopped(
            partial_message(partial_of(cmd.out_dir), bool(cmd.options.episodes))
        )
    return 0
