"""The named controllers, built for a scenario and the plant it runs on."""

from __future__ import annotations

from pathlib import Path

from .errors import OptionError
from .estimators import Estimator, ModelEstimator
from .laws import AFSMC, PD, SMC, Law, Oracle
from .plant import Plant
from .scenario import MODELS_DIR, Scenario

#: The shipped network for the default scenario, identified by `arm-control identify`.
SHIPPED_WEIGHTS = MODELS_DIR / "paper_weights.safetensors"

CONTROLLERS = ("oracle", "pd", "smc", "afsmc")


def network_estimator(
    scenario: Scenario, weights: str | Path | None, force: bool = False
) -> Estimator:
    """The identified network for the afsmc law: `weights`, else the shipped file."""
    from .network import load_estimator  # torch is imported only when a network is used

    path = Path(weights) if weights is not None else SHIPPED_WEIGHTS
    return load_estimator(path, scenario, force=force)


def build(
    name: str,
    scenario: Scenario,
    plant: Plant,
    *,
    weights: str | Path | None = None,
    force: bool = False,
    estimator: Estimator | None = None,
) -> Law:
    """The law called `name` with the scenario's gains.

    The oracle knows the true plant (its params, including any mismatch); smc knows the
    nominal model read from the MJCF and nothing of the saturation; afsmc uses the
    identified network (`weights`, the shipped file by default) unless `estimator` is given.

    Raises:
        OptionError: an unknown name.
    """
    gains = scenario.controller
    if name == "oracle":
        return Oracle(gains.oracle, plant.params, plant.gain)
    if name == "pd":
        return PD(gains.pd)
    if name == "smc":
        return SMC(gains.smc, ModelEstimator(plant.nominal, plant.gain), "smc")
    if name == "afsmc":
        est = estimator if estimator is not None else network_estimator(scenario, weights, force)
        return AFSMC(gains.afsmc, est, "afsmc")
    raise OptionError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
