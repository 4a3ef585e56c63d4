"""The paper's comparative experiment: the controller ladder on five scenarios, and the ablation.

The ladder climbs from no model to the true model:

| name | law | model |
|---|---|---|
| pd | v = -kp e - kd e_dot | none |
| smc | eq. (10), phi_hat = 0 | the nominal MJCF model, no saturation knowledge |
| nnsmc_no_de | eq. (10) | the network at its untrained initialisation (paper: "DE deactivated") |
| nnsmc | eq. (10) | the network trained by DE |
| afsmc | eq. (20), with v_FA | the network trained by DE |
| oracle | eq. (8) | the true plant of the scenario (never the disturbance) |

The scenarios are variants of a base scenario (the shipped paper.toml by default).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from arm_control.closed_loop import core as loop
from arm_control.closed_loop import metrics
from arm_control.control.estimators import Estimator
from arm_control.control.laws import AFSMC, AFSMCGains, Law
from arm_control.errors import OptionError
from arm_control.experiments import factory as controllers
from arm_control.plant.mujoco_arm import make_plant
from arm_control.scenario.spec import Scenario

LADDER = controllers.CONTROLLERS

#: Each scenario as changes to the base scenario's tables.
SCENARIOS: dict[str, dict[str, dict[str, Any]]] = {
    "nominal": {},
    "disturbance": {"disturbance": {"kind": "sine", "amplitude": 1.5, "omega": 3.0}},
    "mismatch": {"plant": {"mass_scale": 1.2, "damping_scale": 0.75}},
    "noise": {"sensor": {"velocity_noise": 0.01}},
    "payload": {"payload": {"mass_scale": 1.3, "time": 5.0}},
}

SCENARIO_NOTES = {
    "nominal": "the base scenario",
    "disturbance": "a torque disturbance 1.5 sin(3 t) N m, unknown to every law",
    "mismatch": "the true arm has mass +20% and damping -25%; the models are the nominal arm's",
    "noise": "velocity noise 0.01 rad/s RMS; the acceleration is differenced from it",
    "payload": "the true mass steps to +30% at t = 5 s",
}


def variant(base: Scenario, name: str) -> Scenario:
    """The scenario `name` built on `base`."""
    if name not in SCENARIOS:
        raise OptionError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    sc = base.replace(**SCENARIOS[name]) if SCENARIOS[name] else base
    return dataclasses.replace(sc, name=name)


def check_names(names: Iterable[str], known: Iterable[str], what: str) -> list[str]:
    """`names` as a list, each checked against `known`."""
    known = tuple(known)
    out = list(names)
    for n in out:
        if n not in known:
            raise OptionError(f"unknown {what} {n!r}; known: {', '.join(known)}")
    return out


@dataclass(frozen=True)
class Models:
    """The estimators the ladder needs: the trained network and the untrained one.

    Either may be None when no law of the run uses it.
    """

    trained: Estimator | None
    untrained: Estimator | None

    def get(self, which: str) -> Estimator:
        est = self.trained if which == "trained" else self.untrained
        if est is None:
            raise OptionError(f"the {which} network was not loaded for this run")
        return est


def build_law(
    name: str, sc: Scenario, plant: Any, models: Models, afsmc_gains: AFSMCGains | None = None
) -> Law:
    """The ladder's law `name` for scenario `sc` on `plant`, with the networks of `models`."""
    if name not in LADDER:
        raise OptionError(f"unknown controller {name!r}; known: {', '.join(LADDER)}")
    return controllers.build(
        name,
        sc,
        plant,
        estimator=models.get("trained") if name in ("nnsmc", "afsmc") else None,
        untrained=models.get("untrained") if name == "nnsmc_no_de" else None,
        afsmc_gains=afsmc_gains,
    )


def run_grid(
    base: Scenario,
    scenarios: list[str],
    names: list[str],
    make: Callable[[str, Scenario, Any], Law],
    on_run: Callable[[str, str], None] | None = None,
    sink: dict[str, dict[str, loop.Trace]] | None = None,
) -> dict[str, dict[str, loop.Trace]]:
    """`make(name, scenario, plant)` run on a fresh plant of every scenario variant.

    Args:
        sink: a dict to fill as runs finish, so a caller keeps them on Ctrl-C.

    Returns:
        {scenario: {name: trace}}.
    """
    out: dict[str, dict[str, loop.Trace]] = {} if sink is None else sink
    for sname in scenarios:
        sc = variant(base, sname)
        out[sname] = {}
        for name in names:
            plant = make_plant(sc)
            out[sname][name] = loop.simulate(sc, make(name, sc, plant), plant=plant)
            if on_run is not None:
                on_run(sname, name)
    return out


def compare(
    base: Scenario,
    models: Models,
    *,
    scenarios: Iterable[str] = tuple(SCENARIOS),
    controllers: Iterable[str] = LADDER,
    on_run: Callable[[str, str], None] | None = None,
    sink: dict[str, dict[str, loop.Trace]] | None = None,
) -> dict[str, dict[str, loop.Trace]]:
    """Every controller on every scenario, with the base scenario's seed.

    Returns:
        {scenario: {controller: trace}}; `sink`, if given, is filled as runs finish.
    """
    names = check_names(scenarios, SCENARIOS, "scenario")
    laws = check_names(controllers, LADDER, "controller")

    def make(name: str, sc: Scenario, plant: Any) -> Law:
        return build_law(name, sc, plant, models)

    return run_grid(base, names, laws, make, on_run, sink)


# ---------------------------------------------------------------------------------------
# The ablation: each switch of the AFSMC flipped from its default, and each part removed.


class _NoPhi:
    """An estimator without its phi_hat: the law is told the actuator never saturates."""

    def __init__(self, inner: Estimator):
        self.inner = inner

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        return self.inner.fg(theta, omega)

    def phi(self, theta: Any, omega: Any, v: Any) -> Any:
        return v * 0.0


#: name -> (what it changes, change to the AFSMC gains, which network, phi_hat kept).
ABLATIONS: dict[str, tuple[str, dict[str, Any], str, bool]] = {
    "afsmc": ("the default AFSMC", {}, "trained", True),
    "paper_faithful": (
        "every engineering switch off (eqs. 20-23 as written)",
        {
            "freeze_when_saturated": False,
            "v_fa_max": 0.0,
            "leak": 0.0,
            "accel_filter_hz": 0.0,
            "phi_loop": "delay",
        },
        "trained",
        True,
    ),
    "no_freeze": (
        "v_FA integrates while saturated",
        {"freeze_when_saturated": False},
        "trained",
        True,
    ),
    "bounded_v_fa": ("|v_FA| <= 5 rad/s^2", {"v_fa_max": 5.0}, "trained", True),
    "leak": ("leakage 2 1/s on v_FA", {"leak": 2.0}, "trained", True),
    "accel_filter": (
        "20 Hz low-pass on measured and predicted acceleration",
        {"accel_filter_hz": 20.0},
        "trained",
        True,
    ),
    "phi_delay": ("phi_hat loop by a one-tick delay", {"phi_loop": "delay"}, "trained", True),
    "no_g_guard": ("no floor on |g_hat| beyond 1e-9", {"g_min": 1e-9}, "trained", True),
    "no_phi_hat": ("phi_hat removed: the network's saturation model unused", {}, "trained", False),
    "no_v_fa": ("v_FA removed (= nnsmc)", {"fuzzy": False}, "trained", True),
    "no_de": ("untrained network (= nnsmc_no_de with v_FA)", {}, "untrained", True),
}


def ablation(
    base: Scenario,
    models: Models,
    *,
    scenarios: Iterable[str] = tuple(SCENARIOS),
    variants: Iterable[str] = tuple(ABLATIONS),
    on_run: Callable[[str, str], None] | None = None,
    sink: dict[str, dict[str, loop.Trace]] | None = None,
) -> dict[str, dict[str, loop.Trace]]:
    """Every ablation variant of the AFSMC on every scenario.

    Returns:
        {scenario: {variant: trace}}; `sink`, if given, is filled as runs finish.
    """
    names = check_names(scenarios, SCENARIOS, "scenario")
    vnames = check_names(variants, ABLATIONS, "ablation")

    def make(name: str, sc: Scenario, plant: Any) -> Law:
        _, change, net, keep_phi = ABLATIONS[name]
        est = models.get(net)
        return AFSMC(
            dataclasses.replace(sc.controller.afsmc, **change),
            est if keep_phi else _NoPhi(est),
            name,
        )

    return run_grid(base, names, vnames, make, on_run, sink)


def metrics_table(runs: dict[str, dict[str, loop.Trace]]) -> dict[str, dict[str, dict[str, Any]]]:
    """{scenario: {controller: {status, t_diverged, metric: value}}} for JSON."""
    return {
        s: {
            c: {"status": tr.status, "t_diverged": tr.t_diverged, **metrics.of_trace(tr)}
            for c, tr in row.items()
        }
        for s, row in runs.items()
    }
