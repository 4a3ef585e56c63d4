"""Table I against scikit-fuzzy, a fuzzy library nobody here wrote.

The same rule base (N -> N, ZO -> ZO, P -> P) and the same sets: the input memberships of
`fuzzy.memberships` (shoulders N and P, triangle ZO of half-width w) and the output
triangles of half-width 1 at -1, 0 and 1. scikit-fuzzy's own inference is Mamdani's (min
implication, max aggregation, centroid), which `fuzzy.mamdani` matches to the resolution
of the sampled universes. Our default `fuzzy.infer` uses product implication and sum
aggregation instead: both are smooth sign functions that agree at 0 and at |e| >= w, and
differ in between, by up to about 0.06 (at e = w/4: 0.25 against 0.289).
"""

from __future__ import annotations

import numpy as np
import pytest

skfuzzy = pytest.importorskip("skfuzzy")
from skfuzzy import control as ctrl  # noqa: E402

from arm_control.control import fuzzy, ops  # noqa: E402

WIDTH = 1.0


@pytest.fixture(scope="module")
def reference():
    e = ctrl.Antecedent(np.linspace(-3, 3, 6001), "e")
    y = np.linspace(-2, 2, 4001)
    F = ctrl.Consequent(y, "F", defuzzify_method="centroid")
    e["N"] = skfuzzy.trapmf(e.universe, [-3, -3, -WIDTH, 0])
    e["ZO"] = skfuzzy.trimf(e.universe, [-WIDTH, 0, WIDTH])
    e["P"] = skfuzzy.trapmf(e.universe, [0, WIDTH, 3, 3])
    for name, c in zip(("N", "ZO", "P"), fuzzy.OUTPUT_CENTROIDS, strict=True):
        F[name] = skfuzzy.trimf(y, [c - 1, c, c + 1])
    rules = [ctrl.Rule(e[n], F[n]) for n in ("N", "ZO", "P")]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))

    def infer(x: float) -> float:
        sim.input["e"] = x
        sim.compute()
        return float(sim.output["F"])

    return infer


POINTS = [-2.5, -1.0, -0.7, -0.4, -0.25, -0.1, 0.0, 0.05, 0.25, 0.5, 0.8, 1.0, 2.0]


@pytest.mark.parametrize("e", POINTS)
def test_mamdani_equals_scikit_fuzzy(reference, e):
    assert fuzzy.mamdani(np.array([e]), WIDTH, ops.ARRAY)[0] == pytest.approx(
        reference(e), abs=2e-3
    )


def test_the_default_inference_differs_from_mamdani_where_documented(reference):
    ours = fuzzy.infer(np.array(POINTS), WIDTH, ops.ARRAY)
    diffs = [abs(f - reference(e)) for f, e in zip(ours, POINTS, strict=True)]
    # Equal at 0 and beyond the width; apart in between, by at most about 0.06.
    for e, d in zip(POINTS, diffs, strict=True):
        if e == 0.0 or abs(e) >= WIDTH:
            assert d < 2e-3, e
    assert 0.02 < max(diffs) < 0.07
    assert fuzzy.infer(np.array([0.25]), WIDTH, ops.ARRAY)[0] == pytest.approx(0.25)
    assert reference(0.25) == pytest.approx(0.289, abs=1e-3)
