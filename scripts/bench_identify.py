"""Benchmark the identification: our DE (both modes), scipy's DE and Adam on one objective.

Every method minimises the same J = mean(e_m^2) (eq. 14, as a mean square) on the same
training samples of the default scenario, with the same budget of objective evaluations,
NP (G + 1) (one Adam step counts as one evaluation), and is judged on the same held-out
samples. Prints a markdown table; `--json FILE` also writes the numbers.

    .venv/bin/python scripts/bench_identify.py [--generations 1000] [--json bench.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from typing import Any

import numpy as np
import torch
from scipy.optimize import differential_evolution as scipy_de

from arm_control.identification import de, excitation, network
from arm_control.identification import fit as identify
from arm_control.identification.network import Network, Normalisation
from arm_control.scenario import spec as scenario_mod


def run_ours(data, norm, opts, init) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    objective = identify.Objective(data.train, opts.arch, norm, opts.mode, opts.ridge)
    lo, hi = identify.bounds(opts.mode, opts.arch)
    start = time.perf_counter()
    r = de.differential_evolution(
        objective,
        (lo, hi),
        population=opts.population,
        F=opts.F,
        C=opts.C,
        generations=opts.generations,
        seed=opts.seeds()[1],
        init=init,
    )
    wall = time.perf_counter() - start
    full, _ = objective.full(r.x[None, :])
    return {"x": full[0], "J": r.fun, "evaluations": r.evaluations, "wall_s": wall}


def run_scipy(data, norm, opts, init) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    objective = identify.Objective(data.train, opts.arch, norm, opts.mode, opts.ridge)
    lo, hi = identify.bounds(opts.mode, opts.arch)
    start = time.perf_counter()
    r = scipy_de(
        lambda X: objective(X.T),
        list(zip(lo, hi, strict=True)),
        strategy="rand1bin",
        maxiter=opts.generations,
        tol=0.0,
        atol=0.0,
        mutation=opts.F,
        recombination=opts.C,
        rng=opts.seed,
        polish=False,
        init=init,
        vectorized=True,
        updating="deferred",
    )
    wall = time.perf_counter() - start
    n = objective.evaluations
    full, _ = objective.full(r.x[None, :])
    return {"x": full[0], "J": float(r.fun), "evaluations": n, "wall_s": wall}


def run_adam(data, norm, opts, steps: int, lr: float) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """Adam on every weight of the same network, full batch, from the untrained init,
    with the learning rate decayed by a cosine over the steps."""
    arch = opts.arch
    x, v, y = identify.tensors(data.train, norm)
    g_min_n = norm.g_min_normalised(arch.g_min)
    p0 = Network.initial(arch, norm, opts.seed).params
    p = torch.tensor(p0[None, :], requires_grad=True)
    optim = torch.optim.Adam([p], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, steps)
    start = time.perf_counter()
    best, best_p = math.inf, p0
    for _ in range(steps):
        optim.zero_grad()
        loss = network.mean_square_error(p, x, v, y, arch, g_min_n)[0]
        value = float(loss.detach())
        if value < best:
            best, best_p = value, p.detach().numpy()[0].copy()
        loss.backward()
        optim.step()
        sched.step()
    wall = time.perf_counter() - start
    return {"x": best_p, "J": best, "evaluations": steps, "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    d = identify.IdentifyOptions()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=d.generations)
    ap.add_argument("--population", type=int, default=d.population)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--adam-lr", type=float, default=1e-2)
    ap.add_argument("--timing-generations", type=int, default=20)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)

    sc = scenario_mod.load(None)
    base = dataclasses.replace(
        d, generations=args.generations, population=args.population, seed=args.seed
    )
    data = excitation.collect(sc, base.excitation_options())
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    budget = base.population * (base.generations + 1)
    rows = []
    with identify.torch_threads(base.threads):
        for mode in identify.MODES:
            opts = dataclasses.replace(base, mode=mode)
            lo, hi = identify.bounds(mode, opts.arch)
            # Both DEs start from one initial population, drawn as ours draws it.
            init = lo + (hi - lo) * np.random.default_rng(args.seed).random(
                (opts.population, lo.size)
            )
            for name, fn in (("ours", run_ours), ("scipy", run_scipy)):
                print(f"running {name} DE, {mode} ...", file=sys.stderr)
                r = fn(data, norm, opts, init)
                rows.append({"method": f"{name} DE, {mode}", "dimension": int(lo.size), **r})
        print("running Adam ...", file=sys.stderr)
        r = run_adam(data, norm, base, budget, args.adam_lr)
        rows.append(
            {"method": f"Adam (lr {args.adam_lr:g}), every weight", "dimension": d.arch.size, **r}
        )
    for row in rows:
        net = Network(base.arch, norm, row.pop("x"))
        row.update(identify.evaluate(net, data))
    print("timing one generation ...", file=sys.stderr)
    timing = identify.time_generation(sc, generations=args.timing_generations, seed=args.seed)

    print(
        f"\nDefault scenario, {len(tr)} training / {len(data.heldout)} held-out samples, "
        f"budget {budget} evaluations (NP {base.population} x {base.generations + 1}), "
        f"torch threads {base.threads}.\n"
    )
    print(
        "| method | D | evaluations | final J | held-out NMSE | f rel RMSE | g rel RMSE "
        "| phi RMSE / umax | wall (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['method']} | {r['dimension']} | {r['evaluations']} | {r['J']:.3g} "
            f"| {r['nmse_heldout']:.3g} | {r['f_rel_rmse']:.3g} | {r['g_rel_rmse']:.3g} "
            f"| {r['phi_rmse_over_umax']:.3g} | {r['wall_s']:.2f} |"
        )
    print(
        f"\nOne DE generation (hybrid, NP {int(timing['population'])}, "
        f"D {int(timing['dimension'])}): "
        f"ours {1e3 * float(timing['ours_s']):.2f} ms, "
        f"scipy {1e3 * float(timing['scipy_s']):.2f} ms"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "timing": timing, "budget": budget}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
