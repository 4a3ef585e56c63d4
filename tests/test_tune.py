"""`tune`: gains measured for the arm by DE against each episode's own limit."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from arms import random_arm, random_scenario

from arm_control import api
from arm_control.cli import main as cli
from arm_control.errors import OptionError
from arm_control.experiments import factory, ladder, statistics, tune
from arm_control.identification.network import untrained_estimator
from arm_control.resources import DEFAULT_SCENARIO, SCENARIOS_DIR
from arm_control.scenario import spec
from arm_control.scenario.arm import make_plant


def _short(path=None):
    sc = spec.load(path) if path else spec.load()
    return sc.replace(run={"duration": 1.0})


def _opts(**kw):
    base = dict(controller="pd", families=("nominal",), episodes=2, held_out=2, population=4,
                generations=1, grid_dt=0.05)  # fmt: skip
    return tune.TuneOptions(**(base | kw))


def test_tuning_never_ends_worse_on_its_training_episodes_and_is_judged_on_other_draws():
    sc = _short()
    models = factory.Models.load(sc, ["pd"])
    r = tune.tune(sc, _opts(), models)
    # The scenario's own gains are a member of the first population: DE keeps the best.
    assert r.train_after.fitness <= r.train_before.fitness
    assert r.before == {"kp": (60.0,), "kd": (10.0,)}
    assert set(r.after) == {"kp", "kd"} and all(len(v) == 1 for v in r.after.values())
    lo, hi = tune._box(sc, "pd")
    assert np.all(tune._encode(r.after, "pd") >= lo - 1e-12)
    assert np.all(tune._encode(r.after, "pd") <= hi + 1e-12)
    # The held-out episodes are other draws than the training ones.
    a = [statistics.draw(sc, 2, 0).params(b) for b in range(2)]
    b = [statistics.draw(sc, 2, 1).params(b) for b in range(2)]
    assert a != b
    assert r.held_out_after.episodes == r.held_out_before.episodes == 2
    # The same seed gives the same gains, bit for bit.
    again = tune.tune(sc, _opts(), models)
    assert again.after == r.after and again.train_after == r.train_after


def test_des_first_member_is_the_scenarios_own_gains_exactly(monkeypatch):
    # Not 10^log10 of them, an ulp off: on a sensitive loop an ulp moves the score.
    sc = _short().replace(controller={"pd": {"kp": 61.7, "kd": 9.3}})
    seen = []

    def score(self, s, controller, models):
        seen.append((s.controller.pd.kp, s.controller.pd.kd))
        return tune.Score(1.0, 1.0, 2, 0)

    monkeypatch.setattr(tune.Episodes, "score", score)
    assert 10.0 ** np.log10(61.7) != 61.7  # the round trip this guards against
    r = tune.tune(sc, _opts(), factory.Models.load(sc, ["pd"]))
    assert seen[0] == (61.7, 9.3)
    # Every member scores the same, so the start stays the best: the gains come back as given.
    assert r.after == {"kp": (61.7,), "kd": (9.3,)}


def test_the_score_is_the_pooled_ratio_and_a_lost_episode_is_a_large_penalty(monkeypatch):
    sc = _short()
    models = factory.Models.load(sc, ["pd"])
    (eps,) = tune.Episodes.solve(sc, _opts(), [(2, 0)], tune.solves.Cache(None), 1)
    limits = eps.limits["nominal"]
    # The family's episodes: the draws of the scenario named after it.
    recs = statistics.episode_records(ladder.variant(sc, "nominal"), "pd", models, 2, 0)
    s = eps.score(sc, "pd", models)
    iae = [r["metrics"]["iae"] for r in recs]
    assert s.ratio == pytest.approx(sum(iae) / limits.sum(), rel=1e-12)
    assert s.fitness == s.ratio and s.diverged == 0
    lost = [dict(recs[0], status="diverged"), recs[1]]
    monkeypatch.setattr(statistics, "episode_records", lambda *a, **k: lost)
    s = eps.score(sc, "pd", models)
    assert s.diverged == 1 and s.ratio == pytest.approx(iae[1] / limits[1], rel=1e-12)
    want = (iae[1] + tune.DIVERGED_RATIO * limits[0]) / limits.sum()
    assert s.fitness == pytest.approx(want, rel=1e-12)
    assert s.shown() == f"{s.ratio:.4g} (1 of 2 lost)"
    # A run on a solver's fallback weighs as a lost one, and is told apart from it.
    failed = [dict(recs[0], status="failed"), recs[1]]
    monkeypatch.setattr(statistics, "episode_records", lambda *a, **k: failed)
    f = eps.score(sc, "pd", models)
    assert (f.diverged, f.failed, f.fitness) == (0, 1, s.fitness)
    assert f.shown() == f"{f.ratio:.4g} (0 of 2 lost, 1 failed)"


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"controller": "mpc"}, "has no tuned gains"),
        ({"families": ("sideways",)}, "unknown family 'sideways'"),
        ({"held_out_seed": 0}, "is the training seed"),
        ({"population": 2}, "--population"),
        ({"episodes": 0}, "--episodes"),
    ],
)
def test_options_out_of_range_are_refused_naming_the_option(kw, needle):
    with pytest.raises(OptionError, match=needle):
        _opts(**kw)


def _result(controller, after, n):
    score = tune.Score(1.5, 1.5, 4, 0)
    return tune.TuneResult(controller, {k: (1.0,) * n for k in after}, after, score, score,
                           score, tune.Score(1.25, 1.25, 4, 1), 3, "max_generations",
                           _opts(controller=controller))  # fmt: skip


def test_written_gains_load_back_and_every_other_line_stays(tmp_path):
    path = tmp_path / "paper.toml"
    text = DEFAULT_SCENARIO.read_text()  # its model resolves to the shipped models/
    path.write_text(text)
    tune.write_gains(path, _result("pd", {"kp": (123.5,), "kd": (7.25,)}, 1))
    sc = spec.load(path)
    assert (sc.controller.pd.kp, sc.controller.pd.kd) == (123.5, 7.25)
    new = path.read_text()
    assert "1.25 (1 of 4 lost) after" in new and "# N m / rad" in new
    # A tuned line's own comment stays in its column where the value leaves room.
    was = next(x for x in text.splitlines() if x.startswith("kd ="))
    now = next(x for x in new.splitlines() if x.startswith("kd ="))
    assert now.index("#") == was.index("#") and now.startswith("kd = 7.25 ")
    # Every line but the tuned keys and the comment is what it was.
    kept = [x for x in text.splitlines() if not x.startswith(("kp =", "kd ="))]
    assert [x for x in new.splitlines() if not x.startswith(("kp =", "kd =", "# tuned", "# held",
                                                             "# training"))] == kept  # fmt: skip
    # A second tuning replaces the first's comment rather than adding another.
    tune.write_gains(path, _result("pd", {"kp": (99.0,), "kd": (5.0,)}, 1))
    assert path.read_text().count(tune.MARK) == 1
    assert spec.load(path).controller.pd.kp == 99.0


def test_gains_per_joint_are_written_as_lists_of_n(tmp_path):
    src = SCENARIOS_DIR / "two_link.toml"
    path = tmp_path / "two_link.toml"
    path.write_text(src.read_text())
    tune.write_gains(path, _result("smc", {"c": (4.0, 9.5), "K": (30.0, 12.0)}, 2))
    sc = spec.load(path)
    assert tuple(sc.controller.smc.c) == (4.0, 9.5) and tuple(sc.controller.smc.K) == (30.0, 12.0)


def test_tune_refuses_to_write_into_the_shipped_scenario(capsys):
    code = cli.main(["tune", "--controller", "pd"])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "--no-write" in err


@pytest.mark.slow
def test_the_command_tunes_writes_and_reports(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(DEFAULT_SCENARIO.read_text().replace("duration = 10.0", "duration = 1.0"))
    j = tmp_path / "t.json"
    argv = ["tune", "--scenario", str(path), "--controller", "pd", "--families", "nominal",
            "--episodes", "2", "--held-out", "2", "--population", "4", "--generations", "1",
            "--grid-dt", "0.05", "--quiet", "--json", str(j), "--workers", "1"]  # fmt: skip
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "held-out" in out and "wrote the tuned gains" in out
    d = json.loads(j.read_text())
    sc = spec.load(path)
    assert (sc.controller.pd.kp,) == tuple(d["after"]["kp"])
    assert d["train_after"]["fitness"] <= d["train_before"]["fitness"]


def test_every_sets_limits_go_to_the_pool_at_once_and_match_each_set_alone(monkeypatch):
    # tune's training and held-out sets, every family: one pool of every limit, so that
    # one episode a family does not keep one core busy; each set's limits are its own.
    sc = _short()
    opts = _opts(families=("nominal", "disturbance"))
    alone = {
        (fam, seed): [
            b["iae"] for b in statistics.own_bounds(ladder.variant(sc, fam), 1, seed, grid_dt=0.05)
        ]
        for fam in opts.families
        for seed in (0, 1)
    }
    pools = []
    real = statistics.solves.run_tasks

    def counted(fn, tasks, **kw):
        pools.append(len(tasks))
        return real(fn, tasks, **kw)

    monkeypatch.setattr(statistics.solves, "run_tasks", counted)
    train, held = tune.Episodes.solve(sc, opts, [(1, 0), (1, 1)], tune.solves.Cache(None), 1)
    assert pools == [2 * len(opts.families)]
    for eps in (train, held):
        for fam in opts.families:
            assert list(eps.limits[fam]) == alone[(fam, eps.seed)], (fam, eps.seed)


def test_a_law_tuned_by_choice_tries_every_choice_and_keeps_the_best_on_training():
    # afsmc_plan: every choice of its receding plan's estimate and budget scored on the
    # training episodes (all in one pool); the best kept and judged on the held-out ones.
    sc = _short()
    models = factory.Models.load(sc, ["afsmc_plan"])
    opts = _opts(controller="afsmc_plan", families=("nominal", "disturbance"), episodes=1,
                 held_out=1, generations=0)  # fmt: skip
    r = tune.tune(sc, opts, models)
    own = {"disturbance": True, "disturbance_model": "sine", "max_iter": 60, "inner": "afsmc"}
    assert r.before == own
    # The scenario's own settings are no choice: they are tried first.
    assert [c for c, _ in r.choices] == [own, *tune.CHOICES["afsmc_plan"]]
    # Each choice's pooled score is the score of that choice alone.
    (train,) = tune.Episodes.solve(sc, opts, [(1, 0)], tune.solves.Cache(None), 1)
    alone = [train.score(tune.with_gains(sc, "afsmc_plan", c), "afsmc_plan", models)
             for c, _ in r.choices]  # fmt: skip
    assert [s for _, s in r.choices] == alone
    best = min(range(len(alone)), key=lambda i: (alone[i].fitness, i))
    assert r.after == r.choices[best][0] and r.train_after == alone[best]
    assert r.train_after.fitness <= r.train_before.fitness
    assert r.held_out_after.episodes == r.held_out_before.episodes == 2
    # Settings that are a choice are tried once, in their place.
    chosen = tune.CHOICES["afsmc_plan"][5]
    mine = tune.tune(tune.with_gains(sc, "afsmc_plan", chosen),
                     dataclasses.replace(opts, families=("nominal",)), models)  # fmt: skip
    assert [c for c, _ in mine.choices] == list(tune.CHOICES["afsmc_plan"])
    assert mine.before == chosen


def test_a_law_tuned_by_choice_runs_no_de_unless_asked():
    plan = tune.TuneOptions(controller="afsmc_plan")
    assert (plan.population, plan.generations) == (6, 0)
    assert (tune.TuneOptions(controller="afsmc").generations) == 10
    with pytest.raises(OptionError, match="--generations"):
        tune.TuneOptions(controller="afsmc", generations=0)


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["paper", "random two-link"])
def test_the_plans_inner_gains_by_de_start_from_the_choice_and_never_end_worse(arm, tmp_path):
    # After the choice, DE over the inner AFSMC's c, K and lambda_a per joint, with the
    # chosen setting's inner gains as a member: its training fitness is never worse than
    # the choice's, and the gains written load back as the plan's own.
    if arm == "paper":
        sc = _short()
        models = factory.Models.load(sc, ["afsmc_plan"])
    else:
        # A random arm nobody tuned for, on an untrained network of it.
        sc = api.load_scenario(str(random_scenario(random_arm(8, n=2), tmp_path, duration=0.6)))
        plant = make_plant(sc.replace(plant={"mass_scale": 1.0, "damping_scale": 1.0}))
        models = factory.Models(None, "physical", trained=untrained_estimator(sc, seed=3),
                                arm=plant)  # fmt: skip
    n = sc.arm.n_joints
    opts = _opts(controller="afsmc_plan", families=("nominal",), episodes=1, held_out=1,
                 population=4, generations=1, grid_dt=0.05 if arm == "paper" else None)  # fmt: skip
    r = tune.tune(sc, opts, models)
    chosen = min(r.choices, key=lambda x: x[1].fitness)
    inner = ("inner_c", "inner_K", "inner_lambda_a")
    assert r.after == {**chosen[0], "inner": "own", **{k: r.after[k] for k in inner}}
    assert all(len(r.after[k]) == n for k in inner)
    assert r.train_after.fitness <= chosen[1].fitness
    assert r.generations == 1 and "inner gains by DE 4 x 1 generations" in r.status
    # `before` gives the inner gains the scenario ran: its [controller.afsmc]'s here.
    assert r.before["inner_c"] == tune._per_joint(sc.controller.afsmc.c, n)
    path = tmp_path / "tuned.toml"
    path.write_text(Path(sc.path).read_text())
    tune.write_gains(path, r)
    plan = spec.load(path).controller.afsmc_plan
    assert plan.inner == "own"
    assert tune._per_joint(plan.inner_lambda_a, n) == r.after["inner_lambda_a"]
    assert "inner gains by DE 4 x 1 generations" in path.read_text()


def test_scores_of_several_settings_share_one_pool(monkeypatch):
    sc = _short()
    models = factory.Models.load(sc, ["afsmc_plan"])
    opts = _opts(controller="afsmc_plan", families=("nominal", "disturbance"), episodes=2)
    (train,) = tune.Episodes.solve(sc, opts, [(2, 0)], tune.solves.Cache(None), 1)
    pools = []
    real = statistics.solves.run_tasks

    def counted(fn, tasks, **kw):
        pools.append(len(tasks))
        return real(fn, tasks, **kw)

    monkeypatch.setattr(statistics.solves, "run_tasks", counted)
    settings = [tune.with_gains(sc, "afsmc_plan", c) for c in tune.CHOICES["afsmc_plan"][:3]]
    got = train.scores(settings, "afsmc_plan", models, workers=2)
    assert pools == [3 * 2 * 2]
    assert [s.episodes for s in got] == [4, 4, 4]


def test_chosen_settings_are_written_as_toml_values_and_load_back(tmp_path):
    path = tmp_path / "two_link.toml"
    path.write_text((SCENARIOS_DIR / "two_link.toml").read_text())
    after = {"disturbance": False, "disturbance_model": "v_fa", "max_iter": 200,
             "inner": "default"}  # fmt: skip
    score = tune.Score(1.5, 1.5, 4, 0)
    before = {"disturbance": True, "disturbance_model": "sine", "max_iter": 60, "inner": "afsmc"}
    result = tune.TuneResult("afsmc_plan", before, after, score, score, score, score, 0,
                             "every one of 8 choices tried",
                             _opts(controller="afsmc_plan"))  # fmt: skip
    tune.write_gains(path, result)
    plan = spec.load(path).controller.afsmc_plan
    assert (plan.disturbance, plan.disturbance_model, plan.max_iter) == (False, "v_fa", 200)
    assert plan.inner == "default"
    assert "every one of 8 choices tried." in path.read_text()


@pytest.mark.slow
@pytest.mark.parametrize("delay", [1.0, 4.0])
def test_ctrl_c_ends_the_plans_tune_within_2_s(tmp_path, delay):
    # 2 s runs from an empty cache: the limits take about a second here, then the nine
    # settings' plans in two workers; 1 s lands in the limits or the first runs, 4 s in
    # the runs.
    from cli_contract import check_ctrl_c_within_2_s

    argv = ["tune", "--controller", "afsmc_plan", "--duration", "2", "--no-write",
            "--families", "nominal,disturbance", "--episodes", "1", "--held-out", "1",
            "--workers", "2", "--quiet", "--cache", str(tmp_path / "cache")]  # fmt: skip
    check_ctrl_c_within_2_s(argv, tmp_path, delay)
