"""The limit from many starts (`bound_n.Start`, `bound.solve(starts=...)`): the best is kept,
it is never worse than one start, and a start at a controller's torques ends at or below
that controller's IAE on the limit's own grid."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arm_control.closed_loop.core import simulate
from arm_control.experiments import ladder
from arm_control.experiments import statistics as st
from arm_control.experiments.factory import Models, build
from arm_control.optimal import bound, bound_n
from arm_control.optimal import bound_n as bn
from arm_control.scenario import spec

ROOT = Path(__file__).resolve().parents[1]


def _short(name: str = "nominal", duration: float = 1.0):
    return ladder.variant(spec.load().replace(run={"duration": duration}), name)


def _controller_torques(sc, name: str, grid_dt: float) -> np.ndarray:
    models = Models(nominal=sc.arm.nominal, gain="physical", note="test")
    tr = simulate(sc, build(name, sc, models))
    assert tr.status == "ok"
    hold = round(grid_dt / sc.run.control_dt)
    u = bn.grid_torques(tr.u, hold, round(sc.run.duration / grid_dt))
    assert u is not None and u.shape == (round(sc.run.duration / grid_dt), 1)
    return u


@pytest.mark.parametrize("name", ["payload", "mismatch"])
def test_multi_start_is_never_worse_than_the_reference_start_alone(name):
    sc = _short(name)
    problem = bound.problem_of(sc, 0.02)
    one = bound.solve(problem)
    many = bound.solve(problem, starts=["reference", "bang-bang"])
    assert one.status == many.status == "ok"
    assert many.iae <= one.iae
    names = [s["name"] for s in many.starts]
    assert sorted(names) == ["bang-bang", "reference"]
    # The best first, and it is the one kept.
    assert many.starts[0]["iae"] == pytest.approx(many.iae, rel=1e-12)
    assert all(s["iae"] >= many.starts[0]["iae"] for s in many.starts if s["success"])


@pytest.mark.parametrize("controller", ["pd", "smc"])
def test_a_start_at_a_controllers_torques_ends_at_or_below_its_iae_on_the_grid(controller):
    sc = _short("mismatch")
    grid = 0.02
    problem = bound.problem_of(sc, grid)
    u = _controller_torques(sc, controller, grid)
    own = bound.rollout(problem, u.reshape(-1))["iae"]
    r = bound.solve(problem, starts=[bound_n.Start(controller, u)])
    assert r.status == "ok" and r.starts[0]["name"] == controller
    assert r.iae <= own
    # And the default starts plus the controller's: still at most its IAE.
    summary = bound.bound_summary(problem, {controller: u})
    assert summary["iae"] <= own
    assert {s["name"] for s in summary["starts"]} == {"reference", "bang-bang", controller}
    assert 1 <= summary["starts_agree"] <= summary["starts_n"] == 3
    assert summary["starts_worst_iae"] >= summary["iae"]
    # The controller's torques are part of the cache key: other torques, another entry.
    assert summary["key"] == bound.summary_key(problem, {controller: u})
    assert summary["key"] != bound.summary_key(problem, {controller: u * 0.5})
    assert summary["key"] != bound.summary_key(problem)


def test_own_bounds_start_at_the_controllers_torques_of_their_episode():
    sc = _short("mismatch", 0.6)
    models = Models(nominal=sc.arm.nominal, gain="physical", note="test")
    got: dict[int, np.ndarray] = {}
    st.episode_records(sc, "pd", models, 2, seed=3, torques=got, grid_dt=0.02)
    assert sorted(got) == [0, 1] and got[0].shape == (30, 1)
    bounds = st.own_bounds(
        sc, 2, seed=3, grid_dt=0.02, torques={i: {"pd": u} for i, u in got.items()}
    )
    for b in bounds:
        assert b["status"] == "ok"
        assert {s["name"] for s in b["starts"]} == {"reference", "bang-bang", "pd"}
        problem = bound.episode_problem(sc, st.draw(sc, 2, 3), b["episode"], 0.02)
        assert b["iae"] <= bound.rollout(problem, got[b["episode"]].reshape(-1))["iae"]


def test_two_link_multi_start_keeps_the_best_and_lists_every_start():
    sc = spec.load(ROOT / "scripts" / "scenarios" / "two_link.toml").replace(run={"duration": 0.3})
    one = bn.of_scenario(sc, 0.01, warm_start=False)
    many = bn.of_scenario(sc, 0.01)
    d = many.to_dict()
    assert d["status"] == "ok" and [s["name"] for s in d["starts"]][0] in ("reference", "bang-bang")
    assert {s["name"] for s in d["starts"]} == {"reference", "bang-bang"}
    assert d["iae"] == pytest.approx(d["starts"][0]["iae"], rel=1e-12)
    assert d["iae"] <= one.to_dict()["iae"] * (1 + 1e-6)
    assert d["replay_iae"] == pytest.approx(d["iae"], rel=1e-6)


def test_cli_bound_json_lists_the_starts_best_first(tmp_path):
    out = tmp_path / "b.json"
    r = subprocess.run(
        [sys.executable, "-m", "arm_control", "bound", "--duration", "1", "--grid-dt", "0.02",
         "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert [set(s) for s in d["starts"]] == [{"name", "iae", "status", "iterations"}] * 2
    assert d["starts"][0]["iae"] == pytest.approx(d["iae"], rel=1e-12)
    assert d["starts"][0]["iae"] <= d["starts"][1]["iae"]
    assert d["starts_n"] == 2 and "starts (best first): " in r.stdout


def test_the_fold_keeps_the_single_hinges_figures():
    # The nominal limit of the shipped scenario, as published before the fold (0.0713359),
    # to 1e-9 relative: the same NLP, now bound_n's Transcription.
    sc = spec.load()
    r = bound.solve(bound.problem_of(sc))
    assert r.status == "ok" and r.iterations == 33
    assert r.iae == pytest.approx(0.07133588945982175, rel=1e-9)


def test_one_solver_serves_one_hinge_through_the_n_hinge_path():
    # The single hinge's MuJoCo arm through bound_n (the rigid-body transcription) and
    # through bound (the hinge's own): the same limit.
    sc = spec.load().replace(run={"duration": 2.0})
    one = bound.bound_of(sc)
    n = bn.of_scenario(sc)
    assert one.result.status == "ok" and n.result.success
    assert n.to_dict()["iae"] == pytest.approx(one.to_dict()["iae"], rel=1e-6)
    assert n.to_dict()["replay_iae"] == pytest.approx(one.to_dict()["replay_iae"], rel=1e-6)


def test_controllers_with_the_same_torques_are_one_start():
    u = np.ones((3, 1))
    starts = bn.controller_starts({"smc": u, "oracle": u.copy(), "pd": -u})
    assert [s.name for s in starts] == ["oracle+smc", "pd"]


class _Roll:
    """A stand-in transcription: a start's rolled-out IAE is the sum of its torques."""

    intervals, n_u, weight = 2, 1, 1.0

    def roll(self, x0, u, p):
        return None, np.asarray(u, dtype=float)


class _Memo:
    """A stand-in StartMemo: records each start's budget and returns the given outcomes."""

    def __init__(self, outcomes):
        self.outcomes, self.budgets = list(outcomes), []

    def solve(self, nlp, x0, p, lo, hi, u, nodes, budget=None):
        self.budgets.append(budget)
        iae, success, iterations = self.outcomes.pop(0)
        return bn.Solution(
            u=np.asarray(u), nodes=np.zeros((2, 3)), errors=np.zeros((1, 2)), iae=iae,
            objective=iae, status="Solve_Succeeded" if success else "x", success=success,
            iterations=iterations, solve_s=0.0,
        )  # fmt: skip


def _sweep(outcomes, starts):
    memo = _Memo(outcomes)
    runs = [(bn.Start(name, u), np.asarray(u, dtype=float), nodes) for name, u, nodes in starts]
    found = bn.solve_starts(memo, _Roll(), np.zeros(2), np.zeros((1, 2)), -10.0, 10.0, runs,
                            lambda: False)  # fmt: skip
    return memo.budgets, found


def test_later_starts_get_a_budget_from_the_first_starts_iterations(monkeypatch):
    monkeypatch.setattr(bn, "START_BUDGET_FACTOR", 3)
    monkeypatch.setattr(bn, "START_BUDGET_MIN", 100)
    nodes = np.zeros((2, 3))
    # The first converged at 1.0 in 40 iterations: a budget of 120 for the later ones whose
    # own torques track worse than 1.0 (IAE 4 and 6 here) and for a start at given nodes.
    budgets, found = _sweep(
        [(1.0, True, 40), (1.0, True, 120), (1.0, True, 120), (2.0, True, 50)],
        [("reference", [0.0, 0.0], nodes), ("pd", [2.0, 2.0], None),
         ("bang-bang", [3.0, 3.0], None), ("nodes", [0.1, 0.1], nodes)],
    )  # fmt: skip
    assert budgets == [None, 120, 120, 120]
    assert [s.name for s, _ in found] == ["reference", "pd", "bang-bang", "nodes"]
    # Few iterations first: the floor.
    budgets, _ = _sweep([(1.0, True, 10), (1.0, True, 5)],
                        [("reference", [0.0, 0.0], nodes), ("pd", [2.0, 2.0], None)])  # fmt: skip
    assert budgets == [None, 100]


def test_a_start_that_already_beats_the_best_limit_runs_to_convergence():
    nodes = np.zeros((2, 3))
    # pd's own torques roll out to IAE 0.5, below the first start's optimum 1.0: no budget,
    # so the limit can end at or below pd's IAE. Then smc's own 0.6 is above the best (0.4
    # from pd's start): a budget again.
    budgets, _ = _sweep(
        [(1.0, True, 40), (0.4, True, 900), (0.4, True, 10)],
        [("reference", [0.0, 0.0], nodes), ("pd", [0.25, 0.25], None),
         ("smc", [0.3, 0.3], None)],
    )  # fmt: skip
    assert budgets == [None, None, 120]
    # Nothing converged yet: no budget, as nothing is known to be beaten.
    budgets, _ = _sweep([(math.inf, False, 3000), (2.0, True, 900)],
                        [("reference", [0.0, 0.0], nodes), ("pd", [5.0, 5.0], None)])  # fmt: skip
    assert budgets == [None, None]


def test_a_start_past_its_budget_is_stopped_and_listed_as_not_converged(monkeypatch):
    monkeypatch.setattr(bn, "START_BUDGET_FACTOR", 0)
    monkeypatch.setattr(bn, "START_BUDGET_MIN", 2)
    sc = _short("mismatch")
    problem = bound.problem_of(sc, 0.02)
    res = bound.solve(problem, starts=["reference", "bang-bang"])
    by_name = {s["name"]: s for s in res.starts}
    assert res.status == "ok" and by_name["reference"]["success"]
    assert by_name["bang-bang"]["status"] == bn.BUDGET_STATUS
    assert by_name["bang-bang"]["iterations"] == 2 and not by_name["bang-bang"]["success"]
    # The limit is the converged start's, and the stopped one is not counted as agreeing.
    assert res.iae == pytest.approx(by_name["reference"]["iae"], rel=1e-12)
    assert res.starts[0]["name"] == "reference"
    assert bn.agreement(res.starts)["starts_agree"] == 1
