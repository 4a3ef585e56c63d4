"""The comparison: the ladder on every scenario variant, the ablation, and their claims."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from arm_control.experiments import claims, factory, ladder
from arm_control.experiments.factory import ABLATIONS, LADDER, Models
from arm_control.experiments.ladder import SCENARIOS, Runs
from arm_control.scenario.spec import Scenario


@dataclass(frozen=True)
class CompareOptions:
    """What to compare: scenario variants, ladder laws, and whether to run the ablation."""

    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    controllers: tuple[str, ...] = LADDER
    ablation: bool = False

    def __post_init__(self) -> None:
        factory.check_names(self.scenarios, tuple(SCENARIOS), "scenario")
        factory.check_names(self.controllers, LADDER, "controller")

    @property
    def runs(self) -> int:
        """How many single runs the comparison makes."""
        per = len(self.controllers) + (len(ABLATIONS) if self.ablation else 0)
        return len(self.scenarios) * per


@dataclass
class Comparison:
    """What a comparison produced: the JSON result and the traces behind it.

    On Ctrl-C, `interrupted` is set and the traces hold the runs that finished plus the
    cut-short one (status "interrupted"), which no table judges.
    """

    result: dict[str, Any]
    runs: Runs
    ablation: Runs = field(default_factory=dict)
    interrupted: bool = False


def compare(
    base: Scenario,
    models: Models,
    options: CompareOptions,
    *,
    on_run: Callable[[str, str], None] | None = None,
) -> Comparison:
    """Every controller on every scenario with the base scenario's seed, and the ablation.

    Stops at the first Ctrl-C: the result then says `"interrupted": true` and holds what
    finished.
    """
    runs: Runs = {}
    abl: Runs = {}
    interrupted = False
    try:
        ladder.run_grid(
            base, options.scenarios, options.controllers, models, on_run=on_run, sink=runs
        )
        if options.ablation:
            ladder.run_grid(
                base, options.scenarios, tuple(ABLATIONS), models, on_run=on_run, sink=abl
            )
    except KeyboardInterrupt:
        # Interrupted (a run cut short, kept in the tables as "interrupted") or an
        # interrupt between runs: either way nothing more starts.
        interrupted = True
    table = ladder.metrics_table(runs)
    result: dict[str, Any] = {
        "base_scenario": base.to_dict(),
        "models": models.note,
        "scenarios": table,
        "claims": claims.claims(table, base.umax, base.run.duration),
        "interrupted": interrupted,
    }
    if abl:
        result["ablation"] = ladder.metrics_table(abl)
    return Comparison(result, runs, abl, interrupted)
