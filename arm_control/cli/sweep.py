"""`arm-control sweep`: every controller on N randomised arms, batched, resumable, on Ray too."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_control import checks, files
from arm_control.cli import common
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.experiments.sweep import DEFAULT_CHUNK, Sweep, SweepSpec, load_models

DEFAULT_N = 1000
DEFAULT_OUT = Path("runs") / "sweep.jsonl"
#: The most batch threads one may ask for: more is a typo (MuJoCo's batch takes a C int).
MAX_THREADS = 1024


@dataclass(frozen=True)
class SweepCommand:
    """What `sweep` was asked for."""

    n: int
    controllers: tuple[str, ...]
    scenario: str | None
    seed: int
    duration: float | None
    out: Path
    json: Path | None
    plot: Path | None
    resume: bool
    force: bool
    threads: int
    chunk: int
    weights: str | None
    force_weights: bool
    ray: str | None
    allow_partial_weights: bool
    quiet: bool
    argv: tuple[str, ...]

    def outputs(self) -> list[files.Output | None]:
        return [
            files.Output("--out", self.out, (".jsonl",), lock=True),
            common.json_output("--json", str(self.json) if self.json else None),
            common.figure_output("--plot", str(self.plot) if self.plot else None),
        ]


def configure(p: argparse.ArgumentParser) -> None:
    names = ", ".join(factory.BATCHED + factory.COUPLED)
    p.add_argument(
        "--n",
        type=int,
        default=DEFAULT_N,
        metavar="N",
        help=f"episodes per controller (default: {DEFAULT_N})",
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: the shipped paper.toml)"
    )
    p.add_argument(
        "--controllers",
        default="all",
        metavar="A,B",
        help=f"a comma-separated list of {names} (n > 1 hinges), or all: every one but "
        f"{', '.join(factory.COUPLED)} (default: all)",
    )
    # The old spelling, as compare and simulate have it: --controller names one, --controllers
    # a list, in every command. Still accepted, not shown.
    p.add_argument("--controller", dest="controllers", help=argparse.SUPPRESS)
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the episode draws (default: 0)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON (.json; - for stdout)")
    p.add_argument(
        "--plot", metavar="FILE", help="IAE histograms and worst-case traces (.png, .pdf, .svg)"
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="the JSON-lines results (.jsonl; default: beside --json, else runs/sweep.jsonl)",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out where it stopped"
    )
    p.add_argument("--force", action="store_true", help="replace an existing results file")
    p.add_argument(
        "--threads", type=int, default=0, metavar="T", help="batch threads (default: 0 = all cores)"
    )
    p.add_argument(
        "--chunk",
        type=int,
        default=DEFAULT_CHUNK,
        metavar="B",
        help=f"episodes stepped together in one batch (default: {DEFAULT_CHUNK})",
    )
    common.add_weights_options(p, partial=True)
    p.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run the chunks as Ray tasks: local (a Ray instance on this machine), auto "
        "or ray://host:port (an existing cluster)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def parse_controllers(text: str) -> tuple[str, ...]:
    """`all`, one name or a comma-separated list."""
    if text.strip() == "all":
        return factory.BATCHED
    names = [s.strip() for s in text.split(",") if s.strip()]
    try:
        return tuple(factory.check_names(names, factory.CONTROLLERS, "controller"))
    except OptionError as exc:
        raise OptionError(f"{exc}, or all") from None


def options(args: argparse.Namespace) -> SweepCommand:
    if args.out:
        out = Path(args.out)
    elif args.json and args.json != common.STDOUT:
        out = Path(args.json).with_name(Path(args.json).stem + ".jsonl")
    else:
        out = DEFAULT_OUT
    return SweepCommand(
        n=args.n,
        controllers=parse_controllers(args.controllers),
        scenario=args.scenario,
        seed=args.seed,
        duration=args.duration,
        out=out,
        json=common.path_or_none(args.json),
        plot=common.path_or_none(args.plot),
        resume=args.resume,
        force=args.force,
        threads=args.threads,
        chunk=args.chunk,
        weights=args.weights,
        force_weights=args.force_weights,
        ray=args.ray,
        allow_partial_weights=args.allow_partial_weights,
        quiet=args.quiet,
        argv=tuple(sys.argv[1:]),
    )


def resume_command(cmd: SweepCommand) -> str:
    """The command line that resumes this sweep."""
    parts = ["arm-control", "sweep", "--n", str(cmd.n), "--seed", str(cmd.seed),
             "--controllers", ",".join(cmd.controllers), "--chunk", str(cmd.chunk),
             "--out", str(cmd.out), "--resume"]  # fmt: skip
    for opt, value in (
        ("--scenario", cmd.scenario),
        ("--duration", cmd.duration),
        ("--json", cmd.json),
        ("--plot", cmd.plot),
        ("--weights", cmd.weights),
        ("--ray", cmd.ray),
    ):
        if value is not None:
            parts += [opt, str(value)]
    if cmd.allow_partial_weights:
        parts.append("--allow-partial-weights")
    return shlex.join(parts)


def format_table(summary: dict[str, Any]) -> str:
    """A plain-text table, one row per controller, with units."""
    cols = ("episodes", "iae_mean", "iae_median", "iae_p95", "iae_worst", "reach_fraction",
            "diverged_fraction", "max_abs_u", "us_per_arm_step")  # fmt: skip
    rows = {name: [s.get(c) for c in cols] for name, s in summary["controllers"].items()}
    return common.table("controller", cols, rows)


def run(cmd: SweepCommand) -> int:
    checks.integer(
        cmd.threads, "--threads (0 = all cores)", minimum=0, maximum=MAX_THREADS, error=OptionError
    )
    files.check(cmd.outputs())
    sc = common.load_scenario(cmd.scenario, cmd.duration)
    spec = SweepSpec(
        scenario=sc,
        controllers=cmd.controllers,
        n=cmd.n,
        seed=cmd.seed,
        chunk=cmd.chunk,
        weights=cmd.weights,
        force_weights=cmd.force_weights,
    )
    from arm_control.closed_loop.arms import check_size

    check_size(sc, min(spec.n, spec.chunk), 4)
    if cmd.ray:
        from arm_control.experiments import distributed

        # Before the results file is touched: no Ray or a bad address is one line and
        # exit 2, not a sweep stopped by an error.
        distributed.check(cmd.ray)
    models = load_models(spec, allow_partial=cmd.allow_partial_weights)
    sw = Sweep(spec, cmd.out)
    sw.start(resume=cmd.resume, force=cmd.force, models_note=models.note)
    print(common.header(sc) + models.warning())
    before = sw.n_done
    total = spec.n * len(spec.controllers)
    todo = sw.units()
    bar = common.progress(len(todo), cmd.quiet, "sweep", unit="chunk")
    try:
        if cmd.ray:
            from arm_control.experiments import distributed

            # Each task steps its chunk on --threads threads (one by default: a task is
            # one CPU of the cluster).
            threads = max(1, cmd.threads)
            distributed.run(
                sw,
                cmd.ray,
                on_chunk=lambda r: bar.update(1),
                threads_per_task=threads,
                on_stuck=_stuck(cmd, sw, total),
            )
        else:
            sw.run(models, threads=cmd.threads, on_chunk=lambda r: bar.update(1))
    except KeyboardInterrupt:
        bar.close()
        _keep_stopped(cmd, sw, total)
        raise
    except Exception:
        bar.close()
        print(
            f"sweep stopped by an error: {sw.n_done} of {total} episodes are in {cmd.out}; "
            f"after fixing it, resume with: {resume_command(cmd)}",
            file=sys.stderr,
        )
        raise
    bar.close()
    summary = sw.summary()
    print(format_table(summary))
    us = summary["us_per_arm_step"]
    ran = sw.n_done - before
    if us is not None:
        print(f"{ran} episodes run, {us:.3f} us per arm-step (chunks of {spec.chunk})")
    else:
        print(f"nothing to run: all {total} episodes were already in {cmd.out}")
    written = [str(cmd.out)]
    if cmd.json:
        common.write_json(cmd.json, summary)
        written.append(str(cmd.json))
    if cmd.plot:
        from arm_control.outputs import plots

        plots.plot_sweep(sw, models, cmd.plot)
        written.append(str(cmd.plot))
    for w in written:
        print(f"wrote {w}")
    return 0


def _keep_stopped(cmd: SweepCommand, sw: Sweep, total: int) -> None:
    """What a stopped sweep keeps and says: its summary in --json, and how to resume."""
    if cmd.json:
        common.write_json(cmd.json, sw.summary())
    print(
        f"stopped: {sw.n_done} of {total} episodes are in {cmd.out}; resume with:\n"
        f"  {resume_command(cmd)}",
        file=sys.stderr,
    )


def _stuck(cmd: SweepCommand, sw: Sweep, total: int) -> Callable[[int], None] | None:
    """What ends the program when a signal goes unanswered while Ray starts (its start
    waits in C++, seconds at a time): the lines an interrupt prints, then the exit. None
    for a caller of cli.main.main(), which is never ended."""
    from arm_control.cli import main as cli_main

    if not cli_main.is_program():
        return None

    def stuck(signum: int) -> None:
        _keep_stopped(cmd, sw, total)
        cli_main.end_now("arm-control sweep", signum, "what finished is written")

    return stuck


def main(args: argparse.Namespace) -> int:
    return run(options(args))
