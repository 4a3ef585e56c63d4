"""Benchmark the identification over many seeds: our DE, scipy's DE and Adam on one objective.

Every method minimises the same J = mean(e_m^2) (eq. 14, as a mean square, in normalised
units, so J is a fraction of the variance of x_ddot) on the same training samples of the
default scenario, with the same budget of objective evaluations per run, NP (G + 1) (one
Adam step counts as one evaluation), and is judged on the same held-out samples:

- ours DE and scipy's DE (`differential_evolution(strategy="rand1bin", vectorized=True,
  polish=False)`), each in the hybrid mode (DE over the hidden layer and the clip level,
  least squares for the linear heads) and the faithful mode (DE over every weight);
- Adam over every weight (torch autograd, full batch, cosine-decayed learning rate).

A single seed says little (the results flip from seed to seed), so each method runs on
seeds first-seed .. first-seed + N - 1. A seed s sets both the data and the optimiser as
`IdentifyOptions(seed=s).seeds()` does: the excitation seed, and the search stream from
which both DEs draw their initial population (ours then reproduces `identify` bitwise) and
Adam its initial network. Torch runs on one thread, so every figure but the times is
deterministic for a given seed.

For each method it reports the median and IQR (25th to 75th percentile) of the held-out
NMSE, the median and IQR of the wall time to first reach J <= --target (1e-6) on the
training set, with the count of seeds that never reach it within the budget ("never" is
ranked above every time, so a median or quartile that falls on it reads "never"), the
same in objective evaluations (which other work on the machine does not change), and the
median wall and CPU time of a run. Prints a markdown table; `--json FILE` writes every per-seed
figure and the summary.

    .venv/bin/python scripts/bench_identify.py [--seeds 10] [--generations 1000] [--json FILE]
    .venv/bin/python scripts/bench_identify.py --quick        # 3 seeds, small budget
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np
import torch
from scipy.optimize import differential_evolution as scipy_de

from arm_control import files
from arm_control.errors import ArmControlError, OptionError
from arm_control.identification import de, excitation, network
from arm_control.identification import fit as identify
from arm_control.identification.excitation import Dataset
from arm_control.identification.network import Network, Normalisation
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario


@dataclass(frozen=True)
class Method:
    """One optimiser on one parameterisation of the network."""

    name: str  # the key on the command line and in the JSON
    label: str  # the table's row name
    optimiser: str  # "ours", "scipy" or "adam"
    mode: str  # the objective's mode: "hybrid" or "faithful"


METHODS = (
    Method("ours-hybrid", "ours DE, hybrid", "ours", "hybrid"),
    Method("scipy-hybrid", "scipy DE, hybrid", "scipy", "hybrid"),
    Method("ours-faithful", "ours DE, faithful", "ours", "faithful"),
    Method("scipy-faithful", "scipy DE, faithful", "scipy", "faithful"),
    Method("adam", "Adam, every weight", "adam", "faithful"),
)
BY_NAME = {m.name: m for m in METHODS}

#: What --quick changes, unless the option is given explicitly.
QUICK = {"seeds": 3, "generations": 40}
DEFAULTS = {"seeds": 10, "generations": identify.IdentifyOptions().generations}


@dataclass(frozen=True)
class Problem:
    """One seed's identification problem: the options (with the seed), data and units."""

    opts: identify.IdentifyOptions
    data: Dataset
    norm: Normalisation

    @classmethod
    def for_seed(cls, scenario: Scenario, base: identify.IdentifyOptions, seed: int) -> Problem:
        """Collect the seed's excitation data, as `identify` does for that seed."""
        opts = dataclasses.replace(base, seed=seed)
        data = excitation.collect(scenario, opts.excitation_options())
        tr = data.train
        return cls(opts, data, Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc))

    def objective(self, mode: str) -> identify.Objective:
        """A fresh batched J over the training samples in `mode` (it counts evaluations)."""
        return identify.Objective(self.data.train, self.opts.arch, self.norm, mode, self.opts.ridge)

    def start(self, mode: str) -> tuple[np.random.Generator, np.ndarray]:
        """A fresh search stream of the seed and the initial population drawn from it
        first, as `de.differential_evolution` draws it."""
        _, rng = self.opts.seeds()
        lo, hi = identify.bounds(mode, self.opts.arch)
        return rng, lo + (hi - lo) * rng.random((self.opts.population, lo.size))


@dataclass
class Progress:
    """The first time and evaluation count at which the best J reached the target."""

    target: float
    reach_s: float | None = None
    reach_evaluations: int | None = None

    def check(self, best: float, wall_s: float, evaluations: int) -> None:
        if self.reach_s is None and best <= self.target:
            self.reach_s, self.reach_evaluations = wall_s, evaluations


def run_ours(problem: Problem, mode: str, progress: Progress) -> dict[str, Any]:
    """Our DE; the time to the target is read from its per-generation trace."""
    objective = problem.objective(mode)
    rng, init = problem.start(mode)
    o = problem.opts
    start = time.perf_counter()
    r = de.differential_evolution(
        objective,
        identify.bounds(mode, o.arch),
        population=o.population,
        F=o.F,
        C=o.C,
        generations=o.generations,
        seed=rng,
        init=init,
    )
    wall = time.perf_counter() - start
    for g in r.trace:
        progress.check(g.best, g.wall_s, g.evaluations)
    return _result(objective, r.x, r.fun, r.evaluations, wall)


def run_scipy(problem: Problem, mode: str, progress: Progress) -> dict[str, Any]:
    """scipy's DE from the same initial population; the time to the target is read in
    its callback, which runs after every generation (not after the initial population)."""
    objective = problem.objective(mode)
    rng, init = problem.start(mode)
    o = problem.opts
    lo, hi = identify.bounds(mode, o.arch)

    def callback(intermediate_result: Any) -> None:
        progress.check(
            float(intermediate_result.fun), time.perf_counter() - start, objective.evaluations
        )

    start = time.perf_counter()
    r = scipy_de(
        lambda X: objective(X.T),
        list(zip(lo, hi, strict=True)),
        strategy="rand1bin",
        maxiter=o.generations,
        tol=0.0,
        atol=0.0,
        mutation=o.F,
        recombination=o.C,
        rng=rng,
        polish=False,
        init=init,
        vectorized=True,
        updating="deferred",
        callback=callback,
    )
    wall = time.perf_counter() - start
    return _result(objective, r.x, float(r.fun), objective.evaluations, wall)


def _result(
    objective: identify.Objective, x: np.ndarray, J: float, evaluations: int, wall: float
) -> dict[str, Any]:
    """A DE run's figures, with the full parameter vector of its best member."""
    full, _ = objective.full(x[None, :])  # the hybrid heads; faithful members are whole
    return {"x": full[0], "final_J": J, "evaluations": evaluations, "wall_s": wall}


def run_adam(problem: Problem, progress: Progress, lr: float) -> dict[str, Any]:
    """Adam on every weight, full batch, for NP (G + 1) steps with the learning rate
    decayed by a cosine, from `Network.initial` seeded from the seed's search stream.
    Every step's J (before the step) is checked against the target; the best is kept."""
    o = problem.opts
    arch, norm = o.arch, problem.norm
    steps = o.population * (o.generations + 1)
    x, v, y = identify.tensors(problem.data.train, norm)
    g_min_n = norm.g_min_normalised(arch.g_min)
    _, rng = o.seeds()
    p0 = Network.initial(arch, norm, int(rng.integers(2**32))).params
    p = torch.tensor(p0[None, :], requires_grad=True)
    optim = torch.optim.Adam([p], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, steps)
    best, best_p = math.inf, p0
    start = time.perf_counter()
    for k in range(steps):
        optim.zero_grad()
        loss = network.mean_square_error(p, x, v, y, arch, g_min_n)[0]
        value = float(loss.detach())
        if value < best:
            best, best_p = value, p.detach().numpy()[0].copy()
        progress.check(best, time.perf_counter() - start, k + 1)
        loss.backward()
        optim.step()
        sched.step()
    wall = time.perf_counter() - start
    return {"x": best_p, "final_J": best, "evaluations": steps, "wall_s": wall}


def run(method: Method, problem: Problem, target: float, adam_lr: float) -> dict[str, Any]:
    """One method on one seed: its figures and the held-out metrics of its network.

    cpu_s is the process's CPU time over the run (with the final head solve and the
    conversion), a check on wall_s when other work shares the machine.
    """
    progress = Progress(target)
    cpu = time.process_time()
    if method.optimiser == "adam":
        r = run_adam(problem, progress, adam_lr)
    else:
        r = (run_ours if method.optimiser == "ours" else run_scipy)(problem, method.mode, progress)
    r["cpu_s"] = time.process_time() - cpu
    net = Network(problem.opts.arch, problem.norm, r.pop("x"))
    return {
        "seed": problem.opts.seed,
        **r,
        "reach_s": progress.reach_s,
        "reach_evaluations": progress.reach_evaluations,
        **identify.evaluate(net, problem.data),
    }


# ---------------------------------------------------------------------------------------
# Statistics over the seeds, with "never" (None) ranked above every value.


def quantile(values: Sequence[float | None], q: float) -> float | None:
    """The q-quantile by numpy's default (linear) rule; None ("never") counts as +inf,
    and a quantile whose interpolation touches one is None."""
    xs = sorted(math.inf if v is None else float(v) for v in values)
    pos = q * (len(xs) - 1)
    i = math.floor(pos)
    w = pos - i
    lo = xs[i]
    value = lo if w == 0 else lo + w * (xs[i + 1] - lo)
    return None if math.isinf(value) or math.isnan(value) else value


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """Median, quartiles, range and the count of None ("never")."""
    finite = [v for v in values if v is not None]
    return {
        "median": quantile(values, 0.5),
        "q25": quantile(values, 0.25),
        "q75": quantile(values, 0.75),
        "min": min(finite) if finite else None,
        "max": None if len(finite) < len(values) else max(finite),
        "never": len(values) - len(finite),
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A method's summary over its seeds."""
    return {
        key: spread([r[key] for r in runs])
        for key in ("nmse_heldout", "final_J", "reach_s", "reach_evaluations", "wall_s", "cpu_s")
    }


# ---------------------------------------------------------------------------------------
# The report.


def _fmt(v: float | None, spec: str) -> str:
    return "never" if v is None else format(v, spec)


def _iqr(s: dict[str, Any], spec: str) -> str:
    return f"{_fmt(s['median'], spec)} [{_fmt(s['q25'], spec)}, {_fmt(s['q75'], spec)}]"


def table(report: dict[str, Any]) -> str:
    """The markdown table of the summary."""
    st = report["settings"]
    t = f"{st['target']:g}"
    lines = [
        f"| method | D | held-out NMSE, median [IQR] | s to J <= {t}, median [IQR] "
        f"| evaluations to J <= {t}, median [IQR] | never <= {t} | wall (s), median "
        "| CPU (s), median |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in report["methods"]:
        s = m["summary"]
        lines.append(
            f"| {m['label']} | {m['dimension']} | {_iqr(s['nmse_heldout'], '.2g')} "
            f"| {_iqr(s['reach_s'], '.2f')} | {_iqr(s['reach_evaluations'], '.0f')} "
            f"| {s['reach_s']['never']}/{len(m['runs'])} "
            f"| {_fmt(s['wall_s']['median'], '.2f')} | {_fmt(s['cpu_s']['median'], '.2f')} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# The command line.


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse(argv: list[str] | None) -> argparse.Namespace:
    """The options, with --quick's defaults filled in where none was given.

    Raises:
        OptionError: an option out of range, named in one line.
    """
    d = identify.IdentifyOptions()
    ap = _Parser(prog="bench_identify", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, help="seeds per method (default 10; --quick 3)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    ap.add_argument(
        "--generations", type=int, help=f"DE generations G (default {d.generations}; --quick 40)"
    )
    ap.add_argument("--population", type=int, default=d.population, help="DE population NP")
    ap.add_argument("--adam-lr", type=float, default=1e-2, help="Adam's initial learning rate")
    ap.add_argument("--target", type=float, default=1e-6, help="the J to reach (default 1e-6)")
    ap.add_argument(
        "--methods",
        default=",".join(m.name for m in METHODS),
        help="comma-separated, of " + ", ".join(m.name for m in METHODS) + " (default all)",
    )
    ap.add_argument("--quick", action="store_true", help="a smoke test: 3 seeds, 40 generations")
    ap.add_argument("--json", metavar="FILE", help="write every per-seed figure and the summary")
    args = ap.parse_args(argv)
    for key, default in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, QUICK[key] if args.quick else default)
    if args.seeds < 1:
        raise OptionError(f"--seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise OptionError(f"--first-seed must be >= 0, got {args.first_seed}")
    if not (math.isfinite(args.target) and args.target > 0):
        raise OptionError(f"--target must be a finite number > 0, got {args.target}")
    if not (math.isfinite(args.adam_lr) and args.adam_lr > 0):
        raise OptionError(f"--adam-lr must be a finite number > 0, got {args.adam_lr}")
    names = [n.strip() for n in args.methods.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown or not names:
        raise OptionError(
            f"--methods: unknown {', '.join(unknown) or '(none given)'}; "
            f"choose from {', '.join(BY_NAME)}"
        )
    args.methods = [BY_NAME[n] for n in dict.fromkeys(names)]
    # The identification's defaults with this budget; it checks the population and G.
    args.base = dataclasses.replace(d, generations=args.generations, population=args.population)
    return args


def bench(args: argparse.Namespace, log: Callable[[str], None]) -> dict[str, Any]:
    """Run every method on every seed; the report (settings, per-seed runs, summaries)."""
    base = args.base
    sc = scenario_mod.load(None)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    runs: dict[str, list[dict[str, Any]]] = {m.name: [] for m in args.methods}
    samples: dict[str, int] = {}
    load_before = os.getloadavg()
    start = time.perf_counter()
    with identify.torch_threads(base.threads):
        for seed in seeds:
            problem = Problem.for_seed(sc, base, seed)
            samples = {"train": len(problem.data.train), "heldout": len(problem.data.heldout)}
            for m in args.methods:
                r = run(m, problem, args.target, args.adam_lr)
                runs[m.name].append(r)
                log(
                    f"seed {seed} {m.label}: J {r['final_J']:.3g}, held-out NMSE "
                    f"{r['nmse_heldout']:.3g}, reach {_fmt(r['reach_s'], '.2f')}, "
                    f"{r['wall_s']:.2f} s"
                )
    arch = base.arch
    return {
        "settings": {
            "scenario": sc.name,
            "seeds": seeds,
            "generations": base.generations,
            "population": base.population,
            "F": base.F,
            "C": base.C,
            "budget_evaluations": base.population * (base.generations + 1),
            "target": args.target,
            "adam_lr": args.adam_lr,
            "torch_threads": base.threads,
            "samples": samples,
            "quick": args.quick,
            # Other work on the machine inflates wall_s (not the figures of the search):
            # the 1-minute load average before and after, against the cores there are.
            "load_average": [load_before[0], os.getloadavg()[0]],
            "cpu_count": os.cpu_count(),
        },
        "methods": [
            {
                "method": m.name,
                "label": m.label,
                "dimension": arch.n_nonlinear if m.mode == "hybrid" else arch.size,
                "summary": summarise(runs[m.name]),
                "runs": runs[m.name],
            }
            for m in args.methods
        ],
        "total_wall_s": time.perf_counter() - start,
    }


def main(argv: list[str] | None = None) -> int:
    """Parse, run, print the table and write the JSON; 2 on a bad option (one line)."""
    try:
        args = parse(argv)
    except OptionError as exc:
        print(f"bench_identify: error: {exc}", file=sys.stderr)
        return 2
    report = bench(args, lambda s: print(s, file=sys.stderr))
    st = report["settings"]
    print(
        f"\nDefault scenario, seeds {st['seeds'][0]}..{st['seeds'][-1]} "
        f"({len(st['seeds'])} per method), {st['samples']['train']} training / "
        f"{st['samples']['heldout']} held-out samples per seed, budget "
        f"{st['budget_evaluations']} evaluations per run (NP {st['population']} x "
        f"{st['generations'] + 1}), torch threads {st['torch_threads']}, "
        f"{report['total_wall_s']:.0f} s in all; load average {st['load_average'][0]:.1f} "
        f"before, {st['load_average'][1]:.1f} after, on {st['cpu_count']} cores.\n"
    )
    print(table(report))
    if args.json:
        try:
            # Atomically: minutes of measurements are not lost to a half-written file.
            files.write_text(args.json, json.dumps(report, indent=2, allow_nan=False) + "\n")
        except ArmControlError as exc:  # the file cannot be written, named in the message
            print(f"bench_identify: error: {exc}", file=sys.stderr)
            return 2
        print(f"\nwrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
