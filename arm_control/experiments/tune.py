"""Gains measured for the arm: a law's gains tuned by DE against each episode's own limit.

`tune` searches a law's per-joint gains (`SEARCHED`) with the project's DE
(`identification.de`) on training episodes drawn from the scenario's families
(`experiments.episodes`, the same draws as `compare`'s statistics). Its objective is the
headline ratio of the comparison, sum IAE / sum of the episodes' own limits, pooled over
the families, where an episode the law loses (status "diverged"), or runs on a solver's
fallback (status "failed"), counts as `DIVERGED_RATIO` times its own limit. The result is
judged on held-out episodes drawn with another seed, before and after; `write_gains` puts
the gains into the scenario's TOML with a comment that gives those measurements.

The plan-then-track law (`afsmc_plan`) is tuned otherwise: what decides it on an arm is
structure, not a scale, so `tune` tries every one of its `CHOICES` (the receding plan's
disturbance estimate, its iteration budget and its inner law's gains) on the training
episodes, keeps the best and judges it on the held-out ones the same way. Its episodes
run one arm at a time, every choice's in one pool of workers.

The limits do not depend on the gains: they are solved once per episode (cached, as in
`compare`), and every member of every generation is one batched run per family.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_control import checks
from arm_control.errors import OptionError
from arm_control.experiments import factory, ladder, statistics
from arm_control.experiments.factory import Models
from arm_control.identification import de
from arm_control.optimal import solves
from arm_control.scenario.spec import Scenario

#: An episode the law loses counts as this many times its own limit.
DIVERGED_RATIO = 1000.0

#: The gains searched per law, each per joint, on a log scale between bounds that are
#: fixed (c in 1/s, K in rad/s^2, lambda_a in 1/s) or, for pd's, proportional to the
#: joint's torque limit umax (kp in N m/rad = umax x [lo, hi] per rad, kd in N m s/rad).
SEARCHED: dict[str, tuple[tuple[str, float, float, bool], ...]] = {
    "pd": (("kp", 0.1, 100.0, True), ("kd", 0.01, 10.0, True)),
    "smc": (("c", 0.5, 100.0, False), ("K", 0.1, 300.0, False)),
    "oracle": (("c", 0.5, 100.0, False), ("K", 0.1, 300.0, False)),
    "afsmc": (("c", 0.5, 100.0, False), ("K", 0.1, 300.0, False), ("lambda_a", 1.0, 2000.0, False)),
    # The plan's inner AFSMC (`PlanGains.inner` = "own"), in the same box as afsmc's, tuned
    # after the choice among CHOICES when `--generations` asks for it.
    "afsmc_plan": (("inner_c", 0.5, 100.0, False), ("inner_K", 0.1, 300.0, False),
                   ("inner_lambda_a", 1.0, 2000.0, False)),
}  # fmt: skip
#: The settings `tune` chooses among, per law tuned by choice: each a full set of the
#: tuned keys. For afsmc_plan: the receding plan's disturbance estimate (the angle fit's
#: sines, its window mean, the AFSMC's v_FA, or none), with 200 IPOPT iterations a plan
#: (the shipped 60 left plans unfinished, and so runs `failed`, on an untuned two-link
#: arm), and whose gains its inner AFSMC runs on (`PlanGains.inner`: afsmc's table, tuned
#: to track x_d alone, or the gentler defaults). On the single hinge the sines measured
#: best (docs/plan.md); on an untuned two-link arm v_FA with the default inner gains did
#: (docs/n-hinge.md), so each arm has it measured.
CHOICES: dict[str, tuple[dict[str, Any], ...]] = {
    "afsmc_plan": tuple(
        {
            "disturbance": model != "none",
            "disturbance_model": "sine" if model == "none" else model,
            "max_iter": 200,
            "inner": inner,
        }
        for inner in ("afsmc", "default")
        for model in ("sine", "window", "v_fa", "none")
    ),
}
#: The laws `tune` takes.
TUNED = tuple(dict.fromkeys((*SEARCHED, *CHOICES)))
#: DE's population and generations where `TuneOptions` names none: a law tuned by choice
#: runs no DE unless asked (each of its members is a set of plan-then-track runs, about
#: 25 CPU-s per 10 s episode on two links).
DE_DEFAULTS = {"afsmc_plan": (6, 0)}
DE_DEFAULT = (12, 10)
#: The scenario table each tuned law reads its gains from.
TABLE = {"pd": "pd", "smc": "smc", "oracle": "oracle", "afsmc": "afsmc", "afsmc_plan": "afsmc_plan"}
#: The families the training and held-out episodes come from, by default.
FAMILIES = ("nominal", "disturbance", "mismatch")


@dataclass(frozen=True)
class TuneOptions:
    """What `tune` searches and on which episodes.

    Attributes:
        controller: the law whose gains are tuned (a key of SEARCHED).
        families: the scenario families the episodes come from.
        episodes: training episodes per family.
        held_out: held-out episodes per family, drawn with `held_out_seed`.
        population: DE's NP (None: DE_DEFAULTS's, else DE_DEFAULT's).
        generations: DE's most generations (the same defaults); 0, for a law tuned by
            choice, is the choice alone, and N > 0 then tunes its SEARCHED gains by DE.
        seed: the training draws' seed and DE's.
        held_out_seed: the held-out draws' seed (another than `seed`).
        grid_dt: the limits' control grid, s (None: the limit's default).
    """

    controller: str
    families: tuple[str, ...] = FAMILIES
    episodes: int = 4
    held_out: int = 8
    population: int | None = None
    generations: int | None = None
    seed: int = 0
    held_out_seed: int = 1
    grid_dt: float | None = None

    def __post_init__(self) -> None:
        if self.controller not in TUNED:
            raise OptionError(
                f"--controller {self.controller!r} has no tuned gains; tuned laws are: "
                f"{', '.join(TUNED)}"
            )
        for name in self.families:
            if name not in ladder.SCENARIOS:
                raise OptionError(
                    f"--families: unknown family {name!r}; known: {', '.join(ladder.SCENARIOS)}"
                )
        if not self.families:
            raise OptionError("--families: name at least one family")
        checks.integer(self.episodes, "--episodes", minimum=1, error=OptionError)
        checks.integer(self.held_out, "--held-out", minimum=1, error=OptionError)
        population, generations = DE_DEFAULTS.get(self.controller, DE_DEFAULT)
        if self.population is None:
            object.__setattr__(self, "population", population)
        if self.generations is None:
            object.__setattr__(self, "generations", generations)
        checks.integer(self.population, "--population", minimum=4, maximum=de.MAX_POPULATION,
                       error=OptionError)  # fmt: skip
        checks.integer(self.generations, "--generations", minimum=int(self.controller not in
                       CHOICES), error=OptionError)  # fmt: skip
        if self.held_out_seed == self.seed:
            raise OptionError(
                f"--held-out-seed {self.held_out_seed} is the training seed: held-out "
                "episodes must be other draws"
            )


@dataclass(frozen=True)
class Score:
    """A law's gains measured on a set of episodes (every family pooled).

    Attributes:
        ratio: sum IAE / sum own limit over the finished episodes, or None if none was.
        fitness: the objective: an episode not "ok" counted as DIVERGED_RATIO x its limit.
        episodes: the episodes measured.
        diverged: how many the law lost (status "diverged").
        failed: how many ran on a solver's fallback (status "failed": a plan that IPOPT
            did not finish), counted in the fitness as a lost one is.
    """

    ratio: float | None
    fitness: float
    episodes: int
    diverged: int
    failed: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def shown(self) -> str:
        """The score as the summary and the scenario's comment give it."""
        r = "none finished" if self.ratio is None else f"{self.ratio:.4g}"
        failed = f", {self.failed} failed" if self.failed else ""
        return f"{r} ({self.diverged} of {self.episodes} lost{failed})"


@dataclass(frozen=True)
class TuneResult:
    """What `tune` found.

    Attributes:
        controller: the law tuned.
        before: the scenario's gains, as a dict of per-joint tuples (a law tuned by choice:
            of its settings' values).
        after: the tuned gains, the same keys.
        train_before, train_after: both scored on the training episodes.
        held_out_before, held_out_after: both scored on the held-out episodes.
        generations: the generations DE ran (0 for a law tuned by choice); status: why
            it stopped.
        evaluations: batched runs made; wall_s: the tuning's wall time, s.
    """

    controller: str
    before: dict[str, Any]
    after: dict[str, Any]
    train_before: Score
    train_after: Score
    held_out_before: Score
    held_out_after: Score
    generations: int
    status: str
    options: TuneOptions
    evaluations: int = 0
    wall_s: float = 0.0
    trace: tuple[float, ...] = field(default=())  # the best fitness of each generation
    # A law tuned by choice: each choice with its training score, in CHOICES' order.
    choices: tuple[tuple[dict[str, Any], Score], ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["options"] = dataclasses.asdict(self.options)
        d["choices"] = [{"settings": c, "train": sc.to_dict()} for c, sc in self.choices]
        return d


def _per_joint(value: Any, n: int) -> tuple[float, ...]:
    a = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    return tuple(float(x) for x in a)


def current_gains(scenario: Scenario, controller: str) -> dict[str, Any]:
    """The scenario's gains of `controller` that `tune` searches, one value per joint (a
    law tuned by choice: its settings as they are)."""
    gains = getattr(scenario.controller, TABLE[controller])
    if controller in CHOICES:
        return {k: getattr(gains, k) for k in CHOICES[controller][0]}
    n = scenario.arm.n_joints
    return {name: _per_joint(getattr(gains, name), n) for name, *_ in SEARCHED[controller]}


def with_gains(scenario: Scenario, controller: str, gains: dict[str, Any]) -> Scenario:
    """`scenario` with `controller`'s table holding `gains` (per joint; one hinge: floats;
    a law tuned by choice: its settings)."""
    n = scenario.arm.n_joints
    values = {
        k: (v[0] if n == 1 else tuple(v)) if isinstance(v, (tuple, list)) else v
        for k, v in gains.items()
    }
    return scenario.replace(controller={TABLE[controller]: values})


def inner_of(scenario: Scenario) -> dict[str, tuple[float, ...]]:
    """The gains the plan's inner AFSMC runs on in `scenario`, per joint, under the keys
    that `PlanGains.inner` = "own" reads them from."""
    ctl = scenario.controller
    g = ctl.afsmc_plan.inner_gains(ctl.afsmc)
    n = scenario.arm.n_joints
    return {f"inner_{k}": _per_joint(getattr(g, k), n) for k in ("c", "K", "lambda_a")}


def _box(scenario: Scenario, controller: str) -> tuple[np.ndarray, np.ndarray]:
    """The search box in log10 of each gain, joint by joint: (lower, upper)."""
    umax = np.broadcast_to(np.asarray(scenario.arm.umax_per_joint, float), (scenario.arm.n_joints,))
    lo, hi = [], []
    for _, a, b, scaled in SEARCHED[controller]:
        for j in range(scenario.arm.n_joints):
            s = umax[j] if scaled else 1.0
            lo.append(math.log10(a * s))
            hi.append(math.log10(b * s))
    return np.array(lo), np.array(hi)


def _decode(x: np.ndarray, scenario: Scenario, controller: str) -> dict[str, tuple[float, ...]]:
    n = scenario.arm.n_joints
    out = {}
    for i, (name, *_) in enumerate(SEARCHED[controller]):
        out[name] = tuple(float(10.0**v) for v in x[i * n : (i + 1) * n])
    return out


def _encode(gains: dict[str, tuple[float, ...]], controller: str) -> np.ndarray:
    return np.log10(np.concatenate([gains[name] for name, *_ in SEARCHED[controller]]))


class Episodes:
    """One set of episodes (a seed, N per family) with their own limits, solved once."""

    def __init__(self, n: int, seed: int, limits: dict[str, np.ndarray]) -> None:
        self.n, self.seed = n, seed
        #: family -> its episodes' own limits, in the options' order of families.
        self.limits = limits

    @staticmethod
    def solve(scenario: Scenario, opts: TuneOptions, sets: list[tuple[int, int]],
              cache: solves.Cache, workers: int) -> list[Episodes]:  # fmt: skip
        """The sets of (N a family, seed), every family's limits of all of them solved in
        one pool (`statistics.own_bounds_of`), not family after family.

        Raises:
            OptionError: a limit failed to solve.
        """
        requests = [
            statistics.BoundRequest(ladder.variant(scenario, fam), n, seed)
            for n, seed in sets
            for fam in opts.families
        ]
        got = iter(statistics.own_bounds_of(
            requests, grid_dt=opts.grid_dt, workers=workers, cache=cache
        ))  # fmt: skip
        out = []
        for n, seed in sets:
            limits = {}
            for fam in opts.families:
                bounds = next(got)
                failed = [b["episode"] for b in bounds
                          if b["status"] != "ok" or b.get("iae") is None]  # fmt: skip
                if failed:
                    raise OptionError(
                        f"the own limit of {fam} episode(s) {failed} (seed {seed}) failed to "
                        "solve; tune needs every limit"
                    )
                limits[fam] = np.array([b["iae"] for b in bounds], dtype=float)
            out.append(Episodes(n, seed, limits))
        return out

    def score(self, scenario: Scenario, controller: str, models: Models) -> Score:
        """`controller` with the gains of `scenario` on these episodes."""
        return self.scores([scenario], controller, models)[0]

    def scores(self, scenarios: list[Scenario], controller: str, models: Models, *,
               workers: int = 1, cache: solves.Cache | None = None) -> list[Score]:  # fmt: skip
        """`controller` with the gains of each of `scenarios` on these episodes. A law that
        runs one arm at a time has every scenario's episodes of every family run in one pool
        of `workers` (each record kept in `cache`); the batched laws run family by family."""
        fams = list(self.limits)
        jobs = [ladder.variant(sc, fam) for sc in scenarios for fam in fams]
        if controller in factory.BATCHED + factory.COUPLED:
            recs = [statistics.episode_records(sc, controller, models, self.n, self.seed)
                    for sc in jobs]  # fmt: skip
        else:
            pairs = [(sc, statistics.draw(sc, self.n, self.seed)) for sc in jobs]
            recs = statistics.solved_records(pairs, controller, models, workers=workers,
                                             cache=cache)  # fmt: skip
        k = len(fams)
        return [self._score(dict(zip(fams, recs[i * k : (i + 1) * k], strict=True)))
                for i in range(len(scenarios))]  # fmt: skip

    def _score(self, records: dict[str, list[dict[str, Any]]]) -> Score:
        iae_ok, lim_ok, penalty, diverged, failed, total = 0.0, 0.0, 0.0, 0, 0, 0
        for fam, recs in records.items():
            for r, lim in zip(recs, self.limits[fam], strict=True):
                total += 1
                if r["status"] == "ok" and math.isfinite(r["metrics"]["iae"]):
                    iae_ok += r["metrics"]["iae"]
                    lim_ok += lim
                else:
                    failed += r["status"] == "failed"
                    diverged += r["status"] != "failed"
                    penalty += DIVERGED_RATIO * lim
        lim_all = float(sum(lim.sum() for lim in self.limits.values()))
        ratio = float(iae_ok / lim_ok) if lim_ok > 0 else None
        return Score(ratio, float((iae_ok + penalty) / lim_all), total, diverged, failed)


def tune(
    scenario: Scenario,
    opts: TuneOptions,
    models: Models,
    *,
    cache: solves.Cache | None = None,
    workers: int = 1,
    output: Any = None,
    on_generation: Callable[[int, float], None] | None = None,
) -> TuneResult:
    """Tune `opts.controller`'s gains for the arm of `scenario` (see the module docstring).

    The DE population starts with the scenario's own gains as one member (clipped to the
    box), so the tuned gains are never worse on the training episodes than the shipped ones.
    A law tuned by choice has its scenario's own settings among those tried, for the same
    reason.

    Raises:
        OptionError: an episode's limit failed to solve, or the options are out of range.
        KeyboardInterrupt: on Ctrl-C (nothing is written).
    """
    t0 = time.perf_counter()
    cache = cache or solves.Cache(None)
    c = opts.controller
    sets = [(opts.episodes, opts.seed), (opts.held_out, opts.held_out_seed)]
    train, held = Episodes.solve(scenario, opts, sets, cache, workers)
    before = current_gains(scenario, c)
    if c in CHOICES:
        return _choose(scenario, opts, models, train, held, before, cache, workers, t0, output)
    evaluations = [0]

    def score(scenarios: list[Scenario]) -> list[float]:
        evaluations[0] += len(scenarios) * len(opts.families)
        return [train.score(sc, c, models).fitness for sc in scenarios]

    after, result = _search(scenario, c, before, opts, score, output)
    tuned = with_gains(scenario, c, after)
    return TuneResult(
        controller=c,
        before=before,
        after=after,
        train_before=train.score(scenario, c, models),
        train_after=train.score(tuned, c, models),
        held_out_before=held.score(scenario, c, models),
        held_out_after=held.score(tuned, c, models),
        generations=result.generations,
        status=result.status.value,
        options=opts,
        evaluations=evaluations[0],
        wall_s=time.perf_counter() - t0,
        trace=tuple(float(g.best) for g in result.trace),
    )


def _search(base: Scenario, c: str, start: dict[str, tuple[float, ...]], opts: TuneOptions,
            score: Callable[[list[Scenario]], list[float]],
            output: Any) -> tuple[dict[str, tuple[float, ...]], de.Result]:  # fmt: skip
    """DE over `c`'s SEARCHED gains on `base`, with `start` (clipped to the box) as one
    member of the first population; `score` gives the training fitness of scenarios.

    Raises:
        KeyboardInterrupt: on Ctrl-C.
    """
    lo, hi = _box(base, c)
    assert opts.population is not None and opts.generations is not None  # set by the options
    x0 = np.clip(_encode(start, c), lo, hi)
    inside = np.array_equal(x0, _encode(start, c))

    def gains_of(x: np.ndarray) -> dict[str, tuple[float, ...]]:
        # The start member is `start` itself, not 10^log10 of it, which can be an ulp off:
        # on a loop as sensitive as the plan's on two links, an ulp of c moved the training
        # ratio by 6 % (docs/plan.md), so an ulp-off start would not be the start.
        return dict(start) if inside and np.array_equal(x, x0) else _decode(x, base, c)

    def fitness(pop: np.ndarray) -> np.ndarray:
        return np.array(score([with_gains(base, c, gains_of(x)) for x in pop]))

    rng = np.random.default_rng(opts.seed)
    init = lo + (hi - lo) * rng.random((opts.population, lo.size))
    init[0] = x0
    result = de.differential_evolution(
        fitness, (lo, hi), population=opts.population, generations=opts.generations,
        seed=rng, init=init, output=output,
    )  # fmt: skip
    if result.status is de.Status.INTERRUPTED:
        raise KeyboardInterrupt
    return gains_of(result.x), result


def _choose(scenario: Scenario, opts: TuneOptions, models: Models, train: Episodes,
            held: Episodes, before: dict[str, Any], cache: solves.Cache, workers: int,
            t0: float, output: Any = None) -> TuneResult:  # fmt: skip
    """A law tuned by choice: every one of its CHOICES (and the scenario's own settings,
    first, where they are none of them) scored on the training episodes; the best (the
    first of equals), with its SEARCHED gains then tuned by DE where `opts.generations` >
    0, judged on the held-out ones."""
    c = opts.controller
    choices = [dict(x) for x in CHOICES[c]]
    if before not in choices:
        choices.insert(0, dict(before))
    scenarios = [with_gains(scenario, c, x) for x in choices]
    scores = train.scores(scenarios, c, models, workers=workers, cache=cache)
    best = min(range(len(choices)), key=lambda i: (scores[i].fitness, i))
    mine = choices.index(before)
    evaluations = len(choices) * len(opts.families)
    after, train_after, tuned = choices[best], scores[best], scenarios[best]
    status, generations = f"every one of {len(choices)} choices tried", 0
    trace: tuple[float, ...] = ()
    if opts.generations:
        # The inner gains by DE, from the chosen setting's (`PlanGains.inner` = "own").
        base = with_gains(scenario, c, {**choices[best], "inner": "own"})

        def score(members: list[Scenario]) -> list[float]:
            got = train.scores(members, c, models, workers=workers, cache=cache)
            return [x.fitness for x in got]

        gains, result = _search(base, c, inner_of(tuned), opts, score, output)
        evaluations += result.evaluations * len(opts.families)
        before = {**before, **inner_of(scenario)}
        after = {**choices[best], "inner": "own", **gains}
        tuned = with_gains(base, c, gains)
        train_after = train.scores([tuned], c, models, workers=workers, cache=cache)[0]
        evaluations += len(opts.families)
        generations, trace = result.generations, tuple(float(g.best) for g in result.trace)
        status += (
            f", then the inner gains by DE {opts.population} x {generations} generations "
            f"({result.status.value})"
        )
    judged = [scenarios[mine]] if tuned is scenarios[mine] else [scenarios[mine], tuned]
    held_scores = held.scores(judged, c, models, workers=workers, cache=cache)
    return TuneResult(
        controller=c,
        before=before,
        after=after,
        train_before=scores[mine],
        train_after=train_after,
        held_out_before=held_scores[0],
        held_out_after=held_scores[-1],
        generations=generations,
        status=status,
        options=opts,
        evaluations=evaluations + len(judged) * len(opts.families),
        wall_s=time.perf_counter() - t0,
        trace=trace or tuple(s.fitness for s in scores),
        choices=tuple(zip(choices, scores, strict=True)),
    )


def _toml_value(v: Any) -> str:
    # Every digit: the file holds exactly the gains the comment's ratios were measured with.
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    shown = [repr(float(x)) for x in v]
    return shown[0] if len(shown) == 1 else "[" + ", ".join(shown) + "]"


#: The comment `write_gains` writes above the tuned keys (replaced by the next tuning).
MARK = "# tuned by `arm-control tune`:"


def write_gains(path: Path, result: TuneResult) -> None:
    """Put the tuned gains into the scenario file at `path`, in the law's table, with a
    comment giving the ratios before and after; every other line is kept as it was.

    The file is replaced atomically (a temporary file beside it, then a rename).

    Raises:
        OptionError: the file cannot be read or written.
    """
    try:
        text = path.read_text()
    except OSError as exc:
        raise OptionError(f"--scenario: cannot read {path} ({exc.strerror})") from None
    table = f"[controller.{TABLE[result.controller]}]"
    lines = text.splitlines()

    o = result.options
    comment = [
        f"{MARK} sum IAE / sum own limit over {', '.join(o.families)};",
        f"# held-out ({o.held_out} a family, seed {o.held_out_seed}): "
        f"{result.held_out_before.shown()} before, {result.held_out_after.shown()} after;",
        f"# training ({o.episodes} a family, seed {o.seed}): {result.train_before.shown()} before,"
        f" {result.train_after.shown()} after; "
        + (
            f"{result.status}."
            if result.controller in CHOICES
            else f"DE {o.population} x {result.generations} generations."
        ),
    ]
    keys = {k: _toml_value(v) for k, v in result.after.items()}
    header = next((i for i, x in enumerate(lines) if x.strip() == table), None)
    if header is None:
        lines += ["", table, *comment, *(f"{k} = {v}" for k, v in keys.items())]
    else:
        end = next(
            (i for i in range(header + 1, len(lines)) if lines[i].lstrip().startswith("[")),
            len(lines),
        )
        body = lines[header + 1 : end]
        # The previous tuning's comment goes; the new one takes its place.
        if body and body[0].startswith(MARK):
            body.pop(0)
            while body and body[0].startswith(("# held-out (", "# training (")):
                body.pop(0)
        for k, v in keys.items():
            pattern = re.compile(rf"^\s*{re.escape(k)}\s*=")
            hit = [i for i, x in enumerate(body) if pattern.match(x)]
            if hit:
                # The line's own comment (its unit, say) stays, in its column if it fits.
                line = body[hit[0]]
                head, note = f"{k} = {v}", line.partition("#")[2]
                column = max(line.find("#"), len(head) + 2)
                body[hit[0]] = head.ljust(column) + f"#{note}" if note else head
            else:
                body.append(f"{k} = {v}")
        lines = lines[: header + 1] + comment + body + lines[end:]
    tmp = path.with_name(f".{path.name}.tune-{os.getpid()}")
    try:
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OptionError(f"--scenario: cannot write {path} ({exc.strerror})") from None
