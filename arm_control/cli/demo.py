"""`arm-control demo`: the paper's comparison on the default arm with the shipped weights."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from arm_control.experiments.compare import run_compare
from arm_control.experiments.ladder import LADDER
from arm_control.outputs import report

#: Everything demo promises to write under --out-dir.
DEMO_FILES = (
    "metrics.json",
    "report.md",
    "compare.rrd",
    "fig05-08_afsmc_nominal.png",
    "fig09-12_nnsmc_no_de_nominal.png",
    "error_nominal.png",
)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out-dir",
        metavar="DIR",
        default="runs/latest",
        help="where to write (default: runs/latest)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    ns = argparse.Namespace(
        scenario=None,
        scenarios="nominal",
        controllers=",".join(LADDER),
        weights=None,
        force=False,
        ablation=False,
        json=None,
        out_dir=args.out_dir,
        duration=None,
        seed=None,
        no_rrd=False,
        quiet=args.quiet,
    )
    result, written, code = run_compare(ns)
    print(report.markdown_table(result["scenarios"]))
    print()
    print(report.claims_markdown(result["claims"]))
    out = Path(args.out_dir)
    print(f"\nDone in {time.perf_counter() - start:.1f} s. Everything is in {out}/:")
    for p in written:
        print(f"  {p}")
    print(f"Read {out / 'report.md'}; view the runs with: .venv/bin/rerun {out / 'compare.rrd'}")
    return code
