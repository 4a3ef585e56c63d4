"""The NNSMC without DE (the paper's Figs. 9-12) over many random initialisations of the network.

    .venv/bin/python scripts/untrained_seeds.py [--seeds 20] [--json FILE]

An untrained network is a random draw, so one draw says little about the paper's claim
that without DE the arm still tracks from about 2.2 s on. This runs nnsmc_no_de on the
nominal scenario for each initialisation seed and prints how often the arm settles in the
0.01 rad band, when, how large the error stays, and how often the arm turns full circles.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import numpy as np

from arm_control.closed_loop import core as loop
from arm_control.closed_loop import metrics
from arm_control.experiments import factory as controllers
from arm_control.identification import network
from arm_control.plant.mujoco_arm import make_plant
from arm_control.scenario import spec as scenario


def run(seeds: int) -> list[dict[str, float | None]]:
    base = scenario.load()
    rows = []
    for seed in range(seeds):
        plant = make_plant(base)
        untrained = network.untrained_estimator(base, seed=seed)
        law = controllers.build("nnsmc_no_de", base, plant, untrained=untrained)
        tr = loop.simulate(base, law, plant=plant)
        m = metrics.of_trace(tr)
        settled = m["t_settle"] is not None and m["t_settle"] < base.run.duration
        rows.append(
            {
                "seed": seed,
                "status": tr.status,
                "iae": m["iae"],
                "rms_error_after_1s": m["rms_error_after_1s"],
                "t_settle": m["t_settle"] if settled else None,
                "full_circle": bool(np.max(np.abs(tr.theta)) > math.pi),
            }
        )
    return rows


def summary(rows: list[dict]) -> str:
    n = len(rows)
    settled = [r["t_settle"] for r in rows if r["t_settle"] is not None]
    rms = [r["rms_error_after_1s"] for r in rows if r["rms_error_after_1s"] is not None]
    spins = sum(r["full_circle"] for r in rows)
    lines = [
        "| initialisations | settle in the band | settle time (s) | turn full circles "
        "| RMS e after 1 s (rad), median [min, max] |",
        "|---|---|---|---|---|",
        f"| {n} | {len(settled)} | {', '.join(f'{t:.2f}' for t in settled) or '-'} | {spins} | "
        f"{statistics.median(rms):.3g} [{min(rms):.3g}, {max(rms):.3g}] |",
    ]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="initialisations to try (default 20)")
    ap.add_argument("--json", metavar="FILE", help="write every run's figures as JSON")
    args = ap.parse_args()
    if args.seeds < 1:
        print("untrained_seeds: --seeds must be >= 1", file=sys.stderr)
        return 2
    rows = run(args.seeds)
    print(summary(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
