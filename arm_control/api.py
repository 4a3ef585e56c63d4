"""The three calls of a notebook: load a scenario, simulate a controller on it, compare.

    import arm_control as ac
    sc = ac.load_scenario(duration=5)            # a file, or None for the shipped default
    trace = ac.run(sc, "afsmc")                  # one closed-loop run, a Trace
    cmp = ac.compare(sc, ["pd", "afsmc"], scenarios=["nominal", "disturbance"])

Each is what the command of the same name does, without its files: the commands call these.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from arm_control import checks
from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.trace import Trace
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.arm import make_plant
from arm_control.scenario.spec import Scenario

if TYPE_CHECKING:
    from arm_control.experiments.compare import Comparison


def load_scenario(
    path: str | Path | None = None, *, duration: float | None = None, seed: int | None = None
) -> Scenario:
    """A scenario file (None: the shipped default), with its duration and seed overridden.

    Raises:
        ScenarioError, ModelError: the file or its MJCF is wrong.
        OptionError: an override out of range.
    """
    sc = scenario_mod.load(path)
    changes: dict[str, Any] = {}
    if duration is not None:
        changes["duration"] = checks.number(duration, "--duration", above=0, error=OptionError)
    if seed is not None:
        changes["seed"] = checks.integer(seed, "--seed", minimum=0, error=OptionError)
    return sc.replace(run=changes) if changes else sc


def run(
    scenario: Scenario | None = None,
    controller: str = "afsmc",
    *,
    weights: str | Path | None = None,
    force_weights: bool = False,
) -> Trace:
    """One closed-loop run of a ladder controller on the scenario (as `arm-control simulate`).

    Args:
        scenario: the scenario; None for the shipped default.
        controller: one of `factory.CONTROLLERS`.
        weights: the network file of the laws that use one (default: the shipped weights).
        force_weights: accept weights identified on another arm, with a warning.

    Returns:
        The trace; `metrics(trace)` gives its IAE, t_reach, ...

    Raises:
        OptionError, WeightsError: an unknown controller, or weights of another arm.
    """
    sc = load_scenario() if scenario is None else scenario
    factory.check_names([controller], factory.CONTROLLERS, "controller")
    models = factory.Models.load(sc, [controller], weights=weights, force=force_weights)
    if models.partial is not None:
        from arm_control.identification.weights import WeightsWarning

        # As simulate's header line warns.
        warnings.warn(f"the network {models.partial}", WeightsWarning, stacklevel=2)
    return simulate(sc, factory.build(controller, sc, models), plant=make_plant(sc))


def metrics(trace: Trace) -> dict[str, float | None]:
    """A trace's metrics: iae (rad s), t_reach and t_settle (s), max_abs_u (N m), ..."""
    return metrics_mod.of_trace(trace)


def compare(
    scenario: Scenario | None = None,
    controllers: Sequence[str] = factory.COMPARED,
    *,
    scenarios: Sequence[str] = ("nominal", "disturbance", "mismatch"),
    weights: str | Path | None = None,
    force_weights: bool = False,
    bound: bool = True,
    episodes: int = 0,
    allow_partial_weights: bool = False,
) -> Comparison:
    """The controllers on each variant of the scenario, with the physical limit and the
    claims (as `arm-control compare`, without its folder).

    Weights whose identification was interrupted are refused (WeightsError), as compare
    refuses them, unless `allow_partial_weights`; the result then says so
    (`models_partial`).

    Returns:
        The comparison: `.result` is compare's metrics.json (per scenario and controller
        the metrics and `iae_over_bound`, the bounds, the claims), `.runs` the traces.
    """
    # Here, not at the top: a run needs none of the comparison's statistics.
    from arm_control.experiments.compare import CompareOptions
    from arm_control.experiments.compare import compare as compare_all

    sc = load_scenario() if scenario is None else scenario
    names = tuple(controllers)
    options = CompareOptions(
        scenarios=tuple(scenarios), controllers=names, bound=bound, episodes=episodes
    )
    models = factory.Models.load(
        sc, names, weights=weights, force=force_weights, allow_partial=allow_partial_weights
    )
    return compare_all(sc, models, options)
