"""The one place a named law is built: from a scenario's gains and models loaded once."""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arm_control.closed_loop.arms import Arms
from arm_control.control.afsmc import AFSMC, AFSMCGains
from arm_control.control.estimators import (
    Estimator,
    ModelEstimator,
    RigidBodyEstimator,
    WithoutPhi,
)
from arm_control.control.law import Law, joint_gains
from arm_control.control.pd import PD
from arm_control.control.smc import SMC, Oracle, RigidOracle
from arm_control.errors import OptionError, WeightsError
from arm_control.plant.joints import per_joint, values
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import ArmParams
from arm_control.scenario.arm import make_plant, plant_gain
from arm_control.scenario.spec import Scenario
from arm_control.signals.disturbance import DisturbanceSpec

#: The seed of the untrained network of nnsmc_no_de: fixed, so that it is the same network
#: whatever the run's seed, and every episode of a sweep meets the same one.
UNTRAINED_SEED = 0

#: The ladder, from no model to the true model.
LADDER = ("pd", "smc", "nnsmc_no_de", "nnsmc", "afsmc", "mpc", "afsmc_plan", "oracle")
#: Beside the ladder, for arms of n > 1 hinges only: the AFSMC on the network's full input
#: matrix G_hat (`AFSMC(coupled=True)`), where the ladder's afsmc divides by its diagonal.
#: On one hinge G_hat is g_hat and the law is afsmc, so it is refused there
#: (`check_joints`). The n-hinge oracle is computed torque, coupled already.
COUPLED = ("afsmc_coupled",)
#: Every law a command can name.
CONTROLLERS = LADDER + COUPLED
#: What `compare` runs unless --controllers names more: the ladder bar afsmc_plan, whose
#: plans (about a second of solving per run) doubled the default comparison's time.
COMPARED = tuple(name for name in LADDER if name != "afsmc_plan")
#: The laws that run on a batch of arms (the MPC solves an optimal control problem per arm),
#: those a sweep's "all" runs; a sweep also runs COUPLED, named.
BATCHED = tuple(name for name in LADDER if name not in ("mpc", "afsmc_plan"))
#: What each law of the ladder is, for tables.
LAWS = {
    "pd": ("v = -kp e - kd e_dot", "none"),
    "smc": (
        "eq. (10), phi_hat = 0 (on n hinges per joint, by the input matrix's diagonal)",
        "the nominal MJCF model (on n hinges its rigid body), no saturation knowledge",
    ),
    "nnsmc_no_de": ("eq. (10)", "the network at its untrained initialisation (no DE)"),
    "nnsmc": ("eq. (10)", "the network trained by DE"),
    "afsmc": ("eq. (20), with v_FA", "the network trained by DE"),
    "mpc": ("nonlinear MPC, IAE over a 1.5 s preview", "the network trained by DE, |u| <= a"),
    "afsmc_plan": (
        "eq. (20) tracking a plan re-solved every 0.1 s over 1.5 s",
        "the network trained by DE, |u| <= a; in the plan, a disturbance fitted on the angle",
    ),
    "oracle": (
        "eq. (8), K + D/I (on n hinges computed torque with the full input matrix, K + |G| D)",
        "the true plant (on n hinges each arm's true rigid body), its saturation, and the "
        "disturbance's bound D (not its signal)",
    ),
    "afsmc_coupled": (
        "eq. (20) with G_hat^-1 for 1/g_hat, n > 1 hinges",
        "the network trained by DE, its full input matrix",
    ),
}
#: The laws that run on the identified network, and the one on the untrained network.
TRAINED_LAWS = ("nnsmc", "afsmc", "mpc", "afsmc_plan", "afsmc_coupled")
UNTRAINED_LAWS = ("nnsmc_no_de",)


@dataclass(frozen=True)
class Variant:
    """A law of the AFSMC family as a change of gains and models: the ablation's unit.

    Attributes:
        description: what it changes, in words.
        gains: changes to the scenario's [controller.afsmc] gains.
        network: "trained" or "untrained".
        phi_hat: whether the network's saturation model is used.
    """

    description: str
    gains: dict[str, Any] = dataclasses.field(default_factory=dict)
    network: str = "trained"
    phi_hat: bool = True


#: The NNSMC of eq. (10) is the AFSMC with v_FA off: said here once, for nnsmc, nnsmc_no_de,
#: the ablation's no_v_fa and the readings of `no_de` (`nnsmc`).
NNSMC = Variant("v_FA removed (= nnsmc)", {"fuzzy": False})

#: The ablation: each switch of the AFSMC flipped from its default, and each part removed.
ABLATIONS: dict[str, Variant] = {
    "afsmc": Variant("the default AFSMC"),
    "paper_faithful": Variant(
        "every engineering switch off (eqs. 20-23 as written)",
        {
            "freeze_when_saturated": False,
            "v_fa_max": 0.0,
            "leak": 0.0,
            "accel_filter_hz": 0.0,
            "phi_loop": "delay",
        },
    ),
    "no_freeze": Variant("v_FA integrates while saturated", {"freeze_when_saturated": False}),
    "bounded_v_fa": Variant("|v_FA| <= 5 rad/s^2", {"v_fa_max": 5.0}),
    "leak": Variant("leakage 2 1/s on v_FA", {"leak": 2.0}),
    "accel_filter": Variant(
        "20 Hz low-pass on measured and predicted acceleration", {"accel_filter_hz": 20.0}
    ),
    "phi_delay": Variant("phi_hat loop by a one-tick delay", {"phi_loop": "delay"}),
    "no_g_guard": Variant("no floor on |g_hat| beyond 1e-9", {"g_min": 1e-9}),
    "mamdani": Variant(
        "Table I by Mamdani inference (min, max, centroid)", {"inference": "mamdani"}
    ),
    "no_phi_hat": Variant("phi_hat removed: the network's saturation model unused", phi_hat=False),
    "no_v_fa": NNSMC,
    "no_de": Variant("untrained network (= nnsmc_no_de with v_FA)", network="untrained"),
}


class UnusedOptionWarning(UserWarning):
    """An option that no part of the run uses (it is ignored, and said so)."""


@dataclass(frozen=True)
class Models:
    """The models the laws are built on, each loaded once per run of many laws.

    Attributes:
        nominal: the model-file arm read from the MJCF (the plain SMC's model); None for
            an arm of n > 1 hinges, whose model is `arm`.
        gain: the plant's input gain, "physical" or "paper".
        trained: the identified network, or None if no law of the run needs it.
        untrained: the network at its untrained initialisation, or None.
        note: which network file was loaded, with its sha256, for reports.
        partial: why the network file is not its search's result (an interrupted
            identification, `weights.partial_reason`), or None.
        poor: why the network fits the arm poorly (`weights.poor_reason`), or None.
    """

    nominal: ArmParams | None
    gain: str
    trained: Estimator | None = None
    untrained: Estimator | None = None
    note: str | None = None
    #: The model-file arm of n > 1 hinges (its rigid-body model is the laws'), else None.
    arm: MujocoArm | None = None
    partial: str | None = None
    poor: str | None = None

    def warning(self) -> str:
        """ "; warning: ..." for a command's header line when the network is partial or
        poor, else ""."""
        said = [f"the network {why}" for why in (self.partial, self.poor) if why is not None]
        return "".join(f"; warning: {x}" for x in said)

    @property
    def joints(self) -> int:
        """The hinges of the arm."""
        return 1 if self.arm is None else self.arm.n_joints

    @classmethod
    def load(
        cls,
        scenario: Scenario,
        names: tuple[str, ...] | list[str] = LADDER,
        *,
        weights: str | Path | None = None,
        force: bool = False,
        ablation: bool = False,
        allow_partial: bool = True,
        allow_poor: bool = True,
    ) -> Models:
        """The models that the laws `names` (and the ablation, if asked) need.

        Args:
            scenario: whose arm the network must belong to.
            names: the laws that will be built.
            weights: the network file, None for the shipped one of this arm
                (`weights.default_path`).
            force: accept a network identified on another arm, with a warning.
            ablation: the ablation's variants will be built too (both networks).
            allow_partial: accept a network whose identification was interrupted (it is
                then named in `partial`); False refuses it.
            allow_poor: accept a network that fits the arm poorly (named in `poor`); False
                refuses it.

        Raises:
            WeightsError: the network file is missing, corrupt or of another arm, or it is
                partial and `allow_partial` is False, or poor and `allow_poor` is False.

        Warns:
            UnusedOptionWarning: `weights` is given but no law of the run uses a network.
        """
        need_trained = ablation or any(n in TRAINED_LAWS for n in names)
        need_untrained = ablation or any(n in UNTRAINED_LAWS for n in names)
        if weights is not None and not need_trained:
            # A warning, not an error: a script that passes the same flags to every
            # controller (a loop over pd, smc, afsmc) keeps working.
            warnings.warn(
                f"--weights {weights} is unused: no controller of this run uses the network "
                f"({', '.join(names)}); the network laws are {', '.join(TRAINED_LAWS)}",
                UnusedOptionWarning,
                stacklevel=2,
            )
            weights = None
        trained = untrained = None
        note = partial = poor = None
        if need_trained:
            from arm_control.identification import weights as weights_mod

            path = Path(weights) if weights is not None else weights_mod.default_path(scenario)
            trained = weights_mod.load_estimator(path, scenario, force=force)
            digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
            note = f"network {path.name} sha256:{digest}"
            partial = weights_mod.partial_reason(weights_mod.metadata(path))
            if partial is not None:
                if not allow_partial:
                    raise WeightsError(
                        f"{path}: {partial}, not the search's result; identify again, or "
                        "pass --allow-partial-weights to use it anyway"
                    )
                note += f" ({partial})"
            poor = weights_mod.poor_reason(weights_mod.metadata(path), scenario)
            if poor is not None:
                if not allow_poor:
                    raise WeightsError(
                        f"{path}: the network {poor}; identify again (more generations, "
                        "contacts off), or pass --allow-poor-weights to use it anyway"
                    )
                note += f" ({poor})"
        if need_untrained:
            from arm_control.identification.network import untrained_estimator

            untrained = untrained_estimator(scenario, seed=UNTRAINED_SEED)
        if scenario.arm.n_joints > 1:
            plant = make_plant(scenario.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
            assert isinstance(plant, MujocoArm)
            return cls(None, plant_gain(scenario), trained, untrained, note, plant, partial, poor)
        return cls(
            scenario.arm.nominal, plant_gain(scenario), trained, untrained, note,
            partial=partial, poor=poor,
        )  # fmt: skip

    def network(self, which: str) -> Estimator:
        """The "trained" or "untrained" network; an error if it was not loaded."""
        est = self.trained if which == "trained" else self.untrained
        if est is None:
            raise OptionError(f"the {which} network was not loaded for this run")
        return est


def check_joints(names: list[str] | tuple[str, ...], scenario: Scenario) -> None:
    """Refuse a law of `names` that does not run on the scenario's arm: a coupled law
    (COUPLED) on a single hinge.

    Raises:
        OptionError: one line naming the law and the arm.
    """
    arm = scenario.arm
    for name in names:
        if name in COUPLED and arm.n_joints == 1:
            raise OptionError(
                f"{name} runs on an arm of n > 1 hinges; {arm.model} has one, where the input "
                f"matrix is g_hat itself and the law is afsmc: name afsmc"
            )


def check_names(names: list[str] | tuple[str, ...], known: tuple[str, ...], what: str) -> list[str]:
    """`names` as a list, each known and none twice.

    Raises:
        OptionError: an unknown or repeated name, or none at all.
    """
    out = list(names)
    if not out:
        raise OptionError(f"no {what} given; known: {', '.join(known)}")
    for n in out:
        if n not in known:
            # The case folded first ("PD" is pd), then the nearest spelling.
            folded = [k for k in known if k.lower() == n.lower()]
            near = folded or difflib.get_close_matches(n.lower(), known, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise OptionError(f"unknown {what} {n!r}; {hint}known: {', '.join(known)}")
    repeated = sorted({n for n in out if out.count(n) > 1})
    if repeated:
        raise OptionError(f"{what} named more than once: {', '.join(repeated)}")
    return out


def build(
    name: str,
    scenario: Scenario,
    models: Models,
    *,
    truth: ArmParams | None = None,
    arms: Arms | None = None,
) -> Law:
    """The law called `name` (a ladder law or an ablation variant) with the scenario's gains.

    - pd: no model;
    - smc: eq. (10) on the nominal model read from the MJCF, knowing nothing of the saturation;
    - nnsmc_no_de: eq. (10) on the untrained network, the paper's "DE deactivated";
    - nnsmc: eq. (10) on the identified network;
    - afsmc: eq. (20), the same network plus v_FA;
    - mpc: nonlinear MPC on the same network, with the reference previewed over its horizon
      and the learned saturation level as its input bound ([controller.mpc]);
    - oracle: eq. (8) on `truth`, the true arm (the scenario's by default; (B,) arrays for
      a batch of different arms), its saturation included, with the switching gain
      K + D / I that meets the sliding condition against each arm's disturbance bound D
      (`disturbance_bound` of `arms`, or of the scenario), never the disturbance's signal;
    - any name of ABLATIONS: the AFSMC with that variant's gains and models.

    Raises:
        OptionError: an unknown name, or a network the run did not load.
    """
    gains = scenario.controller
    if name == "pd":
        return PD(gains.pd)
    if name in COUPLED:
        check_joints([name], scenario)
        return AFSMC(gains.afsmc, models.network("trained"), name, coupled=True)
    if models.arm is not None and name in ONE_HINGE_LAWS:
        return _build_joints(name, scenario, models, arms)
    if name == "smc":
        assert models.nominal is not None
        return SMC(gains.smc, ModelEstimator(models.nominal, models.gain), "smc")
    if name == "oracle":
        true = truth if truth is not None else true_arm(scenario, models)
        specs = arms.disturbances if arms is not None else ((scenario.disturbance,),)
        d = [disturbance_bound(s) for s in specs]
        single = not isinstance(true.inertia, np.ndarray)
        return Oracle(gains.oracle, true, models.gain, d[0] if single else np.array(d))
    if name in ("nnsmc", "nnsmc_no_de"):
        net = models.network("untrained" if name == "nnsmc_no_de" else "trained")
        return nnsmc(gains.afsmc, net, name)
    if name == "mpc":
        # Imported here: building the MPC's problem is what needs casadi.
        from arm_control.optimal.mpc import MPC, network_model

        est = models.network("trained")
        model = network_model(est)  # type: ignore[arg-type]
        return MPC(model, scenario.reference, gains.mpc, joint_gains(gains.smc, 1))
    if name == "afsmc_plan":
        from arm_control.optimal.plan import AFSMCPlan

        est = models.network("trained")
        inner = gains.afsmc_plan.inner_gains(gains.afsmc)
        return AFSMCPlan(gains.afsmc_plan, inner, est, scenario.reference,
                         scenario.run.duration)  # fmt: skip
    if name in ABLATIONS:
        return variant(name, gains.afsmc, models)
    raise OptionError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")


#: The laws built otherwise on an arm of n > 1 hinges (`_build_joints`): those whose model
#: is the single hinge's eq. (30) (smc, oracle: an n-hinge arm's is its rigid body), and
#: the optimisers (mpc, afsmc_plan), whose bound is each motor's within the network's
#: levels. The network laws (nnsmc_no_de, nnsmc, afsmc and the ablation) are the same for
#: any n.
ONE_HINGE_LAWS = ("smc", "oracle", "mpc", "afsmc_plan")
#: The laws an arm of n > 1 hinges runs: every one.
JOINT_LAWS = CONTROLLERS


def _build_joints(name: str, scenario: Scenario, models: Models, arms: Arms | None) -> Law:
    """The law `name` on an arm of n > 1 hinges: smc per joint on the model file's rigid
    body (no saturation knowledge); the oracle on each arm's true rigid body (its link
    masses and damping), its motors' saturation and its disturbance's bound per joint."""
    gains, arm = scenario.controller, models.arm
    assert arm is not None
    if name == "smc":
        return SMC(gains.smc, RigidBodyEstimator.of_arm(arm), "smc")
    if name == "oracle":
        arms = arms if arms is not None else Arms.of(scenario)
        damping = arms.damping_scale

        def truth(scales: Any) -> Estimator:
            return RigidBodyEstimator.of_arm(arm, scales, damping, knows_saturation=True)

        d = np.array([disturbance_bounds(s, arm.n_joints) for s in arms.disturbances])
        return RigidOracle(gains.oracle, truth, arms.mass_scale, d)
    if name == "mpc":
        from arm_control.optimal.mpc import MPC, network_model

        est = models.network("trained")
        model = network_model(est, arm.umax)  # type: ignore[arg-type]
        return MPC(model, scenario.reference, gains.mpc, joint_gains(gains.smc, arm.n_joints))
    if name == "afsmc_plan":
        from arm_control.optimal.mpc import network_model
        from arm_control.optimal.plan import AFSMCPlan

        # The plan on the network's coupled model under each joint's learned level within
        # its motor's limit (the n-joint MPC's bound), tracked by the coupled AFSMC (on
        # two links the decentralised one lost the elbow's plan by up to 1.9 rad, 24 times
        # the limit offline over 2 s, against 2.4 coupled: docs/plan.md). Its problem
        # steps as the MPC's prediction does ([controller.mpc] rate / substeps): with
        # every 1 ms tick in it a solve took seconds on two links.
        est = models.network("trained")
        bound = network_model(est, arm.umax).u_max  # type: ignore[arg-type]
        step = gains.mpc.rate / gains.mpc.substeps
        inner = gains.afsmc_plan.inner_gains(gains.afsmc)
        return AFSMCPlan(gains.afsmc_plan, inner, est, scenario.reference,
                         scenario.run.duration, u_max=bound, coupled=True,
                         step=step)  # fmt: skip
    raise OptionError(
        f"{name} does not run yet on an arm of n = {arm.n_joints} hinges ({arm.path.name}); "
        f"the laws that do: {', '.join(JOINT_LAWS)}"
    )


def disturbance_bound(specs: tuple[DisturbanceSpec, ...]) -> float:
    """sup |tau_dist| of a sum of disturbances, N m: the sum of their amplitudes (a sine's
    and a step's |tau| never exceed their amplitude)."""
    return float(sum(np.abs(values(s.amplitude)).max() for s in specs if s.kind != "none"))


def disturbance_bounds(specs: tuple[DisturbanceSpec, ...], n: int) -> np.ndarray:
    """sup |tau_dist| of a sum of disturbances at each of n joints, N m, (n,): the sum of
    their amplitudes at that joint."""
    out = np.zeros(n)
    for s in specs:
        if s.kind != "none":
            out = out + np.abs(per_joint(s.amplitude, n, "[disturbance] amplitude"))
    return out


def nnsmc(gains: AFSMCGains, est: Estimator, name: str) -> AFSMC:
    """The NNSMC of eq. (10) on the network `est`: the AFSMC of `gains` with v_FA off."""
    return AFSMC(dataclasses.replace(gains, **NNSMC.gains), est, name)


def variant(name: str, base: AFSMCGains, models: Models) -> AFSMC:
    """The AFSMC variant `name` of ABLATIONS on the gains `base`."""
    v = ABLATIONS[name]
    try:
        gains = dataclasses.replace(base, **v.gains)
    except ValueError as exc:
        raise OptionError(f"ablation {name}: {exc}") from None
    est = models.network(v.network)
    return AFSMC(gains, est if v.phi_hat else WithoutPhi(est), name)


def true_arm(scenario: Scenario, models: Models) -> ArmParams:
    """The scenario's true arm: the model file's, with its mass and damping scales."""
    p = scenario.plant
    if models.nominal is None:
        raise OptionError("the constants of eq. (30) are a single hinge's")
    return models.nominal.scaled(p.mass_scale, p.damping_scale)
