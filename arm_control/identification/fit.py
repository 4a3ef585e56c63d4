"""Identification of f_hat, g_hat and phi_hat by differential evolution (section IV.A).

The network of eq. (9) is fitted to rollouts of the scenario's plant by minimising
J = mean(e_m^2), e_m = x_ddot - x_ddot_hat  (eqs. 12 and 14, read as a mean square), over
the training samples, in normalised units (so J is a fraction of the variance of x_ddot).

Two modes:
- "faithful": DE evolves every weight of the network, as the paper does.
- "hybrid" (the default): DE evolves only the nonlinear parameters, the hidden layer and
  the clip level rho; for each member the linear heads of f and g are solved in closed
  form by batched least squares (`network.hybrid_fit`).

`arm-control identify` runs it; `identify()` is the library entry point and
`time_generation()` times one generation of ours against one of scipy's DE.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from arm_control import __version__
from arm_control.control.estimators import true_f, true_g
from arm_control.errors import ArmControlError, OptionError
from arm_control.identification import de, excitation, weights
from arm_control.identification.excitation import Dataset, ExcitationOptions, Samples
from arm_control.identification.network import DEFAULT_G_MIN, Architecture, Network, Normalisation
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario

MODES = ("hybrid", "faithful")

# The search box, in network units. Inputs are normalised to unit spread, so hidden
# weights and biases of +-3 span units from nearly linear to sharp steps over the data.
HIDDEN_BOUND = 3.0  # |W1|, |b1|
RHO_BOUNDS = (-3.0, 1.0)  # a = exp(rho) v_scale in [0.05, 2.7] v_scale
HEAD_BOUND = 4.0  # |alpha|, |beta| (faithful mode only; hybrid solves them)

#: The keys of the metrics a run reports.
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
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise OptionError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise OptionError(f"noise must be finite and >= 0 rad/s, got {self.noise!r}")
        if not (math.isfinite(self.ridge) and self.ridge >= 0):
            raise OptionError(f"ridge must be finite and >= 0, got {self.ridge!r}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 1:
            raise OptionError(f"threads must be an integer >= 1, got {self.threads!r}")
        try:
            Architecture(self.hidden, self.g_min)
        except ValueError as exc:
            raise OptionError(str(exc)) from None

    @property
    def arch(self) -> Architecture:
        return Architecture(self.hidden, self.g_min)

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
    h = arch.hidden
    lo = np.concatenate([np.full(3 * h, -HIDDEN_BOUND), [RHO_BOUNDS[0]]])
    hi = np.concatenate([np.full(3 * h, HIDDEN_BOUND), [RHO_BOUNDS[1]]])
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
        mode: "hybrid": members are (P, 3 H + 1) and their heads are solved;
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
    """Normalised training tensors: x (N, 2), v_n (N,) and x_ddot_n (N,), float64."""
    x = np.stack(
        [
            (samples.theta - norm.theta_mean) / norm.theta_std,
            (samples.omega - norm.omega_mean) / norm.omega_std,
        ],
        axis=1,
    )
    return (
        torch.from_numpy(np.ascontiguousarray(x)),
        torch.from_numpy(samples.v / norm.v_scale),
        torch.from_numpy((samples.acc - norm.acc_mean) / norm.acc_std),
    )


def evaluate(network: Network, data: Dataset) -> dict[str, float]:
    """The model's errors on the held-out samples, against the plant's true f, g and phi.

    Returns:
        nmse_heldout: mean (x_ddot_hat - x_ddot)^2 over var(x_ddot);
        f_rel_rmse, g_rel_rmse: RMS(f_hat - f) / RMS(f), likewise for g;
        phi_rmse_over_umax: RMS(phi_hat - phi) / umax;
        umax_hat: the learned clip level a, N m; nmse_train likewise on the training set.
    """
    ho, tr = data.heldout, data.train
    p = network.predict(ho.theta, ho.omega, ho.v)
    f = true_f(data.params, ho.theta, ho.omega)
    g = true_g(data.params, ho.theta, ho.omega, data.gain)

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(a))))

    pt = network.predict(tr.theta, tr.omega, tr.v)
    return {
        "nmse_heldout": float(np.mean((p["acc_hat"] - ho.acc) ** 2) / np.var(ho.acc)),
        "f_rel_rmse": rms(p["f_hat"] - f) / rms(f),
        "g_rel_rmse": rms(p["g_hat"] - g) / rms(g),
        "phi_rmse_over_umax": rms(p["phi_hat"] - ho.phi) / data.umax,
        "umax_hat": network.umax_hat,
        "nmse_train": float(np.mean((pt["acc_hat"] - tr.acc) ** 2) / np.var(tr.acc)),
    }


@dataclass(frozen=True)
class Identification:
    """One identification: the network, the DE result and the held-out metrics."""

    network: Network
    result: de.Result
    metrics: dict[str, float]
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
            **self.metrics,
            "umax": self.data.umax,
            "generations": r.generations,
            "evaluations": r.evaluations,
            "wall_s": self.wall_s,
            "de_wall_s": r.wall_s,
            "final_J": r.fun,
            "status": r.status.value,
            "samples": {"train": len(self.data.train), "heldout": len(self.data.heldout)},
            "trace": [dataclasses.asdict(g) for g in r.trace],
        }


def identify(
    scenario: Scenario,
    options: IdentifyOptions | None = None,
    *,
    data: Dataset | None = None,
    output: TextIO | None = None,
) -> Identification:
    """Identify the network of eq. (9) for the scenario's plant.

    Deterministic for given options on one machine: the excitation and DE are seeded
    from `options.seed`, and torch runs on `options.threads` threads.

    Args:
        scenario: the scenario; its plant is rolled out (`excitation.collect`).
        options: the settings; the defaults if None.
        data: excitation data to use instead of collecting it.
        output: a stream for DE's progress bar, or None.

    Returns:
        The identification. On Ctrl-C during the search it holds the best network so
        far with `interrupted` set; the caller should save what it wants and re-raise.

    Raises:
        ExcitationError: the plant cannot be excited.
        OptionError: an option out of range.
    """
    opts = options if options is not None else IdentifyOptions()
    start = time.perf_counter()
    _, rng = opts.seeds()
    if data is None:
        data = excitation.collect(scenario, opts.excitation_options())
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    arch = opts.arch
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
    p = ident.data.params
    return {
        "package_version": __version__,
        "scenario": scenario.name,
        "scenario_path": weights.display_path(Path(scenario.path)) if scenario.path else "",
        "plant_kind": scenario.plant.kind,
        "mjcf": weights.arm_identity(scenario),
        "identified_on": {name: float(getattr(p, name)) for name in weights.ARM_FIELDS},
        "mode": ident.options.mode,
        "seed": ident.options.seed,
        "options": ident.options.to_dict(),
        "metrics": {k: ident.metrics[k] for k in (*METRIC_KEYS, "umax_hat", "nmse_train")},
        "generations": ident.result.generations,
        "evaluations": ident.result.evaluations,
        "final_J": ident.result.fun,
        "status": ident.result.status.value,
    }


# ---------------------------------------------------------------------------------------
# Timing, for the bench command.


def time_generation(
    scenario: Scenario | None = None,
    *,
    mode: str = "hybrid",
    population: int | None = None,
    generations: int = 20,
    repeats: int = 1,
    seed: int = 0,
) -> dict[str, float]:
    """Seconds per DE generation: ours against scipy's DE on the same objective.

    Both run DE/rand/1/bin with the default identification's F, C and population from
    the same initial population, on the same batched objective (scipy's vectorized call
    receives (D, S) and is handed the transpose). A repeat runs `generations` generations
    of each; its cost per generation is the mean over them (the initial population not
    counted), and the figure is the median over the repeats. Torch uses the
    identification's thread count.

    Args:
        scenario: the scenario; the shipped default if None.
        mode: "hybrid" or "faithful".
        population: NP; the identification's default if None.
        generations: generations per repeat, >= 2.
        repeats: repeats, >= 1.
        seed: seeds the data and the initial population.

    Returns:
        ours_s and scipy_s (seconds per generation), the same as ours_ms and scipy_ms,
        and the population, dimension and training samples of the objective.

    Raises:
        OptionError: generations < 2 or repeats < 1.
    """
    from scipy.optimize import differential_evolution as scipy_de

    if generations < 2 or repeats < 1:
        raise OptionError(
            f"time_generation needs generations >= 2 and repeats >= 1, got {generations}, {repeats}"
        )
    sc = scenario if scenario is not None else scenario_mod.load(None)
    opts = IdentifyOptions(mode=mode, seed=seed, generations=generations)
    if population is not None:
        opts = dataclasses.replace(opts, population=population)
    data = excitation.collect(sc, opts.excitation_options())
    tr = data.train
    norm = Normalisation.from_data(tr.theta, tr.omega, tr.v, tr.acc)
    lo, hi = bounds(mode, opts.arch)
    init = lo + (hi - lo) * np.random.default_rng(seed).random((opts.population, lo.size))
    ours_s: list[float] = []
    scipy_s: list[float] = []
    stamps: list[float] = []
    with torch_threads(opts.threads):
        objective = Objective(tr, opts.arch, norm, mode, opts.ridge)
        objective(init)  # warm up
        for k in range(repeats):
            ours = de.differential_evolution(
                objective,
                (lo, hi),
                population=opts.population,
                F=opts.F,
                C=opts.C,
                generations=generations,
                seed=seed + k,
                init=init,
            )
            ours_s.append((ours.trace[-1].wall_s - ours.trace[0].wall_s) / generations)
            # scipy calls back after each generation: the gaps are the generations' costs.
            stamps.clear()
            scipy_de(
                lambda X: objective(X.T),
                list(zip(lo, hi, strict=True)),
                strategy="rand1bin",
                maxiter=generations,
                tol=0.0,
                atol=0.0,
                mutation=opts.F,
                recombination=opts.C,
                rng=seed + k,
                polish=False,
                init=init,
                vectorized=True,
                updating="deferred",
                callback=lambda *a, **kw: stamps.append(time.perf_counter()),
            )
            scipy_s.append((stamps[-1] - stamps[0]) / (len(stamps) - 1))
    ours_med, scipy_med = float(np.median(ours_s)), float(np.median(scipy_s))
    return {
        "ours_s": ours_med,
        "scipy_s": scipy_med,
        "ours_ms": 1e3 * ours_med,
        "scipy_ms": 1e3 * scipy_med,
        "population": float(opts.population),
        "dimension": float(lo.size),
        "samples": float(len(tr)),
    }


# ---------------------------------------------------------------------------------------
# Outputs, each written whole or not at all.


def _atomic_write(path: Path, write: Callable[[str], None]) -> None:
    """Call write(tmp) on a temporary file beside `path`, then rename it into place."""
    weights.atomic_write(path, write)


def write_json(path: str | Path, report: dict[str, Any]) -> None:
    def write(tmp: str) -> None:
        Path(tmp).write_text(json.dumps(report, indent=2, allow_nan=True) + "\n")

    _atomic_write(Path(path), write)


def plot(path: str | Path, runs: list[Identification]) -> None:
    """f_hat against f, g_hat and g over theta, phi_hat and phi over v (held-out, the
    first run), and the DE convergence of every run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ident = runs[0]
    data, net = ident.data, ident.network
    ho = data.heldout
    p = net.predict(ho.theta, ho.omega, ho.v)
    f = true_f(data.params, ho.theta, ho.omega)
    g = true_g(data.params, ho.theta, ho.omega, data.gain)
    fig, ax = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    try:
        a = ax[0, 0]
        a.plot(f, p["f_hat"], ".", ms=2, alpha=0.5, label="held-out states")
        lim = [float(min(f.min(), p["f_hat"].min())), float(max(f.max(), p["f_hat"].max()))]
        a.plot(lim, lim, "k-", lw=0.8, label="f_hat = f")
        a.set(xlabel="f (rad/s$^2$)", ylabel="f_hat (rad/s$^2$)", title="f_hat against f")
        a.legend(loc="upper left")
        a = ax[0, 1]
        order = np.argsort(ho.theta)
        a.plot(ho.theta[order], p["g_hat"][order], ".", ms=2, alpha=0.5, label="g_hat")
        a.plot(ho.theta[order], g[order], "k-", lw=1.0, label="g (true)")
        a.set(xlabel="theta (rad)", ylabel="g (rad/s$^2$ per N m)", title="g_hat against g")
        # Scale the axis to g itself, so that a tiny error does not look like a large one.
        top = float(max(np.abs(g).max(), np.abs(p["g_hat"]).max()))
        a.set_ylim(min(0.0, float(g.min()), float(p["g_hat"].min())) - 0.05 * top, 1.2 * top)
        a.legend(loc="best")
        a = ax[1, 0]
        order = np.argsort(ho.v)
        a.plot(ho.v[order], ho.phi[order], "k-", lw=2.0, label="phi = sat(v) - v")
        a.plot(ho.v[order], p["phi_hat"][order], "--", lw=1.2, label="phi_hat")
        a.set(
            xlabel="v (N m)",
            ylabel="phi (N m)",
            title=f"phi_hat against phi (a = {net.umax_hat:.4g}, umax = {data.umax:g})",
        )
        a.legend(loc="best")
        a = ax[1, 1]
        for run in runs:
            tr = run.result.trace
            a.semilogy(
                [t.generation for t in tr],
                [t.best for t in tr],
                label=f"{run.options.mode}: J = {run.result.fun:.3g}",
            )
        a.set(xlabel="generation", ylabel="best J (fraction of var x_ddot)", title="DE convergence")
        a.legend(loc="best")

        def write(tmp: str) -> None:
            fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", dpi=110)

        _atomic_write(Path(path), write)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------------------------
# Command line.


def configure(parser: argparse.ArgumentParser) -> None:
    d = IdentifyOptions()
    parser.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: the shipped paper.toml)"
    )
    parser.add_argument("--out", metavar="FILE", help="write the weights here (.safetensors)")
    parser.add_argument(
        "--mode",
        choices=MODES,
        default=d.mode,
        help="hybrid: DE on the hidden layer, heads by least squares; "
        "faithful: DE on every weight (default: %(default)s)",
    )
    parser.add_argument(
        "--generations",
        type=int,
        default=d.generations,
        metavar="N",
        help="DE generations (default: %(default)s)",
    )
    parser.add_argument(
        "--population",
        type=int,
        default=d.population,
        metavar="N",
        help="DE population NP (default: %(default)s)",
    )
    parser.add_argument(
        "--seed", type=int, default=d.seed, metavar="N", help="seed (default: %(default)s)"
    )
    parser.add_argument(
        "--F", type=float, default=d.F, help="DE scale factor (default: %(default)s)"
    )
    parser.add_argument(
        "--C", type=float, default=d.C, help="DE crossover rate (default: %(default)s)"
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=d.noise,
        metavar="SIGMA",
        help="rad/s RMS noise on omega; the acceleration is then differentiated "
        "from it (default: 0, the simulator's acceleration)",
    )
    parser.add_argument(
        "--patience",
        type=int,
        default=d.patience,
        metavar="N",
        help="stop after N generations without improvement (default: never)",
    )
    parser.add_argument(
        "--compare-modes",
        action="store_true",
        help="also run the other mode on the same data and report it",
    )
    parser.add_argument("--json", metavar="FILE", help="write the report as JSON")
    parser.add_argument(
        "--plot", metavar="FILE", help="write the identification plot (PNG, PDF, SVG)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _write(path: Path, write: Callable[[], None]) -> None:
    """Run a writer, turning an OSError into a one-line error that names the file."""
    try:
        write()
    except OSError as exc:
        raise ArmControlError(f"{path}: cannot write ({exc.strerror or exc})") from None


def _line(ident: Identification) -> str:
    m = ident.metrics
    return (
        f"{ident.options.mode}: nmse_heldout {m['nmse_heldout']:.3g}, "
        f"f_rel_rmse {m['f_rel_rmse']:.3g}, "
        f"g_rel_rmse {m['g_rel_rmse']:.3g}, phi_rmse/umax {m['phi_rmse_over_umax']:.3g}, "
        f"a {m['umax_hat']:.4g} N m, {ident.result.generations} generations x NP "
        f"{ident.options.population}, {ident.wall_s:.1f} s"
    )


def main(args: argparse.Namespace) -> int:
    sc = scenario_mod.load(args.scenario)
    opts = IdentifyOptions(
        mode=args.mode,
        generations=args.generations,
        population=args.population,
        F=args.F,
        C=args.C,
        seed=args.seed,
        noise=args.noise,
        patience=args.patience,
    )
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not args.force:
        raise OptionError(f"{out} exists; pass --force to overwrite it")
    progress = None if args.quiet else sys.stderr
    say: Callable[[str], None] = (lambda s: None) if args.quiet else (lambda s: print(s))
    ident = identify(sc, opts, output=progress)
    report: dict[str, Any] = {
        "scenario": sc.name,
        "scenario_path": sc.path,
        "weights": str(out) if out else None,
        **ident.summary(),
    }
    # Each output is written as soon as it exists, so that a later failure or Ctrl-C
    # loses nothing that was already produced. After a Ctrl-C in the search the outputs
    # of the best network so far are written, then the interrupt goes on.
    if out is not None:
        _write(out, lambda: weights.save(out, ident.network, weights_metadata(ident, sc)))
        say(f"wrote {out}")
    if args.json:
        _write(Path(args.json), lambda: write_json(args.json, report))
    say(_line(ident))
    runs = [ident]
    if args.compare_modes and not ident.interrupted:
        other = dataclasses.replace(opts, mode=MODES[1 - MODES.index(opts.mode)])
        second = identify(sc, other, data=ident.data, output=progress)
        runs.append(second)
        report["other_mode"] = second.summary()
        if args.json:
            _write(Path(args.json), lambda: write_json(args.json, report))
        say(_line(second))
    if args.plot:
        _write(Path(args.plot), lambda: plot(args.plot, runs))
        say(f"wrote {args.plot}")
    if any(r.interrupted for r in runs):
        raise KeyboardInterrupt
    if args.json:
        say(f"wrote {args.json}")
    return 0
