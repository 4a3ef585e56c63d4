"""How often the limit's default start is not its best: multi-start over episodes.

Each episode's limit (`bound.bound_summary`, its own arm, start, disturbance and payload) is
solved from the reference start (the default, today's), the bang-bang law and each batched
ladder controller's applied torques of that episode (`statistics.episode_records`), and
every start's IAE is kept. The output says, per scenario and in all, how many episodes'
best start was not the reference one, by how much the reference start's IAE exceeded the
best (relative), and how many starts agreed within 1e-6.

Usage (one JSON line per episode as it finishes, so an interrupted run keeps what it did):

    .venv/bin/python scripts/limit_starts.py --episodes 20 --out /tmp/starts.jsonl
    .venv/bin/python scripts/limit_starts.py --two-link --episodes 10 --duration 3 \\
        --out /tmp/starts2.jsonl
    .venv/bin/python scripts/limit_starts.py --summarise /tmp/starts.jsonl /tmp/starts2.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from arm_control.experiments import factory, ladder
from arm_control.experiments import statistics as st
from arm_control.optimal import bound, bound_n, solves
from arm_control.scenario import spec

ROOT = Path(__file__).resolve().parents[1]
SINGLE = ("nominal", "disturbance", "mismatch", "payload")
SINGLE_LAWS = ("pd", "smc", "nnsmc", "afsmc", "oracle")
TWO_LINK_LAWS = ("pd", "smc")


def _task(problem: Any, torques: dict[str, np.ndarray]) -> dict[str, Any]:
    return bound.bound_summary(problem, torques)


def episode_tasks(sc: Any, laws: tuple[str, ...], per: int, seed: int) -> list[tuple[Any, Any]]:
    """(problem, torques) of each of `per` episodes of `sc` (`statistics.draw`, `seed`): its
    limit's problem and each law's applied torques on that episode, the limit's starts."""
    models = factory.Models.load(sc, list(laws))
    torques: dict[int, dict[str, np.ndarray]] = {}
    for law in laws:
        got: dict[int, np.ndarray] = {}
        st.episode_records(sc, law, models, per, seed, torques=got)
        for i, u in got.items():
            torques.setdefault(i, {})[law] = u
    eps = st.draw(sc, per, seed)
    return [(bound.episode_problem(sc, eps, b), torques.get(int(eps.index[b]), {}))
            for b in range(per)]  # fmt: skip


def run(args: argparse.Namespace) -> None:
    base = (
        spec.load(ROOT / "scripts" / "scenarios" / "two_link.toml")
        if args.two_link
        else spec.load()
    )
    base = base.replace(run={"duration": args.duration})
    names = ("mismatch",) if args.two_link else SINGLE
    laws = TWO_LINK_LAWS if args.two_link else SINGLE_LAWS
    per = max(1, args.episodes // len(names))
    out = open(args.out, "a")
    for s in names:
        sc = ladder.variant(base, s)
        tasks = episode_tasks(sc, laws, per, args.seed)

        def done(j: int, summary: dict[str, Any], s: str = s, n: int = sc.arm.n_joints) -> None:
            line = {"scenario": s, "n_joints": n, "episode": j,
                    "duration": args.duration, **summary}  # fmt: skip
            out.write(json.dumps(line) + "\n")
            out.flush()
            ref = next(x for x in summary["starts"] if x["name"] == "reference")
            print(f"{s} {j}: best {summary['starts'][0]['name']} {summary['iae']:.6g}, "
                  f"reference {ref['iae']:.6g} ({ref['status']})", flush=True)  # fmt: skip

        solves.run_tasks(_task, tasks, workers=args.workers, on_result=done)
    solves.shutdown()


def summarise(paths: list[str]) -> dict[str, Any]:
    """The statistics of the JSON lines of `run`, by number of joints."""
    rows = [json.loads(line) for p in paths for line in Path(p).read_text().splitlines() if line]
    out: dict[str, Any] = {}
    for n in sorted({r["n_joints"] for r in rows}):
        sel = [r for r in rows if r["n_joints"] == n and r["status"] == "ok"]
        gaps, worse, agree, names = [], 0, [], {}
        for r in sel:
            ref = next(x for x in r["starts"] if x["name"] == "reference")
            best = r["iae"]
            gap = (ref["iae"] - best) / best if ref["iae"] is not None else float("inf")
            gaps.append(gap)
            worse += gap > 1e-6
            agree.append(r["starts_agree"] / r["starts_n"])
            names[r["starts"][0]["name"]] = names.get(r["starts"][0]["name"], 0) + 1
        g = np.array(gaps)
        out[f"{n}_joints"] = {
            "episodes": len(sel),
            "failed": sum(r["n_joints"] == n and r["status"] != "ok" for r in rows),
            "duration_s": sorted({r["duration"] for r in rows if r["n_joints"] == n}),
            "reference_not_best": int(worse),
            "reference_gap_max": float(g.max()) if len(g) else None,
            "reference_gap_median_where_worse": float(np.median(g[g > 1e-6])) if worse else None,
            "best_start_counts": names,
            "share_of_starts_agreeing_mean": float(np.mean(agree)) if agree else None,
            "worst_start_over_best_max": max(
                (r["starts_worst_iae"] / r["iae"] - 1 for r in sel), default=None),
            "cpu_s_median": float(np.median([r["cpu_s"] for r in sel])) if sel else None,
            **_iterations(sel),
        }  # fmt: skip
    return out


def _iterations(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """IPOPT's iterations of the reference start and of the others (min, max), and how many
    starts were stopped at their budget (`bound_n.START_BUDGET_FACTOR`); lines written
    before the starts listed their iterations give none."""
    ref, other, stopped = [], [], 0
    for r in rows:
        for x in r["starts"]:
            if x.get("iterations") is None:
                continue
            (ref if x["name"] == "reference" else other).append(int(x["iterations"]))
            stopped += x["status"] == bound_n.BUDGET_STATUS
    if not ref and not other:
        return {}
    return {
        "reference_iterations": [min(ref), max(ref)] if ref else None,
        "other_iterations": [min(other), max(other)] if other else None,
        "starts": len(ref) + len(other),
        "stopped_at_budget": stopped,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--two-link", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="/tmp/limit_starts.jsonl")
    p.add_argument("--summarise", nargs="+", metavar="FILE")
    args = p.parse_args()
    if args.summarise:
        json.dump(summarise(args.summarise), sys.stdout, indent=1)
        print()
        return
    run(args)


if __name__ == "__main__":
    main()
