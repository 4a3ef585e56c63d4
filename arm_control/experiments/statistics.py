"""Statistics over episodes: every controller on the same draws, against each one's own limit.

`episode_records` runs one controller on N episodes of a scenario (drawn from the family of
the scenario's name, `experiments.episodes`): batched for every law but the MPC, whose
episodes are solved one by one, in parallel and cached (`optimal.solves`).
`own_bounds` solves each episode's own physical limit (its arm, theta0 and disturbance, all
known to the bound), in parallel and cached. `summary` condenses one controller's records
(the one summary of episodes, which the sweep and `no_de` use too), with
percentile-bootstrap 95% confidence intervals from a seeded resampler;
`own_bound_summary` gives its IAE against the episodes' own bounds (the headline ratio);
`paired` compares two controllers on the episodes both finished, resampling the pairs
together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm_control import __version__
from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.core import run_batch, simulate
from arm_control.experiments import episodes as episodes_mod
from arm_control.experiments import factory
from arm_control.experiments.factory import Models
from arm_control.optimal import solves
from arm_control.scenario.spec import Scenario

#: The rules that decide a record's status, in the content key of a cached one: 2 since a
#: lost arm is diverged and a run with failed solves is "failed" (a record cached under
#: the rules before says "ok" of both, and is solved again).
RECORD_RULES = 2
#: Bootstrap resamples for every confidence interval.
RESAMPLES = 4000
#: Episodes stepped together in one batch.
CHUNK = 256


def episode_records(
    scenario: Scenario,
    name: str,
    models: Models,
    n: int,
    seed: int,
    *,
    threads: int = 0,
    progress: Callable[[int], None] | None = None,
    have: dict[int, dict[str, Any]] | None = None,
    on_records: Callable[[list[dict[str, Any]]], None] | None = None,
    workers: int = 1,
    cache: solves.Cache | None = None,
    ray: bool = False,
    torques: dict[int, Any] | None = None,
    grid_dt: float | None = None,
) -> list[dict[str, Any]]:
    """Controller `name` on episodes 0 .. n-1 of `scenario`: one record per episode.

    Each record has the episode number, its status ("ok" or "diverged") and the metrics of
    `metrics.compute`. Episode i is the same draw for every controller (the seed and i
    decide it), which is what makes the comparisons paired.

    Args:
        have: records already computed, by episode (a resumed comparison): a chunk whose
            episodes are all there is not run again, unless `torques` asks for its
            torques. A chunk is a pure function of the scenario, the seed and its
            episodes, so the result is the same either way.
        on_records: called with each newly computed chunk's records (a checkpoint).
        workers: processes for the MPC's episodes (the batched laws use threads).
        ray: solve the MPC's episodes as Ray tasks (this process is connected to Ray).
        cache: where the MPC's episode records are kept by content (None: nowhere).
        torques: filled, where given, with each episode's applied torques on the limit's
            grid of `grid_dt` (`bound_n.grid_torques`), by episode, for the episodes run
            here in a batch that did not diverge: the starts of each episode's limit at
            this controller's torques (`own_bounds`). The MPC's episodes, solved in
            workers and cached as records, give none.

    Raises:
        Interrupted: on Ctrl-C (nothing of the unfinished chunk is returned).
    """
    eps = draw(scenario, n, seed)
    have = have or {}
    if name not in factory.BATCHED + factory.COUPLED:
        return _solved_records(scenario, name, models, eps, have, on_records, workers,
                               cache or solves.Cache(None), progress, ray)  # fmt: skip
    out: list[dict[str, Any]] = []
    size = CHUNK
    for lo in range(0, n, size):
        hi = min(n, lo + size)
        kept = all(i in have for i in range(lo, hi))
        if kept and torques is None:
            out.extend(have[i] for i in range(lo, hi))
        else:
            chunk = eps.subset(slice(lo, hi))
            arms = chunk.arms(scenario)
            truth = None if models.nominal is None else arms.params(models.nominal, single=False)
            law = factory.build(name, scenario, models, truth=truth, arms=arms)
            bt = run_batch(scenario, law, arms, threads=threads)
            if torques is not None:
                # Run again where the records were kept (a resume): the limits' starts must
                # be the same torques as a run without the cut, so the limits are the same.
                _keep_torques(scenario, bt, chunk, grid_dt, torques)
            ran = [
                _record(int(chunk.index[b]), bt.status[b], metrics_mod.of_trace(bt.arm(b)))
                for b in range(len(chunk))
            ]
            # A chunk cut short in the checkpoint (a write torn between its lines) is run
            # whole, but only its missing records are saved: the others are there already,
            # and a second copy would make the checkpoint one that no resume accepts.
            new = [r for r in ran if r["episode"] not in have]
            if new and on_records is not None:
                on_records(new)
            out.extend(have.get(r["episode"], r) for r in ran)
        if progress is not None:
            progress(hi - lo)
    return out


def _keep_torques(scenario: Scenario, bt: Any, chunk: episodes_mod.Episodes,
                  grid_dt: float | None, into: dict[int, Any]) -> None:  # fmt: skip
    """Each finished episode's applied torques of a batch, on the limit's grid, into `into`."""
    from arm_control.optimal import bound_n

    grid = bound_n.grid_of(scenario, grid_dt)
    hold = round(grid / scenario.run.control_dt)
    intervals = round(scenario.run.duration / grid)
    for b in range(len(chunk)):
        if bt.status[b] != "ok":
            continue
        u = bound_n.grid_torques(bt.arm(b).u, hold, intervals)
        if u is not None:
            into[int(chunk.index[b])] = u


def draw(scenario: Scenario, n: int, seed: int) -> episodes_mod.Episodes:
    """The statistics' episodes of a scenario: the family of its name (`episodes.FAMILIES`)."""
    return episodes_mod.draw(scenario, n, seed, episodes_mod.family_of(scenario.name))


def _cached(cache: solves.Cache, kind: str, key: str, scenario: Scenario) -> dict[str, Any] | None:
    """The cache's entry, if it is one a solve gives (`records.cached_problem`); a damaged
    or doctored one is a miss, solved again and overwritten."""
    from arm_control.experiments import records as records_mod

    got = cache.get(kind, key)
    if got is None:
        return None
    limits = records_mod.Limits.of(scenario)
    return got if records_mod.cached_problem(kind, got, limits) is None else None


def _record(i: int, status: str, m: dict[str, Any]) -> dict[str, Any]:
    return {"episode": i, "status": status, "metrics": m}


def one_episode(scenario: Scenario, name: str, models: Models, eps: episodes_mod.Episodes,
                b: int) -> dict[str, Any]:  # fmt: skip
    """Controller `name` alone on episode b of `eps`: its record (a pool's task)."""
    arms = eps.subset([b]).arms(scenario)
    truth = None if models.nominal is None else arms.params(models.nominal, single=True)
    law = factory.build(name, scenario, models, truth=truth, arms=arms)
    tr = simulate(scenario, law, arm=arms)
    return _record(int(eps.index[b]), tr.status, metrics_mod.of_trace(tr))


def record_key(scenario: Scenario, name: str, models: Models, params: dict[str, Any]) -> str:
    """The content key of one controller's record on one episode: the scenario (bar its
    file path), the law, the network file and the episode's parameters, and the package
    version (a new version may compute a record differently)."""
    import hashlib
    import json

    d = scenario.content()
    if name != "afsmc_plan":
        # The plan's gains change no other law's record (and came after the cache's first
        # entries, which stay valid so).
        d["controller"].pop("afsmc_plan", None)
    if params.get("payload_scale") == 1.0:
        # A factor of 1 is the scenario's own payload: the run is what it was before the
        # payload was drawn, and so is its key (the records cached then stay valid).
        params = {k: v for k, v in params.items() if k != "payload_scale"}
    text = json.dumps(
        {"scenario": d, "law": name, "models": models.note, "episode": params,
         "version": __version__, "rules": RECORD_RULES}, sort_keys=True, default=str,
    )  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()


def _solved_records(
    scenario: Scenario,
    name: str,
    models: Models,
    eps: episodes_mod.Episodes,
    have: dict[int, dict[str, Any]],
    on_records: Callable[[list[dict[str, Any]]], None] | None,
    workers: int,
    cache: solves.Cache,
    progress: Callable[[int], None] | None,
    ray: bool = False,
) -> list[dict[str, Any]]:
    """The episodes of a law that runs one arm at a time (the MPC): each from the
    checkpoint, the cache, or a worker, in that order of preference."""
    kept = None if on_records is None else (lambda _j, recs: on_records(recs))
    return solved_records([(scenario, eps)], name, models, workers=workers, cache=cache,
                          have=[have], on_records=kept, progress=progress, ray=ray)[0]  # fmt: skip


def solved_records(
    jobs: list[tuple[Scenario, episodes_mod.Episodes]],
    name: str,
    models: Models,
    *,
    workers: int = 1,
    cache: solves.Cache | None = None,
    have: list[dict[int, dict[str, Any]]] | None = None,
    on_records: Callable[[int, list[dict[str, Any]]], None] | None = None,
    progress: Callable[[int], None] | None = None,
    ray: bool = False,
) -> list[list[dict[str, Any]]]:
    """Law `name`, one arm at a time, on each job's episodes (a scenario and its draws): one
    list of records per job, every episode not checkpointed (`have`, one dict per job) or
    cached run in one pool, so that the jobs' episodes share the workers.

    Args:
        on_records: called with (job, its newly computed records).

    Raises:
        Interrupted: on Ctrl-C.
    """
    cache = cache or solves.Cache(None)
    out: list[dict[int, dict[str, Any]]] = [{} for _ in jobs]
    todo: list[tuple[int, int, str]] = []  # (job, b, key)
    for j, (scenario, eps) in enumerate(jobs):
        had = have[j] if have is not None else {}
        for b in range(len(eps)):
            i = int(eps.index[b])
            key = record_key(scenario, name, models, eps.params(b))
            got = had.get(i) or _cached(cache, "record", key, scenario)
            if got is None:
                todo.append((j, b, key))
                continue
            rec = {"episode": i, "status": got["status"], "metrics": got["metrics"]}
            out[j][i] = rec
            if i not in had and on_records is not None:
                on_records(j, [rec])
            if progress is not None:
                progress(1)

    def done(k: int, rec: dict[str, Any]) -> None:
        j, _, key = todo[k]
        cache.put("record", key, rec)
        out[j][rec["episode"]] = rec
        if on_records is not None:
            on_records(j, [rec])
        if progress is not None:
            progress(1)

    tasks = [(jobs[j][0], name, models, jobs[j][1], b) for j, b, _ in todo]
    solves.run_tasks(one_episode, tasks, workers=workers, on_result=done, ray=ray, isolate=True)
    return [[out[j][int(i)] for i in eps.index] for j, (_, eps) in enumerate(jobs)]


def own_bounds(
    scenario: Scenario,
    n: int,
    seed: int,
    *,
    grid_dt: float | None = None,
    workers: int = 1,
    cache: solves.Cache | None = None,
    have: dict[int, dict[str, Any]] | None = None,
    on_bound: Callable[[int, dict[str, Any]], None] | None = None,
    progress: Callable[[int], None] | None = None,
    ray: bool = False,
    torques: dict[int, dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """The physical limit of each of episodes 0 .. n-1 of `scenario`, on its own arm.

    Each is `bound.bound_summary` of `bound.episode_problem`: the episode's arm (mass and
    damping), theta0 and disturbance, all known to the solver, from the scenario's own
    solver start (so the result does not depend on which controller ran first). Episodes
    that share a problem (the same content key) are solved once.

    Args:
        have: bounds already known, by episode (a resumed comparison).
        on_bound: called with (episode, summary) for each newly obtained bound.
        torques: by episode, controller name -> its applied torques on the limit's grid
            (`episode_records`'s): more starts of that episode's limit, besides the
            reference and the bang-bang law (`bound_n.DEFAULT_STARTS`).

    Returns:
        One summary per episode, in order, each with its `episode` number; a failed solve
        has status "failed" and is kept (counted, never dropped).
    """
    request = BoundRequest(scenario, n, seed, have or {}, on_bound, progress, torques)
    return own_bounds_of([request], grid_dt=grid_dt, workers=workers, cache=cache, ray=ray)[0]


@dataclass(frozen=True)
class BoundRequest:
    """One set of episodes whose own limits are wanted: `own_bounds`'s arguments."""

    scenario: Scenario
    n: int
    seed: int
    have: dict[int, dict[str, Any]] = field(default_factory=dict)
    on_bound: Callable[[int, dict[str, Any]], None] | None = None
    progress: Callable[[int], None] | None = None
    torques: dict[int, dict[str, Any]] | None = None


def own_bounds_of(
    requests: Sequence[BoundRequest],
    *,
    grid_dt: float | None = None,
    workers: int = 1,
    cache: solves.Cache | None = None,
    ray: bool = False,
) -> list[list[dict[str, Any]]]:
    """`own_bounds` of several sets of episodes (families, seeds) in one pool: every limit
    not cached is solved side by side, not one set after another (`tune`'s sets of one
    episode a family would otherwise keep one core busy). A problem two sets share is
    solved once. One list of summaries per request, as `own_bounds` gives."""
    from arm_control.optimal import bound as bound_mod

    cache = cache or solves.Cache(None)
    outs: list[dict[int, dict[str, Any]]] = [{} for _ in requests]
    # key -> (problem, own starts, the (request, episode) pairs it answers)
    todo: dict[str, tuple[Any, Any, list[tuple[int, int]]]] = {}

    def give(r: int, i: int, summary: dict[str, Any]) -> None:
        outs[r][i] = {**summary, "episode": i}
        req = requests[r]
        if req.on_bound is not None:
            req.on_bound(i, outs[r][i])
        if req.progress is not None:
            req.progress(1)

    draws = []
    for r, req in enumerate(requests):
        eps = draw(req.scenario, req.n, req.seed)
        draws.append(eps)
        for b in range(req.n):
            i = int(eps.index[b])
            if i in req.have:
                outs[r][i] = req.have[i]
                if req.progress is not None:
                    req.progress(1)
                continue
            problem = bound_mod.episode_problem(req.scenario, eps, b, grid_dt)
            own = (req.torques or {}).get(i) or None
            key = bound_mod.summary_key(problem, own)
            got = _cached(cache, "bound", key, req.scenario)
            if got is not None:
                give(r, i, got)
                continue
            todo.setdefault(key, (problem, own, []))[2].append((r, i))
    keys = list(todo)

    def done(j: int, summary: dict[str, Any]) -> None:
        cache.put("bound", keys[j], summary)
        for r, i in todo[keys[j]][2]:
            give(r, i, summary)

    # Isolated: a signal stops a solve at once in any phase (`solves.run_tasks`).
    # Each start of each limit is kept too (`bound_n.StartMemo`): a comparison with other
    # controllers' starts (after a `tune`) solves only those.
    starts_cache = solves.worker_cache(cache)
    solves.run_tasks(bound_mod.bound_summary, [(*todo[k][:2], starts_cache) for k in keys],
                     workers=workers, on_result=done, ray=ray, isolate=True)  # fmt: skip
    return [[out[int(i)] for i in eps.index] for out, eps in zip(outs, draws, strict=True)]


def own_bound_summary(
    records: list[dict[str, Any]], bounds: list[dict[str, Any]], *, seed: int
) -> dict[str, Any]:
    """One controller's IAE against each episode's own bound.

    Over the episodes the controller finished and whose bound was solved (`n`): the ratio
    of sums, sum IAE / sum own bound, with a paired bootstrap 95% CI (episodes resampled
    with their bounds); the median of the per-episode ratios IAE_i / bound_i with its CI;
    and the least ratio. Episodes whose bound solve failed are counted in
    `n_bound_failed`, those the controller did not finish in `n_diverged`; neither enters
    the ratios.
    """
    by_ep = {b["episode"]: b for b in bounds}
    failed = {i for i, b in by_ep.items() if b["status"] != "ok" or b.get("iae") is None}
    pairs = [
        (r["metrics"]["iae"], by_ep[r["episode"]]["iae"])
        for r in records
        if r["status"] == "ok" and r["episode"] in by_ep and r["episode"] not in failed
    ]
    x = np.array(pairs, dtype=float).reshape(-1, 2)
    out: dict[str, Any] = {
        "n": len(x),
        "n_bound_failed": sum(r["episode"] in failed for r in records),
        "n_diverged": sum(r["status"] != "ok" for r in records),
    }
    if len(x) == 0:
        return out | {"sum_ratio": None, "sum_ratio_ci95": None, "median_ratio": None,
                      "median_ratio_ci95": None, "min_ratio": None}  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratios = x[:, 0] / x[:, 1]

        def sum_ratio(s: np.ndarray) -> np.ndarray:
            return s[..., 0].sum(axis=-1) / s[..., 1].sum(axis=-1)

        # A ratio to a bound of 0 (an episode that starts on its reference) does not exist:
        # None, not inf.
        return out | {
            "sum_ratio": _figure(x[:, 0].sum() / x[:, 1].sum()),
            "sum_ratio_ci95": bootstrap_ci(x, sum_ratio, seed=seed + 2),
            "median_ratio": _figure(np.median(ratios)),
            "median_ratio_ci95": bootstrap_ci(ratios, _median, seed=seed + 3),
            "min_ratio": _figure(ratios.min()),
        }


def bound_times(bounds: list[dict[str, Any]]) -> dict[str, Any]:
    """The own bounds of a scenario condensed: how many were solved, their IAE and the
    solve time per episode (median and worst; cached ones count as they were solved), and
    the bound's own median t_reach and t_settle (None where it never reaches or settles).
    solve_s is the wall time of a solve where it ran, cpu_s its process's CPU time (on a
    shared machine the wall time overstates the cost)."""
    ok = [b for b in bounds if b["status"] == "ok" and b.get("iae") is not None]
    solve = np.array([b["solve_s"] for b in bounds], dtype=float)
    cpu = np.array([b["cpu_s"] for b in bounds if b.get("cpu_s") is not None], dtype=float)
    iae = np.array([b["iae"] for b in ok], dtype=float)
    return {
        "n": len(bounds),
        "n_failed": len(bounds) - len(ok),
        "iae_min": float(iae.min()) if len(iae) else None,
        "iae_median": _finite_median(iae),
        "iae_max": float(iae.max()) if len(iae) else None,
        "solve_s_median": _finite_median(solve),
        "solve_s_max": float(solve.max()) if len(solve) else None,
        "cpu_s_median": _finite_median(cpu),
        "cpu_s_max": float(cpu.max()) if len(cpu) else None,
        "t_reach_median": _median_time(ok, "t_reach"),
        "t_reach_never": _never(ok, "t_reach"),
        "t_settle_median": _median_time(ok, "t_settle"),
        "t_settle_never": _never(ok, "t_settle"),
    }


def _finite_median(values: Sequence[float] | np.ndarray) -> float | None:
    """The median, or None where there is no value or it is not finite."""
    m = float(np.median(values)) if len(values) else None
    return None if m is None or not np.isfinite(m) else m


def _median_time(rows: Sequence[dict[str, Any]], key: str) -> float | None:
    """The median of a time that may be None (never reached, never settled), which counts
    as later than any: None where the median itself is such a time."""
    return _finite_median([np.inf if r[key] is None else r[key] for r in rows])


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    stat: Callable[[np.ndarray], np.ndarray],
    *,
    seed: int,
    resamples: int = RESAMPLES,
    events: bool = False,
) -> tuple[float, float] | None:
    """The 95% percentile-bootstrap interval of `stat` over `values` (None for no value,
    and for an interval whose bound is not a number: a ratio to a resampled zero).

    Args:
        values: the sample, (n,) or (n, k) for paired columns.
        stat: maps resamples (R, n[, k]) to R statistics, e.g. `lambda x: x.mean(axis=1)`.
        seed: the resampler's seed.
        resamples: R.
        events: the values are times of an event, inf where it never happened: a bound
            is then a resampled statistic itself (the nearest), inf where that never
            happened, instead of an interpolation between inf and a time (NaN).
    """
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(resamples, len(x)))
    s = np.asarray(stat(x[idx]), dtype=float)
    if events and np.isinf(s).any():
        lo, hi = np.percentile(s, [2.5, 97.5], method="nearest")
        return (float(lo), float(hi)) if not np.isnan([lo, hi]).any() else None
    with np.errstate(invalid="ignore"):
        lo, hi = np.percentile(s, [2.5, 97.5])
    return (float(lo), float(hi)) if np.isfinite([lo, hi]).all() else None


def _figure(x: float) -> float | None:
    """x, or None where it is not finite (a ratio to zero, a sum past the float range)."""
    return float(x) if np.isfinite(x) else None


def _never(rows: Sequence[dict[str, Any]], key: str) -> int:
    """How many of `rows` have no `key` time: the event never happened there."""
    return sum(r[key] is None for r in rows)


def _mean(x: np.ndarray) -> np.ndarray:
    return x.mean(axis=1)


def _median(x: np.ndarray) -> np.ndarray:
    return np.median(x, axis=1)


def summary(
    records: Sequence[dict[str, Any]],
    *,
    seed: int | None = None,
    bound_iae: float | None = None,
) -> dict[str, Any]:
    """One controller's episodes condensed: the one summary of episodes, which the
    comparison's statistics, the sweep and the "DE deactivated" readings all use.

    Each record has the episode number, its status and its `metrics.compute`. `n` counts
    every episode; the IAE and time statistics are over those that finished (`n_finished`),
    as a diverged episode's IAE covers a cut-short run; the others are `n_diverged`.
    `reach_fraction` is the share of all n that ever entered the band, `worst_episode` the
    finished one of the largest IAE. With `seed`, the mean and median IAE get bootstrap 95%
    CIs (seeds `seed` and seed + 1; none without, as in a sweep of millions of episodes).
    With `bound_iae` (the unperturbed scenario's limit) the IAE figures also divided by it.
    """
    n = len(records)
    ok = [r for r in records if r["status"] == "ok"]
    scored = [r for r in ok if r["metrics"]["iae"] is not None]
    iae = np.array([r["metrics"]["iae"] for r in scored], dtype=float)
    have = len(iae) > 0
    # A sum past the float range (IAEs near 1e308) gives None, not inf, and no warning.
    with np.errstate(over="ignore", invalid="ignore"):
        return _summary(records, ok, scored, iae, have, n, seed, bound_iae)


def _summary(
    records: Sequence[dict[str, Any]],
    ok: list[dict[str, Any]],
    scored: list[dict[str, Any]],
    iae: np.ndarray,
    have: bool,
    n: int,
    seed: int | None,
    bound_iae: float | None,
) -> dict[str, Any]:
    """The body of `summary`."""
    us = [r["metrics"]["max_abs_u"] for r in records if r["metrics"]["max_abs_u"] is not None]
    out: dict[str, Any] = {
        "n": n,
        "n_finished": len(ok),
        "n_diverged": n - len(ok),
        "iae_mean": _figure(iae.mean()) if have else None,
        "iae_median": _figure(np.median(iae)) if have else None,
    }
    if seed is not None:
        out["iae_ci95"] = bootstrap_ci(iae, _mean, seed=seed)
        out["iae_median_ci95"] = bootstrap_ci(iae, _median, seed=seed + 1)
    reached = sum(r["metrics"]["t_reach"] is not None for r in records)
    out |= {
        "t_reach_median": _median_time([r["metrics"] for r in ok], "t_reach"),
        "t_reach_never": _never([r["metrics"] for r in ok], "t_reach"),
        "t_settle_median": _median_time([r["metrics"] for r in ok], "t_settle"),
        "t_settle_never": _never([r["metrics"] for r in ok], "t_settle"),
        "max_abs_u": max(us) if us else None,
        "iae_p95": _figure(np.percentile(iae, 95)) if have else None,
        "iae_worst": _figure(iae.max()) if have else None,
        "worst_episode": scored[int(np.argmax(iae))]["episode"] if have else None,
        "reach_fraction": reached / n if n else None,
        "diverged_fraction": (n - len(ok)) / n if n else None,
    }
    if bound_iae:
        for key in ("iae_mean", "iae_median"):
            v = out[key]
            out[f"{key}_over_bound"] = None if v is None else v / bound_iae
        ci = out.get("iae_ci95")
        out["iae_ci95_over_bound"] = None if ci is None else [ci[0] / bound_iae, ci[1] / bound_iae]
        for key in ("iae_mean_over_bound", "iae_median_over_bound"):
            out[key] = None if out[key] is None else _figure(out[key])
    return out


def paired(
    a: list[dict[str, Any]],
    b: list[dict[str, Any]],
    *,
    key: str = "iae",
    seed: int,
) -> dict[str, Any]:
    """Controller a against b on the same episodes: the ratio of their mean `key`.

    Only the episodes both finished are paired (the others are counted); the interval
    resamples the pairs together, so what the two share (the draw) cancels.

    Returns:
        n_pairs, n_excluded, ratio (mean a / mean b), ratio_ci95, mean_difference (a - b)
        and its ci95.
    """
    by_b = {r["episode"]: r for r in b}
    pairs = [
        (r["metrics"][key], by_b[r["episode"]]["metrics"][key])
        for r in a
        if r["status"] == "ok" and r["episode"] in by_b and by_b[r["episode"]]["status"] == "ok"
    ]
    x = np.array(pairs, dtype=float).reshape(-1, 2)
    n_ex = len(a) - len(x)
    if len(x) == 0:
        return {"n_pairs": 0, "n_excluded": n_ex, "ratio": None, "ratio_ci95": None,
                "mean_difference": None, "mean_difference_ci95": None}  # fmt: skip

    def ratio(s: np.ndarray) -> np.ndarray:
        return s[..., 0].mean(axis=-1) / s[..., 1].mean(axis=-1)

    def diff(s: np.ndarray) -> np.ndarray:
        return (s[..., 0] - s[..., 1]).mean(axis=-1)

    # A mean of 0 (b's) or past the float range gives no ratio or difference: None.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return {
            "n_pairs": len(x),
            "n_excluded": n_ex,
            "ratio": _figure(x[:, 0].mean() / x[:, 1].mean()),
            "ratio_ci95": bootstrap_ci(x, ratio, seed=seed),
            "mean_difference": _figure((x[:, 0] - x[:, 1]).mean()),
            "mean_difference_ci95": bootstrap_ci(x, diff, seed=seed + 1),
        }


def fraction_ci(hits: int, n: int) -> tuple[float, float] | None:
    """The 95% Wilson interval of a fraction hits / n (None for n = 0)."""
    if n == 0:
        return None
    z = 1.959963984540054
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))
