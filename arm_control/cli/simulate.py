"""`arm-control simulate`: one closed-loop run, with metrics, JSON, plot and rerun recording."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

from arm_control.closed_loop import core as loop
from arm_control.closed_loop import metrics
from arm_control.errors import OptionError
from arm_control.experiments import factory as controllers
from arm_control.plant.mujoco_arm import make_plant
from arm_control.scenario import spec as scenario


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: scripts/scenarios/paper.toml)"
    )
    p.add_argument(
        "--controller",
        default="afsmc",
        metavar="NAME",
        help=f"one of {', '.join(controllers.CONTROLLERS)} (default: afsmc)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--seed", type=int, metavar="N", help="override [run] seed")
    p.add_argument(
        "--weights", metavar="FILE", help="network weights for afsmc (default: the shipped ones)"
    )
    p.add_argument(
        "--force", action="store_true", help="use weights identified on another arm, with a warning"
    )
    p.add_argument("--rrd", metavar="FILE", help="write a rerun recording")
    p.add_argument("--plot", metavar="FILE", help="write the Fig. 5-8 panels as PNG")
    p.add_argument("--json", metavar="FILE", help="write the metrics as JSON")
    p.add_argument(
        "--spawn", action="store_true", help="open a live rerun viewer, where there is a display"
    )


def apply_overrides(
    sc: scenario.Scenario, duration: float | None, seed: int | None
) -> scenario.Scenario:
    """The scenario with the command line's --duration and --seed, each checked."""
    changes: dict[str, Any] = {}
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise OptionError(f"--duration must be > 0, got {duration}")
        changes["duration"] = duration
    if seed is not None:
        if seed < 0:
            raise OptionError(f"--seed must be >= 0, got {seed}")
        changes["seed"] = seed
    return sc.replace(run=changes) if changes else sc


def result_dict(trace: loop.Trace) -> dict[str, Any]:
    """The JSON of one run: scenario, controller, status, sizes, timing and metrics."""
    return {
        "scenario": trace.scenario.to_dict(),
        "controller": trace.controller,
        "status": trace.status,
        "t_diverged": trace.t_diverged,
        "steps": trace.steps,
        "sim_time_s": trace.sim_time_s,
        "wall_s": trace.wall_s,
        "metrics": metrics.of_trace(trace),
    }


def format_metrics(rows: dict[str, dict[str, Any]]) -> str:
    """A plain-text table: one row per run, the headline metrics as columns."""
    cols = (
        "status",
        "iae",
        "rms_error_after_1s",
        "max_error_after_1s",
        "t_reach",
        "t_settle",
        "saturation_fraction",
        "max_abs_u",
    )
    head = ["controller", *cols]
    lines = [head]
    for name, r in rows.items():
        m = r.get("metrics", r)
        cells = [name]
        for c in cols:
            v = r.get("status") if c == "status" else m.get(c)
            cells.append("-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)))
        lines.append(cells)
    widths = [max(len(row[i]) for row in lines) for i in range(len(head))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in lines
    )


def write_outputs(trace: loop.Trace, args: argparse.Namespace) -> list[str]:
    """Write whatever outputs were asked for; returns what was written."""
    written = []
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result_dict(trace), indent=2) + "\n")
        written.append(args.json)
    if args.plot:
        from arm_control.outputs import plots

        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plots.plot_run(trace, args.plot)
        written.append(args.plot)
    if args.rrd or args.spawn:
        from arm_control.outputs import recording

        # The viewer opens a file: without --rrd, --spawn writes one to the temp folder.
        rrd = Path(args.rrd) if args.rrd else Path(tempfile.gettempdir()) / "arm-control-run.rrd"
        rrd.parent.mkdir(parents=True, exist_ok=True)
        recording.write_rrd(rrd, trace, spawn=args.spawn)
        written.append(str(rrd))
    return written


def main(args: argparse.Namespace) -> int:
    sc = apply_overrides(scenario.load(args.scenario), args.duration, args.seed)
    plant = make_plant(sc)
    law = controllers.build(args.controller, sc, plant, weights=args.weights, force=args.force)
    trace = loop.simulate(sc, law, plant=plant)
    # Outputs are written before anything else can fail, so a diverged or interrupted run
    # still leaves its JSON, plot and recording behind.
    written = write_outputs(trace, args)
    print(format_metrics({trace.controller: result_dict(trace)}))
    rt = trace.sim_time_s / trace.wall_s if trace.wall_s > 0 else float("inf")
    print(
        f"{trace.steps} steps, {trace.sim_time_s:.3f} s simulated in {trace.wall_s:.3f} s "
        f"({rt:.0f}x real time)"
    )
    if trace.status == "diverged":
        print(f"diverged at t = {trace.t_diverged:.3f} s", file=sys.stderr)
    for w in written:
        print(f"wrote {w}")
    if trace.status == "interrupted":
        print("interrupted: the outputs hold what was simulated", file=sys.stderr)
        return 130
    # A diverged run is a result, but not a success: scripts can tell by the exit code.
    return 1 if trace.status == "diverged" else 0
