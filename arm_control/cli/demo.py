"""`arm-control demo`: the informative comparison on the default arm, into runs/latest/."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from arm_control.cli import compare as compare_cli
from arm_control.experiments.compare import CompareOptions
from arm_control.experiments.factory import LADDER
from arm_control.outputs import report

#: The scratch folder demo replaces at every run.
DEFAULT_OUT = Path("runs") / "latest"
#: Everything demo promises to write under --out-dir.
DEMO_FILES = (
    "metrics.json",
    "report.md",
    "compare.rrd",
    "fig05-08_afsmc_nominal.png",
    "fig09-12_nnsmc_no_de_nominal.png",
    "error_nominal.png",
    "error_disturbance.png",
    "error_mismatch.png",
)
#: The scenarios the demo shows: where the laws differ.
DEMO_SCENARIOS = ("nominal", "disturbance", "mismatch")


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out-dir",
        metavar="DIR",
        default=str(DEFAULT_OUT),
        help=f"where to write; replaced at every run (default: {DEFAULT_OUT})",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    cmd = compare_cli.CompareCommand(
        options=CompareOptions(scenarios=DEMO_SCENARIOS, controllers=LADDER),
        out_dir=Path(args.out_dir),
        quiet=args.quiet,
        # runs/latest/ is demo's scratch folder: it is replaced every time, as documented.
        force=True,
    )
    cmp, written = compare_cli.run(cmd)
    print(report.markdown_table(cmp.result["scenarios"]))
    print()
    print(report.claims_markdown(cmp.result["claims"]))
    out = cmd.out_dir
    print(f"\nDone in {time.perf_counter() - start:.1f} s. Everything is in {out}/:")
    for p in written:
        print(f"  {p}")
    print(f"Read {out / 'report.md'}; view the runs with: .venv/bin/rerun {out / 'compare.rrd'}")
    if cmp.interrupted:
        raise KeyboardInterrupt
    return 0
