"""How the identification's cost grows with the number of joints n (issue 18).

At fixed options (hybrid mode, H tanh units, NP members, G generations, the same
excitation: R rollouts of 0.06 s, every 10th sample kept), on the shipped arms of 1, 2 and 7
hinges (models/scene.xml, two_link_scene.xml, seven_link_scene.xml), each excited over the
same region (q within +-1 rad of 0, inside the hinges' ranges; |qd| <= 2 rad/s; v within
+-2.5 umax per joint), it times the excitation and DE separately (torch on one thread, as
`identify` runs) and reports the held-out figures per joint, with the machine's load
average before and after. Every figure but the times is the same on every run.

    .venv/bin/python scripts/bench_identify_joints.py [--generations 100] [--hidden 8]
        [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from arm_control.identification import excitation, fit
from arm_control.identification.excitation import ExcitationOptions, Region
from arm_control.identification.fit import IdentifyOptions
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.resources import MODELS_DIR

MODELS = ("scene.xml", "two_link_scene.xml", "seven_link_scene.xml")


def measure(model: str, opts: IdentifyOptions) -> dict[str, object]:
    arm = MujocoArm(MODELS_DIR / model)
    n = arm.n_joints
    wide = Region(np.full(n, -1.0), np.full(n, 1.0), np.full(n, 2.0), 2.5 * arm.umax)
    reg = excitation.within_ranges(wide, arm)
    start = time.perf_counter()
    data = excitation.collect_from(arm, reg, opts.excitation_options())
    collect_s = time.perf_counter() - start
    ident = fit.identify(None, opts, data=data)
    r = ident.result
    arch = ident.network.arch
    return {
        "model": model,
        "n_joints": n,
        "joints": list(arm.joint_names),
        "parameters": arch.size,
        "de_dimension": arch.n_nonlinear,
        "features_per_least_squares": (n + 1) * (arch.hidden + 1),
        "train_samples": len(data.train),
        "collect_s": collect_s,
        "de_s": r.wall_s,
        "ms_per_generation": 1e3 * r.wall_s / max(r.generations, 1),
        "generations": r.generations,
        "nmse_heldout": ident.metrics["nmse_heldout"],
        "metrics_per_joint": ident.metrics["metrics_per_joint"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=100)
    ap.add_argument("--hidden", type=int, default=8)
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--rollouts", type=int, default=400)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    opts = IdentifyOptions(
        generations=args.generations,
        hidden=args.hidden,
        population=args.population,
        excitation=ExcitationOptions(rollouts=args.rollouts, stride=10),
    )
    load_before = os.getloadavg()
    rows = [measure(m, opts) for m in MODELS]
    report = {
        "options": {
            "mode": opts.mode,
            "hidden": opts.hidden,
            "population": opts.population,
            "generations": opts.generations,
            "rollouts": args.rollouts,
            "stride": 10,
            "threads": opts.threads,
        },
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "cpus": os.cpu_count(),
        "runs": rows,
    }
    for row in rows:
        print(
            f"n = {row['n_joints']}: {row['parameters']} parameters, DE on {row['de_dimension']}, "
            f"{row['features_per_least_squares']} features x {row['train_samples']} samples: "
            f"collect {row['collect_s']:.2f} s, DE {row['de_s']:.1f} s "
            f"({row['ms_per_generation']:.1f} ms a generation), "
            f"nmse_heldout {row['nmse_heldout']:.3g}"
        )
    print(f"load average before {load_before}, after {report['load_average_after']}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
