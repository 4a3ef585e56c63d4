"""Statistics and claims: bootstrap intervals, paired ratios, verdicts, and what is not judged."""

from __future__ import annotations

import numpy as np
import pytest

from arm_control.experiments import claims as claims_mod
from arm_control.experiments import statistics as st


def _recs(values, status=None):
    status = status or ["ok"] * len(values)
    return [
        {
            "episode": i,
            "status": s,
            "metrics": {"iae": v, "t_reach": 0.2, "t_settle": 1.0, "max_abs_u": 11.0},
        }  # fmt: skip
        for i, (v, s) in enumerate(zip(values, status, strict=True))
    ]


def test_the_bootstrap_is_seeded_and_covers_the_mean():
    x = np.random.default_rng(0).normal(3.0, 1.0, 400)
    a = st.bootstrap_ci(x, lambda s: s.mean(axis=1), seed=5)
    b = st.bootstrap_ci(x, lambda s: s.mean(axis=1), seed=5)
    c = st.bootstrap_ci(x, lambda s: s.mean(axis=1), seed=6)
    assert a == b and a != c
    lo, hi = a
    assert lo < x.mean() < hi
    # The interval of a mean of 400 unit-variance draws is about 2 x 1.96 / sqrt(400) wide.
    assert hi - lo == pytest.approx(2 * 1.96 / 20, rel=0.2)
    assert st.bootstrap_ci([], lambda s: s.mean(axis=1), seed=0) is None


def test_a_summary_counts_every_episode_and_judges_the_finished_ones():
    recs = _recs([1.0, 2.0, 3.0, 50.0], ["ok", "ok", "ok", "diverged"])
    s = st.summary(recs, seed=0, bound_iae=0.5)
    assert (s["n"], s["n_finished"], s["n_diverged"]) == (4, 3, 1)
    assert s["iae_mean"] == 2.0 and s["iae_median"] == 2.0
    assert s["iae_mean_over_bound"] == 4.0
    lo, hi = s["iae_ci95"]
    assert 1.0 <= lo <= 2.0 <= hi <= 3.0


def test_paired_ratios_pair_by_episode_and_leave_out_the_unfinished():
    rng = np.random.default_rng(1)
    common = rng.uniform(0.5, 5.0, 300)  # what the draw does to both controllers
    a = _recs(list(0.8 * common + rng.normal(0, 0.01, 300)))
    b = _recs(list(common))
    p = st.paired(a, b, seed=0)
    assert p["n_pairs"] == 300 and p["ratio"] == pytest.approx(0.8, abs=0.01)
    lo, hi = p["ratio_ci95"]
    assert lo < 0.8 < hi and hi - lo < 0.01  # the shared draw cancels: a narrow interval
    b[3]["status"] = "diverged"
    assert st.paired(a, b, seed=0)["n_excluded"] == 1


def test_wilson_interval():
    lo, hi = st.fraction_ci(0, 20)
    assert lo == 0.0 and 0.1 < hi < 0.2
    lo, hi = st.fraction_ci(10, 20)
    assert lo < 0.5 < hi
    assert st.fraction_ci(0, 0) is None


@pytest.mark.parametrize(
    ("ci", "verdict"),
    [((0.6, 0.9), "holds"), ((1.1, 1.4), "fails"), ((0.9, 1.1), "inconclusive")],
)
def test_a_paired_claim_holds_fails_or_is_inconclusive_by_its_interval(ci, verdict):
    result = {
        "scenarios": {"disturbance": {}},
        "paired": {"disturbance": {"afsmc/nnsmc": {
            "n_pairs": 100, "n_excluded": 0, "ratio": sum(ci) / 2, "ratio_ci95": ci,
        }}},
    }  # fmt: skip
    judged = claims_mod.claims(result)["claims"]
    c = next(c for c in judged if "below nnsmc's on disturbance" in c["claim"])
    assert c["verdict"] == verdict and c["ci95"] == list(ci)
    assert set(c) == {"claim", "criterion", "measured", "ci95", "verdict"}
    assert all(c["verdict"] in claims_mod.VERDICTS for c in judged)


def test_a_run_that_did_not_finish_is_never_judged():
    table = {
        "nominal": {
            "afsmc": {"status": "ok", "iae": 0.1, "t_reach": 0.29, "t_settle": 7.3,
                      "max_abs_u": 11.0},
            "oracle": {"status": "interrupted", "iae": 0.01, "t_reach": None, "t_settle": 0.5,
                       "max_abs_u": 3.0},
        }
    }  # fmt: skip
    judged = claims_mod.claims({"scenarios": table, "umax": {"nominal": 11.0}})
    texts = [c["claim"] for c in judged["claims"]]
    assert not any("oracle IAE on nominal" in t for t in texts)
    assert any("oracle IAE on nominal" in t for t in judged["not_judged"])
    # A claim over every controller cannot be judged while one of them was cut short: the
    # interrupted run is neither a divergence nor a finish (tests/test_faults.py, 3b).
    assert not any(t.startswith("every controller finishes on nominal") for t in texts)
    assert any("every run finishing on nominal (oracle interrupted)" in t
               for t in judged["not_judged"])  # fmt: skip
    reach = next(
        c for c in judged["claims"] if "within 0.3 s" in c["claim"] and "t_reach" in c["criterion"]
    )
    assert reach["verdict"] == "holds"
    settle = next(c for c in judged["claims"] if "t_settle" in c["criterion"])
    assert settle["verdict"] == "fails"  # judged on both criteria: in the band only at 7.3 s


def test_the_de_deactivated_claim_is_judged_on_each_reading():
    no_de = {
        r: {"n": 20, "settled_by": 0.0, "settled_by_ci95": st.fraction_ci(0, 20),
            "reached_by": 0.5, "reached_by_ci95": st.fraction_ci(10, 20)}
        for r in ("untrained", "random_ls", "adam")
    }  # fmt: skip
    judged = claims_mod.claims({"scenarios": {}}, no_de=no_de)["claims"]
    rows = [c for c in judged if "without DE" in c["claim"]]
    assert len(rows) == 6
    assert {c["verdict"] for c in rows if "settles" in c["criterion"]} == {"fails"}
    assert {c["verdict"] for c in rows if "first reaches" in c["criterion"]} == {"inconclusive"}
