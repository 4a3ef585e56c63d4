"""Differential evolution, DE/rand/1/bin (eqs. 15 to 18), over a batched fitness.

Modelled on `mujoco.minimize.least_squares`: keyword-only options, a frozen result with a
status and a trace of frozen per-generation records, and an optional progress stream.

    result = de.differential_evolution(fitness, (lower, upper), population=40, seed=0)

`fitness` maps a whole population (NP, D) to its fitness (NP,) in one call, so that the
caller can evaluate every member in one batched computation; the DE loop itself is
vectorised over the members too.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.errors import OptionError

BOUND_MODES = ("reflect", "clip")
#: The largest population: each generation draws NP x NP keys to pick the donors.
MAX_POPULATION = 10_000


class Status(enum.Enum):
    """Why the search stopped (the termination rules of section IV.A)."""

    MAX_GENERATIONS = "max_generations"  # ran the most generations allowed
    THRESHOLD = "threshold"  # the best fitness reached the threshold
    STALLED = "stalled"  # the best fitness did not improve for `patience` generations
    INTERRUPTED = "interrupted"  # Ctrl-C: the result holds the last whole generation


@dataclass(frozen=True)
class DEOptions:
    """The options of DE/rand/1/bin, checked on construction.

    Raises:
        OptionError: an option out of range, named in one line.
    """

    population: int = 40  # NP, members (eq. 15); at least 4, so 3 others can be drawn
    F: float = 0.7  # scale of the difference vector (eq. 16), in (0, 2]
    C: float = 0.9  # crossover rate (eq. 17), in [0, 1]
    generations: int = 200  # G_max, generations after the initial population, >= 1
    threshold: float = -math.inf  # stop once the best fitness is <= this
    patience: int = 0  # stop after this many generations without improvement; 0: never
    bounds_mode: str = "reflect"  # how a mutant outside the bounds is brought back

    def __post_init__(self) -> None:
        if checks.integer(self.population, "population", minimum=4, error=OptionError) > (
            MAX_POPULATION
        ):
            raise OptionError(
                f"population {self.population} is more than the {MAX_POPULATION} DE can hold "
                "(its population is NP x NP random keys a generation)"
            )
        checks.integer(self.generations, "generations", minimum=1, error=OptionError)
        checks.integer(self.patience, "patience", minimum=0, error=OptionError)
        checks.number(self.F, "F", above=0, maximum=2, error=OptionError)
        checks.number(self.C, "C", minimum=0, maximum=1, error=OptionError)
        if not isinstance(self.threshold, (int, float)) or math.isnan(self.threshold):
            raise OptionError(f"threshold must be a number, got {self.threshold!r}")
        if self.bounds_mode not in BOUND_MODES:
            raise OptionError(
                f"bounds_mode must be one of {', '.join(BOUND_MODES)}, got {self.bounds_mode!r}"
            )


@dataclass(frozen=True)
class Generation:
    """One generation's record; generation 0 is the initial population."""

    generation: int
    best: float  # the best fitness so far (inf while every member is NaN or inf)
    median: float  # the population's median fitness
    accepted: int  # trials that replaced their target in this generation (eq. 18)
    evaluations: int  # fitness evaluations so far
    wall_s: float  # seconds since the search started


@dataclass(frozen=True)
class Result:
    """What `differential_evolution` found."""

    x: np.ndarray  # (D,), the best member
    fun: float  # its fitness
    status: Status
    generations: int  # generations run after the initial population
    evaluations: int  # fitness evaluations, NP (1 + generations)
    population: np.ndarray  # (NP, D), the final population
    fitness: np.ndarray  # (NP,), its fitness (NaN counted as inf)
    trace: tuple[Generation, ...]
    wall_s: float


def _bounds(bounds: tuple[npt.ArrayLike, npt.ArrayLike]) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo, hi = (np.atleast_1d(np.asarray(b, dtype=np.float64)) for b in bounds)
    except (TypeError, ValueError):
        raise OptionError("bounds must be a pair (lower, upper) of arrays of numbers") from None
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
        raise OptionError(
            f"bounds must be two arrays (D,) of one shape, got {lo.shape} and {hi.shape}"
        )
    checks.numbers(lo, "lower bound", error=OptionError)
    checks.numbers(hi, "upper bound", error=OptionError)
    if not np.all(lo < hi):
        bad = int(np.argmax(lo >= hi))
        raise OptionError(f"bounds must have lower < upper; entry {bad} is [{lo[bad]}, {hi[bad]}]")
    return lo, hi


def _generator(seed: int | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(checks.integer(seed, "seed", minimum=0, error=OptionError))


def _evaluate(fitness: Callable[[np.ndarray], npt.ArrayLike], pop: np.ndarray) -> np.ndarray:
    """The fitness of a population, NaN counted as the worst (inf)."""
    f = np.asarray(fitness(pop), dtype=np.float64)
    if f.shape != (pop.shape[0],):
        raise ValueError(f"fitness must return shape ({pop.shape[0]},), got {f.shape}")
    return np.where(np.isnan(f), np.inf, f)


def bring_back(y: np.ndarray, lo: np.ndarray, hi: np.ndarray, mode: str) -> np.ndarray:
    """Keep mutants within the bounds (eq. 16's constraint).

    "reflect" mirrors an entry at the bound it crossed (lo - d becomes lo + d), then clips
    what a reflection still leaves outside (a step longer than the box); "clip" clips.
    Reflection keeps the mutants spread out where clipping piles them on the bounds.
    """
    if mode == "reflect":
        y = np.where(y < lo, 2.0 * lo - y, y)
        y = np.where(y > hi, 2.0 * hi - y, y)
    return np.clip(y, lo, hi)


def differential_evolution(
    fitness: Callable[[np.ndarray], npt.ArrayLike],
    bounds: tuple[npt.ArrayLike, npt.ArrayLike],
    *,
    population: int = 40,
    F: float = 0.7,
    C: float = 0.9,
    generations: int = 200,
    threshold: float = -math.inf,
    patience: int = 0,
    bounds_mode: str = "reflect",
    seed: int | np.random.Generator = 0,
    init: npt.ArrayLike | None = None,
    output: TextIO | None = None,
) -> Result:
    """Minimise `fitness` over a box by DE/rand/1/bin.

    Each generation, for every target x_i:
        mutant   v_i = x_z1 + F (x_z2 - x_z3), z1, z2, z3 distinct and != i   (eq. 16)
        crossover u_ij = v_ij if rand_ij < C or j = j_rand_i else x_ij       (eq. 17)
        selection x_i <- u_i if f(u_i) < f(x_i)                              (eq. 18)
    from a population drawn uniformly within the bounds (eq. 15). The forced gene j_rand
    makes every trial differ from its target. A NaN fitness counts as inf: never the best.

    Args:
        fitness: (NP, D) -> (NP,), the whole population in one call.
        bounds: (lower, upper), each (D,), with lower < upper.
        population: NP >= 4.
        F: the difference scale, in (0, 2].
        C: the crossover rate, in [0, 1].
        generations: the most generations, >= 1.
        threshold: stop once the best fitness is <= threshold.
        patience: stop after this many generations without a better best; 0: never.
        bounds_mode: "reflect" or "clip" (see `bring_back`).
        seed: an integer seed or a numpy Generator; the only source of randomness.
        init: an initial population (NP, D) instead of the uniform draw; clipped to bounds.
        output: a stream for a tqdm progress bar with the best fitness, or None.

    Returns:
        The result. Ctrl-C during the search returns the last whole generation with
        status INTERRUPTED; the caller decides whether to re-raise.

    Raises:
        OptionError: an option out of range.
    """
    opts = DEOptions(population, F, C, generations, threshold, patience, bounds_mode)
    lo, hi = _bounds(bounds)
    rng = _generator(seed)
    n, d = opts.population, lo.size
    if init is None:
        pop = lo + (hi - lo) * rng.random((n, d))
    else:
        pop = np.array(init, dtype=np.float64)
        if pop.shape != (n, d):
            raise OptionError(f"init must have shape ({n}, {d}), got {pop.shape}")
        pop = np.clip(pop, lo, hi)
    rows = np.arange(n)
    start = time.perf_counter()
    fit = _evaluate(fitness, pop)
    evaluations = n
    best = float(fit.min())
    trace = [
        Generation(0, best, float(np.median(fit)), 0, evaluations, time.perf_counter() - start)
    ]
    status = Status.MAX_GENERATIONS
    since_better = 0
    bar = None
    if output is not None:
        from tqdm import tqdm

        bar = tqdm(total=opts.generations, file=output, desc="DE", unit="gen", mininterval=0.5)
        bar.set_postfix_str(f"best J {best:.4g}", refresh=False)
    g = 0
    try:
        if best <= opts.threshold:
            status = Status.THRESHOLD
        while status is Status.MAX_GENERATIONS and g < opts.generations:
            # Three distinct members other than the target: the first three of a random
            # permutation of the others, drawn for all targets at once.
            keys = rng.random((n, n))
            keys[rows, rows] = 2.0
            z = np.argsort(keys, axis=1)[:, :3]
            mutant = pop[z[:, 0]] + opts.F * (pop[z[:, 1]] - pop[z[:, 2]])
            mutant = bring_back(mutant, lo, hi, opts.bounds_mode)
            cross = rng.random((n, d)) < opts.C
            cross[rows, rng.integers(0, d, n)] = True
            trial = np.where(cross, mutant, pop)
            f_trial = _evaluate(fitness, trial)
            better = f_trial < fit
            pop, fit = np.where(better[:, None], trial, pop), np.where(better, f_trial, fit)
            g, evaluations = g + 1, evaluations + n
            new_best = float(fit.min())
            since_better = 0 if new_best < best else since_better + 1
            best = new_best
            trace.append(
                Generation(
                    g,
                    best,
                    float(np.median(fit)),
                    int(better.sum()),
                    evaluations,
                    time.perf_counter() - start,
                )
            )
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"best J {best:.4g}", refresh=False)
            if best <= opts.threshold:
                status = Status.THRESHOLD
            elif opts.patience and since_better >= opts.patience:
                status = Status.STALLED
    except KeyboardInterrupt:
        status = Status.INTERRUPTED
    finally:
        if bar is not None:
            bar.close()
    i = int(np.argmin(fit))
    return Result(
        x=pop[i].copy(),
        fun=float(fit[i]),
        status=status,
        generations=g,
        evaluations=evaluations,
        population=pop,
        fitness=fit,
        trace=tuple(trace),
        wall_s=time.perf_counter() - start,
    )
