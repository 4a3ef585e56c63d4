"""Each start of a limit is kept in the cache (`bound_n.StartMemo`): a start solved once is
read back, to the bit, and never solved again, by `bound` or by `compare` after it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from arm_control.optimal import bound
from arm_control.optimal import bound_n as bn
from arm_control.optimal.solves import Cache
from arm_control.resources import MODELS_DIR
from arm_control.scenario import spec

REFERENCE = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))


def _entries(folder: Path) -> list[Path]:
    return sorted((folder / "start").rglob("*.json")) if (folder / "start").exists() else []


def _same(a: bound.BoundResult, b: bound.BoundResult) -> None:
    """Two results of one problem are the same to the bit (bar the solve's own times)."""
    assert a.status == b.status and a.message == b.message and a.iterations == b.iterations
    assert np.array_equal(a.u, b.u) and np.array_equal(a.error, b.error)
    assert a.iae == b.iae and a.objective == b.objective
    assert [{k: v for k, v in s.items() if k != "cached"} for s in a.starts] == [
        {k: v for k, v in s.items() if k != "cached"} for s in b.starts
    ]


def test_a_single_hinge_limit_read_back_is_the_solved_one_to_the_bit(tmp_path):
    problem = bound.problem_of(spec.load().replace(run={"duration": 0.5}), 0.02)
    cache = Cache(tmp_path)
    solved = bound.solve(problem, starts=["reference", "bang-bang"], cache=cache)
    assert solved.status == "ok" and len(_entries(tmp_path)) == 2
    assert [s["cached"] for s in solved.starts] == [False, False]
    again = bound.solve(problem, starts=["reference", "bang-bang"], cache=cache)
    assert [s["cached"] for s in again.starts] == [True, True]
    _same(solved, again)
    # And the cache changes nothing: the same as a solve without one.
    _same(solved, bound.solve(problem, starts=["reference", "bang-bang"]))
    # Another start (a controller's torques) is a new entry; the two kept are read back.
    other = bn.Start("held", np.full(problem.intervals, 0.5))
    three = bound.solve(problem, starts=["reference", "bang-bang", other], cache=cache)
    assert sorted(s["cached"] for s in three.starts) == [False, True, True]
    assert len(_entries(tmp_path)) == 3 and three.iae <= solved.iae
    # Other IPOPT options are another NLP: nothing is read back.
    loose = bound.solve(problem, starts=["reference"], tol=1e-6, cache=cache)
    assert [s["cached"] for s in loose.starts] == [False]


def test_another_arm_is_another_key():
    sc = spec.load().replace(run={"duration": 0.5})
    heavy = sc.replace(plant={"mass_scale": 1.5})
    memo = [bn.StartMemo(None, bn.digest("one hinge", bound.problem_of(s, 0.02).key()))
            for s in (sc, heavy)]  # fmt: skip
    x0, p = np.zeros(2), np.zeros((3, 25))
    lo, hi, u0 = np.full(1, -1.0), np.full(1, 1.0), np.zeros((25, 1))
    assert memo[0].key(x0, p, lo, hi, u0, None) != memo[1].key(x0, p, lo, hi, u0, None)
    # The start's own numbers are in the key, to the bit.
    u1 = u0.copy()
    u1[3, 0] = np.nextafter(0.0, 1.0)
    assert memo[0].key(x0, p, lo, hi, u0, None) != memo[0].key(x0, p, lo, hi, u1, None)


@pytest.mark.parametrize("damage", ["garbage", "short", "off-bounds"])
def test_a_damaged_start_entry_is_solved_again_not_trusted(tmp_path, damage):
    problem = bound.problem_of(spec.load().replace(run={"duration": 0.5}), 0.02)
    cache = Cache(tmp_path)
    solved = bound.solve(problem, starts=["reference"], cache=cache)
    (entry,) = _entries(tmp_path)
    d = json.loads(entry.read_text())
    if damage == "garbage":
        d["u"] = "not base64 !"
    elif damage == "short":
        d["u"] = d["u"][: len(d["u"]) // 2]
    else:  # torques past the motor's limit, as no solve of this problem gives
        d["u"] = __import__("base64").b64encode(np.full(problem.intervals, 1e3).tobytes()).decode()
    entry.write_text(json.dumps(d))
    again = bound.solve(problem, starts=["reference"], cache=cache)
    assert [s["cached"] for s in again.starts] == [False]
    _same(solved, again)
    assert json.loads(entry.read_text())["u"] != d["u"]  # stored whole again


class _Cut:
    """A transcription stand-in whose solve a signal cut short."""

    intervals, n_u, weight = 2, 1, 0.01

    status = "User_Requested_Stop"

    def solve(self, x0, p, lo, hi, u0, nodes, budget=None):
        return bn.Solution(u=np.zeros((2, 1)), nodes=np.zeros((2, 3)), errors=np.zeros((1, 2)),
                           iae=0.0, objective=0.0, status=self.status, success=False,
                           iterations=3 if budget is None else budget, solve_s=0.1)  # fmt: skip

    def roll(self, x0, u, p):
        return np.zeros((2, 3)), np.zeros((1, 2))


def test_a_solve_a_signal_cut_short_is_not_kept(tmp_path):
    memo = bn.StartMemo(Cache(tmp_path), "base")
    sol = memo.solve(_Cut(), np.zeros(2), np.zeros((1, 2)), -1.0, 1.0, np.zeros((2, 1)), None)
    assert sol.status == "User_Requested_Stop" and memo.solved == 1
    assert _entries(tmp_path) == []


def test_a_solve_stopped_at_its_budget_is_kept_under_that_budget_only(tmp_path):
    # Stopped at a budget is an outcome of that budget, the same every time: kept, and read
    # back for the same budget; another budget (or none) is another solve.
    nlp = _Cut()
    nlp.status = bn.BUDGET_STATUS
    args = (np.zeros(2), np.zeros((1, 2)), -1.0, 1.0, np.zeros((2, 1)), None)
    memo = bn.StartMemo(Cache(tmp_path), "base")
    first = memo.solve(nlp, *args, 5)
    assert first.status == bn.BUDGET_STATUS and len(_entries(tmp_path)) == 1
    again = memo.solve(nlp, *args, 5)
    assert again.cached and again.status == bn.BUDGET_STATUS and again.iterations == 5
    memo.solve(nlp, *args, 7)
    memo.solve(nlp, *args)
    assert memo.hits == 1 and memo.solved == 3 and len(_entries(tmp_path)) == 3


def test_a_two_link_limit_read_back_is_the_solved_one_to_the_bit(tmp_path):
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml"))
    kw = dict(horizon=0.2, control_dt=0.01, q0=(np.pi / 20, 0.0))
    starts = [bn.Start("zero", np.zeros((20, 2))), bn.Start("held", np.full((20, 2), 0.5))]
    cache = Cache(tmp_path)
    a = bn.solve(model, REFERENCE, starts=starts, cache=cache, **kw)
    b = bn.solve(model, REFERENCE, starts=starts, cache=cache, **kw)
    assert a.success and [s["cached"] for s in a.starts] == [False, False]
    assert [s["cached"] for s in b.starts] == [True, True]
    assert a.iae == b.iae and np.array_equal(a.u, b.u) and a.status == b.status
    assert np.array_equal(a.iae_per_joint, b.iae_per_joint) and a.iterations == b.iterations
    assert b.solve_s == 0.0 and len(_entries(tmp_path)) == 2
    # A heavier arm (another model) reads nothing back.
    heavy = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml"))
    heavy.body_mass[:] *= 1.2
    c = bn.solve(heavy, REFERENCE, starts=starts, cache=cache, **kw)
    assert [s["cached"] for s in c.starts] == [False, False] and c.iae != a.iae


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "arm_control", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


@pytest.mark.slow
def test_compare_after_bound_solves_only_its_controllers_starts(tmp_path):
    """`bound` keeps its two starts; `compare` then reads them back and solves only the
    controllers' (one here); a second `bound` reads everything and gives the same limit."""
    cache = tmp_path / "cache"
    one = _cli("bound", "--duration", "1", "--cache", str(cache), "--json", "b.json", cwd=tmp_path)
    assert one.returncode == 0, one.stderr
    assert "0 of 2 read from the cache" in one.stdout
    assert len(_entries(cache)) == 2
    cmp = _cli("compare", "--duration", "1", "--scenarios", "nominal", "--controllers", "pd",
               "--cache", str(cache), "--no-rrd", "--quiet", "--out-dir", "o", "--json", "c.json",
               cwd=tmp_path)  # fmt: skip
    assert cmp.returncode == 0, cmp.stderr
    assert len(_entries(cache)) == 3  # pd's start, the only one solved
    b = json.loads((tmp_path / "b.json").read_text())
    c = json.loads((tmp_path / "c.json").read_text())["bound"]["nominal"]
    assert {s["name"] for s in c["starts"]} == {"reference", "bang-bang", "pd"}
    by_name = {s["name"]: s["iae"] for s in c["starts"]}
    assert all(by_name[s["name"]] == s["iae"] for s in b["starts"])  # read back, to the bit
    assert c["iae"] <= b["iae"]
    two = _cli("bound", "--duration", "1", "--cache", str(cache), "--json", "b2.json", cwd=tmp_path)
    assert "2 of 2 read from the cache" in two.stdout
    b2 = json.loads((tmp_path / "b2.json").read_text())
    assert {k: v for k, v in b2.items() if k != "solve_s"} == {
        k: v for k, v in b.items() if k != "solve_s"
    }
    # --no-cache keeps nothing.
    none = _cli("bound", "--duration", "1", "--no-cache", cwd=tmp_path)
    assert none.returncode == 0 and "0 of 2 read from the cache" in none.stdout
    assert len(_entries(cache)) == 3
