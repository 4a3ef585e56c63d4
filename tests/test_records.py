"""Resume files read back (`experiments.records`): a size cap checked before reading, one-line
refusals of what a checkpoint is not, and records checked against what physics allows
(issue 24, class B)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from cli_contract import check_error

from arm_control.cli import main as cli
from arm_control.experiments import records

CMP = ["compare", "--scenarios", "nominal", "--controllers", "pd,smc", "--episodes", "4",
       "--no-bound", "--duration", "0.2", "--quiet", "--no-rrd"]  # fmt: skip
SWEEP = ["sweep", "--n", "4", "--chunk", "2", "--duration", "0.2", "--controller", "pd",
         "--quiet"]  # fmt: skip


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> bytes:
    """The checkpoint of a finished statistics comparison."""
    root = tmp_path_factory.mktemp("ckpt")
    assert cli.main([*CMP, "--out-dir", str(root / "out")]) == 0
    return (root / "out" / "episodes.jsonl").read_bytes()


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> bytes:
    """The results file of a finished sweep."""
    root = tmp_path_factory.mktemp("sweep")
    assert cli.main([*SWEEP, "--out", str(root / "s.jsonl")]) == 0
    return (root / "s.jsonl").read_bytes()


def _resume_compare(capsys, tmp_path: Path, body: bytes | None) -> tuple[int, str]:
    partial = tmp_path / "out.partial"
    partial.mkdir(exist_ok=True)
    if body is not None:
        (partial / "episodes.jsonl").write_bytes(body)
    code, _, err = _main(capsys, *CMP, "--out-dir", str(tmp_path / "out"), "--resume")
    return code, err


def _resume_sweep(capsys, tmp_path: Path, body: bytes) -> tuple[int, str]:
    (tmp_path / "s.jsonl").write_bytes(body)
    code, _, err = _main(capsys, *SWEEP, "--out", str(tmp_path / "s.jsonl"), "--resume")
    return code, err


# ---------------------------------------------------------------------------------------
# Defect 6: a size cap, checked with stat before reading, stated in the message.


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_a_resume_file_past_its_cap_is_refused_unread(
    tmp_path, capsys, checkpoint, results, command
):
    body = checkpoint if command == "compare" else results
    path = tmp_path / ("out.partial/episodes.jsonl" if command == "compare" else "s.jsonl")
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(body)
    # A 1 GB tail without a newline, as a torn last line: sparse, so it costs no disk. It
    # used to be read whole (1.16 GB of memory) and the resume exited 0.
    with open(path, "r+b") as f:
        f.truncate(1 << 30)
    if command == "compare":
        code, _, err = _main(capsys, *CMP, "--out-dir", str(tmp_path / "out"), "--resume")
        most = 4 * 2
    else:
        code, _, err = _main(capsys, *SWEEP, "--out", str(path), "--resume")
        most = 4
    line = check_error(code, err, command)
    cap = (most + 1) * records.MAX_LINE_BYTES
    assert code == 2 and f"{1 << 30} bytes, more than the {cap} bytes" in line, line
    assert f"of {most} records" in line and "not read" in line, line
    assert path.stat().st_size == 1 << 30


def test_a_line_past_its_cap_is_refused_naming_it(tmp_path, capsys, checkpoint):
    lines = checkpoint.splitlines(keepends=True)
    rec = json.loads(lines[2])
    rec["padding"] = "x" * records.MAX_LINE_BYTES
    body = b"".join([*lines[:2], json.dumps(rec).encode() + b"\n"])
    code, err = _resume_compare(capsys, tmp_path, body)
    line = check_error(code, err, "compare")
    assert code == 2 and "line 3" in line and "bytes a line may have" in line, line


@pytest.mark.parametrize("toml", ["paper.toml", "seven_link.toml"])
def test_a_line_holds_ten_of_the_largest_records(toml):
    """MAX_LINE_BYTES is stated as ten times the largest record: a sweep's record (the
    longer kind) of a seven-hinge arm, every number at full length (measured 1284 bytes;
    916 on one hinge)."""
    from arm_control.closed_loop.metrics import METRIC_KEYS
    from arm_control.experiments import statistics
    from arm_control.scenario import spec

    sc = spec.load(Path(__file__).resolve().parents[1] / "scripts" / "scenarios" / toml)
    long = 1.2345678901234567e-05
    rec = {
        "type": "episode", "scenario": "disturbance", "controller": "afsmc_coupled",
        "episode": 9_999_999, "status": "diverged", "metrics": dict.fromkeys(METRIC_KEYS, long),
        "scenario_hash": "0" * 16, "seed": 2**62, "params": statistics.draw(sc, 2, 0).params(1),
        "t_diverged": long, "reason": "command not finite or beyond 1e10 in actuator units",
    }  # fmt: skip
    assert 10 * len(json.dumps(rec)) <= records.MAX_LINE_BYTES


# ---------------------------------------------------------------------------------------
# Defect 7: what a checkpoint is not is said in one line, by what it is.


@pytest.mark.parametrize("depth", [20, 5000])
@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_a_deeply_nested_line_is_refused_in_one_line(
    tmp_path, capsys, checkpoint, results, command, depth
):
    body = checkpoint if command == "compare" else results
    lines = body.splitlines(keepends=True)
    lines[2] = b"[" * depth + b"]" * depth + b"\n"
    body = b"".join(lines)
    if command == "compare":
        code, err = _resume_compare(capsys, tmp_path, body)
    else:
        code, err = _resume_sweep(capsys, tmp_path, body)
    line = check_error(code, err, command)
    assert code == 2 and "line 3" in line and "nested more than 8 levels" in line, line


@pytest.mark.parametrize("case", ["folder", "dev-zero", "fifo", "dangling"])
def test_a_checkpoint_that_is_not_a_file_is_called_what_it_is(tmp_path, capsys, case):
    path = tmp_path / "out.partial" / "episodes.jsonl"
    path.parent.mkdir()
    if case == "folder":
        path.mkdir()
        needle = "is a folder, not a comparison checkpoint"
    elif case == "dev-zero":
        path.symlink_to("/dev/zero")
        needle = "is a device or socket"
    elif case == "fifo":
        os.mkfifo(path)
        needle = "is a named pipe"
    else:
        path.symlink_to(tmp_path / "gone.jsonl")
        needle = "which does not exist"
    code, err = _resume_compare(capsys, tmp_path, None)
    line = check_error(code, err, "compare")
    assert code == 2 and needle in line and "does not exist; nothing" not in line, line


# The class: every other file the package parses refuses a deeply nested document in one
# line too (it gave "unexpected RecursionError").


def test_a_deeply_nested_scenario_is_refused_in_one_line(tmp_path, capsys):
    (tmp_path / "s.toml").write_text("[run]\nduration = 0.1\nx = " + "[" * 5000 + "]" * 5000)
    code, _, err = _main(capsys, "simulate", "--scenario", str(tmp_path / "s.toml"))
    line = check_error(code, err, "simulate")
    assert code == 2 and "nested too deeply" in line, line


def test_weights_whose_metadata_nests_deeply_are_refused_in_one_line(tmp_path, capsys):
    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    from arm_control.identification import weights
    from arm_control.resources import MODELS_DIR

    shipped = MODELS_DIR / "paper_weights.safetensors"
    with safe_open(str(shipped), "np") as f:
        meta = dict(f.metadata())
    meta[weights.METADATA_KEY] = "[" * 5000 + "]" * 5000
    save_file(load_file(shipped), str(tmp_path / "w.safetensors"), metadata=meta)
    code, _, err = _main(capsys, "simulate", "--controller", "afsmc", "--duration", "0.1",
                         "--weights", str(tmp_path / "w.safetensors"))  # fmt: skip
    line = check_error(code, err, "simulate")
    assert code == 2 and "nested too deeply" in line, line


def test_a_deeply_nested_cache_entry_is_a_miss(tmp_path):
    from arm_control.optimal.solves import Cache

    cache = Cache(tmp_path)
    cache.put("bound", "ab" * 8, {"iae": 1.0})
    assert cache.get("bound", "ab" * 8) == {"iae": 1.0}
    path = next(tmp_path.rglob("*.json"))
    path.write_text("[" * 5000 + "]" * 5000)
    assert cache.get("bound", "ab" * 8) is None


# ---------------------------------------------------------------------------------------
# Defect 8: each record is checked against what physics allows, not only its ranges.

CMP_BOUND = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--episodes", "2",
             "--duration", "0.3", "--grid-dt", "0.02", "--workers", "1", "--quiet",
             "--no-rrd"]  # fmt: skip


@pytest.fixture(scope="module")
def bound_checkpoint(tmp_path_factory) -> bytes:
    """The checkpoint of a comparison with each episode's own bound."""
    root = tmp_path_factory.mktemp("bound")
    assert cli.main([*CMP_BOUND, "--out-dir", str(root / "out")]) == 0
    return (root / "out" / "episodes.jsonl").read_bytes()


def _edit(body: bytes, line: int, **changes: object) -> bytes:
    """Line `line` (1-based) with keys set: "a.b" for rec[a][b]."""
    lines = body.splitlines(keepends=True)
    rec = json.loads(lines[line - 1])
    for key, value in changes.items():
        d = rec
        *outer, last = key.split(".")
        for k in outer:
            d = d[k]
        d[last] = value
    lines[line - 1] = json.dumps(rec).encode() + b"\n"
    return b"".join(lines)


#: (edits, what the refusal says): each a value within its range that no run can have.
EPISODE_EDITS = [
    ({"metrics.max_abs_u": 1e6}, "max_abs_u 1000000.0 is more than 11"),
    ({"metrics.iae": 1e308}, "iae 1e+308 is more than"),
    ({"metrics.ise": 1e300}, "ise 1e+300 is more than"),
    ({"metrics.control_tv": 1e9}, "control_tv 1000000000.0 is more than"),
    ({"metrics.itae": 1.0, "metrics.iae": 0.5}, "itae 1.0 is more than duration x iae"),
    ({"metrics.t_reach": 0.15, "metrics.t_settle": 0.1}, "t_settle 0.1 is before t_reach"),
    ({"metrics.t_reach": None, "metrics.t_settle": 0.1}, "t_settle 0.1 without a t_reach"),
    ({"metrics.iae": None}, "a finished (ok) episode without its iae"),
]
EPISODE_IDS = ["max_abs_u", "iae", "ise", "control_tv", "itae", "settle-before-reach",
               "settle-without-reach", "ok-without-iae"]  # fmt: skip
SWEEP_EDITS = [
    *EPISODE_EDITS,
    ({"t_diverged": 0.1}, "an ok episode with a t_diverged (0.1)"),
    ({"reason": "theta not finite"}, "an ok episode with a t_diverged (None) or reason"),
    ({"status": "diverged"}, "a diverged episode without its t_diverged and reason"),
    ({"status": "diverged", "t_diverged": 0.05, "reason": "theta not finite",
      "metrics.t_reach": 0.1}, "t_reach is after t_diverged 0.05"),
]  # fmt: skip
SWEEP_IDS = [*EPISODE_IDS, "t_diverged-on-ok", "reason-on-ok", "diverged-without-time",
             "reached-after-diverging"]  # fmt: skip


@pytest.mark.parametrize("edits, needle", EPISODE_EDITS, ids=EPISODE_IDS)
def test_compare_resume_refuses_an_episode_no_run_can_have(
    tmp_path, capsys, checkpoint, edits, needle
):
    body = _edit(checkpoint, 3, **edits)
    code, err = _resume_compare(capsys, tmp_path, body)
    line = check_error(code, err, "compare")
    assert code == 2 and "line 3" in line and needle in line, line
    assert (tmp_path / "out.partial" / "episodes.jsonl").read_bytes() == body


@pytest.mark.parametrize("edits, needle", SWEEP_EDITS, ids=SWEEP_IDS)
def test_sweep_resume_refuses_an_episode_no_run_can_have(tmp_path, capsys, results, edits, needle):
    body = _edit(results, 3, **edits)
    code, err = _resume_sweep(capsys, tmp_path, body)
    line = check_error(code, err, "sweep")
    assert code == 2 and "line 3" in line and needle in line, line
    assert (tmp_path / "s.jsonl").read_bytes() == body


BOUND_EDITS = [
    ({"iae": 1e308}, "iae 1e+308 is more than"),
    ({"iae": None}, "an ok bound without its iae"),
    ({"t_reach": None}, "a t_settle or t_leave without a t_reach"),
    ({"t_reach": 0.2, "t_settle": 0.1, "t_leave": None}, "t_settle 0.1 is before t_reach"),
    ({"t_leave": 0.1}, "t_leave 0.1 is not after t_reach"),
    ({"t_settle": 0.2}, "t_settle 0.2 is not after t_leave"),
]
BOUND_IDS = ["iae", "ok-without-iae", "leave-without-reach", "settle-before-reach",
             "leave-before-reach", "settle-before-leave"]  # fmt: skip


@pytest.mark.parametrize("edits, needle", BOUND_EDITS, ids=BOUND_IDS)
def test_compare_resume_refuses_a_bound_no_solve_gives(
    tmp_path, capsys, bound_checkpoint, edits, needle
):
    lines = [json.loads(x) for x in bound_checkpoint.splitlines()]
    # The bound that reached the band and left it again: every time field is there.
    n = next(k for k, r in enumerate(lines, 1) if r["type"] == "bound" and r["t_leave"])
    assert lines[n - 1]["t_reach"] < 0.2 < lines[n - 1]["t_leave"], lines[n - 1]
    body = _edit(bound_checkpoint, n, **edits)
    partial = tmp_path / "out.partial"
    partial.mkdir()
    (partial / "episodes.jsonl").write_bytes(body)
    code, _, err = _main(capsys, *CMP_BOUND, "--out-dir", str(tmp_path / "out"), "--resume")
    line = check_error(code, err, "compare")
    assert code == 2 and f"line {n}" in line and needle in line, line


def test_every_record_a_run_writes_is_within_what_physics_allows(
    checkpoint, results, bound_checkpoint
):
    """The bounds never refuse a real record (the three files above, whole)."""
    from arm_control import api
    from arm_control.experiments import ladder
    from arm_control.experiments.sweep import SweepSpec, check_records

    for body in (checkpoint, bound_checkpoint):
        base = api.load_scenario(None, duration=0.2 if body is checkpoint else 0.3)
        for r in (json.loads(x) for x in body.splitlines()[1:]):
            lim = records.Limits.of(ladder.variant(base, r["scenario"]))
            if r["type"] == "bound":
                records.check_bound(r, lim, "here")
            else:
                records.check_physics(r, lim, "here")
    sc = api.load_scenario(None, duration=0.2)
    sweep_spec = SweepSpec(scenario=sc, controllers=("pd",), n=4, seed=0, chunk=2)
    check_records([json.loads(x) for x in results.splitlines()[1:]], sweep_spec, Path("r"))


# The class: the solve cache is read back like a resume file. An entry that is a FIFO, too
# large, or holds a bound no solve gives is a miss (solved again), never a hang or a number
# taken on trust.


@pytest.mark.parametrize("damage", ["fifo", "huge", "iae", "times", "record-u"])
def test_a_damaged_cache_entry_is_solved_again(tmp_path, capsys, damage):
    cache = tmp_path / "cache"
    argv = [*CMP_BOUND, "--controllers", "pd,mpc", "--cache", str(cache)]
    assert cli.main([*argv, "--out-dir", str(tmp_path / "a")]) == 0
    want = json.loads((tmp_path / "a" / "metrics.json").read_text())
    kind = "record" if damage == "record-u" else "bound"
    entry = sorted((cache / kind).rglob("*.json"))[-1]
    value = json.loads(entry.read_text())
    orig = json.loads(entry.read_text())
    entry.unlink()
    if damage == "fifo":
        os.mkfifo(entry)
    elif damage == "huge":
        entry.write_text(json.dumps(value) + " " * (1 << 20))
    elif damage == "iae":
        entry.write_text(json.dumps({**value, "iae": 1e308}))
    elif damage == "times":
        entry.write_text(json.dumps({**value, "t_reach": 0.25, "t_settle": 0.1}))
    else:
        value["metrics"]["max_abs_u"] = 1e6
        entry.write_text(json.dumps(value))
    code, _, err = _main(capsys, *argv, "--out-dir", str(tmp_path / "b"))
    assert code == 0, err
    got = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert got["statistics"] == want["statistics"]

    def solved(d: dict) -> dict:  # the bounds' figures, without their solve times
        return {k: v for k, v in d.items() if "solve" not in k and "cpu" not in k}

    assert solved(got["own_bounds"]["nominal"]) == solved(want["own_bounds"]["nominal"])
    if damage == "fifo":
        assert entry.is_fifo()  # not the cache's own file: left alone
    else:  # solved again and stored whole
        got_entry = json.loads(entry.read_text())
        timing = ("solve_s", "cpu_s")
        assert {k: v for k, v in got_entry.items() if k not in timing} == {
            k: v for k, v in orig.items() if k not in timing
        }
