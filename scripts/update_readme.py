"""Regenerate the README's results block and figures from `arm-control compare --ablation`.

    .venv/bin/python scripts/update_readme.py

The block between the `results:begin` and `results:end` markers is replaced by what compare
prints today, and the figures are copied to docs/figures/. tests/test_experiments.py checks
that the README still holds exactly what compare produces.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from arm_control.experiments import compare

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
FIGURES = ROOT / "docs" / "figures"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def splice(text: str, block: str) -> str:
    """`text` with the part between the markers replaced by `block`."""
    head, sep, rest = text.partition(BEGIN)
    _, sep2, tail = rest.partition(END)
    if not sep or not sep2:
        raise SystemExit(f"README.md lacks the {BEGIN} ... {END} markers")
    return f"{head}{BEGIN}\n{block}\n{END}{tail}"


def block_of(text: str) -> str:
    """The part of `text` between the markers."""
    return text.partition(BEGIN)[2].partition(END)[0].strip("\n")


def main() -> int:
    out = ROOT / "runs" / "readme"
    ns = argparse.Namespace(
        scenario=None,
        scenarios=",".join(compare.SCENARIOS),
        controllers=",".join(compare.LADDER),
        weights=None,
        force=False,
        ablation=True,
        json=None,
        out_dir=str(out),
        duration=None,
        seed=None,
        no_rrd=True,
        quiet=False,
    )
    result, written, code = compare.run_compare(ns)
    if code:
        return code
    README.write_text(splice(README.read_text(), compare.results_markdown(result)))
    FIGURES.mkdir(parents=True, exist_ok=True)
    for p in written:
        if p.suffix == ".png":
            shutil.copy(p, FIGURES / p.name)
    print(f"updated {README} and {FIGURES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
