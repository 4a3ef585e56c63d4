"""The named controllers, built for a scenario and the plant it runs on."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from arm_control.control.estimators import Estimator, ModelEstimator
from arm_control.control.laws import AFSMC, PD, SMC, AFSMCGains, Law, Oracle
from arm_control.errors import OptionError
from arm_control.plant.mujoco_arm import Plant
from arm_control.scenario.spec import MODELS_DIR, Scenario

#: The shipped network for the default scenario, identified by `arm-control identify`.
SHIPPED_WEIGHTS = MODELS_DIR / "paper_weights.safetensors"

#: The seed of the untrained network of nnsmc_no_de: fixed, so that it is the same network
#: whatever the run's seed, and every episode of a sweep meets the same one.
UNTRAINED_SEED = 0

#: The ladder, from no model to the true model (see experiments.py for the table).
CONTROLLERS = ("pd", "smc", "nnsmc_no_de", "nnsmc", "afsmc", "oracle")


def network_estimator(
    scenario: Scenario, weights: str | Path | None, force: bool = False
) -> Estimator:
    """The identified network for the afsmc law: `weights`, else the shipped file."""
    from arm_control.identification.network import (
        load_estimator,
    )  # torch is imported only when a network is used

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
    untrained: Estimator | None = None,
    afsmc_gains: AFSMCGains | None = None,
) -> Law:
    """The law called `name` with the scenario's gains.

    - oracle: eq. (8) on the true plant (its params, mismatch and payload included);
    - pd: no model;
    - smc: eq. (10) on the nominal model read from the MJCF, knowing nothing of the saturation;
    - nnsmc_no_de: eq. (10) on the network at its untrained initialisation (`untrained`, or
      seeded from the scenario), the paper's "DE deactivated";
    - nnsmc: eq. (10) on the identified network (`estimator`, or `weights`, or the shipped file);
    - afsmc: eq. (20), the same network plus v_FA, with `afsmc_gains` if given.

    Raises:
        OptionError: an unknown name.
    """
    gains = scenario.controller
    af = afsmc_gains if afsmc_gains is not None else gains.afsmc
    if name == "oracle":
        return Oracle(gains.oracle, plant.params, plant.gain)
    if name == "pd":
        return PD(gains.pd)
    if name == "smc":
        return SMC(gains.smc, ModelEstimator(plant.nominal, plant.gain), "smc")
    if name == "nnsmc_no_de":
        if untrained is None:
            from arm_control.identification.network import untrained_estimator

            untrained = untrained_estimator(scenario, seed=UNTRAINED_SEED)
        return AFSMC(dataclasses.replace(af, fuzzy=False), untrained, "nnsmc_no_de")
    if name in ("nnsmc", "afsmc"):
        est = estimator if estimator is not None else network_estimator(scenario, weights, force)
        if name == "nnsmc":
            return AFSMC(dataclasses.replace(af, fuzzy=False), est, "nnsmc")
        return AFSMC(af, est, "afsmc")
    raise OptionError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
