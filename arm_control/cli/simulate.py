"""`arm-control simulate`: one closed-loop run, with metrics, JSON, plot, recording and video."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_control import files
from arm_control.cli import common
from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import Interrupted, simulate
from arm_control.closed_loop.trace import Trace
from arm_control.experiments import factory
from arm_control.scenario.arm import make_plant


@dataclass(frozen=True)
class SimulateOptions:
    """What `simulate` was asked for."""

    scenario: str | None = None
    controller: str = "afsmc"
    duration: float | None = None
    seed: int | None = None
    weights: str | None = None
    force: bool = False
    rrd: Path | None = None
    plot: Path | None = None
    json: Path | None = None
    video: Path | None = None
    spawn: bool = False
    viewer: bool = False

    def outputs(self) -> list[files.Output | None]:
        return [
            common.json_output("--json", str(self.json) if self.json else None),
            common.figure_output("--plot", str(self.plot) if self.plot else None),
            None if self.rrd is None else files.Output("--rrd", self.rrd, (".rrd",)),
            None if self.video is None else files.Output("--video", self.video, (".mp4",)),
        ]


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: the shipped paper.toml)"
    )
    p.add_argument(
        "--controller",
        default="afsmc",
        metavar="NAME",
        help=f"one of {', '.join(factory.CONTROLLERS)} ({', '.join(factory.COUPLED)}: n > 1 "
        "hinges; default: afsmc)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--seed", type=int, metavar="N", help="override [run] seed")
    p.add_argument("--weights", metavar="FILE", help="network weights (default: the shipped ones)")
    # --force-weights as in sweep and compare, which the arm-mismatch error names. --force
    # means "replace existing results" in every other command; here it is kept only as the
    # old spelling of --force-weights, hidden from --help and silent, so that scripts that
    # read stderr line by line keep working.
    p.add_argument(
        "--force-weights",
        dest="force",
        action="store_true",
        help="use weights identified on another arm, with a warning",
    )
    p.add_argument("--force", dest="force", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--rrd", metavar="FILE", help="write a rerun recording (.rrd)")
    p.add_argument("--plot", metavar="FILE", help="write the Fig. 5-8 panels (.png, .pdf, .svg)")
    p.add_argument("--json", metavar="FILE", help="write the metrics as JSON (.json; - for stdout)")
    p.add_argument("--video", metavar="FILE", help="render the arm offscreen to an MP4 (.mp4)")
    p.add_argument(
        "--spawn", action="store_true", help="open a rerun viewer on the recording, given a display"
    )
    p.add_argument(
        "--viewer",
        action="store_true",
        help="watch the run live in MuJoCo's viewer, in real time, with the reference as a "
        "ghost (needs a display; closing the window stops the run)",
    )


def options(args: argparse.Namespace) -> SimulateOptions:
    return SimulateOptions(
        scenario=args.scenario,
        controller=args.controller,
        duration=args.duration,
        seed=args.seed,
        weights=args.weights,
        force=args.force,
        rrd=common.path_or_none(args.rrd),
        plot=common.path_or_none(args.plot),
        json=common.path_or_none(args.json),
        video=common.path_or_none(args.video),
        spawn=args.spawn,
        viewer=args.viewer,
    )


def result_dict(trace: Trace) -> dict[str, Any]:
    """The JSON of one run: scenario (resolved), controller, status, sizes, timing, metrics
    (each figure summed or the worst over the joints, `metrics.aggregate`) and the metrics
    of each joint (`metrics_per_joint`: each figure a list, one entry per joint)."""
    joints = metrics.of_trace_per_joint(trace)
    return {
        "scenario": trace.scenario.to_dict(),
        "controller": trace.controller,
        "status": trace.status,
        "t_diverged": trace.t_diverged,
        "reason": trace.reason,
        "steps": trace.steps,
        "ticks": trace.ticks,
        "sim_time_s": trace.sim_time_s,
        "wall_s": trace.wall_s,
        "solves": trace.solves,
        "failed_solves": trace.failed_solves,
        "units": {"u": "N m at the joint", "v": "N m at the joint", "umax": "N m at the joint"},
        "umax": trace.umax if trace.n_joints == 1 else trace.umax_per_joint.tolist(),
        "metrics": metrics.aggregate(joints),
        "n_joints": trace.n_joints,
        "joints": list(trace.scenario.arm.joints),
        "umax_per_joint": trace.umax_per_joint.tolist(),
        "metrics_per_joint": metrics.transpose(joints),
    }


def format_metrics(rows: dict[str, dict[str, Any]]) -> str:
    """A plain-text table: one row per run, the headline metrics as columns, with units;
    a time that does not exist (the band never reached) shows as an en dash."""
    cols = (
        "status", "iae", "rms_error_after_1s", "max_error_after_1s", "t_reach", "t_settle",
        "saturation_fraction", "max_abs_u",
    )  # fmt: skip
    values = {}
    for name, r in rows.items():
        m = r.get("metrics", r)
        values[name] = [r.get("status") if c == "status" else m.get(c) for c in cols]
    return common.table("controller", cols, values)


def write_outputs(trace: Trace, opts: SimulateOptions) -> tuple[list[Path], list[str]]:
    """Write whatever outputs were asked for, each atomically; returns what was written and
    the outputs not written ("--rrd run.rrd"), which the JSON lists under `not_written`.

    After an interrupt the exit must come within well under 2 s, and the plot, recording
    and video take seconds (matplotlib's and rerun's imports alone, under load): an
    interrupted run writes its JSON only, and a Ctrl-C while those are written stops the
    writing there. The JSON is written last, with the signals held (it takes milliseconds
    to a few tenths of a second), so that it always says how the run and its writing ended.

    Raises:
        KeyboardInterrupt: a signal arrived while the outputs were written (the JSON was
            written first, marked "interrupted").
    """
    written: list[Path] = []
    heavy = _heavy_outputs(trace, opts)
    not_written = [what for what, _ in heavy] if trace.status == "interrupted" else []
    cut: KeyboardInterrupt | None = None
    if not not_written:
        for what, write in heavy:
            if cut is not None:
                not_written.append(what)
                continue
            try:
                path = write()
            except KeyboardInterrupt as exc:
                cut = exc
                not_written.append(what)
            else:
                if path is not None:
                    written.append(path)
    with files.signals_held():
        if opts.json:
            data = result_dict(trace)
            if cut is not None:
                # The run finished; its writing did not.
                data["status"] = "interrupted"
                data["reason"] = "interrupted while the outputs were written"
            data["not_written"] = not_written
            written.insert(0, common.write_json(opts.json, data))
    if cut is not None:
        _say_not_written(not_written)
        raise cut
    if not_written:
        _say_not_written(not_written)
    return written, not_written


def _say_not_written(not_written: list[str]) -> None:
    print(
        f"arm-control simulate: not written after the interrupt: {', '.join(not_written)}",
        file=sys.stderr,
    )


def _heavy_outputs(trace: Trace, opts: SimulateOptions) -> list[tuple[str, Any]]:
    """(the output as its option names it, a writer returning its path or None) for the
    plot, the recording and the video asked for, in that order."""
    out: list[tuple[str, Any]] = []
    if opts.plot:
        plot = opts.plot

        def write_plot() -> Path:
            from arm_control.outputs import plots

            return Path(plots.plot_run(trace, plot))

        out.append((f"--plot {plot}", write_plot))
    rrd = opts.rrd
    if rrd is not None or opts.spawn:

        def write_rrd() -> Path:
            from arm_control.outputs import recording

            path = rrd
            if path is None:
                # The viewer opens a file: without --rrd, a fresh temp file (never a fixed
                # name), made only when it is written.
                fd, name = tempfile.mkstemp(prefix="arm-control-", suffix=".rrd")
                os.close(fd)
                path = Path(name)
            return Path(recording.write_rrd(path, trace, spawn=opts.spawn))

        out.append((f"--rrd {rrd}" if rrd is not None else "--spawn's recording", write_rrd))
    if opts.video:
        video_path = opts.video

        def write_video() -> Path | None:
            if trace.ticks == 0:
                # A run that stopped before its first tick has no frame to draw; its status
                # (and why) is still reported.
                warnings.warn(
                    f"--video {video_path}: not written, the run has no tick to draw",
                    stacklevel=1,
                )
                return None
            from arm_control.outputs import video

            return Path(video.render_trace(video_path, trace).path)

        out.append((f"--video {video_path}", write_video))
    return out


def run(opts: SimulateOptions) -> int:
    files.check(opts.outputs())
    if opts.viewer:
        from arm_control.outputs import viewer

        viewer.check_display()
    sc = common.load_scenario(opts.scenario, opts.duration, opts.seed)
    factory.check_names([opts.controller], factory.CONTROLLERS, "controller")
    models = factory.Models.load(sc, [opts.controller], weights=opts.weights, force=opts.force)
    law = factory.build(opts.controller, sc, models)
    if opts.video:
        from arm_control.outputs import video

        # Before the run: a renderer that cannot start is found now, not after it.
        video.check_renderer(sc.model_path)
    print(common.header(sc) + models.warning())
    try:
        plant = make_plant(sc)
        if opts.viewer:
            trace = viewer.run_live(sc, law, plant)  # type: ignore[arg-type]
        else:
            trace = simulate(sc, law, plant=plant)
    except Interrupted as stop:
        trace = stop.trace
    # The outputs are written whatever happened, so a diverged or interrupted run still
    # leaves its JSON, plot and recording behind, marked with its status.
    written, _ = write_outputs(trace, opts)
    print(format_metrics({trace.controller: result_dict(trace)}))
    print(
        f"{trace.steps} steps, {trace.sim_time_s:.3f} s simulated in {trace.wall_s:.3f} s "
        f"({real_time(trace.sim_time_s, trace.wall_s)})"
    )
    for w in written:
        print(f"wrote {w}")
    if trace.status == "interrupted":
        raise KeyboardInterrupt
    if trace.status == "diverged":
        print(
            f"arm-control simulate: error: diverged at t = {trace.t_diverged:.3f} s: "
            f"{trace.reason}",
            file=sys.stderr,
        )
        return 1
    if trace.status == "failed":
        print(f"arm-control simulate: error: the controller's solver failed: {trace.reason}",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


def real_time(simulated: float, wall: float) -> str:
    """How the run's pace compares with real time, in two significant digits: "0.04x real
    time" for a slow run (never "0x"), "180x" for a fast one."""
    if wall <= 0:
        return "faster than the clock could measure"
    ratio = simulated / wall
    return f"{ratio:.0f}x real time" if ratio >= 10 else f"{ratio:.2g}x real time"


def main(args: argparse.Namespace) -> int:
    return run(options(args))
