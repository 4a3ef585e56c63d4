"""The limit from many starts (`bound_n.Start`, `bound.solve(starts=...)`): the best is kept,
it is never worse than one start, and a start at a controller's torques ends at or below
that controller's IAE on the limit's own grid."""

from __future__ import annotations

import json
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
    assert [set(s) for s in d["starts"]] == [{"name", "iae", "status"}] * 2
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
