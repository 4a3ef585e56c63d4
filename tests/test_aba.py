"""The limit's dynamics switch (`bound_n.DYNAMICS`): the form the n-hinge limit
differentiates, measured by scripts/bench_dynamics.py, and part of its cache keys."""

from __future__ import annotations

import math

import mujoco
import pytest
from random_arms import random_arm_xml

from arm_control.optimal import bound_n as bn
from arm_control.optimal import solves
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

TWO_LINK = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml"))
REFERENCE = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))
PROBLEM = {"horizon": 0.05, "control_dt": 0.01, "q0": [math.pi / 20, 0.0]}


def test_the_limit_differentiates_the_articulated_bodies_in_the_hinges_frames():
    tree = rb.hinge_tree(TWO_LINK)
    assert bn.DYNAMICS == "auto" and bn.dynamics_of(tree) == "aba_local"
    size = {a: bn.interval_function(tree, 10, algorithm=a).n_instructions() for a in rb.ALGORITHMS}
    assert bn.interval_function(tree, 10).n_instructions() == size["aba_local"]
    assert size["aba_local"] < size["crba"] < size["aba"]


@pytest.mark.parametrize(
    "xml, form",
    [(None, "aba_local"), (random_arm_xml(9), "crba")],
    ids=["seven-link-aligned", "random-9-turned"],
)
def test_each_arm_gets_the_lighter_form(xml, form):
    """Aligned frames make the hinges' own frames cheap; turned ones make CRBA cheaper."""
    model = (mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seven_link.xml")) if xml is None
             else mujoco.MjModel.from_xml_string(xml))  # fmt: skip
    tree = rb.hinge_tree(model)
    assert bn.dynamics_of(tree) == form
    size = {a: bn.interval_function(tree, 2, algorithm=a).n_instructions() for a in bn.AUTO_FORMS}
    assert min(size, key=size.__getitem__) == form
    assert bn.interval_function(tree, 2).n_instructions() == size[form]


def test_the_dynamics_is_part_of_the_limit_cache_key_and_keeps_the_optimum(tmp_path, monkeypatch):
    cache = solves.Cache(tmp_path)
    first = bn.solve(TWO_LINK, REFERENCE, cache=cache, **PROBLEM)
    again = bn.solve(TWO_LINK, REFERENCE, cache=cache, **PROBLEM)
    assert [s["cached"] for s in first.starts] == [False]
    assert [s["cached"] for s in again.starts] == [True]
    assert again.iae == first.iae
    # Another form of the dynamics is another NLP: nothing of the first is read back.
    monkeypatch.setattr(bn, "DYNAMICS", "crba")
    crba = bn.solve(TWO_LINK, REFERENCE, cache=cache, **PROBLEM)
    assert [s["cached"] for s in crba.starts] == [False]
    assert crba.iae == pytest.approx(first.iae, rel=1e-9)
