"""The starts' budget against none: each episode's limit solved both ways, the same starts.

Each episode of the named families (`limit_starts.episode_tasks`, seed 0) has its limit
solved from the reference start, the bang-bang law and pd's and smc's applied torques of
that episode, once with the starts' iteration budget (`bound_n.START_BUDGET_FACTOR`,
`START_BUDGET_MIN`) and once without, with no cache, so nothing is read back. One JSON line
per solve: the limit, the CPU-s and every start's iterations and status.

Usage:

    .venv/bin/python scripts/limit_budget.py --scenario my_arm/scenario.toml \\
        --duration 5 --episodes 1 --scenarios nominal,disturbance,mismatch --out budget.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
from limit_starts import episode_tasks  # this folder's, as `python scripts/...` runs it

from arm_control.experiments import ladder
from arm_control.optimal import bound, bound_n, solves
from arm_control.scenario import spec

LAWS = ("pd", "smc")
MIN = bound_n.START_BUDGET_MIN


def _task(problem: Any, torques: dict[str, np.ndarray], budget: bool) -> dict[str, Any]:
    # Set both ways: a worker process runs many tasks, budgeted and not.
    bound_n.START_BUDGET_MIN = MIN if budget else 10**9
    t0 = time.process_time()
    summary = bound.bound_summary(problem, torques)
    return {**summary, "cpu_s": time.process_time() - t0}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", required=True)
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--episodes", type=int, default=1, help="per family")
    p.add_argument("--scenarios", default="nominal,disturbance,mismatch")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="/tmp/limit_budget.jsonl")
    args = p.parse_args()
    base = spec.load(args.scenario).replace(run={"duration": args.duration})
    tasks, meta = [], []
    for name in args.scenarios.split(","):
        episodes = episode_tasks(ladder.variant(base, name), LAWS, args.episodes, 0)
        for b, (problem, torques) in enumerate(episodes):
            for budget in (True, False):
                tasks.append((problem, torques, budget))
                meta.append((name, b, budget))
    with open(args.out, "a") as out:

        def done(i: int, r: dict[str, Any]) -> None:
            name, b, budget = meta[i]
            line = {"scenario": name, "episode": b, "budget": budget, "iae": r["iae"],
                    "cpu_s": r["cpu_s"], "starts": r["starts"]}  # fmt: skip
            out.write(json.dumps(line) + "\n")
            out.flush()
            said = ", ".join(f"{x['name']} {x['iterations']} {x['status']}" for x in r["starts"])
            print(f"{name} {b} budget={budget}: {r['iae']:.12g} ({r['cpu_s']:.0f} CPU-s): {said}",
                  flush=True)  # fmt: skip

        solves.run_tasks(_task, tasks, workers=args.workers, on_result=done)
    solves.shutdown()


if __name__ == "__main__":
    main()
