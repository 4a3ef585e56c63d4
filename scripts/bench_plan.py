"""afsmc_plan on single runs: its ratio to the physical limit, its costs, and the ablation.

    .venv/bin/python scripts/bench_plan.py [--json FILE] [--figure FILE] [--quick]
                                           [--episodes N]

For each variant (the default, offline, the disturbance estimate off, fixed and measured
margins) on the nominal and the disturbance scenarios of the ladder: IAE, IAE over the
scenario's physical limit, the offline plan's solve time, the receding plans' median and
worst solve time, the angle fits' time (the "window" and "sine" estimates), and the wall
time per control tick. `--figure` draws the default's plan, the optimum and the tracked
run (`outputs.plots.plot_plan`). Timings are wall times on whatever load the machine has.

With `--episodes N`, each variant also runs on the first N episodes of the comparison's
nominal and disturbance families (seed 0, the README's episodes), each against its own
physical limit (the bounds from the solve cache, `optimal.solves`): sum IAE / sum own
bound with its 95% CI, and the variant paired against the default (ratio of mean IAE).
The plan's own records are not cached (the cache keys a record by the gains, not the code).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

import numpy as np

from arm_control import files
from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import simulate
from arm_control.experiments import factory, ladder
from arm_control.optimal import bound as bound_mod
from arm_control.outputs import plots
from arm_control.scenario import load

#: The ablation: changes to [controller.afsmc_plan].
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "v_fa_held": {"disturbance_model": "v_fa"},
    "window_constant": {"disturbance_model": "window"},
    "one_sine": {"disturbance_sines": 1},
    "offline": {"mode": "offline"},
    "no_disturbance_estimate": {"disturbance": False},
    "margin_0.2": {"margin": 0.2},
    "margin_measured": {"margin_mode": "measured"},
}
SCENARIOS = ("nominal", "disturbance")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the results here (.json)")
    ap.add_argument("--figure", help="draw the default's plan, optimum and run here (.png)")
    ap.add_argument("--quick", action="store_true", help="the default and offline only")
    ap.add_argument("--episodes", type=int, default=0, help="also N episodes per variant")
    ap.add_argument("--variants", help="comma-separated variants (default: all)")
    args = ap.parse_args()
    base = load()
    models = factory.Models.load(base, ["afsmc_plan"])
    names = ["default", "offline"] if args.quick else list(VARIANTS)
    if args.variants:
        names = args.variants.split(",")
        unknown = sorted(set(names) - set(VARIANTS))
        if unknown:
            raise SystemExit(f"unknown variants {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
    out: dict[str, Any] = {"variants": {k: VARIANTS[k] for k in names}, "runs": {}}
    drawn = []
    for sname in SCENARIOS:
        sc = ladder.variant(base, sname)
        bound = bound_mod.bound_of(sc)
        out["runs"][sname] = {"bound_iae": bound.result.iae}
        for name in names:
            g = dataclasses.replace(sc.controller.afsmc_plan, **VARIANTS[name])
            spec = dataclasses.replace(
                sc, controller=dataclasses.replace(sc.controller, afsmc_plan=g)
            )
            law = factory.build("afsmc_plan", spec, models)
            started = time.perf_counter()
            tr = simulate(spec, law)
            wall = time.perf_counter() - started
            m = metrics.of_trace(tr)
            receding = law.plan_times[1:]
            fit_s = law.fit_times
            row = {
                "iae": m["iae"],
                "iae_over_bound": m["iae"] / bound.result.iae,
                "max_abs_u": m["max_abs_u"],
                "offline_plan_s": law.plan_times[0],
                "receding_plans": len(receding),
                "receding_plan_median_s": float(np.median(receding)) if receding else None,
                "receding_plan_max_s": float(np.max(receding)) if receding else None,
                "angle_fit_median_s": float(np.median(fit_s)) if fit_s else None,
                "angle_fit_max_s": float(np.max(fit_s)) if fit_s else None,
                "wall_s": wall,
                "wall_per_tick_us": wall / len(tr.t) * 1e6,
                "failures": law.failures,
            }
            out["runs"][sname][name] = row
            print(f"{sname:12s} {name:26s} " + " ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
            ), flush=True)  # fmt: skip
            if name == "default":
                drawn.append((bound, law.plan, tr))
    if args.episodes:
        out["episodes"] = episodes(base, models, names, args.episodes)
    if args.figure:
        plots.plot_plan(drawn, args.figure)
    if args.json:
        files.write_text(args.json, json.dumps(out, indent=2, sort_keys=True) + "\n")


def with_variant(sc: Any, name: str) -> Any:
    """Scenario `sc` with variant `name`'s changes to [controller.afsmc_plan]."""
    g = dataclasses.replace(sc.controller.afsmc_plan, **VARIANTS[name])
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, afsmc_plan=g))


def episodes(base: Any, models: Any, names: list[str], n: int) -> dict[str, Any]:
    """Each variant on episodes 0 .. n-1 of nominal and disturbance, against own bounds."""
    from arm_control.experiments import statistics as st
    from arm_control.optimal import solves

    cache = solves.Cache(str(solves.default_cache_dir()))
    seed = base.run.seed
    out: dict[str, Any] = {"n": n, "seed": seed}
    for sname in SCENARIOS:
        sc = ladder.variant(base, sname)
        bounds = st.own_bounds(sc, n, seed, workers=2, cache=cache)
        recs = {}
        out[sname] = {}
        for name in names:
            started = time.perf_counter()
            recs[name] = st.episode_records(with_variant(sc, name), "afsmc_plan", models, n,
                                            seed, workers=2, cache=solves.Cache(None))  # fmt: skip
            ob = st.own_bound_summary(recs[name], bounds, seed=seed)
            row = {k: ob[k] for k in ("n", "sum_ratio", "sum_ratio_ci95", "median_ratio",
                                      "median_ratio_ci95", "min_ratio")}  # fmt: skip
            if name != "default" and "default" in recs:
                pair = st.paired(recs[name], recs["default"], seed=seed)
                row["over_default"], row["over_default_ci95"] = pair["ratio"], pair["ratio_ci95"]
            row["wall_s"] = time.perf_counter() - started
            out[sname][name] = row
            print(f"episodes {sname:12s} {name:26s} N={row['n']} sum={row['sum_ratio']:.4f} "
                  f"{np.round(row['sum_ratio_ci95'], 3)} over default "
                  f"{row.get('over_default')}", flush=True)  # fmt: skip
    return out


if __name__ == "__main__":
    main()
