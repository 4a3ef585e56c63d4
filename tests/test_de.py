"""DE/rand/1/bin (eqs. 15 to 18): known minima, determinism, NaN handling and bad options."""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.errors import OptionError
from arm_control.identification import de


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(x**2, axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    return np.sum(100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1.0 - x[:, :-1]) ** 2, axis=1)


def box(d: int, half: float) -> tuple[np.ndarray, np.ndarray]:
    return np.full(d, -half), np.full(d, half)


def test_sphere_reaches_its_minimum():
    r = de.differential_evolution(
        sphere, box(5, 5.0), population=20, F=0.5, C=0.9, generations=400, seed=0
    )
    assert r.status is de.Status.MAX_GENERATIONS
    assert r.fun < 1e-10
    assert_allclose(r.x, 0.0, atol=1e-5)
    assert r.generations == 400
    assert r.evaluations == 20 * 401


def test_rosenbrock_reaches_its_minimum():
    r = de.differential_evolution(
        rosenbrock, box(3, 2.0), population=30, F=0.6, C=0.9, generations=1500, seed=1
    )
    assert r.fun < 1e-8
    assert_allclose(r.x, 1.0, atol=1e-4)


def test_the_best_fitness_never_gets_worse_and_matches_the_population():
    r = de.differential_evolution(sphere, box(4, 3.0), population=10, generations=50, seed=3)
    best = [g.best for g in r.trace]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))
    assert [g.generation for g in r.trace] == list(range(51))
    assert r.trace[-1].best == r.fun == float(r.fitness.min())
    assert_array_equal(r.x, r.population[np.argmin(r.fitness)])
    assert_allclose(sphere(r.population), r.fitness, rtol=0, atol=0)


def test_same_seed_gives_the_same_trace_and_another_seed_does_not():
    def run(seed):  # type: ignore[no-untyped-def]
        return de.differential_evolution(
            rosenbrock, box(3, 2.0), population=12, generations=60, seed=seed
        )

    a, b, c = run(7), run(7), run(8)
    assert_array_equal(a.x, b.x)
    assert_array_equal(a.population, b.population)
    assert [(g.best, g.median, g.accepted) for g in a.trace] == [
        (g.best, g.median, g.accepted) for g in b.trace
    ]
    assert not np.array_equal(a.x, c.x)
    # A Generator is consumed as given: the same state gives the same run.
    g1 = de.differential_evolution(
        sphere, box(2, 1.0), population=6, generations=5, seed=np.random.default_rng(5)
    )
    g2 = de.differential_evolution(
        sphere, box(2, 1.0), population=6, generations=5, seed=np.random.default_rng(5)
    )
    assert_array_equal(g1.population, g2.population)


def test_the_whole_population_is_evaluated_in_one_call_within_the_bounds():
    calls = []
    lo, hi = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 9.0])

    def fitness(x: np.ndarray) -> np.ndarray:
        calls.append(x.copy())
        return sphere(x)

    de.differential_evolution(fitness, (lo, hi), population=9, generations=25, F=1.9, seed=0)
    assert len(calls) == 26
    for x in calls:
        assert x.shape == (9, 3)
        assert np.all(x >= lo) and np.all(x <= hi)


def test_every_trial_differs_from_its_target_in_at_least_one_gene():
    # C = 0 leaves only the forced gene of eq. (17)'s binomial crossover.
    seen = []

    def fitness(x: np.ndarray) -> np.ndarray:
        seen.append(x.copy())
        return sphere(x)

    r = de.differential_evolution(fitness, box(6, 1.0), population=8, C=0.0, generations=1, seed=2)
    target, trial = seen[0], seen[1]
    changed = np.sum(target != trial, axis=1)
    assert np.all(changed == 1)
    assert r.generations == 1


def test_nan_fitness_counts_as_the_worst_never_the_best():
    # The unconstrained minimum (0) lies where the fitness is NaN: x0 < 1.
    def fitness(x: np.ndarray) -> np.ndarray:
        f = sphere(x)
        return np.where(x[:, 0] < 1.0, np.nan, f)

    r = de.differential_evolution(fitness, box(2, 3.0), population=12, generations=200, seed=0)
    assert math.isfinite(r.fun)
    assert r.x[0] >= 1.0
    assert_allclose(r.fun, 1.0, atol=1e-6)
    assert not np.any(np.isnan(r.fitness))
    assert all(not math.isnan(g.best) for g in r.trace)


def test_all_nan_gives_an_infinite_best():
    r = de.differential_evolution(
        lambda x: np.full(len(x), np.nan), box(2, 1.0), population=5, generations=3, seed=0
    )
    assert r.fun == math.inf
    assert np.all(r.fitness == math.inf)


def test_threshold_and_patience_stop_the_search():
    r = de.differential_evolution(
        sphere, box(3, 2.0), population=10, generations=1000, threshold=1e-3, seed=0
    )
    assert r.status is de.Status.THRESHOLD
    assert r.fun <= 1e-3 and r.generations < 1000
    assert r.trace[-2].best > 1e-3
    flat = de.differential_evolution(
        lambda x: np.zeros(len(x)), box(3, 2.0), population=6, generations=100, patience=7, seed=0
    )
    assert flat.status is de.Status.STALLED
    assert flat.generations == 7


def test_ctrl_c_returns_the_last_whole_generation():
    calls = {"n": 0}

    def fitness(x: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return sphere(x)

    r = de.differential_evolution(fitness, box(2, 1.0), population=5, generations=50, seed=0)
    assert r.status is de.Status.INTERRUPTED
    assert r.generations == 4
    assert len(r.trace) == 5
    assert_allclose(sphere(r.population), r.fitness)


def test_records_are_frozen_and_progress_goes_to_the_stream():
    out = io.StringIO()
    r = de.differential_evolution(
        sphere, box(2, 1.0), population=5, generations=3, seed=0, output=out
    )
    assert "best J" in out.getvalue()
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.trace[0].best = 0.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.fun = 0.0  # type: ignore[misc]


def test_reflection_mirrors_at_the_bound_it_crossed():
    lo, hi = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    y = np.array([[-0.25, 1.5], [0.5, -3.0]])
    # -3 reflects to 3, which reflects to -1 at the upper bound, and is then clipped.
    assert_allclose(de.bring_back(y, lo, hi, "reflect"), [[0.25, 0.5], [0.5, 0.0]])
    assert_allclose(de.bring_back(y, lo, hi, "clip"), [[0.0, 1.0], [0.5, 0.0]])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"population": 3}, "population must be an integer >= 4"),
        ({"population": 2.5}, "population must be an integer"),
        ({"F": 0.0}, r"F must be a finite number in \(0, 2\]"),
        ({"F": -0.5}, r"F must be a finite number in \(0, 2\]"),
        ({"F": 2.01}, r"F must be a finite number in \(0, 2\]"),
        ({"C": -0.1}, r"C must be a finite number in \[0, 1\]"),
        ({"C": 1.5}, r"C must be a finite number in \[0, 1\]"),
        ({"generations": 0}, "generations must be an integer >= 1"),
        ({"patience": -1}, "patience must be an integer >= 0"),
        ({"bounds_mode": "wrap"}, "bounds_mode must be one of"),
        ({"seed": -1}, "seed must be"),
        ({"init": np.zeros((3, 2))}, "init must have shape"),
        ({"bounds": ([0.0, 1.0], [1.0, 1.0])}, "lower < upper; entry 1"),
        ({"bounds": ([0.0, 0.0], [1.0])}, "of one shape"),
        ({"bounds": ([0.0, -np.inf], [1.0, 1.0])}, "finite"),
    ],
)
def test_bad_options_raise_one_line_option_errors(kwargs, match):
    args = {"bounds": box(2, 1.0), "population": 5, "generations": 2, **kwargs}
    bounds = args.pop("bounds")
    with pytest.raises(OptionError, match=match) as err:
        de.differential_evolution(sphere, bounds, **args)
    assert "\n" not in str(err.value)


def test_option_dataclass_checks_on_construction():
    assert de.DEOptions().population == 40
    with pytest.raises(OptionError):
        de.DEOptions(population=1)
