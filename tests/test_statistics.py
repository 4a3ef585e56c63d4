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


def test_the_one_summary_gives_every_figure_the_sweep_and_no_de_read():
    recs = _recs([1.0, 4.0, 3.0, 2.0, 50.0], ["ok", "ok", "ok", "ok", "diverged"])
    recs[2]["metrics"] |= {"t_reach": None, "t_settle": None, "max_abs_u": 12.5}
    recs[3]["metrics"] |= {"t_reach": None, "t_settle": None}
    s = st.summary(recs)
    assert "iae_ci95" not in s and "iae_median_ci95" not in s  # no seed, no intervals
    assert (s["n"], s["n_finished"], s["n_diverged"], s["diverged_fraction"]) == (5, 4, 1, 0.2)
    assert (s["iae_worst"], s["worst_episode"]) == (4.0, 1)  # the diverged 50 is not scored
    assert s["iae_p95"] == pytest.approx(np.percentile([1.0, 4.0, 3.0, 2.0], 95))
    assert s["reach_fraction"] == 3 / 5 and s["max_abs_u"] == 12.5
    # Two of the four finished never reach: the median is a never, so None.
    assert s["t_reach_median"] is None and st.summary(recs[:3])["t_reach_median"] == 0.2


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
    assert set(c) == {"claim", "criterion", "measured", "bound_measured", "ci95", "verdict"}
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


#: The nominal bound as the default arm gives it: in the band from 0.281 s to 5.621 s, and
#: for good only from 7.034 s.
BOUND = {"status": "ok", "iae": 0.0713, "t_reach": 0.281, "t_settle": 7.034, "t_leave": 5.621}


def test_the_de_deactivated_claim_is_judged_on_each_reading():
    no_de = {
        r: {"n": 20, "tracks_until": 5.621, "tracks": tr, "tracks_ci95": st.fraction_ci(k, 20),
            "settled_by": 0.0, "settled_by_ci95": st.fraction_ci(0, 20),
            "reached_by": 0.5, "reached_by_ci95": st.fraction_ci(10, 20),
            "iae_median": iae, "iae_median_ci95": [0.9 * iae, 1.1 * iae]}
        for r, tr, k, iae in (("untrained", 0.0, 0, 30.0), ("random_ls", 0.5, 10, 10.0),
                              ("adam", 1.0, 20, 0.05))
    }  # fmt: skip
    table = {"nominal": {"nnsmc": {"status": "ok", "iae": 0.106, "t_reach": 0.29,
                                   "t_settle": 7.3}}}  # fmt: skip
    judged = claims_mod.claims({"scenarios": table, "bound": {"nominal": BOUND}}, no_de=no_de)
    rows = {c["claim"]: c for c in judged["claims"] if "without DE" in c["claim"]}
    assert len(rows) == 9  # tracking, settling and the degradation, for each reading
    tracks = {k: c["verdict"] for k, c in rows.items() if "until the saturation" in c["criterion"]}
    assert sorted(tracks.values()) == ["fails", "holds", "inconclusive"]
    # The limit itself is out of the band until 7.03 s: settling by 2.7 s is infeasible.
    settle = [c for c in rows.values() if "settles in the band" in c["criterion"]]
    assert {c["verdict"] for c in settle} == {"infeasible"}
    assert all("7.034" in c["bound_measured"] for c in settle)
    degrade = {
        c["claim"].split("`")[1]: c["verdict"] for c in rows.values() if "degrades" in c["claim"]
    }
    assert degrade == {"untrained": "holds", "random_ls": "holds", "adam": "fails"}


def test_a_time_claim_the_limit_cannot_meet_is_infeasible_not_failed():
    table = {"nominal": {"afsmc": {"status": "ok", "iae": 0.1, "t_reach": 0.29,
                                   "t_settle": None, "max_abs_u": 11.0}}}  # fmt: skip
    judged = claims_mod.claims({"scenarios": table, "bound": {"nominal": BOUND}})
    reach = next(c for c in judged["claims"] if "t_reach" in c["criterion"])
    settle = next(c for c in judged["claims"] if "t_settle" in c["criterion"])
    assert reach["verdict"] == "holds" and reach["bound_measured"].startswith("0.281 s")
    assert settle["verdict"] == "infeasible" and settle["measured"].startswith("never")
    # Without the limit's settling the same claim is the controller's failure.
    slow = dict(BOUND, t_settle=0.2)
    judged = claims_mod.claims({"scenarios": table, "bound": {"nominal": slow}})
    settle = next(c for c in judged["claims"] if "t_settle" in c["criterion"])
    assert settle["verdict"] == "fails"


def test_engineering_checks_are_apart_from_the_claims():
    row = {c: {"status": "ok", "iae": 0.2, "t_reach": 0.3, "t_settle": None, "max_abs_u": 11.0}
           for c in ("pd", "afsmc")}  # fmt: skip
    judged = claims_mod.claims({"scenarios": {"nominal": row}, "umax": {"nominal": 11.0},
                                "controllers": ["pd", "afsmc"]})  # fmt: skip
    assert not any("umax" in c["claim"] or "finishes" in c["claim"] for c in judged["claims"])
    names = [c["check"] for c in judged["checks"]]
    assert any("within umax" in n for n in names) and any("finishes" in n for n in names)
    assert {c["verdict"] for c in judged["checks"]} == {"holds"}


def _records(iae):
    return [{"episode": i, "status": "ok", "metrics": {"iae": v}} for i, v in enumerate(iae)]


def test_the_own_bound_ratio_is_a_ratio_of_sums_with_failed_bounds_counted():
    recs = _records([2.0, 3.0, 4.0, 10.0])
    bounds = [{"episode": 0, "status": "ok", "iae": 1.0},
              {"episode": 1, "status": "ok", "iae": 2.0},
              {"episode": 2, "status": "ok", "iae": 4.0},
              {"episode": 3, "status": "failed", "iae": 0.5}]  # fmt: skip
    o = st.own_bound_summary(recs, bounds, seed=0)
    assert o["n"] == 3 and o["n_bound_failed"] == 1
    assert o["sum_ratio"] == pytest.approx(9.0 / 7.0)
    assert o["median_ratio"] == pytest.approx(1.5) and o["min_ratio"] == pytest.approx(1.0)
    lo, hi = o["sum_ratio_ci95"]
    assert 1.0 <= lo <= o["sum_ratio"] <= hi <= 2.0
    assert set(o) >= {"n", "n_bound_failed", "sum_ratio", "sum_ratio_ci95", "median_ratio",
                      "median_ratio_ci95", "min_ratio"}  # fmt: skip


def test_each_family_draws_only_what_its_name_says():
    from arm_control.experiments import episodes as ep
    from arm_control.scenario import spec

    sc = spec.load()
    full = ep.draw(sc, 50, 4, "randomised")
    nom = ep.draw(sc, 50, 4, "nominal")
    assert set(ep.distribution("nominal")) == {"theta0_offset"}
    np.testing.assert_array_equal(nom.theta0, full.theta0)  # the same row of uniforms
    assert (nom.mass_scale == 1).all() and (nom.damping_scale == 1).all()
    assert (nom.dist_amplitude == 0).all()
    assert all(len(nom.disturbances(sc, b)) == 1 for b in range(50))
    dist = ep.draw(sc, 50, 4, "disturbance")
    assert (dist.mass_scale == 1).all() and dist.dist_amplitude.max() > 1.0
    mis = ep.draw(sc, 50, 4, "mismatch")
    assert (mis.dist_amplitude == 0).all() and mis.mass_scale.min() < 0.9
    assert set(ep.distribution("mismatch")) == {"theta0_offset", "mass_scale", "damping_scale"}
    for fam in ep.FAMILIES:
        for k, v in ep.distribution(fam).items():
            assert v == "integer" or list(v) == list(ep.DRAWS[k])


def test_the_fair_oracle_meets_the_sliding_condition_against_each_episode():
    from arm_control.closed_loop.arms import Arms
    from arm_control.control.smc import sliding_gain
    from arm_control.experiments import factory
    from arm_control.scenario import spec
    from arm_control.signals.disturbance import DisturbanceSpec

    sc = spec.load()
    models = factory.Models.load(sc, ["oracle"])
    arms = Arms(
        mass_scale=np.array([1.0, 1.2]), damping_scale=np.ones(2), theta0=np.zeros(2),
        omega0=np.zeros(2), noise_seeds=np.zeros(2, dtype=np.int64),
        disturbances=((DisturbanceSpec(),),
                      (DisturbanceSpec(kind="sine", amplitude=1.5, omega=3.0),
                       DisturbanceSpec(kind="step", amplitude=-0.5))),
    )  # fmt: skip
    truth = arms.params(models.nominal, single=False)
    law = factory.build("oracle", sc, models, truth=truth, arms=arms)
    K = sc.controller.oracle.K
    np.testing.assert_allclose(law.K, [K, K + 2.0 / truth.inertia[1]])
    # The rule: K_eff >= sup |tau_dist| / I + K, the nominal margin.
    assert sliding_gain(3.0, 2.0, 0.5) == 7.0
    # Without a disturbance the oracle is the nominal design, K unchanged.
    assert factory.build("oracle", sc, models).K == K


def test_the_payload_family_draws_its_own_payload_and_leaves_the_other_draws_alone():
    from arm_control.experiments import episodes as ep
    from arm_control.scenario import spec

    sc = spec.load()
    n, seed = 40, 7
    # The documented layout: one row of six uniforms per episode, the same in every family.
    u = np.random.default_rng(seed).random((n, 6))

    def between(col, lo_hi):
        return lo_hi[0] + (lo_hi[1] - lo_hi[0]) * u[:, col]

    for fam, drawn in ep.FAMILIES.items():
        e = ep.draw(sc, n, seed, fam)
        want = {
            "mass_scale": between(0, ep.MASS_SCALE) if "mass_scale" in drawn else np.ones(n),
            "damping_scale": between(1, ep.DAMPING_SCALE)
            if "damping_scale" in drawn else np.ones(n),
            "theta0": sc.initial.theta + between(2, (-ep.THETA_OFFSET, ep.THETA_OFFSET)),
            "dist_amplitude": between(3, ep.DIST_AMPLITUDE)
            if "dist_amplitude" in drawn else np.zeros(n),
            "dist_omega": between(4, ep.DIST_OMEGA) if "dist_omega" in drawn else np.ones(n),
            "noise_seed": (u[:, 5] * 2.0**53).astype(np.int64),
        }  # fmt: skip
        for k, v in want.items():
            np.testing.assert_array_equal(getattr(e, k), v, err_msg=f"{fam}.{k}")
        if fam != "payload":
            assert (e.payload_scale == 1.0).all(), fam
    pay = ep.draw(sc, n, seed, "payload")
    assert set(ep.distribution("payload")) == {"theta0_offset", "payload_scale"}
    lo, hi = ep.PAYLOAD_SCALE
    assert ((pay.payload_scale >= lo) & (pay.payload_scale <= hi)).all()
    assert len(set(pay.payload_scale.tolist())) == n
    # Episode i's payload depends on the seed and i alone.
    np.testing.assert_array_equal(ep.draw(sc, 5, seed, "payload").payload_scale,
                                  pay.payload_scale[:5])  # fmt: skip
    assert not np.array_equal(ep.draw(sc, 5, seed + 1, "payload").payload_scale,
                              pay.payload_scale[:5])  # fmt: skip
    arms = pay.arms(sc)
    assert arms.payload_scale is not None
    np.testing.assert_array_equal(arms.payload_scale, sc.payload.mass_scale * pay.payload_scale)
    assert pay.params(3)["payload_scale"] == float(pay.payload_scale[3])
    assert "payload scale U[0.8, 1.2]" in ep.describe("payload")
    # The report heads the payload table with it (from the JSON's episode_distributions).
    from arm_control.outputs.report import describe_keys

    head = describe_keys(ep.distribution("payload"), ep.describe, "payload")
    assert (
        head
        == "theta0 offset U[-0.3, 0.3] rad, payload scale U[0.8, 1.2] x the scenario's payload mass"
    )


def test_an_episode_record_carries_its_payload_and_nothing_made_up():
    from arm_control.errors import OptionError
    from arm_control.experiments import episodes as ep
    from arm_control.experiments import records
    from arm_control.scenario import spec

    sc = spec.load()
    eps = ep.draw(sc, 3, 0, "payload")
    schema = records.params_schema()
    good = eps.params(1)
    assert schema.problem(good) is None
    assert "lacks payload_scale" in schema.problem({k: v for k, v in good.items()
                                                   if k != "payload_scale"})  # fmt: skip
    assert "payload_mass" in schema.problem({**good, "payload_mass": 1.0})
    assert "payload_scale" in schema.problem({**good, "payload_scale": "heavy"})
    # A record of another payload draw is another run's.
    with pytest.raises(OptionError, match="params.payload_scale"):
        records.check_identity({"params": {**good, "payload_scale": 1.0}}, {"params": good}, "f:1")


def test_the_payload_familys_bound_is_solved_on_each_episodes_own_payload():
    import dataclasses

    from arm_control.experiments import episodes as ep
    from arm_control.optimal import bound
    from arm_control.scenario import spec

    sc = spec.load().replace(run={"duration": 1.0}, payload={"mass_scale": 1.3, "time": 0.3})
    eps = ep.draw(sc, 4, 0, "payload")
    for b in range(4):
        prob = bound.episode_problem(sc, eps, b, grid_dt=0.02)
        assert prob.payload_scale == 1.3 * float(eps.payload_scale[b])
        assert prob.payload_time == 0.3
    # Other families keep the scenario's payload, and so their cached bounds' keys.
    nom = ep.draw(sc, 4, 0, "nominal")
    assert (
        bound.episode_problem(sc, nom, 0, 0.02).key()
        == dataclasses.replace(bound.episode_problem(sc, eps, 0, 0.02), payload_scale=1.3).key()
    )
    # On the same theta0, a heavier payload is a larger limit.
    first = eps.subset([0])
    light = dataclasses.replace(first, payload_scale=np.array([0.8]))
    heavy = dataclasses.replace(first, payload_scale=np.array([1.2]))
    lo = bound.bound_summary(bound.episode_problem(sc, light, 0, 0.02))
    hi = bound.bound_summary(bound.episode_problem(sc, heavy, 0, 0.02))
    assert lo["status"] == hi["status"] == "ok"
    assert hi["iae"] > lo["iae"] * 1.01


def test_a_record_key_leaves_out_a_payload_factor_of_one_and_keeps_any_other():
    # Records cached before the payload was drawn stay valid: a factor of 1 runs the
    # scenario's own payload, so its key is the key of the same episode without the field.
    from arm_control.experiments import episodes as ep
    from arm_control.experiments.factory import Models
    from arm_control.scenario import spec

    sc = spec.load()
    models = Models(nominal=sc.arm.nominal, gain="physical", note="net")
    params = ep.draw(sc, 3, 0, "nominal").params(1)
    assert params["payload_scale"] == 1.0
    bare = {k: v for k, v in params.items() if k != "payload_scale"}
    assert st.record_key(sc, "mpc", models, params) == st.record_key(sc, "mpc", models, bare)
    heavier = {**params, "payload_scale": 1.1}
    assert st.record_key(sc, "mpc", models, heavier) != st.record_key(sc, "mpc", models, params)


@pytest.mark.slow
def test_the_no_de_readings_are_the_one_summary_of_their_seeds():
    from arm_control import scenario
    from arm_control.experiments import no_de

    sc = scenario.load().replace(run={"duration": 0.5})
    r = no_de.run(sc, 2, readings=("untrained",))["untrained"]
    iae = [x["iae"] for x in r["runs"]]
    assert r["n"] == 2 and r["diverged"] == sum(x["status"] != "ok" for x in r["runs"])
    assert r["iae_median"] == float(np.median(iae))
    # The median's interval is drawn with seed 7, as the committed rows were.
    assert r["iae_median_ci95"] == st.bootstrap_ci(iae, lambda x: np.median(x, axis=1), seed=7)


# -- no nan or inf reaches a table, JSON or claim (issue 24, #24) --------------------------


def _events(values, status=None, iae=0.1):
    """Records whose t_reach and t_settle are `values` (None: never)."""
    status = status or ["ok"] * len(values)
    return [
        {
            "episode": i,
            "status": s,
            "metrics": {"iae": iae, "t_reach": v, "t_settle": v, "max_abs_u": 11.0},
        }  # fmt: skip
        for i, (v, s) in enumerate(zip(values, status, strict=True))
    ]


def _strings(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _strings(v)
    elif isinstance(x, (list, tuple)):
        for v in x:
            yield from _strings(v)
    else:
        yield x


def _no_nan_or_inf(x):
    """Every number of x is finite and no text says nan or inf, and x is strict JSON."""
    import json
    import math
    import re

    from arm_control import jsontext

    for v in _strings(x):
        if isinstance(v, float):
            assert math.isfinite(v), x
        elif isinstance(v, str):
            assert not re.search(r"\b(nan|inf|infinity)\b", v, re.I), v
    json.loads(jsontext.dumps(x), parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))


TABLE = {"nominal": {"afsmc": {"status": "ok", "iae": 0.1, "t_reach": 0.29, "t_settle": None,
                               "max_abs_u": 11.0},
                     "oracle": {"status": "ok", "iae": 0.0, "t_reach": 0.1, "t_settle": 0.2,
                                "max_abs_u": 11.0}}}  # fmt: skip


@pytest.mark.parametrize(
    "values",
    [[None] * 5, [None, None, 0.2, 0.3], [0.2], [None], [0.1, 0.2, None]],
    ids=["no-episode-reaches", "half-never", "one-episode", "one-that-never", "one-never"],
)
def test_a_time_that_never_happened_is_never_with_its_count(values):
    # The claims table said "median inf s [nan, nan]".
    judged = claims_mod.claims(
        {"scenarios": TABLE}, records={"nominal": {"afsmc": _events(values)}}
    )
    _no_nan_or_inf(judged)
    times = [c["measured"] for c in judged["claims"] if "episodes started" in c["measured"]]
    assert len(times) == 2
    never = sum(v is None for v in values)
    for text in times:
        assert (f"{never} of {len(values)} never" in text) == bool(never)
        if 2 * never >= len(values):
            assert "median never" in text
    # A ratio to an IAE of 0 does not exist: left out with why, not a ZeroDivisionError.
    assert any("oracle on nominal is 0: no ratio" in n for n in judged["not_judged"])


@pytest.mark.parametrize(
    "records",
    [
        _events([None, None]),  # no episode reaches
        _events([0.2, 0.3], status=["diverged", "diverged"]),  # all diverge
        _events([0.2]),  # one episode
        _events([None], iae=1e308) + _events([None], iae=1e308),  # a mean past the floats
    ],
    ids=["none-reach", "all-diverge", "one", "overflow"],
)
def test_degenerate_episodes_give_no_nan_or_inf(records):
    from arm_control.outputs import report

    for i, r in enumerate(records):
        r["episode"] = i
    s = st.summary(records, seed=0, bound_iae=0.07)
    _no_nan_or_inf(s)
    assert s["t_reach_never"] == sum(
        r["metrics"]["t_reach"] is None for r in records if r["status"] == "ok"
    )
    zero_b = _events([0.1] * len(records), iae=0.0)
    p = st.paired(records, zero_b, seed=0)
    _no_nan_or_inf(p)
    bounds = [{"episode": r["episode"], "status": "ok", "iae": 0.0} for r in records]
    o = st.own_bound_summary(records, bounds, seed=0)
    _no_nan_or_inf(o)
    s["own_bound"] = o
    text = report.statistics_markdown({"nominal": {"afsmc": s}})
    _no_nan_or_inf(text)
    if s["t_reach_never"]:
        assert f"never ({s['t_reach_never']} of {s['n_finished']} never)" in text


def test_json_is_strict_and_maps_what_is_not_finite_to_null(tmp_path, capsys):
    import json
    import math

    from arm_control.cli import common

    data = {"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": np.float64("nan"),
            "e": np.array([1.0, np.inf])}  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        data["d"] = list(np.array([0.0, 1.0]) / 0.0)
    path = common.write_json(tmp_path / "x.json", data)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text, parse_constant=lambda c: pytest.fail(c))
    assert back == {"a": None, "b": [None, None, 1.5], "c": None, "d": [None, None],
                    "e": [1.0, None]}  # fmt: skip
    common.write_json(common.Path("-"), data)
    common.flush_stdout_json(__import__("sys").stdout)
    out = capsys.readouterr().out
    assert json.loads(out, parse_constant=lambda c: pytest.fail(c))["a"] is None


def test_a_table_cell_never_shows_nan_or_inf():
    import math

    from arm_control.cli import common

    assert common.cell(math.nan) == common.MISSING and common.cell(math.inf) == common.MISSING
    table = common.table("controller", ("iae", "t_reach", "t_settle"),
                         {"pd": [math.nan, None, math.inf]})  # fmt: skip
    assert "nan" not in table and "inf" not in table
    assert table.splitlines()[-1].split() == ["pd", common.MISSING, "never", "never"]


def test_the_reports_and_the_bound_line_never_print_nan_or_inf():
    import math

    from arm_control.cli import bound as bound_cli
    from arm_control.outputs import report

    for x in (math.nan, math.inf, -math.inf, None):
        assert report._num(x) == "-" and report._cell(x) == "-" and report._time(x) != "nan"
        assert bound_cli._num(x, ".6g") == "-"
    assert report._time(math.inf) == "never" and report._num(0.25) == "0.25"
