"""The single-seed comparison: every law of the ladder on five variants of a base scenario.

The laws are `factory.LADDER`, each described once in `factory.LAWS` (the nnsmc laws are
the AFSMC with v_FA off, `factory.NNSMC`).

On the nominal single hinge the MJCF is the truth, so `smc` with the nominal model equals the
oracle there, bit for bit: the ladder is read on the other scenarios and in the statistics.
On n > 1 hinges it does not: smc is decentralised on the model file's rigid body, without
the saturation, and the oracle is computed torque on each arm's true rigid body with its
saturation (`scenario_note`, `NOMINAL_READING`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from typing import Any

from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import Interrupted, simulate
from arm_control.closed_loop.trace import Trace
from arm_control.errors import OptionError
from arm_control.experiments import factory
from arm_control.experiments.factory import Models
from arm_control.scenario.arm import make_plant
from arm_control.scenario.spec import Scenario

#: Each scenario as changes to the base scenario's tables.
SCENARIOS: dict[str, dict[str, dict[str, Any]]] = {
    "nominal": {},
    "disturbance": {"disturbance": {"kind": "sine", "amplitude": 1.5, "omega": 3.0}},
    "mismatch": {"plant": {"mass_scale": 1.2, "damping_scale": 0.75}},
    "noise": {"sensor": {"velocity_noise": 0.01}},
    "payload": {"payload": {"mass_scale": 1.3, "time": 5.0}},
}

#: N m, the paper arm's saturation: an n-hinge arm's disturbance is the same share of each
#: joint's own.
PAPER_UMAX = 11.0

SCENARIO_NOTES = {
    "nominal": "the base scenario; the MJCF is the truth, so smc equals the oracle here",
    "disturbance": "a torque disturbance 1.5 sin(3 t) N m, unknown to every law",
    "mismatch": "the true arm has mass +20% and damping -25%; the models are the nominal arm's",
    "noise": "velocity noise 0.01 rad/s RMS; the acceleration is differenced from it",
    "payload": "the true mass steps to +30% at t = 5 s",
}
#: The notes that read otherwise on an arm of n > 1 hinges (the others hold for any n).
JOINT_SCENARIO_NOTES = {
    "nominal": (
        "the base scenario; the MJCF is the truth, yet smc (per joint on the model file's "
        "rigid body, no saturation knowledge) is not the oracle (computed torque on the true "
        "rigid body, its saturation known)"
    ),
    "disturbance": (
        "a torque disturbance a_i sin(3 t) at every joint i, a_i = 1.5 / 11 of its umax (the "
        "paper arm's 1.5 of 11 N m), unknown to every law"
    ),
    "mismatch": (
        "the true arm has every link's mass +20% and every joint's damping -25%; the models "
        "are the nominal arm's"
    ),
    "noise": (
        "velocity noise 0.01 rad/s RMS at every joint; the acceleration is differenced from it"
    ),
    "payload": "the last link's true mass steps to +30% at t = 5 s",
}
#: How the nominal row reads, for one hinge and for n > 1.
NOMINAL_READING = {
    1: (
        "On `nominal` the MJCF is the truth, so `smc` on the nominal model is the oracle "
        "there, bit for bit, and the network's error on the trajectory is too small for "
        "v_FA to matter: the nominal row cannot tell the laws apart. The ladder is read on "
        "the other scenarios and in the statistics."
    ),
    2: (
        "On `nominal` the MJCF is the truth, but on n > 1 hinges `smc` is not the oracle: "
        "smc runs per joint on the model file's rigid body (the diagonal of its input "
        "matrix) and knows nothing of the saturation; the oracle is computed torque on each "
        "arm's true rigid body (the full input matrix) with its motors' saturation."
    ),
}


def scenario_note(name: str, n_joints: int = 1) -> str:
    """What scenario `name` changes, in words, on an arm of `n_joints` hinges."""
    if n_joints > 1:
        return JOINT_SCENARIO_NOTES[name]
    return SCENARIO_NOTES[name]


def nominal_reading(n_joints: int = 1) -> str:
    """How the nominal row of the ladder reads on an arm of `n_joints` hinges."""
    return NOMINAL_READING[min(n_joints, 2)]


Runs = dict[str, dict[str, Trace]]


def variant(base: Scenario, name: str) -> Scenario:
    """The scenario `name` built on `base`.

    Raises:
        OptionError: an unknown name.
    """
    if name not in SCENARIOS:
        raise OptionError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    changes = SCENARIOS[name]
    if name == "disturbance" and base.arm.n_joints > 1:
        # The same share of each joint's motor as the paper arm's 1.5 of 11 N m.
        share = changes["disturbance"]["amplitude"] / PAPER_UMAX
        amplitude = [share * float(u) for u in base.arm.umax_per_joint]
        changes = {"disturbance": changes["disturbance"] | {"amplitude": amplitude}}
    sc = base.replace(**changes) if changes else base
    return dataclasses.replace(sc, name=name)


def run_grid(
    base: Scenario,
    scenarios: Iterable[str],
    names: Iterable[str],
    models: Models,
    *,
    on_run: Callable[[str, str], None] | None = None,
    sink: Runs | None = None,
) -> Runs:
    """Every law (or ablation variant) of `names` on a fresh plant of every scenario.

    Args:
        base: the base scenario.
        scenarios: names of SCENARIOS.
        names: ladder laws or ablation variants (`factory.build` knows both).
        models: the models, loaded once.
        on_run: called with (scenario, law) after each run.
        sink: a dict to fill as runs finish, so a caller keeps them on Ctrl-C.

    Returns:
        {scenario: {law: trace}}.

    Raises:
        Interrupted: on Ctrl-C, after the cut-short run (status "interrupted") is put in
            `sink`; no later run starts.
    """
    out: Runs = {} if sink is None else sink
    for sname in scenarios:
        sc = variant(base, sname)
        out.setdefault(sname, {})
        for name in names:
            plant = make_plant(sc)
            law = factory.build(name, sc, models)
            try:
                out[sname][name] = simulate(sc, law, plant=plant)
            except Interrupted as stop:
                out[sname][name] = stop.trace
                raise
            if on_run is not None:
                on_run(sname, name)
    return out


def metrics_table(runs: Runs) -> dict[str, dict[str, dict[str, Any]]]:
    """{scenario: {law: {status, t_diverged, reason, metric: value}}}, for JSON."""
    return {
        s: {
            c: {
                "status": tr.status,
                "t_diverged": tr.t_diverged,
                "reason": tr.reason,
                **metrics.of_trace(tr),
            }
            for c, tr in row.items()
        }
        for s, row in runs.items()
    }
