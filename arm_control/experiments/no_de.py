"""The paper's "DE deactivated" result under three readings, each over many seeds.

The paper shows the NNSMC without DE tracking from about 2.2 s on (its Figs. 9-12). What
"without DE" means is not said, so three readings are run, each over the same seeds:

- `untrained`: the network at its random initialisation (`Network.initial(seed)`);
- `random_ls`: that random hidden layer and clip level, with the two linear heads solved by
  least squares on the identification data (the hybrid mode's fit without the search);
- `adam`: every weight fitted by Adam from that initialisation (`fit.adam_fit`).

Each network runs the NNSMC (eq. 10) on the scenario. The claim is read as "tracks": in
the 0.01 rad band from some time <= 2.2 + 0.5 s until the saturation phase, that is on
every tick of [2.7 s, `until`), where `until` is the time the physical limit itself leaves
the band (the saturated stretch, which no controller can track through); as "settles in the
band by 2.7 s" (t_settle <= 2.7 s, which the limit itself cannot do on the default arm);
and by its IAE, against the trained network's (the paper's "degradation").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import simulate
from arm_control.experiments import factory
from arm_control.experiments import statistics as stats_mod
from arm_control.experiments.statistics import fraction_ci
from arm_control.scenario.spec import Scenario

READINGS = ("untrained", "random_ls", "adam")
#: The paper's "tracks from about 2.2 s on", with half a second of slack.
TRACKS_BY = 2.2 + 0.5  # s


def network_of(reading: str, scenario: Scenario, seed: int, *, adam_steps: int = 2000) -> Any:
    """The estimator of one reading and seed (see the module docstring)."""
    from arm_control.identification import excitation, fit
    from arm_control.identification.network import Architecture, Network, Normalisation

    data = excitation.collect(scenario, excitation.ExcitationOptions(seed=seed))
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    arch = Architecture(joints=norm.joints)
    net = Network.initial(arch, norm, seed)
    if reading == "untrained":
        return net.estimator()
    if reading == "random_ls":
        objective = fit.Objective(tr, arch, norm, "hybrid", fit.IdentifyOptions().ridge)
        full, _ = objective.full(net.params[None, : arch.n_nonlinear].copy())
        return Network(arch, norm, full[0]).estimator()
    if reading == "adam":
        return fit.adam_fit(data, arch, seed, steps=adam_steps)[0].estimator()
    raise ValueError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")


def run(
    scenario: Scenario,
    seeds: int,
    *,
    readings: tuple[str, ...] = READINGS,
    adam_steps: int = 2000,
    progress: Callable[[int], None] | None = None,
    until: float | None = None,
) -> dict[str, Any]:
    """Every reading over seeds 0 .. seeds-1 on the scenario.

    Args:
        until: s, the end of the tracking window (None: the run's end).

    Returns:
        {reading: {"runs": [{seed, status, t_reach, t_settle, tracks, iae}], "n",
        "tracks_until", "tracks", "tracks_ci95", "settled_by", "settled_by_ci95",
        "reached_by", "reached_by_ci95", "diverged", and the keys of `statistics.summary`}}.
    """
    end = scenario.run.duration if until is None else until
    out: dict[str, Any] = {}
    for reading in readings:
        runs: list[dict[str, Any]] = []
        recs: list[dict[str, Any]] = []
        for seed in range(seeds):
            est = network_of(reading, scenario, seed, adam_steps=adam_steps)
            tr = simulate(
                scenario, factory.nnsmc(scenario.controller.afsmc, est, f"nnsmc_{reading}")
            )
            m = metrics.of_trace(tr)
            window = (tr.t >= TRACKS_BY) & (tr.t < end)
            tracks = tr.status == "ok" and bool(np.all(np.abs(tr.error[window]) <= metrics.BAND))
            runs.append({"seed": seed, "status": tr.status, "t_reach": m["t_reach"],
                         "t_settle": m["t_settle"], "tracks": tracks,
                         "iae": m["iae"]})  # fmt: skip
            recs.append({"episode": seed, "status": tr.status, "metrics": m})
            if progress is not None:
                progress(1)
        # The one summary of episodes, the seeds as its episodes: seed 6 draws the median's
        # interval with seed 7, as the committed rows were drawn, and its n_diverged is
        # named `diverged` here, the name the committed rows and the report read.
        s = stats_mod.summary(recs, seed=6)
        n = s["n"]
        settled = sum(
            r["status"] == "ok" and r["t_settle"] is not None and r["t_settle"] <= TRACKS_BY
            for r in runs
        )
        reached = sum(r["t_reach"] is not None and r["t_reach"] <= TRACKS_BY for r in runs)
        tracked = sum(bool(r["tracks"]) for r in runs)
        out[reading] = {
            "runs": runs,
            "n": n,
            "tracks_until": end,
            "tracks": tracked / n if n else None,
            "tracks_ci95": fraction_ci(tracked, n),
            "settled_by": settled / n if n else None,
            "settled_by_ci95": fraction_ci(settled, n),
            "reached_by": reached / n if n else None,
            "reached_by_ci95": fraction_ci(reached, n),
            "diverged": s.pop("n_diverged"),
            **s,
        }
    return out
