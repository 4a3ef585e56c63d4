"""Identification where the controller goes: the states a first controller visits on the
scenario, added to the excitation's path, and the network identified again on them.

The excitation's box covers the states a run might visit; its path rollouts start along the
reference (`excitation.region`). A first controller, run on the network just identified,
shows where the arm actually goes: the approach from the initial state, the stretches
where the torque saturates and the reference is left. Each round adds those states to the
path and identifies again with the same options and seed (so the box's rollouts are the
same), and the next round's controller runs on the new network.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np

from arm_control import checks
from arm_control.closed_loop.core import LOST_ERROR, simulate
from arm_control.closed_loop.metrics import of_trace
from arm_control.closed_loop.trace import Trace
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.identification import excitation
from arm_control.identification.fit import Identification, IdentifyOptions, identify
from arm_control.identification.network import Network
from arm_control.scenario.arm import make_plant
from arm_control.scenario.spec import Scenario


@dataclass(frozen=True)
class Round:
    """One round: the controller's run on the network before it, and the identification
    on the states it visited."""

    controller: str
    trace: Trace
    visited: int  # the run's states added to the path (those within LOST_ERROR of it)
    identification: Identification

    def summary(self) -> dict[str, object]:
        """The round's JSON: the run's status and IAE, and the new network's errors."""
        m = of_trace(self.trace)
        return {
            "controller": self.controller,
            "run_status": self.trace.status,
            "run_iae": m["iae"],
            "visited_states": self.visited,
            **self.identification.summary(),
        }


def check_controller(name: str, options: IdentifyOptions) -> None:
    """Refuse a round that could not add anything, in one line.

    Raises:
        OptionError: an unknown controller, or no path rollouts to start at its states.
    """
    factory.check_names([name], factory.CONTROLLERS, "--closed-loop")
    if options.excitation.path_rollouts == 0:
        raise OptionError(
            "--closed-loop adds the run's states to the path the path rollouts start on; "
            "give --path-rollouts N > 0 with it"
        )


def run_on(scenario: Scenario, controller: str, network: Network) -> Trace:
    """The controller's run on the scenario, its network laws on `network`."""
    names = [controller] if controller not in factory.TRAINED_LAWS else ["pd"]
    base = factory.Models.load(scenario, names)
    models = dataclasses.replace(
        base, trained=network.estimator(), note="the network of the round before"
    )
    law = factory.build(controller, scenario, models)
    return simulate(scenario, law, plant=make_plant(scenario))


def visited_states(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """The run's (theta, omega), (T, n) each, at the ticks where every joint's tracking
    error is within LOST_ERROR: a lost arm's spin is not where the controller should go."""
    theta, omega = np.asarray(trace.theta), np.asarray(trace.omega)
    keep = np.all(np.abs(np.asarray(trace.error)) <= LOST_ERROR, axis=1)
    keep &= np.all(np.isfinite(theta), axis=1) & np.all(np.isfinite(omega), axis=1)
    return theta[keep], omega[keep]


def refine(
    scenario: Scenario,
    first: Identification,
    controller: str,
    rounds: int = 1,
    *,
    output: TextIO | None = None,
    done: Callable[[Round], None] | None = None,
) -> list[Round]:
    """Rounds of closed-loop identification after `first` (see the module's docstring).

    Each round's path is the reference and the states of that round's run; the
    identification's options are the first's. A round whose search was interrupted is
    returned as the last (its identification says so); the caller saves the round before
    it and re-raises.

    Args:
        scenario: the scenario the first identification was made on.
        first: the identification to start from.
        controller: the first controller, one of `factory.CONTROLLERS`.
        rounds: how many rounds, >= 1.
        output: a stream for DE's progress bar, or None.
        done: called with each round as it completes (to save its network at once).

    Raises:
        OptionError: as `check_controller`, or rounds < 1.
    """
    check_controller(controller, first.options)
    checks.integer(rounds, "--rounds", minimum=1, error=OptionError)
    opts = first.options
    ex = opts.excitation_options()
    plant = make_plant(scenario)
    reg = excitation.scenario_region(scenario, ex, plant)
    assert reg.path_theta is not None and reg.path_omega is not None
    out: list[Round] = []
    net = first.network
    for _ in range(rounds):
        trace = run_on(scenario, controller, net)
        th, om = visited_states(trace)
        path = reg.on_path(
            np.concatenate([reg.path_theta, th]), np.concatenate([reg.path_omega, om])
        )
        data = excitation.collect_from(plant, path, ex)
        ident = identify(None, opts, data=data, output=output)
        r = Round(controller, trace, len(th), ident)
        out.append(r)
        if ident.interrupted:
            break
        if done is not None:
            done(r)
        net = ident.network
    return out
