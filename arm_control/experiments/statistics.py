"""Statistics over randomised episodes: every controller on the same draws, bootstrap CIs.

`episode_records` runs one controller on N episodes of a scenario (drawn as the sweep draws
them, `experiments.episodes`): batched for every law but the MPC, which runs its episodes
one by one. `summary` condenses one controller's records, with percentile-bootstrap 95%
confidence intervals from a seeded resampler; `paired` compares two controllers on the
episodes both finished, resampling the pairs together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.core import run_batch, simulate
from arm_control.experiments import episodes as episodes_mod
from arm_control.experiments import factory
from arm_control.experiments.factory import Models
from arm_control.scenario.spec import Scenario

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
) -> list[dict[str, Any]]:
    """Controller `name` on episodes 0 .. n-1 of `scenario`: one record per episode.

    Each record has the episode number, its status ("ok" or "diverged") and the metrics of
    `metrics.compute`. Episode i is the same draw for every controller (the seed and i
    decide it), which is what makes the comparisons paired.

    Args:
        have: records already computed, by episode (a resumed comparison): a chunk whose
            episodes are all there is not run again. A chunk is a pure function of the
            scenario, the seed and its episodes, so the result is the same either way.
        on_records: called with each newly computed chunk's records (a checkpoint).

    Raises:
        Interrupted: on Ctrl-C (nothing of the unfinished chunk is returned).
    """
    eps = episodes_mod.draw(scenario, n, seed)
    have = have or {}
    out: list[dict[str, Any]] = []
    size = 1 if name not in factory.BATCHED else CHUNK
    for lo in range(0, n, size):
        hi = min(n, lo + size)
        if all(i in have for i in range(lo, hi)):
            out.extend(have[i] for i in range(lo, hi))
        else:
            chunk = eps.subset(slice(lo, hi))
            arms = chunk.arms(scenario)
            if size == 1:
                truth = arms.params(models.nominal, single=True)
                law = factory.build(name, scenario, models, truth=truth)
                tr = simulate(scenario, law, arm=arms)
                new = [_record(lo, tr.status, metrics_mod.of_trace(tr))]
            else:
                truth = arms.params(models.nominal, single=False)
                law = factory.build(name, scenario, models, truth=truth)
                bt = run_batch(scenario, law, arms, threads=threads)
                new = [
                    _record(int(chunk.index[b]), bt.status[b], metrics_mod.of_trace(bt.arm(b)))
                    for b in range(len(chunk))
                ]
            if on_records is not None:
                on_records(new)
            out.extend(new)
        if progress is not None:
            progress(hi - lo)
    return out


def _record(i: int, status: str, m: dict[str, Any]) -> dict[str, Any]:
    return {"episode": i, "status": status, "metrics": m}


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    stat: Callable[[np.ndarray], np.ndarray],
    *,
    seed: int,
    resamples: int = RESAMPLES,
) -> tuple[float, float] | None:
    """The 95% percentile-bootstrap interval of `stat` over `values` (None for no value).

    Args:
        values: the sample, (n,) or (n, k) for paired columns.
        stat: maps resamples (R, n[, k]) to R statistics, e.g. `lambda x: x.mean(axis=1)`.
        seed: the resampler's seed.
        resamples: R.
    """
    x = np.asarray(values, dtype=float)
    if len(x) == 0:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(resamples, len(x)))
    s = np.asarray(stat(x[idx]), dtype=float)
    lo, hi = np.percentile(s, [2.5, 97.5])
    return float(lo), float(hi)


def _mean(x: np.ndarray) -> np.ndarray:
    return x.mean(axis=1)


def _median(x: np.ndarray) -> np.ndarray:
    return np.median(x, axis=1)


def summary(
    records: list[dict[str, Any]], *, seed: int, bound_iae: float | None = None
) -> dict[str, Any]:
    """One controller's episodes condensed, with bootstrap CIs.

    `n` counts every episode drawn; the IAE and time statistics are over the episodes that
    finished (`n_finished`), since a diverged episode's IAE covers a cut-short run; the
    diverged ones are counted in `n_diverged`. With `bound_iae` (the physical limit of the
    unperturbed scenario) the IAE statistics are also given divided by it.
    """
    ok = [r for r in records if r["status"] == "ok"]
    iae = np.array([r["metrics"]["iae"] for r in ok], dtype=float)
    reach = np.array(
        [np.inf if r["metrics"]["t_reach"] is None else r["metrics"]["t_reach"] for r in ok]
    )
    settle = np.array([r["metrics"]["t_settle"] for r in ok], dtype=float)
    out: dict[str, Any] = {
        "n": len(records),
        "n_finished": len(ok),
        "n_diverged": sum(r["status"] == "diverged" for r in records),
        "iae_mean": float(iae.mean()) if len(iae) else None,
        "iae_median": float(np.median(iae)) if len(iae) else None,
        "iae_ci95": bootstrap_ci(iae, _mean, seed=seed),
        "iae_median_ci95": bootstrap_ci(iae, _median, seed=seed + 1),
        "t_reach_median": float(np.median(reach)) if len(reach) else None,
        "t_settle_median": float(np.median(settle)) if len(settle) else None,
        "max_abs_u": max((r["metrics"]["max_abs_u"] or 0.0) for r in records) if records else None,
    }
    if bound_iae:
        for key in ("iae_mean", "iae_median"):
            v = out[key]
            out[f"{key}_over_bound"] = None if v is None else v / bound_iae
        ci = out["iae_ci95"]
        out["iae_ci95_over_bound"] = None if ci is None else [ci[0] / bound_iae, ci[1] / bound_iae]
    if out["t_reach_median"] == np.inf:
        out["t_reach_median"] = None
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

    return {
        "n_pairs": len(x),
        "n_excluded": n_ex,
        "ratio": float(x[:, 0].mean() / x[:, 1].mean()),
        "ratio_ci95": bootstrap_ci(x, ratio, seed=seed),
        "mean_difference": float((x[:, 0] - x[:, 1]).mean()),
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
