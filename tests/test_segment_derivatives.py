"""The limit's derivatives from each segment's own (`bound_n.DERIVATIVES = "segments"`):
casadi's own Jacobian and Hessian of the same NLP, entry by entry, and the same optimum."""

from __future__ import annotations

import copy

import casadi as ca
import mujoco
import numpy as np
import pytest
from random_arms import random_arm_xml

from arm_control.errors import OptionError
from arm_control.optimal import bound_n as bn
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

TWO_LINK = MODELS_DIR / "two_link.xml"
SEVEN_LINK = MODELS_DIR / "seven_link.xml"


def _transcription(model, steps, nodes, intervals, measure_every=1, payload_at=None):
    tree = rb.hinge_tree(model)
    segment = bn.interval_function(tree, steps // nodes, measure_every)
    shooting = bn.Shooting(segment, intervals * nodes)
    if payload_at is not None:  # another arm from a segment on: two segment functions
        after = copy.deepcopy(model)
        after.body_mass[-1] *= 1.7
        shooting = bn.Shooting(segment, intervals * nodes,
                               bn.interval_function(rb.hinge_tree(after), steps // nodes,
                                                    measure_every), payload_at)  # fmt: skip
    return bn.Transcription(shooting, tree.n, intervals, nodes, 1e-3, {}, False,
                            derivatives="segments")  # fmt: skip


CASES = {
    # (model, physics steps an interval, nodes an interval, intervals, measure every, payload)
    "two_link, one node an interval": (TWO_LINK, 10, 1, 3, 1, None),
    "two_link, five nodes, measured every 2nd step": (TWO_LINK, 10, 5, 2, 2, None),
    "two_link, payload from segment 2": (TWO_LINK, 10, 1, 4, 1, 2),
    "seven_link, a node a step": (SEVEN_LINK, 10, 10, 2, 1, None),
    "random arm 9": ("random-9", 4, 2, 3, 1, None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_segments_derivatives_are_casadis_own_entry_by_entry(case):
    file, steps, nodes, intervals, every, payload = CASES[case]
    model = (mujoco.MjModel.from_xml_string(random_arm_xml(9)) if file == "random-9"
             else mujoco.MjModel.from_xml_path(str(file)))  # fmt: skip
    nlp = _transcription(model, steps, nodes, intervals, every, payload)
    ours = nlp.segment_derivative_functions()
    theirs = ca.nlpsol("reference", "ipopt", nlp._nlp, {"print_time": False})
    rng = np.random.default_rng(3)
    tree = rb.hinge_tree(model)
    for _ in range(3):
        w = 0.3 * rng.normal(size=nlp._nlp["x"].numel())
        p = 0.2 * rng.normal(size=nlp._nlp["p"].numel())
        lam_g = rng.normal(size=nlp._nlp["g"].numel())
        w[: tree.n] += tree.qpos0  # near the arm's own pose
        want_j = theirs.get_function("nlp_jac_g")(w, p)[1]
        got_j = ours["jac_g"](w, p)[1]
        want_h = theirs.get_function("nlp_hess_l")(w, p, 1.0, lam_g)
        got_h = ours["hess_lag"](w, p, 1.0, lam_g)
        for got, want in ((got_j, want_j), (got_h, want_h)):
            got, want = np.asarray(ca.densify(got)), np.asarray(ca.densify(want))
            assert got.shape == want.shape
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
            # Nothing placed where casadi has a structural zero.
            assert not np.any((want == 0) & (np.abs(got) > 1e-12 * np.abs(want).max()))


def test_a_limit_on_the_segments_derivatives_is_the_limit_on_casadis(monkeypatch):
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    reference = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))
    got = {}
    for form in ("segments", "casadi"):
        monkeypatch.setattr(bn, "DERIVATIVES", form)
        got[form] = bn.solve(model, reference, horizon=0.5, control_dt=0.01, q0=(0.15, 0.0))
        assert got[form].success
    assert got["segments"].iae == pytest.approx(got["casadi"].iae, rel=1e-9)
    np.testing.assert_allclose(got["segments"].u, got["casadi"].u, atol=1e-6)


def test_auto_takes_the_segments_from_three_hinges_and_refuses_a_stranger(monkeypatch):
    monkeypatch.setattr(bn, "DERIVATIVES", "auto")
    # One and two hinges' limits stay the same bits: their segments gain nothing.
    assert bn.derivatives_of(1) == bn.derivatives_of(2) == "casadi"
    assert bn.derivatives_of(3) == bn.derivatives_of(7) == "segments"
    monkeypatch.setattr(bn, "DERIVATIVES", "finite differences")
    with pytest.raises(OptionError, match="DERIVATIVES must be auto, segments or casadi"):
        bn.derivatives_of(2)
