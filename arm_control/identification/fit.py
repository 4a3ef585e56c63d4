"""Identification of f_hat, g_hat and phi_hat by differential evolution (section IV.A).

The network of eq. (9) is fitted to rollouts of the plant by minimising J, the mean over
the n joints of mean(e_m,i^2), e_m,i = qdd_i - qdd_hat_i  (eqs. 12 and 14, read as a mean
square, joint by joint), over the training samples, in normalised units (so each joint's
term is a fraction of the variance of its qdd). For one joint this is the paper's J.

Two modes:
- "faithful": DE evolves every weight of the network, as the paper does.
- "hybrid" (the default): DE evolves only the nonlinear parameters, the hidden layer and
  the clip level rho; for each member the linear heads of f and g are solved in closed
  form by batched least squares (`network.hybrid_fit`).

`identify()` is the library entry point; `arm-control identify` (cli/identify.py) runs it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from arm_control import __version__, checks
from arm_control.errors import OptionError
from arm_control.identification import de, excitation, weights
from arm_control.identification.excitation import Dataset, ExcitationOptions, Samples
from arm_control.identification.network import DEFAULT_G_MIN, Architecture, Network, Normalisation
from arm_control.scenario.spec import Scenario

MODES = ("hybrid", "faithful")

# The search box, in network units. Inputs are normalised to unit spread, so hidden
# weights and biases of +-3 span units from nearly linear to sharp steps over the data.
HIDDEN_BOUND = 3.0  # |W1|, |b1|
RHO_BOUNDS = (-3.0, 1.0)  # a = exp(rho) v_scale in [0.05, 2.7] v_scale
HEAD_BOUND = 4.0  # |alpha|, |beta| (faithful mode only; hybrid solves them)

#: The keys of the metrics a run reports: the NMSE as the mean over the joints (as J is),
#: the errors of f, g and phi as the worst joint's; `metrics_per_joint` has each joint's.
METRIC_KEYS = ("nmse_heldout", "f_rel_rmse", "g_rel_rmse", "phi_rmse_over_umax")


@dataclass(frozen=True)
class IdentifyOptions:
    """How to identify. Defaults are the settings of the shipped weights.

    Raises:
        OptionError: an option out of range, named in one line.
    """

    mode: str = "hybrid"  # one of MODES
    generations: int = 1000  # DE generations
    population: int = 16  # NP
    F: float = 0.3  # DE difference scale (eq. 16)
    C: float = 0.5  # DE crossover rate (eq. 17)
    seed: int = 0  # seeds both the excitation and DE
    noise: float = 0.0  # rad/s RMS on omega; > 0: acceleration differentiated from it
    hidden: int = 4  # tanh units: fit to 1e-7 (12 units to 1e-8) and cost a third in the loop
    g_min: float = DEFAULT_G_MIN  # rad/s^2 per N m, g_hat's floor
    ridge: float = 1e-8  # hybrid least squares regularisation, relative to N
    patience: int = 0  # stop after this many generations without improvement; 0: never
    threads: int = 1  # torch threads during identification: fixed, for reproducibility
    excitation: ExcitationOptions = field(
        default_factory=lambda: ExcitationOptions(rollouts=400, stride=10)
    )

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise OptionError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        de.DEOptions(self.population, self.F, self.C, self.generations, patience=self.patience)
        checks.integer(self.seed, "seed", minimum=0, error=OptionError)
        checks.number(self.noise, "noise", minimum=0, unit="rad/s", error=OptionError)
        checks.number(self.ridge, "ridge", minimum=0, error=OptionError)
        checks.integer(self.threads, "threads", minimum=1, error=OptionError)
        # Checked here under the option's own name, not the network's internal one.
        checks.integer(self.hidden, "hidden", minimum=1, error=OptionError)
        checks.number(self.g_min, "g_min", above=0, unit="rad/s^2 per N m", error=OptionError)
        try:
            Architecture(self.hidden, self.g_min)
        except ValueError as exc:
            raise OptionError(str(exc)) from None

    @property
    def arch(self) -> Architecture:
        """The architecture for a single hinge (`arch_for` for n joints)."""
        return self.arch_for(1)

    def arch_for(self, joints: int) -> Architecture:
        """The architecture for an arm of n joints."""
        return Architecture(self.hidden, self.g_min, joints)

    def seeds(self) -> tuple[int, np.random.Generator]:
        """The excitation's seed and DE's generator, two independent streams of `seed`."""
        data, search = np.random.SeedSequence(self.seed).spawn(2)
        return int(data.generate_state(1)[0]), np.random.default_rng(search)

    def excitation_options(self) -> ExcitationOptions:
        data_seed, _ = self.seeds()
        return dataclasses.replace(self.excitation, seed=data_seed, noise=self.noise)

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        # The excitation as it is run: with the seed drawn from `seed`, and the noise.
        d["excitation"] = self.excitation_options().to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> IdentifyOptions:
        """The options a weights file's metadata records (see `to_dict`)."""
        d = dict(d)
        exc = d.pop("excitation", None)
        if exc is not None:
            # The recorded seed and noise are those derived from the top-level seed and
            # noise; the base options hold the defaults in their place.
            base = ExcitationOptions()
            exc = {**exc, "seed": base.seed, "noise": base.noise}
            d["excitation"] = ExcitationOptions(**exc)
        return cls(**d)


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with n torch threads, then restore the previous count."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def bounds(mode: str, arch: Architecture) -> tuple[np.ndarray, np.ndarray]:
    """The DE search box: the nonlinear parameters (hybrid) or every weight (faithful)."""
    hidden = arch.hidden * (arch.inputs + 1)  # W1 and b1
    lo = np.concatenate([np.full(hidden, -HIDDEN_BOUND), np.full(arch.joints, RHO_BOUNDS[0])])
    hi = np.concatenate([np.full(hidden, HIDDEN_BOUND), np.full(arch.joints, RHO_BOUNDS[1])])
    if mode == "faithful":
        lo = np.concatenate([lo, np.full(arch.n_linear, -HEAD_BOUND)])
        hi = np.concatenate([hi, np.full(arch.n_linear, HEAD_BOUND)])
    return lo, hi


class Objective:
    """J of a whole population in one batched torch call (float64, no autograd).

    Args:
        samples: the training samples.
        arch: the network's shape.
        norm: the normalisation.
        mode: "hybrid": members are (P, H (2 n + 1) + n) and their heads are solved;
            "faithful": members are full (P, D) vectors.
        ridge: the hybrid least squares regularisation, relative to N.
    """

    def __init__(
        self, samples: Samples, arch: Architecture, norm: Normalisation, mode: str, ridge: float
    ):
        self.arch, self.norm, self.mode, self.ridge = arch, norm, mode, ridge
        self.x, self.v, self.y = tensors(samples, norm)
        self.g_min_n = norm.g_min_normalised(arch.g_min)
        self.dimension = arch.n_nonlinear if mode == "hybrid" else arch.size
        self.evaluations = 0

    def full(self, members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Full parameter vectors (P, D) of the members, and their J (P,)."""
        from arm_control.identification import network

        p = torch.from_numpy(
            np.ascontiguousarray(members, dtype=np.float64).reshape(-1, self.dimension)
        )
        self.evaluations += p.shape[0]
        with torch.no_grad():
            if self.mode == "hybrid":
                full, J = network.hybrid_fit(
                    p, self.x, self.v, self.y, self.arch, self.g_min_n, self.ridge
                )
            else:
                full = p
                J = network.mean_square_error(p, self.x, self.v, self.y, self.arch, self.g_min_n)
        return full.numpy(), J.numpy()

    def __call__(self, members: np.ndarray) -> np.ndarray:
        """J = mean(e_m^2)  (eq. 14, read as a mean square) of each member, (P,)."""
        return self.full(members)[1]


def tensors(
    samples: Samples, norm: Normalisation
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Normalised training tensors: x (N, 2 n), v_n (N, n) and qdd_n (N, n), float64."""
    n = norm.joints
    v = samples.v.reshape(len(samples), n) / norm.vector("v_scale")
    y = (samples.acc.reshape(len(samples), n) - norm.vector("acc_mean")) / norm.vector("acc_std")
    return (
        torch.from_numpy(norm.inputs(samples.theta, samples.omega)),
        torch.from_numpy(np.ascontiguousarray(v)),
        torch.from_numpy(np.ascontiguousarray(y)),
    )


def _nmse(a_hat: np.ndarray, a: np.ndarray) -> np.ndarray:
    """mean (a_hat - a)^2 / var(a), per joint: (n,) of (N, n) samples."""
    return np.mean((a_hat - a) ** 2, axis=0) / np.var(a, axis=0)


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.square(a), axis=0))


def evaluate_per_joint(network: Network, data: Dataset) -> dict[str, list[float]]:
    """The model's errors on the held-out samples of the box's rollouts, joint by joint,
    against the plant's true f, g (the diagonal of M^-1, from MuJoCo itself for the
    MuJoCo arm) and phi; and its errors along the region's path (`path_errors`).

    Returns:
        Each a list of n:
        nmse_heldout: mean (qdd_hat_i - qdd_i)^2 over var(qdd_i);
        f_rel_rmse, g_rel_rmse: RMS(f_hat_i - f_i) / RMS(f_i), likewise for g;
        f_rmse_over_acc_std: RMS(f_hat_i - f_i) / std(qdd_i), f's error against what the
            torques make of the acceleration (where they dwarf f, as on the seven-link
            arm, f_rel_rmse is large while this is small);
        phi_rmse_over_umax: RMS(phi_hat_i - phi_i) / umax_i;
        level: the learned clip level a_i, N m; nmse_train likewise on the training set;
        coupling_share: RMS(sum_{j != i} (M^-1)_ij u_j) / std(qdd_i), how much of joint
            i's acceleration the other joints' torques make (0 for one joint);
        coupling_rel_rmse: the error of the network's off-diagonal terms on that part,
            RMS(sum_{j != i} G_hat_ij u_j - sum_{j != i} (M^-1)_ij u_j) / its RMS;
        f_rel_rmse_path, g_rel_rmse_path, G_rel_rmse_path: where the region has a path.
    """
    ho, tr = data.from_box(data.heldout), data.train
    p = network.predict(ho.theta, ho.omega, ho.v)
    f, G = data.truth(ho)
    g = np.diagonal(G, axis1=1, axis2=2)
    pt = network.predict(tr.theta, tr.omega, tr.v)
    off = ~np.eye(network.arch.joints, dtype=bool)
    coupling = np.einsum("kij,kj->ki", np.where(off, G, 0.0), ho.u)
    coupling_hat = np.einsum("kij,kj->ki", np.where(off, p["input_matrix"], 0.0), ho.u)
    out = {
        "nmse_heldout": _nmse(p["acc_hat"], ho.acc),
        "f_rel_rmse": _rms(p["f_hat"] - f) / _rms(f),
        "f_rmse_over_acc_std": _rms(p["f_hat"] - f) / np.std(ho.acc, axis=0),
        "g_rel_rmse": _rms(p["g_hat"] - g) / _rms(g),
        "phi_rmse_over_umax": _rms(p["phi_hat"] - ho.phi) / data.umax_per_joint,
        "level": network.levels,
        "nmse_train": _nmse(pt["acc_hat"], tr.acc),
        # The other joints' torques through M^-1: what the diagonal alone leaves out, and
        # how well the network's off-diagonal terms give it (0 and 0 for one joint).
        "coupling_share": _rms(coupling) / np.std(ho.acc, axis=0),
        "coupling_rel_rmse": _rms(coupling_hat - coupling) / np.maximum(_rms(coupling), 1e-300),
    }
    reg = data.region
    if reg.path_theta is not None and reg.path_omega is not None:
        out.update(path_errors(network, data, reg.path_theta, reg.path_omega))
    return {k: [float(x) for x in v] for k, v in out.items()}


#: The errors along the region's path, joint by joint (`path_errors`); the summary gives the
#: worst joint's.
PATH_KEYS = ("f_rel_rmse_path", "g_rel_rmse_path", "G_rel_rmse_path")
#: The most path states `path_errors` judges a model at (evenly spaced along the path).
PATH_POINTS = 2000


def path_errors(
    network: Network, data: Dataset, theta: np.ndarray, omega: np.ndarray
) -> dict[str, np.ndarray]:
    """The model's errors at the states of a path (T, n), joint by joint, (n,) each:
    f_rel_rmse_path and g_rel_rmse_path as on the held-out samples, and G_rel_rmse_path,
    the RMS over the path of |G_hat_i - G_i| (joint i's row of the input matrix) over the
    RMS of |G_i|: what the coupled laws and the MPC invert. At most `PATH_POINTS` states,
    evenly spaced."""
    idx = np.unique(np.linspace(0, len(theta) - 1, min(len(theta), PATH_POINTS)).astype(int))
    th, om = theta[idx], omega[idx]
    p = network.predict(th, om, np.zeros_like(th))
    f, G = data.truth_at(th, om)
    g = np.diagonal(G, axis1=1, axis2=2)
    row = np.sqrt(np.mean(np.sum((p["input_matrix"] - G) ** 2, axis=2), axis=0))
    return {
        "f_rel_rmse_path": _rms(p["f_hat"] - f) / np.maximum(_rms(f), 1e-300),
        "g_rel_rmse_path": _rms(p["g_hat"] - g) / _rms(g),
        "G_rel_rmse_path": row / np.sqrt(np.mean(np.sum(G**2, axis=2), axis=0)),
    }


def evaluate(network: Network, data: Dataset) -> dict[str, Any]:
    """The model's errors on the held-out samples (`evaluate_per_joint`), summarised.

    Returns:
        nmse_heldout, nmse_train: the mean over the joints (as J is);
        f_rel_rmse, g_rel_rmse, phi_rmse_over_umax: the worst joint's;
        umax_hat: the learned clip level a, N m (one joint only);
        metrics_per_joint: every figure joint by joint; joints: the joints' names.
        For one joint each figure is that joint's.
    """
    per = evaluate_per_joint(network, data)
    out: dict[str, Any] = {
        "nmse_heldout": float(np.mean(per["nmse_heldout"])),
        "f_rel_rmse": max(per["f_rel_rmse"]),
        "g_rel_rmse": max(per["g_rel_rmse"]),
        "phi_rmse_over_umax": max(per["phi_rmse_over_umax"]),
    }
    for key in PATH_KEYS:
        if key in per:
            out[key] = max(per[key])
    if network.arch.joints == 1:
        out["umax_hat"] = network.umax_hat
    out["nmse_train"] = float(np.mean(per["nmse_train"]))
    out["joints"] = list(data.joint_names)
    out["metrics_per_joint"] = per
    return out


@dataclass(frozen=True)
class Identification:
    """One identification: the network, the DE result and the held-out metrics."""

    network: Network
    result: de.Result
    metrics: dict[str, Any]
    options: IdentifyOptions
    data: Dataset
    wall_s: float  # s, data collection, search and evaluation together

    @property
    def interrupted(self) -> bool:
        return self.result.status is de.Status.INTERRUPTED

    def summary(self) -> dict[str, Any]:
        """The JSON report of this run."""
        r = self.result
        return {
            "mode": self.options.mode,
            "seed": self.options.seed,
            "population": self.options.population,
            "F": self.options.F,
            "C": self.options.C,
            "noise": self.options.noise,
            "n_joints": self.data.n_joints,
            **self.metrics,
            **({"umax": self.data.umax} if self.data.n_joints == 1 else {}),
            "umax_per_joint": [float(x) for x in self.data.umax_per_joint],
            "generations": r.generations,
            "evaluations": r.evaluations,
            "wall_s": self.wall_s,
            "de_wall_s": r.wall_s,
            "final_J": r.fun,
            "status": r.status.value,
            "samples": {"train": len(self.data.train), "heldout": len(self.data.heldout)},
            "trace": [dataclasses.asdict(g) for g in r.trace],
        }


#: Bytes per excitation rollout and physics step and joint: about a dozen float64 arrays
#: of (R, nstep, n) live at once (the commands, the batch's record, the measured states
#: and the samples cut from them); measured: 423 MiB at 80 000 rollouts of 60 steps.
EXCITATION_BYTES = 12 * 8
#: Bytes per rollout beyond its arrays (the batch's per-arm state).
ROLLOUT_BYTES = 1024
#: Bytes DE keeps per generation run (its record, `de.Generation`: about 430 measured).
GENERATION_BYTES = 450


def memory_need(
    opts: IdentifyOptions, joints: int, timestep: float, samples: tuple[int, int] | None = None
) -> tuple[float, str]:
    """The bytes an identification would take at its peak, and the options that set it.

    The excitation holds a dozen (rollouts, steps, joints) float64 arrays; DE keeps a
    record per generation and P x P keys a generation; each generation evaluates the whole
    population on the training samples at once: in hybrid mode the features (P, K, N) and
    two (P, K, K) normal-equation matrices (the Gram matrix and its Cholesky factor) with
    K = (n + 1) (H + 1) (`network.hybrid_fit`), in faithful mode about four (P, H, N)
    activations. Measured: 424 MiB estimated against 421 MiB at H = 400, 530 against 423
    at 80 000 rollouts.

    Args:
        opts: the options.
        joints: the arm's hinges n.
        timestep: the physics timestep, s.
        samples: (training, held-out) sample counts of data already collected, or None
            to count those the excitation would collect.
    """
    ex = opts.excitation
    P, H, n = opts.population, opts.hidden, joints
    if samples is None:
        hold_steps = max(1, int(round(ex.hold / timestep)))
        nstep = max(1, int(round(ex.duration / (hold_steps * timestep)))) * hold_steps
        R, on_path = ex.rollouts, ex.path_rollouts
        held = min(R - 1, max(1, int(round(ex.heldout * R)))) + int(round(ex.heldout * on_path))
        R += on_path
        kept = len(range(min(ex.stride // 2, nstep - 1), nstep, ex.stride))
        train, heldout = (R - held) * kept, held * nstep
        collect = float(R) * (nstep * n * EXCITATION_BYTES + ROLLOUT_BYTES)
    else:
        train, heldout = samples
        collect = 0.0
    data = 8.0 * 6 * n * (train + heldout)
    if opts.mode == "hybrid":
        K = (n + 1) * (H + 1)
        search = 8.0 * P * (K * train + 3.0 * K * K)
    else:
        search = 8.0 * P * 4 * H * train * n
    # DE itself: a generation's P x P donor keys and their argsort, a handful of (P, D)
    # member arrays, and each generation's record.
    D = opts.arch_for(n).size
    search += 8.0 * (2.0 * P * P + 6.0 * P * D) + GENERATION_BYTES * opts.generations
    # The network's final evaluation on the held-out samples.
    final = 8.0 * 4 * H * heldout * n
    what = (
        f"--rollouts {ex.rollouts} ({train + heldout} samples), --hidden {H}, --population "
        f"{P} and --generations {opts.generations} ({opts.mode} mode)"
    )
    return max(collect, search, final) + data, what


def check_memory(
    opts: IdentifyOptions, joints: int, timestep: float, samples: tuple[int, int] | None = None
) -> None:
    """Refuse an identification past the memory budget (`sizes.refuse_past`), before the
    excitation or the search allocates anything (arguments as `memory_need`).

    Raises:
        OptionError: naming the option that sets the size, its estimate and the budget.
    """
    from arm_control import sizes

    need, what = memory_need(opts, joints, timestep, samples)
    sizes.refuse_past(
        f"identify with {what}",
        need,
        "use a smaller --hidden or --population, fewer --rollouts or --generations, or a "
        "larger --stride",
    )


def identify(
    scenario: Scenario | None,
    options: IdentifyOptions | None = None,
    *,
    data: Dataset | None = None,
    output: TextIO | None = None,
) -> Identification:
    """Identify the network of eq. (9) for the scenario's plant.

    Deterministic for given options on one machine: the excitation and DE are seeded
    from `options.seed`, and torch runs on `options.threads` threads.

    Args:
        scenario: the scenario; its plant is rolled out (`excitation.collect`). None
            with `data` (e.g. `excitation.collect_from` a model's hinges).
        options: the settings; the defaults if None.
        data: excitation data to use instead of collecting it.
        output: a stream for DE's progress bar, or None.

    Returns:
        The identification. On Ctrl-C during the search it holds the best network so
        far with `interrupted` set; the caller should save what it wants and re-raise.

    Raises:
        ExcitationError: the plant cannot be excited.
        OptionError: an option out of range, or the run would not fit in memory.
    """
    opts = options if options is not None else IdentifyOptions()
    start = time.perf_counter()
    _, rng = opts.seeds()
    if data is None:
        if scenario is None:
            raise OptionError("identify needs a scenario or its excitation data")
        check_memory(opts, scenario.arm.n_joints, scenario.timestep)
        data = excitation.collect(scenario, opts.excitation_options())
    else:
        check_memory(opts, data.n_joints, 1.0, (len(data.train), len(data.heldout)))
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    arch = opts.arch_for(data.n_joints)
    with torch_threads(opts.threads):
        objective = Objective(tr, arch, norm, opts.mode, opts.ridge)
        result = de.differential_evolution(
            objective,
            bounds(opts.mode, arch),
            population=opts.population,
            F=opts.F,
            C=opts.C,
            generations=opts.generations,
            patience=opts.patience,
            seed=rng,
            output=output,
        )
        full, _ = objective.full(result.x[None, :])
    network = Network(arch, norm, full[0])
    metrics = evaluate(network, data)
    return Identification(network, result, metrics, opts, data, time.perf_counter() - start)


def weights_metadata(ident: Identification, scenario: Scenario) -> dict[str, Any]:
    """What a weights file records about the run that made it."""
    return run_metadata(
        ident,
        weights.arm_identity(scenario),
        {
            "scenario": scenario.name,
            "scenario_path": weights.display_path(Path(scenario.path)) if scenario.path else "",
            "plant_kind": scenario.plant.kind,
        },
    )


def run_metadata(
    ident: Identification, identity: dict[str, Any], source: dict[str, Any]
) -> dict[str, Any]:
    """What a weights file records: the arm's identity (`weights.arm_identity` or
    `weights.model_identity`), where the run came from, and the run itself."""
    p = ident.data.params
    on: dict[str, Any] = {"umax_per_joint": [float(x) for x in ident.data.umax_per_joint]}
    if p is not None:
        on = {name: float(getattr(p, name)) for name in weights.ARM_FIELDS} | on
    keys = (*METRIC_KEYS, *(("umax_hat",) if "umax_hat" in ident.metrics else ()), "nmse_train")
    return {
        "package_version": __version__,
        **source,
        "mjcf": identity,
        "n_joints": ident.data.n_joints,
        "joints": list(ident.data.joint_names),
        "identified_on": on,
        "mode": ident.options.mode,
        "seed": ident.options.seed,
        "options": ident.options.to_dict(),
        "metrics": {k: ident.metrics[k] for k in keys}
        | {"metrics_per_joint": ident.metrics["metrics_per_joint"]},
        "generations": ident.result.generations,
        "evaluations": ident.result.evaluations,
        "final_J": ident.result.fun,
        "status": ident.result.status.value,
    }


def adam_fit(
    data: Dataset,
    arch: Architecture,
    seed: int,
    *,
    steps: int = 2000,
    lr: float = 1e-2,
    callback: Callable[[int, float], None] | None = None,
) -> tuple[Network, float]:
    """Every weight of the network fitted by Adam, without DE: the gradient alternative.

    Full batch on the training samples, J = mean(e_m^2) (eq. 14 as a mean square) in
    normalised units, the learning rate decayed by a cosine from `lr` to 0 over `steps`,
    from `Network.initial(seed)`; the best network seen is returned.

    Args:
        data: the identification data.
        arch: the architecture.
        seed: the initial network's seed.
        steps: Adam steps (one evaluation each).
        lr: the initial learning rate.
        callback: called with (step, J before the step) at every step.

    Returns:
        (the best network, its J).
    """
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    if arch.joints != norm.joints:
        arch = dataclasses.replace(arch, joints=norm.joints)
    x, v, y = tensors(tr, norm)
    g_min_n = norm.g_min_normalised(arch.g_min)
    p0 = Network.initial(arch, norm, seed).params
    with torch_threads(1):
        p = torch.tensor(p0[None, :], requires_grad=True)
        optim = torch.optim.Adam([p], lr=lr)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, steps)
        best, best_p = math.inf, p0
        from arm_control.identification import network

        for k in range(steps):
            optim.zero_grad()
            loss = network.mean_square_error(p, x, v, y, arch, g_min_n)[0]
            value = float(loss.detach())
            if value < best:
                best, best_p = value, p.detach().numpy()[0].copy()
            if callback is not None:
                callback(k, value)
            loss.backward()
            optim.step()
            sched.step()
    return Network(arch, norm, best_p), best
