"""`arm-control demo`: the informative comparison on the default arm, into runs/latest/.

Nominal, disturbance and mismatch, every controller of the ladder with the physical limit
and the MPC, statistics over a modest number of episodes (the MPC on the same ones), each
against its own physical limit, the figure of IAE / bound, and a video of the AFSMC under
the disturbance: in under two minutes on a 2-core machine, its solves on both cores.
`runs/latest/` is demo's scratch folder: it is replaced at every run.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from arm_control import interrupts
from arm_control.cli import common
from arm_control.cli import compare as compare_cli
from arm_control.experiments.compare import CompareOptions
from arm_control.experiments.factory import LADDER
from arm_control.outputs import report

#: s, the demo's aim on this 2-core machine with an empty cache; it says so when it misses.
AIM_S = 120.0
#: The scratch folder demo replaces at every run.
DEFAULT_OUT = Path("runs") / "latest"
#: The scenarios the demo shows: where the laws differ, and nominal, where they cannot.
DEMO_SCENARIOS = ("nominal", "disturbance", "mismatch")
#: A modest statistics run: every controller, the MPC included, on the same episodes, each
#: against its own bound. Not 2, though the episodes' own limits and the MPC's episodes
#: (73% of the demo's CPU time with an empty cache) go with the episodes: 2 took 415 CPU s
#: against 4's 641, still far past the demo's aim, and on 2 episodes "mpc below afsmc on
#: disturbance" came out "fails" (ratio 1.048 [1.024, 1.080]), where 100 episodes give
#: 0.890 [0.859, 0.921] and 4 "inconclusive" (docs/results.md, "The demo's time").
EPISODES = 4
#: The demo's controllers: the ladder bar afsmc_plan, whose plans (seconds per episode)
#: would take the demo past its two minutes; `compare` runs it.
DEMO_CONTROLLERS = tuple(c for c in LADDER if c != "afsmc_plan")
#: Everything demo promises to write under --out-dir.
DEMO_FILES = (
    "metrics.json",
    "report.md",
    "compare.rrd",
    "iae_over_bound.png",
    "fig05-08_afsmc_nominal.png",
    "fig09-12_nnsmc_no_de_nominal.png",
    "error_nominal.png",
    "error_disturbance.png",
    "error_mismatch.png",
    "arm.mp4",
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out-dir",
        metavar="DIR",
        default=str(DEFAULT_OUT),
        help=f"where to write; replaced at every run (default: {DEFAULT_OUT})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    compare_cli.add_figure_format(p)


def rerun_command() -> str:
    """How to start the viewer that ships with rerun-sdk: `rerun` where it is on PATH, else
    the script beside this Python (a venv that is not activated)."""
    if shutil.which("rerun"):
        return "rerun"
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else "rerun"


def main(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    cmd = compare_cli.CompareCommand(
        options=CompareOptions(
            scenarios=DEMO_SCENARIOS,
            controllers=DEMO_CONTROLLERS,
            episodes=EPISODES,
            cache=common.default_cache(),
            cache_optional=True,
        ),
        out_dir=Path(args.out_dir),
        quiet=args.quiet,
        figure_format=args.figure_format,
        # runs/latest/ is demo's scratch folder: it is replaced every time, as documented.
        force=True,
        # The saturated stretch and the recovery after it: 5 s of video.
        video=("disturbance", "afsmc", 4.0, 9.0),
    )
    cmp, written = compare_cli.run(cmd)
    # Ten lines here; the tables are in report.md.
    print("\n".join(report.summary_lines(cmp.result)))
    out = cmd.out_dir
    if cmp.interrupted:
        # Not "Done ... Everything is in runs/latest/": runs/latest/ is as it was.
        partial = compare_cli.partial_of(out)
        raise interrupts.Stopped(compare_cli.partial_message(partial, resumable=False))
    took = time.perf_counter() - start
    print(f"\nDone in {took:.1f} s. Everything is in {out}/:")
    if took > AIM_S:
        print(
            f"(over the {AIM_S:.0f} s the demo aims at: the physical limits and the MPC's "
            "episodes take most of it; a second run reads them back from the cache, each "
            "start of each limit included)"
        )
    for p in written:
        print(f"  {p}")
    print(f"Read {out / 'report.md'}; view the runs with: {rerun_command()} {out / 'compare.rrd'}")
    return 0
