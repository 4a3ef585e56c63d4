"""Faults: SIGINT and SIGTERM at seeded random points of real runs, and one regression test
per defect of the command-line contract (see tests/cli_contract.py)."""

from __future__ import annotations

import contextlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from cli_contract import (
    SIGNAL_CODES,
    Child,
    check_error,
    check_file,
    check_folder,
    check_jsonl,
    leftovers,
    run_cli,
    snapshot,
)
from safetensors.numpy import save_file

from arm_control import files
from arm_control.cli import main as cli
from arm_control.closed_loop import engines
from arm_control.experiments import ladder
from arm_control.identification import weights
from arm_control.resources import MODELS_DIR

SIGNALS = (signal.SIGINT, signal.SIGTERM)
SHIPPED = MODELS_DIR / "paper_weights.safetensors"


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _delays(name: str, sig: int, k: int, hi: float) -> list[float]:
    """k seeded delays in [0, hi] s, spread over the range so that each run lands elsewhere."""
    rng = random.Random(f"{name}-{int(sig)}")
    return [hi * (i + rng.random()) / k for i in range(k)]


def _check_signalled(child: Child, code: int, sig: int) -> None:
    """Exit 0 (it finished first) or the signal's code, and no traceback."""
    assert code in (0, *SIGNAL_CODES[sig]), (code, child.stderr)
    assert "Traceback" not in child.stderr, child.stderr
    if code == SIGNAL_CODES[sig][0]:
        word = "interrupted;" if sig == signal.SIGINT else "terminated (SIGTERM);"
        assert word in child.stderr.splitlines()[-1], child.stderr


def _write_shipped_variant(path: Path, meta_change=None, tensors=None) -> None:  # type: ignore[no-untyped-def]
    """The shipped weights with some metadata entries or tensors replaced."""
    net, meta = weights.read(SHIPPED)
    blocks = {k: np.ascontiguousarray(v) for k, v in net.arch.split(net.params).items()}
    blocks.update(tensors or {})
    meta = json.loads(json.dumps(meta))
    for key, value in (meta_change or {}).items():
        node = meta
        *parents, last = key.split(".")
        for p in parents:
            node = node[p]
        node[last] = value
    save_file(
        blocks, str(path), metadata={"format": weights.FORMAT, "arm_control": json.dumps(meta)}
    )


# ---------------------------------------------------------------------------------------
# Signals at random points of real runs


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """Outputs of earlier complete runs, which the interrupted runs find in place."""
    root = tmp_path_factory.mktemp("earlier")
    here = Path.cwd()
    os.chdir(root)
    try:
        sim = ["simulate", "--controller", "pd", "--duration", "0.5", "--json", "sim/run.json",
               "--plot", "sim/run.png", "--rrd", "sim/run.rrd"]  # fmt: skip
        assert cli.main(sim) == 0
        ident = ["identify", "--generations", "3", "--population", "8", "--quiet",
                 "--out", "id/w.safetensors", "--json", "id/id.json"]  # fmt: skip
        assert cli.main(ident) == 0
        cmp = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
               "--duration", "0.5", "--quiet", "--out-dir", "cmp/cmp"]  # fmt: skip
        assert cli.main(cmp) == 0
        sweep = [*SWEEP, "--out", "sweep/full.jsonl"]
        assert cli.main(sweep) == 0
    finally:
        os.chdir(here)
    return root


SWEEP = ["sweep", "--n", "8", "--chunk", "2", "--duration", "2", "--controller", "pd,oracle",
         "--quiet"]  # fmt: skip


#: (duration s, outputs, the latest delay s): a long stepping that writes its JSON only
#: (the earlier plot and recording beside it are not outputs then, and must stay as they
#: were), and a short one whose writing takes most of the time.
SIMULATE_RUNS = [
    (200, ["--json", "run.json"], 3.0),
    (8, ["--json", "run.json", "--plot", "run.png", "--rrd", "run.rrd"], 4.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_simulate_signalled_keeps_or_replaces_whole_and_marks(tmp_path, earlier, sig):
    rng = random.Random(f"simulate-{int(sig)}")
    for i, (duration, outputs, hi) in enumerate(SIMULATE_RUNS):
        out = tmp_path / f"run{i}"
        shutil.copytree(earlier / "sim", out)
        before = snapshot(out)
        argv = ["simulate", "--controller", "pd", "--duration", str(duration), *outputs]
        child = Child(argv, out)
        child.wait_for(["scenario "])
        _sleep_or_end(child, rng.uniform(0, hi))
        child.signal(sig)
        code = child.finish()
        _check_signalled(child, code, sig)
        now = snapshot(out)
        for name, h in before.items():
            assert name in now, f"{name} was removed"
            if now[name] != h:
                assert name in outputs, f"{name} is no output of this run, and it changed"
                check_file(out / name)
        r = json.loads((out / "run.json").read_text())
        full_steps = duration * 1000
        if code == 0:
            assert r["status"] == "ok" and r["steps"] == full_steps
        elif now["run.json"] != before["run.json"]:
            # Cut while stepping: marked so; cut while writing: the run itself finished.
            # A Ctrl-C just after the last tick is "interrupted" with every step done.
            assert r["status"] in ("interrupted", "ok"), r["status"]
            assert r["steps"] == full_steps if r["status"] == "ok" else r["steps"] <= full_steps
        assert not leftovers(out), leftovers(out)


def _sleep_or_end(child: Child, delay: float) -> None:
    try:
        child.proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        pass


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_identify_signalled_with_force_keeps_or_replaces_the_weights_whole(tmp_path, earlier, sig):
    for i, delay in enumerate(_delays("identify", sig, 1, 3.0)):
        out = tmp_path / f"id{i}"
        shutil.copytree(earlier / "id", out)
        before = snapshot(out)
        argv = ["identify", "--generations", "400", "--population", "16", "--force",
                "--out", "w.safetensors", "--json", "id.json", "--plot", "id.png"]  # fmt: skip
        child = Child(argv, out)
        child.wait_for(["DE"])
        _sleep_or_end(child, delay)
        child.signal(sig)
        code = child.finish()
        _check_signalled(child, code, sig)
        now = snapshot(out)
        for name in before:
            assert name in now, f"{name} was removed"
        statuses = {}
        if now["w.safetensors"] != before["w.safetensors"]:
            _, meta = check_file(out / "w.safetensors")
            statuses["weights"] = meta["status"]
        if now["id.json"] != before["id.json"]:
            statuses["json"] = check_file(out / "id.json")["status"]
        if "id.png" in now:
            check_file(out / "id.png")
        if code == 0:
            assert statuses and "interrupted" not in statuses.values(), statuses
        if len(set(statuses.values())) > 1:
            pytest.fail(f"the weights and the report disagree: {statuses}")
        assert not leftovers(out), leftovers(out)


def _sorted_lines(path: Path) -> list[bytes]:
    lines = path.read_bytes().splitlines()
    return lines[:1] + sorted(lines[1:])


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_sweep_signalled_twice_then_resumed_equals_an_uninterrupted_run(
    tmp_path, earlier, capsys, sig
):
    full = earlier / "sweep" / "full.jsonl"
    argv = [*SWEEP, "--out", str(tmp_path / "s.jsonl"), "--json", str(tmp_path / "s.json")]
    for resume, delay in zip((False, True), _delays("sweep", sig, 2, 2.0), strict=True):
        child = Child([*argv, "--resume"] if resume else argv, tmp_path)
        child.wait_for(["scenario ", "nothing to run"])
        _sleep_or_end(child, delay)
        child.signal(sig)
        code = child.finish()
        _check_signalled(child, code, sig)
        rows = check_jsonl(tmp_path / "s.jsonl", torn_ok=code != 0)
        assert len({(r["episode"], r["controller"]) for r in rows[1:]}) == len(rows) - 1
        if (tmp_path / "s.json").exists():
            summary = check_file(tmp_path / "s.json")
            assert summary["complete"] is (code == 0 or len(rows) == 17), summary["complete"]
        assert not leftovers(tmp_path), leftovers(tmp_path)
    code, _, err = _main(capsys, *argv, "--resume")
    assert code == 0, err
    assert _sorted_lines(tmp_path / "s.jsonl") == _sorted_lines(full)
    assert check_file(tmp_path / "s.json")["complete"] is True


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_compare_signalled_leaves_the_earlier_folder_and_a_marked_partial(tmp_path, earlier, sig):
    for i, delay in enumerate(_delays("compare", sig, 2, 4.0)):
        root = tmp_path / f"c{i}"
        shutil.copytree(earlier / "cmp", root)
        before = snapshot(root / "cmp")
        argv = ["compare", "--scenarios", "nominal,disturbance", "--controllers",
                "pd,smc,oracle", "--no-bound", "--duration", "10", "--quiet", "--force",
                "--out-dir", "cmp"]  # fmt: skip
        child = Child(argv, root)
        child.wait_for(["scenario "])
        _sleep_or_end(child, delay)
        child.signal(sig)
        code = child.finish()
        _check_signalled(child, code, sig)
        partial = root / "cmp.partial"
        if code == 0:
            check_folder(root / "cmp", interrupted=False)
            assert not partial.exists()
        elif snapshot(root / "cmp") != before:
            # Signalled after the new folder had replaced the old one: it is whole.
            result = check_folder(root / "cmp", interrupted=False)
            assert sum(len(row) for row in result["scenarios"].values()) == 6
        else:
            if partial.exists():
                result = check_folder(partial)
                runs = [m for row in result["scenarios"].values() for m in row.values()]
                cut = len(runs) < 6 or any(m["status"] == "interrupted" for m in runs)
                # Cut while a run steps, it is marked. Cut while the folder is written, every
                # run had finished and it says "interrupted": false (test_3c_, a known defect).
                assert result["interrupted"] or not cut, result["interrupted"]
        assert not leftovers(root), leftovers(root)


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_signal_while_the_command_starts_is_no_traceback(tmp_path, sig):
    # Building the parser imports the command's module (torch for identify: seconds).
    # Not earlier than 0.5 s: a signal while CPython itself starts (before any of the
    # package runs) prints CPython's own traceback, which no command can catch.
    for delay in (0.5, 2.0):
        child = Child(["identify", "--generations", "2", "--population", "4"], tmp_path)
        _sleep_or_end(child, delay)
        child.signal(sig)
        code = child.finish()
        _check_signalled(child, code, sig)


# ---------------------------------------------------------------------------------------
# One regression test per defect


def _sweep_argv(tmp_path: Path, *extra: str, out: str = "s.jsonl") -> list[str]:
    return ["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
            "--quiet", "--out", str(tmp_path / out), *extra]  # fmt: skip


def test_1_a_sweep_rerun_without_resume_never_truncates_results(tmp_path, capsys):
    assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
    before = (tmp_path / "s.jsonl").read_bytes()
    code, _, err = _main(capsys, *_sweep_argv(tmp_path))
    line = check_error(code, err, "sweep")
    assert code == 2 and "--resume" in line and "--force" in line
    assert (tmp_path / "s.jsonl").read_bytes() == before


@pytest.mark.parametrize(
    "extra",
    [
        ["--json", "{out}"],  # --json equal to --out
        ["--json", "{dir}/summary.jsonl"],  # --json ending in .jsonl
    ],
)
def test_2_sweep_json_equal_to_out_or_jsonl_is_refused_before_anything_runs(
    tmp_path, capsys, extra
):
    out = tmp_path / "s.jsonl"
    extra = [e.format(out=out, dir=tmp_path) for e in extra]
    code, stdout, err = _main(capsys, *_sweep_argv(tmp_path, *extra))
    check_error(code, err, "sweep")
    assert code == 2 and "--json" in err
    assert stdout == "" and not list(tmp_path.iterdir()), list(tmp_path.iterdir())
    # --json x.jsonl alone: --out defaults beside it, to the same path.
    argv = ["sweep", "--n", "2", "--duration", "0.05", "--controller", "pd", "--quiet",
            "--json", str(tmp_path / "x.jsonl")]  # fmt: skip
    code, stdout, err = _main(capsys, *argv)
    check_error(code, err, "sweep")
    assert code == 2 and not list(tmp_path.iterdir())


def _cut_the_second_run(monkeypatch) -> list[tuple[str, str]]:
    """Make the second single-seed run of compare see a Ctrl-C while stepping."""
    real = ladder.simulate
    calls: list[tuple[str, str]] = []

    def simulate(sc, law, **kw):  # type: ignore[no-untyped-def]
        calls.append((sc.name, law.name))
        if len(calls) == 2:

            def ctrl_c(fraction: float) -> None:
                raise KeyboardInterrupt

            return real(sc, law, progress=ctrl_c, **kw)
        return real(sc, law, **kw)

    monkeypatch.setattr(ladder, "simulate", simulate)
    return calls


CMP = ["compare", "--scenarios", "nominal,disturbance", "--controllers", "pd,smc,oracle",
       "--no-bound", "--duration", "0.5", "--quiet"]  # fmt: skip


def test_3_ctrl_c_during_compare_stops_it_at_once(tmp_path, capsys, monkeypatch):
    out = tmp_path / "cmp"
    assert _main(capsys, *CMP, "--out-dir", str(out))[0] == 0
    before = snapshot(out)
    calls = _cut_the_second_run(monkeypatch)
    code, _, err = _main(capsys, *CMP, "--out-dir", str(out), "--force")
    assert code == 130 and "Traceback" not in err
    assert calls == [("nominal", "pd"), ("nominal", "smc")], "a run started after the Ctrl-C"
    assert snapshot(out) == before, "the earlier folder was changed"
    result = check_folder(tmp_path / "cmp.partial", interrupted=True)
    assert result["scenarios"]["nominal"]["smc"]["status"] == "interrupted"
    assert set(result["scenarios"]["nominal"]) == {"pd", "smc"}
    assert "disturbance" not in result["scenarios"] or not result["scenarios"]["disturbance"]
    for claim in result["claims"]:
        # No claim names the cut run's law; it may only be listed as not judged.
        assert "smc" not in claim["claim"].replace("nnsmc", ""), claim
    assert not leftovers(tmp_path)


def test_3b_a_claim_over_every_controller_is_not_judged_when_a_run_was_cut(
    tmp_path, capsys, monkeypatch
):
    _cut_the_second_run(monkeypatch)
    code, _, _ = _main(capsys, *CMP, "--out-dir", str(tmp_path / "cmp"))
    assert code == 130
    result = check_file(tmp_path / "cmp.partial" / "metrics.json")
    judged = [c["claim"] for c in result["claims"] if "nominal" in c["claim"]]
    assert not any(c.startswith("every controller finishes") for c in judged), judged


def test_3c_ctrl_c_while_the_compare_folder_is_written_marks_the_partial(
    tmp_path, capsys, monkeypatch
):
    from arm_control.outputs import recording

    def ctrl_c(*args, **kw):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(recording, "write_rrd", ctrl_c)
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
            "--duration", "0.2", "--quiet", "--out-dir", str(tmp_path / "cmp")]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 130 and not (tmp_path / "cmp").exists()
    check_folder(tmp_path / "cmp.partial", interrupted=True)


def _simulate_json(capsys, tmp_path: Path) -> tuple[int, dict, str]:
    j = tmp_path / "run.json"
    code, _, err = _main(
        capsys, "simulate", "--controller", "pd", "--duration", "0.05", "--json", str(j)
    )
    return code, (json.loads(j.read_text()) if j.exists() else {}), err


def test_4_ctrl_c_just_after_the_last_tick_still_writes_the_run(tmp_path, capsys, monkeypatch):
    real = engines.MujocoSingle.advance

    def advance(self, lo, hi):  # type: ignore[no-untyped-def]
        done = real(self, lo, hi)
        if hi == self.p.ticks:
            raise KeyboardInterrupt  # the stepping is over; the trace is not made yet
        return done

    monkeypatch.setattr(engines.MujocoSingle, "advance", advance)
    code, r, err = _simulate_json(capsys, tmp_path)
    assert code == 130 and "Traceback" not in err
    assert r["status"] == "interrupted" and r["steps"] == 50


def test_4b_ctrl_c_while_the_trace_is_made_still_writes_the_run(tmp_path, capsys, monkeypatch):
    real = engines.MujocoSingle.finish
    calls = []

    def finish(self, done, health):  # type: ignore[no-untyped-def]
        calls.append(done)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(self, done, health)

    monkeypatch.setattr(engines.MujocoSingle, "finish", finish)
    code, r, err = _simulate_json(capsys, tmp_path)
    assert code == 130
    assert r.get("status") == "interrupted", "nothing was written"


def test_5_the_compare_folder_is_replaced_as_a_whole(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--controllers", "pd", "--no-bound", "--duration", "0.2", "--quiet",
            "--out-dir", str(out)]  # fmt: skip
    assert _main(capsys, *argv, "--scenarios", "nominal,disturbance")[0] == 0
    assert (out / "error_disturbance.png").exists()
    code, _, err = _main(capsys, *argv, "--scenarios", "nominal")
    assert code == 2 and "--force" in check_error(code, err, "compare")
    assert _main(capsys, *argv, "--scenarios", "nominal", "--force")[0] == 0
    assert not (out / "error_disturbance.png").exists(), "a stale figure of the earlier run"
    assert set(check_folder(out, interrupted=False)["scenarios"]) == {"nominal"}
    assert not leftovers(tmp_path)


def test_5b_the_compare_folder_gets_the_usual_permissions(tmp_path, capsys):
    # mkdtemp's private 0o700 used to become the results folder's mode.
    out = tmp_path / "cmp"
    argv = ["compare", "--controllers", "pd", "--scenarios", "nominal", "--no-bound",
            "--duration", "0.1", "--quiet", "--out-dir", str(out)]  # fmt: skip
    assert _main(capsys, *argv)[0] == 0
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~umask


def test_6_a_control_mujoco_would_zero_is_a_divergence(tmp_path, capsys):
    # kp e = 1e12 x 0.157 rad at t = 0: past the 1e10 MuJoCo zeroes a ctrl at, and within
    # the saturation, so only the divergence rule can catch it.
    sc = tmp_path / "s.toml"
    sc.write_text("[plant]\numax = 1e12\n[controller.pd]\nkp = 1e12\n")
    j = tmp_path / "d.json"
    code, _, err = _main(capsys, "simulate", "--scenario", str(sc), "--controller", "pd",
                         "--duration", "0.05", "--json", str(j))  # fmt: skip
    assert code == 1 and "1e10" in check_error(code, err, "simulate")
    r = json.loads(j.read_text())
    assert r["status"] == "diverged" and "1e10" in r["reason"]


def _scenario(tmp_path: Path, text: str | bytes, name: str = "s.toml") -> str:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(p)


SIM = ["simulate", "--controller", "pd", "--duration", "0.05"]


@pytest.mark.parametrize(
    "case",
    [
        "output_is_a_folder",
        "read_only_folder",
        "plot_unknown_extension",
        "binary_scenario",
        "duration_1e9",
        "timestep_1e-7_long",
        "sweep_n_1e11",
        "sweep_n_huge_int",
        "metadata_mjcf_string",
        "afsmc_eps_1e-300",
        "afsmc_K_1e308",
        "smc_K_1e308",
        "resume_line_without_episode",
    ],
)
def test_7_what_used_to_be_a_traceback_is_one_line(tmp_path, capsys, case):
    expect = {2}
    if case == "output_is_a_folder":
        argv = [*SIM, "--json", str(tmp_path)]
    elif case == "read_only_folder":
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: a read-only folder is writable")
        argv = [*SIM, "--json", str(ro / "x.json")]
    elif case == "plot_unknown_extension":
        argv = [*SIM, "--plot", str(tmp_path / "p.jpeg")]
    elif case == "binary_scenario":
        argv = [*SIM, "--scenario", _scenario(tmp_path, b"\x89PNG\r\n\x1a\n\xff\xfe\x00")]
    elif case == "duration_1e9":
        argv = ["simulate", "--controller", "pd", "--duration", "1e9"]
    elif case == "timestep_1e-7_long":
        # 100 s at 1e-7 s is 1e9 physics steps: refused before anything is allocated.
        argv = ["simulate", "--controller", "pd", "--duration", "100",
                "--scenario", _scenario(tmp_path, "[plant]\ntimestep = 1e-7\n")]  # fmt: skip
    elif case == "sweep_n_1e11":
        argv = _sweep_argv(tmp_path, "--n", "1e11")
    elif case == "sweep_n_huge_int":
        argv = _sweep_argv(tmp_path, "--n", "100000000000")
    elif case == "metadata_mjcf_string":
        w = tmp_path / "w.safetensors"
        _write_shipped_variant(w, {"mjcf": "models/scene.xml"})
        argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", str(w)]
    elif case in ("afsmc_eps_1e-300", "afsmc_K_1e308", "smc_K_1e308"):
        law, key, value = case.split("_")
        argv = ["simulate", "--controller", law, "--duration", "0.05", "--scenario",
                _scenario(tmp_path, f"[controller.{law}]\n{key} = {value}\n")]  # fmt: skip
        expect = {0, 1}  # a run, ok or diverged, never an unexpected error
    elif case == "resume_line_without_episode":
        assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
        path = tmp_path / "s.jsonl"
        rows = [json.loads(x) for x in path.read_text().splitlines()]
        del rows[1]["episode"]
        path.write_text("".join(json.dumps(r) + "\n" for r in rows))
        argv = _sweep_argv(tmp_path, "--resume")
    command = argv[0]
    code, _, err = _main(capsys, *argv)
    assert code in expect, (code, err)
    if code:
        line = check_error(code, err, command)
        assert "unexpected" not in line, line


def test_8_a_duration_shorter_than_control_dt_is_refused(capsys):
    code, _, err = _main(capsys, "simulate", "--controller", "pd", "--duration", "0.0004")
    assert code == 2 and "shorter than one control tick" in check_error(code, err, "simulate")


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda rows: rows + [rows[1]], "there twice"),
        (
            lambda rows: rows[:1] + [{**rows[1], "episode": 4}] + rows[2:],
            "episode must be an integer in [0, 3], got 4",
        ),
        (
            lambda rows: rows[:1] + [{**rows[1], "episode": -1}] + rows[2:],
            "episode must be an integer in [0, 3], got -1",
        ),
    ],
    ids=["duplicated", "past_n", "negative"],
)
def test_9_resume_refuses_duplicated_or_out_of_range_episodes(tmp_path, capsys, edit, needle):
    assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
    path = tmp_path / "s.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in edit(rows)))
    before = path.read_bytes()
    code, _, err = _main(capsys, *_sweep_argv(tmp_path, "--resume"))
    assert code == 2 and needle in check_error(code, err, "sweep")
    assert path.read_bytes() == before


@pytest.mark.parametrize("command", ["sweep", "simulate"])
def test_10_the_arm_mismatch_error_names_a_flag_the_command_has(tmp_path, capsys, command):
    w = tmp_path / "w.safetensors"
    _write_shipped_variant(w, {"mjcf.arm.mass": 3.0})
    if command == "sweep":
        argv = _sweep_argv(tmp_path, "--controller", "afsmc", "--weights", str(w))
    else:
        argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", str(w)]
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, command)
    assert code == 2 and "another arm" in line and "--force-weights" in line
    # The flag it names is one of the command's own, and it works.
    code, _, err = _main(capsys, *argv, "--force-weights")
    assert code == 0, err
    assert "used anyway" in err


def test_11_spawn_without_rrd_writes_a_fresh_temp_file(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    victim = tmp_path / "victim.txt"
    victim.write_text("not a recording")
    planted = [tmp / "arm-control-run.rrd"]
    fixed = Path("/tmp/arm-control-run.rrd")
    if not fixed.exists() and not fixed.is_symlink():
        planted.append(fixed)
    for p in planted:
        p.symlink_to(victim)
    try:
        for _ in range(2):
            code, _, err = _main(capsys, *SIM, "--spawn")
            assert code == 0 and "Traceback" not in err
    finally:
        for p in planted[1:]:
            p.unlink()
    assert victim.read_text() == "not a recording", "a planted symlink was followed"
    written = sorted(p for p in tmp.glob("arm-control-*.rrd") if not p.is_symlink())
    assert len(written) == 2, written
    for p in written:
        check_file(p)


@pytest.mark.parametrize(
    "case, needle",
    [
        ("int_tensors", "dtype int64"),
        ("hidden_4.7", "hidden must be an integer"),
        ("controllers_pd_pd", "more than once"),
        ("plot_noext", "no extension"),
    ],
)
def test_12_bad_values_are_refused(tmp_path, capsys, case, needle):
    w = tmp_path / "w.safetensors"
    if case == "int_tensors":
        net, _ = weights.read(SHIPPED)
        blocks = {k: v.astype(np.int64) for k, v in net.arch.split(net.params).items()}
        _write_shipped_variant(w, tensors=blocks)
        argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", str(w)]
    elif case == "hidden_4.7":
        _write_shipped_variant(w, {"architecture.hidden": 4.7})
        argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", str(w)]
    elif case == "controllers_pd_pd":
        argv = ["compare", "--scenarios", "nominal", "--controllers", "pd,pd", "--no-bound",
                "--duration", "0.05", "--quiet", "--out-dir", str(tmp_path / "c")]  # fmt: skip
    else:
        argv = [*SIM, "--plot", str(tmp_path / "noext")]
    code, _, err = _main(capsys, *argv)
    assert code == 2 and needle in check_error(code, err, argv[0])
    assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_12_the_force_weights_warning_is_one_line_without_source(tmp_path):
    w = tmp_path / "w.safetensors"
    _write_shipped_variant(w, {"mjcf.arm.mass": 3.0})
    r = run_cli(["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights",
                 str(w), "--force"], tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("arm-control simulate: warning:") and "used anyway" in lines[0]
    assert "warnings.warn" not in r.stderr and "WeightsWarning" not in r.stderr


def test_12_the_warning_is_one_line_in_process_too(tmp_path, capsys):
    w = tmp_path / "w.safetensors"
    _write_shipped_variant(w, {"mjcf.arm.mass": 3.0})
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        argv = _sweep_argv(tmp_path, "--controller", "afsmc", "--weights", str(w))
        code, _, err = _main(capsys, *argv, "--force-weights")
    assert code == 0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("arm-control sweep: warning:") for ln in lines), err


@pytest.mark.parametrize("text", ["", "\n\n", "# nothing but a comment\n"])
def test_13_an_empty_scenario_file_is_refused_with_one_line(tmp_path, capsys, text):
    code, _, err = _main(capsys, *SIM, "--scenario", _scenario(tmp_path, text))
    assert code == 2 and "empty" in check_error(code, err, "simulate")


# ---------------------------------------------------------------------------------------
# Regressions of the defects found while writing these tests


def test_bound_of_a_run_shorter_than_one_second_prints_its_result(tmp_path, capsys):
    # Its RMS error after 1 s is None, which the summary line used to format as a number.
    j = tmp_path / "b.json"
    code, out, err = _main(capsys, "bound", "--duration", "0.05", "--json", str(j))
    assert code == 0, err
    assert "RMS e after 1 s - rad" in out
    assert check_file(j)["rms_error_after_1s"] is None


def test_sweep_threads_past_any_machine_is_bad_input(tmp_path, capsys):
    code, _, err = _main(capsys, *_sweep_argv(tmp_path, "--threads", "100000000000"))
    assert code == 2 and "--threads" in check_error(code, err, "sweep")


def test_an_exit_1_is_one_line_naming_the_command(tmp_path, capsys):
    sc = _scenario(tmp_path, "[plant]\numax = 1e12\n[controller.pd]\nkp = 1e12\n")
    code, _, err = _main(capsys, *SIM, "--scenario", sc)
    assert code == 1
    assert check_error(code, err, "simulate").startswith("arm-control simulate: error: diverged")


def test_a_toml_key_with_a_line_break_stays_on_the_one_line(tmp_path, capsys):
    for text, shown in (('"a\\rb" = 1\n', '"a\\rb"'), ('[plant]\n"\\u0085" = 0.0\n', '"\\u0085"')):
        code, _, err = _main(capsys, *SIM, "--scenario", _scenario(tmp_path, text))
        line = check_error(code, err, "simulate")
        assert code == 2 and shown in line, line


def test_weights_out_of_range_for_the_network_are_bad_input(tmp_path, capsys):
    # rho past 709 overflows the learned level exp(rho) v_scale.
    net, _ = weights.read(SHIPPED)
    blocks = {k: np.ascontiguousarray(v) for k, v in net.arch.split(net.params).items()}
    w = tmp_path / "w.safetensors"
    _write_shipped_variant(w, tensors={"rho": np.full_like(blocks["rho"], 1e300)})
    argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", str(w)]
    code, _, err = _main(capsys, *argv)
    assert code == 2 and "out of range" in check_error(code, err, "simulate")


@pytest.mark.parametrize(
    "key, value, extra",
    [("iae", "x", []), ("max_abs_u", True, []), ("t_reach", [], []), ("iae", None, ["--plot"])],
)
def test_resume_refuses_metrics_that_are_not_numbers(tmp_path, capsys, key, value, extra):
    assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
    path = tmp_path / "s.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    rows[1]["metrics"][key] = value
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    before = path.read_bytes()
    if extra:
        extra = [*extra, str(tmp_path / "s.png")]
    code, _, err = _main(capsys, *_sweep_argv(tmp_path, "--resume", *extra))
    line = check_error(code, err, "sweep")
    assert code == 2 and "line 2" in line, line
    assert path.read_bytes() == before


def test_bound_past_what_the_replay_can_hold_is_bad_input(capsys):
    code, _, err = _main(capsys, "bound", "--duration", "1e11")
    assert code == 2 and "values" in check_error(code, err, "bound")


def test_identify_population_past_memory_is_bad_input(capsys):
    argv = ["identify", "--generations", "2", "--population", "100000000000", "--quiet"]
    code, _, err = _main(capsys, *argv)
    assert code == 2, err


@pytest.mark.parametrize(
    "extra", [["--episodes", "100000000000"], ["--episodes", "1", "--threads", "100000000000"]]
)
def test_compare_episodes_or_threads_past_any_machine_are_bad_input(tmp_path, capsys, extra):
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
            "--duration", "0.05", "--quiet", "--out-dir", str(tmp_path / "c"), *extra]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 2, err


def test_a_signal_while_a_staged_folder_replaces_the_old_one_leaves_one_whole(
    tmp_path, monkeypatch
):
    # The swap is two renames; a Ctrl-C between them used to leave no folder at all.
    from arm_control import files

    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    real = os.replace

    def replace(src, dst):  # type: ignore[no-untyped-def]
        if Path(dst).name.startswith(".out.old-"):
            os.kill(os.getpid(), signal.SIGINT)
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt), files.staged_folder(out, force=True) as stage:
        (stage / "new.txt").write_text("new")
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert [p.name for p in out.iterdir()] == ["new.txt"]


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_signal_while_a_finalizer_runs_still_stops_the_command(capsys, monkeypatch, sig):
    # Python prints an exception raised in a finalizer ("Exception ignored in ...", with a
    # traceback) and drops it: a signal handled there used to be lost.
    from arm_control.cli import simulate as simulate_cli

    class Finalised:
        def __del__(self) -> None:
            signal.getsignal(sig)(sig, None)  # type: ignore[operator]

    def run(opts):  # type: ignore[no-untyped-def]
        Finalised()  # dropped at once: its finalizer runs here
        for _ in range(500):
            time.sleep(0.01)
        return 0

    monkeypatch.setattr(simulate_cli, "run", run)
    start = time.monotonic()
    code, _, err = _main(capsys, *SIM)
    assert code == SIGNAL_CODES[sig][0], err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert time.monotonic() - start < 4


_FORK_SIGNAL = """
import _thread, functools, os, signal, sys, time
# Before logging is imported, so that this runs first of the hooks after each fork: it
# trips Python's SIGTERM handler without a Python frame, so the handler runs at the top of
# the next hook, logging's _releaseLock, before it releases the lock its twin took.
os.register_at_fork(after_in_parent=functools.partial(_thread.interrupt_main, signal.SIGTERM))
from arm_control.cli import main, simulate
from arm_control.experiments import distributed

class Ray:  # what _connect uses of ray.init: Ray's own SIGTERM handler, then forks
    def init(self, **_):
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))
        pid = os.fork()
        if pid == 0:
            os._exit(0)
        os.waitpid(pid, 0)
        time.sleep(0.3)
    def is_initialized(self):
        return False

def run(opts):
    distributed._connect(Ray(), "local", 1, None)
    time.sleep(5)
    return 0

simulate.run = run
sys.exit(main.main(["simulate", "--controller", "pd", "--duration", "0.05"]))
"""


def _run_script(tmp_path: Path, text: str) -> tuple[subprocess.CompletedProcess[str], float]:
    """A Python script run in a process of its own: what it did and its seconds."""
    script = tmp_path / "script.py"
    script.write_text(text)
    start = time.monotonic()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)  # fmt: skip
    return done, time.monotonic() - start


def test_a_sigterm_in_a_fork_hook_while_ray_starts_still_stops_the_command(tmp_path):
    # Ray starts its processes with a preexec_fn, so os.fork runs logging's fork hooks; a
    # SIGTERM there raised Ray's SystemExit(15) inside `_releaseLock`, where Python prints
    # "Exception ignored" with a traceback and drops it. The sweep went on with logging's
    # lock held, and the thread ending a stuck start then waited on that lock (exit 1, with
    # Ray's "The program will terminate", in one xdist CI run of test_30b).
    done, took = _run_script(tmp_path, _FORK_SIGNAL)
    assert done.returncode == 143, done.stderr
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr
    assert "terminated (SIGTERM);" in done.stderr.splitlines()[-1], done.stderr
    assert took < 4.5


def test_a_signal_dropped_in_loggings_fork_hook_is_sent_again_and_its_lock_released():
    import logging
    import types

    got: list[int] = []
    fallback: list[object] = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        logging._acquireLock()  # type: ignore[attr-defined]  # what the hook before a fork took
        dropped = types.SimpleNamespace(exc_value=SystemExit(signal.SIGTERM),
                                        object=logging._releaseLock)  # type: ignore[attr-defined]  # fmt: skip
        cli._redeliver(dropped, fallback.append)
        assert not logging._lock._is_owned()  # type: ignore[attr-defined]
        deadline = time.monotonic() + 2
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == [signal.SIGTERM] and not fallback
        # Any other exit is no signal's: Python's own report, and nothing sent.
        other = types.SimpleNamespace(exc_value=SystemExit(1), object=logging._releaseLock)  # type: ignore[attr-defined]
        cli._redeliver(other, fallback.append)
        time.sleep(0.1)
        assert fallback == [other] and got == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, before)
        while logging._lock._is_owned():  # type: ignore[attr-defined]
            logging._releaseLock()  # type: ignore[attr-defined]


_STUCK_EXIT = """
import atexit, signal, sys, threading, time
from arm_control.cli import main
hold = threading.Lock()
hold.acquire()  # held by the main thread, as logging's was after a dropped signal
atexit.register(hold.acquire)  # an exit hook that would wait on it for ever
main._PROGRAM[0] = True
threading.Thread(target=main.end_now, args=("arm-control sweep", signal.SIGTERM, "kept")).start()
time.sleep(30)
"""


def test_a_thread_ending_a_stuck_command_exits_even_if_an_exit_hook_waits(tmp_path):
    done, took = _run_script(tmp_path, _STUCK_EXIT)
    assert done.returncode == 143, done.stderr
    assert done.stderr.strip() == "arm-control sweep: terminated (SIGTERM); kept"
    assert took < 4.5  # the interpreter's start and import, then EXIT_HOOKS_S, not 30 s


# ---------------------------------------------------------------------------------------
# Defects found by the slow hypothesis profile (HYPOTHESIS_PROFILE=slow)


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--duration", "0.05", "--json", ""],
        ["bound", "--duration", "0.05", "--json", " "],
        ["identify", "--generations", "2", "--population", "4", "--out", "", "--force"],
        ["sweep", "--n", "2", "--duration", "0.05", "--out", ""],
        ["compare", "--controllers", "pd", "--no-bound", "--duration", "0.05", "--out-dir", ""],
    ],
)
def test_14_an_empty_output_path_is_refused_not_dropped(tmp_path, capsys, argv):
    # It used to be taken as "not given": exit 0 and no output, although one was asked for.
    code, _, err = _main(capsys, *argv)
    assert code == 2 and "empty path" in check_error(code, err, argv[0])
    assert not any(tmp_path.iterdir())


def _arm_with_axis(tmp_path: Path, axis: str) -> str:
    text = (MODELS_DIR / "arm.xml").read_text()
    marked = text.replace('axis="0 -1 0"', f'axis="{axis}"')
    assert marked != text, "the shipped arm's hinge axis is no longer 0 -1 0"
    (tmp_path / "arm.xml").write_text(marked)
    return _scenario(tmp_path, '[plant]\nmodel = "arm.xml"\n')


def test_15_an_arm_whose_constants_are_not_finite_is_bad_input(tmp_path, capsys):
    # A NaN hinge axis gave NaN constants, and "unexpected ValueError" with exit 1.
    code, _, err = _main(capsys, *SIM, "--scenario", _arm_with_axis(tmp_path, "nan 0 0"))
    assert code == 2 and "not finite" in check_error(code, err, "simulate")


def test_15b_a_refused_arm_leaves_no_mujoco_log_in_the_working_folder(tmp_path, capsys):
    # MuJoCo's warning about a singular inertia went to MUJOCO_LOG.TXT in the working folder
    # as well as to stderr.
    sc = _arm_with_axis(tmp_path, "0 -1e308 0")
    before = set(os.listdir("."))
    code, _, err = _main(capsys, *SIM, "--scenario", sc)
    assert code == 2, err
    assert set(os.listdir(".")) == before, "MuJoCo wrote into the working folder"


# Issue 15, class 1: one writer at a time. Every costly output is held under a lock for the
# whole run; a second run on it is refused at once, naming the holder's PID.

_HOLD = (
    "import sys, time; from arm_control import files; files.lock(sys.argv[1]); "
    "print('held', flush=True); time.sleep(60)"
)


def _holder(path: Path) -> subprocess.Popen:
    """Another process that holds `path`'s lock, as a running command would."""
    from cli_contract import child_env

    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE, text=True,
        env=child_env(),
    )  # fmt: skip
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.parametrize(
    "argv, held",
    [
        (["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
          "--quiet", "--out", "r.jsonl"], "r.jsonl"),
        (["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
          "--quiet", "--out", "r.jsonl", "--resume"], "r.jsonl"),
        (["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
          "--quiet", "--out", "r.jsonl", "--force"], "r.jsonl"),
        ([*CMP, "--out-dir", "out"], "out"),
        ([*CMP, "--out-dir", "sub/../out", "--force"], "out"),
        (["compare", "--scenarios", "nominal", "--controllers", "pd", "--episodes", "4",
          "--quiet", "--no-bound", "--out-dir", "out", "--resume"], "out"),
        (["identify", "--generations", "2", "--population", "4", "--quiet",
          "--out", "w.safetensors", "--force"], "w.safetensors"),
    ],
    ids=["sweep", "sweep-resume", "sweep-force", "compare", "compare-other-spelling",
         "compare-resume", "identify"],
)  # fmt: skip
def test_16_a_second_run_on_a_held_output_is_refused_at_once_naming_the_holder(
    tmp_path, capsys, monkeypatch, argv, held
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    proc = _holder(tmp_path / held)
    try:
        before = snapshot(tmp_path)
        start = time.monotonic()
        code, _, err = _main(capsys, *argv)
        line = check_error(code, err, argv[0])
        assert code == 2 and f"PID {proc.pid}" in line and "in use" in line, line
        assert time.monotonic() - start < 5
        assert snapshot(tmp_path) == before
    finally:
        proc.kill()
        proc.wait()


def test_16b_the_lock_is_let_go_at_the_end_and_leaves_no_file(tmp_path, capsys):
    argv = _sweep_argv(tmp_path)
    assert _main(capsys, *argv)[0] == 0
    assert _main(capsys, *argv, "--resume")[0] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.jsonl"]


@pytest.mark.slow
def test_16c_two_real_sweeps_on_one_file_never_both_write(tmp_path):
    """The issue's case: a sweep running, then the same with --resume, then with --force
    and another seed. The running one keeps its file; both others are refused at once."""
    argv = ["sweep", "--n", "96", "--chunk", "8", "--duration", "8", "--controller", "pd",
            "--out", "r.jsonl", "--quiet"]  # fmt: skip
    first = Child(argv, tmp_path)
    try:
        first.wait_for(["scenario "])
        for extra in (["--resume"], ["--force", "--seed", "1"]):
            assert first.proc.poll() is None, "the first sweep ended too soon for the test"
            other = run_cli([*argv, *extra], tmp_path)
            line = check_error(other.returncode, other.stderr, "sweep")
            assert other.returncode == 2 and f"PID {first.proc.pid}" in line, line
    finally:
        code = first.finish()
    assert code == 0, first.stderr
    recs = check_jsonl(tmp_path / "r.jsonl")
    assert len(recs) == 1 + 96
    assert run_cli([*argv, "--resume"], tmp_path).returncode == 0


def _appears_during(monkeypatch, owner: object, name: str, path: Path, text: str) -> None:
    """owner.name wrapped: before the real one runs, another program writes `path`."""
    real = getattr(owner, name)

    def wrapped(*args: object, **kw: object) -> object:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        return real(*args, **kw)

    monkeypatch.setattr(owner, name, wrapped)


def test_17_results_that_appear_while_compare_runs_are_not_replaced(tmp_path, capsys, monkeypatch):
    from arm_control.cli import compare as compare_cli

    out = tmp_path / "out"
    _appears_during(monkeypatch, compare_cli, "compare", out / "theirs.md", "theirs")
    code, _, err = _main(capsys, *CMP, "--out-dir", str(out))
    line = check_error(code, err, "compare")
    assert code == 2 and "--force" in line and "out.partial" in line, line
    assert sorted(p.name for p in out.iterdir()) == ["theirs.md"]
    check_folder(tmp_path / "out.partial")
    assert not leftovers(tmp_path), leftovers(tmp_path)


def test_17b_weights_that_appear_while_identify_runs_are_not_replaced(
    tmp_path, capsys, monkeypatch
):
    from arm_control.cli import identify as identify_cli

    out = tmp_path / "w.safetensors"
    _appears_during(monkeypatch, identify_cli, "identify", out, "theirs")
    argv = ["identify", "--generations", "2", "--population", "4", "--quiet", "--out", str(out)]
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "identify")
    kept = tmp_path / f"w-{os.getpid()}.safetensors"
    assert code == 2 and str(kept) in line, line
    assert out.read_text() == "theirs"
    weights.load(kept)  # this run's network, whole
    assert not leftovers(tmp_path), leftovers(tmp_path)


# Issue 15, class 2: interrupts reach every solver. A signal sent at a seeded random point
# inside an MPC or bound solve (IPOPT, in C) ends the command within 2 s with 130 or 143,
# keeps what finished and marks the cut run interrupted.


class _SignalInside:
    """owner.name wrapped: its first call arms a timer that sends `sig` to this process
    a seeded random delay in [lo, hi] s later, while the solves run."""

    def __init__(self, monkeypatch, owner: object, name: str, sig: int, seed: str,
                 lo: float, hi: float):  # fmt: skip
        self.delay = random.Random(seed).uniform(lo, hi)
        self.sent: float | None = None
        self.timer: threading.Timer | None = None
        real = getattr(owner, name)

        def send() -> None:
            self.sent = time.monotonic()
            os.kill(os.getpid(), sig)

        def wrapped(*args: object, **kw: object) -> object:
            if self.timer is None:
                self.timer = threading.Timer(self.delay, send)
                self.timer.start()
            return real(*args, **kw)

        monkeypatch.setattr(owner, name, wrapped)

    def cancel(self) -> None:
        if self.timer is not None:
            self.timer.cancel()

    def check(self, code: int, sig: int, err: str) -> None:
        """Exit 130 or 143 within 2 s of the signal, said in one line, no traceback."""
        assert self.timer is not None, "the solver never ran"
        self.timer.cancel()
        assert self.sent is not None, f"the run ended before the signal: {err}"
        assert time.monotonic() - self.sent < 2.0
        assert code == SIGNAL_CODES[sig][0], err
        assert "Traceback" not in err and "unexpected" not in err, err


@pytest.fixture
def signal_inside(monkeypatch):
    """signal_inside(owner, name, sig, seed, lo, hi): a _SignalInside, whose timer is
    cancelled after the test (a failed test must not leave a signal armed for the next)."""
    made: list[_SignalInside] = []

    def make(owner: object, name: str, sig: int, seed: str, lo: float, hi: float):  # type: ignore[no-untyped-def]
        made.append(_SignalInside(monkeypatch, owner, name, sig, seed, lo, hi))
        return made[-1]

    yield make
    for m in made:
        m.cancel()


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_19_a_signal_inside_an_mpc_solve_ends_simulate_interrupted(
    tmp_path, capsys, signal_inside, sig
):
    from arm_control.optimal import mpc

    inside = signal_inside(mpc.MPC, "_solve", sig, f"mpc-{sig}", 0.05, 0.8)
    out = tmp_path / "j.json"
    argv = ["simulate", "--controller", "mpc", "--duration", "10", "--json", str(out)]
    code, _, err = _main(capsys, *argv)
    inside.check(code, sig, err)
    r = check_file(out)
    assert r["status"] == "interrupted" and 0 < r["steps"] < 10000, (r["status"], r["steps"])


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_19b_a_signal_inside_an_mpc_solve_marks_compare_interrupted(
    tmp_path, capsys, signal_inside, sig
):
    from arm_control.optimal import mpc

    inside = signal_inside(mpc.MPC, "_solve", sig, f"cmp-{sig}", 0.05, 0.8)
    out = tmp_path / "out"
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd,mpc", "--no-bound",
            "--duration", "10", "--quiet", "--no-rrd", "--out-dir", str(out)]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    inside.check(code, sig, err)
    assert not out.exists()
    result = check_folder(tmp_path / "out.partial", interrupted=True)
    runs = result["scenarios"]["nominal"]
    assert runs["pd"]["status"] == "ok" and runs["mpc"]["status"] == "interrupted", runs


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_20_a_signal_inside_the_bound_solve_is_an_interrupt_not_a_failure(
    tmp_path, capsys, signal_inside, sig
):
    from arm_control.optimal import solves

    # The limit is solved in a worker (`solves.isolated`) that the signal kills at once.
    inside = signal_inside(solves, "isolated", sig, f"bound-{sig}", 0.05, 0.6)
    out = tmp_path / "b.json"
    code, _, err = _main(capsys, "bound", "--json", str(out))
    inside.check(code, sig, err)
    r = check_file(out)
    assert r["status"] == "interrupted" and r["iae"] is None, r


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_20b_an_interrupted_demo_never_replaces_runs_latest(tmp_path, capsys, signal_inside, sig):
    from arm_control.optimal import solves

    latest = tmp_path / "latest"
    latest.mkdir()
    (latest / "report.md").write_text("the last demo\n")
    # The demo's limits go to the workers side by side (`solves.run_tasks`, which kills
    # them on a signal), or one at a time in a worker of their own on one core.
    inside = signal_inside(solves, "run_tasks", sig, f"demo-{sig}", 0.05, 0.6)
    code, _, err = _main(capsys, "demo", "--out-dir", str(latest), "--quiet")
    inside.check(code, sig, err)
    assert sorted(p.name for p in latest.iterdir()) == ["report.md"]
    assert (latest / "report.md").read_text() == "the last demo\n"


def test_20e_a_deadline_cuts_its_block_on_time_and_never_after_it():
    """`interrupts.deadline`: the block is stopped at its time, and a block that ends first
    leaves no interrupt behind (the timer is cancelled, not fired later)."""
    from arm_control import interrupts

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), interrupts.deadline(0.2):
        while time.monotonic() - start < 5.0:
            time.sleep(0.01)
    assert 0.2 <= time.monotonic() - start < 0.5
    with interrupts.deadline(0.1):
        pass
    time.sleep(0.3)  # a timer left armed would raise here


def test_20c_the_interrupt_mechanism_stops_a_solve_in_c_and_raises_after_it():
    """A bare bound solve (seconds in IPOPT): SIGINT from another thread while IPOPT
    iterates in C is a KeyboardInterrupt within 2 s, not a failed solve."""
    from arm_control.optimal import bound
    from arm_control.scenario import spec

    problem = bound.problem_of(spec.load(None))
    # Built once (the NLP is kept per process), so the signal lands in IPOPT's iterations:
    # the build is one C++ call that no signal reaches, which is why every command line
    # solve runs in a worker the signal kills (tests/test_limit_signals.py).
    bound.solve(problem)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    start = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            bound.solve(problem)
    finally:
        timer.cancel()
    assert 0.3 <= time.monotonic() - start < 2.0


# Issue 15, class 3: resume files are checked, not trusted. Every record carries what
# identifies it and is checked against what the run would draw, and every number for
# being finite and in range; a mismatch is refused in one line naming the line.


def _edit_line(path: Path, line: int, edit) -> None:  # type: ignore[no-untyped-def]
    rows = path.read_text().splitlines()
    rows[line - 1] = edit(rows[line - 1])
    path.write_text("".join(r + "\n" for r in rows))


def _set(*keys: str, value: object):  # type: ignore[no-untyped-def]
    """An edit of one JSON line that sets rec[k1][k2]... = value (as JSON text)."""

    def edit(text: str) -> str:
        rec = json.loads(text)
        d = rec
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
        return json.dumps(rec)

    return edit


RESUME_EDITS = [
    (_set("metrics", "iae", value=float("nan")), "iae must be a finite number >= 0, got nan"),
    (_set("metrics", "iae", value=float("inf")), "iae must be a finite number >= 0, got inf"),
    (_set("metrics", "iae", value=-0.5), "iae must be a finite number >= 0, got -0.5"),
    (_set("metrics", "t_reach", value=1e6), "t_reach must be a finite number in [0, "),
    (
        _set("metrics", "saturation_fraction", value=1.5),
        "saturation_fraction must be a finite number in [0, 1], got 1.5",
    ),
    (_set("params", "mass_scale", value=99.0), "params.mass_scale is 99.0"),
    (_set("params", "theta0", value=0.1), "belongs to another run"),
    (_set("seed", value=1), "seed is 1"),
    (_set("scenario_hash", value="0" * 16), "scenario_hash is"),
    (_set("metrics", "extra", value=1.0), "keys no such record has"),
]
RESUME_IDS = ["nan", "inf", "negative", "time", "fraction", "mass", "theta0", "seed", "hash",
              "unknown-key"]  # fmt: skip


@pytest.mark.parametrize("edit, needle", RESUME_EDITS, ids=RESUME_IDS)
def test_21_sweep_resume_checks_every_record_against_what_it_would_draw(
    tmp_path, capsys, edit, needle
):
    assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
    path = tmp_path / "s.jsonl"
    _edit_line(path, 3, edit)
    before = path.read_bytes()
    code, _, err = _main(capsys, *_sweep_argv(tmp_path, "--resume"))
    line = check_error(code, err, "sweep")
    assert code == 2 and "line 3" in line and needle in line, line
    assert path.read_bytes() == before


def test_21b_records_of_another_seed_under_this_header_are_refused(tmp_path, capsys):
    """The issue's case: the lines of a seed-1 run pasted under a seed-0 header."""
    assert _main(capsys, *_sweep_argv(tmp_path))[0] == 0
    assert _main(capsys, *_sweep_argv(tmp_path, "--seed", "1", out="s1.jsonl"))[0] == 0
    zero = (tmp_path / "s.jsonl").read_text().splitlines()
    one = (tmp_path / "s1.jsonl").read_text().splitlines()
    # The seed field put right, as a hand edit would: the draws still differ.
    pasted = [json.dumps({**json.loads(x), "seed": 0}) for x in one[1:]]
    (tmp_path / "s.jsonl").write_text("".join(x + "\n" for x in [zero[0], *pasted]))
    code, _, err = _main(capsys, *_sweep_argv(tmp_path, "--resume"))
    line = check_error(code, err, "sweep")
    assert code == 2 and "line 2" in line and "params" in line, line


_CMP_STATS = ["compare", "--scenarios", "nominal", "--controllers", "pd,smc", "--episodes", "4",
              "--no-bound", "--duration", "0.2", "--quiet", "--no-rrd"]  # fmt: skip


@pytest.fixture(scope="module")
def checkpoint_lines(tmp_path_factory) -> list[str]:
    """The episode records of a finished statistics comparison."""
    root = tmp_path_factory.mktemp("ckpt")
    assert cli.main([*_CMP_STATS, "--out-dir", str(root / "out")]) == 0
    return (root / "out" / "episodes.jsonl").read_text().splitlines()


COMPARE_EDITS = [
    *RESUME_EDITS,
    (_set("episode", value=10**6), "episode must be an integer in [0, 3], got 1000000"),
    (_set("controller", value="lqr"), "controller 'lqr' is not one of"),
    (_set("scenario", value="mismatch"), "scenario 'mismatch' is not one of"),
    (_set("status", value="interrupted"), "status 'interrupted'"),
]


@pytest.mark.parametrize(
    "edit, needle",
    COMPARE_EDITS,
    ids=[*RESUME_IDS, "episode", "controller", "scenario", "status"],
)
def test_22_compare_resume_checks_its_checkpoint(tmp_path, capsys, checkpoint_lines, edit, needle):
    partial = tmp_path / "out.partial"
    partial.mkdir()
    path = partial / "episodes.jsonl"
    path.write_text("".join(x + "\n" for x in checkpoint_lines))
    _edit_line(path, 3, edit)
    before = path.read_bytes()
    code, _, err = _main(capsys, *_CMP_STATS, "--out-dir", str(tmp_path / "out"), "--resume")
    line = check_error(code, err, "compare")
    assert code == 2 and "line 3" in line and needle in line, line
    assert path.read_bytes() == before


def test_22b_compare_resume_of_a_whole_checkpoint_gives_the_same_statistics(
    tmp_path, capsys, checkpoint_lines
):
    partial = tmp_path / "out.partial"
    partial.mkdir()
    (partial / "episodes.jsonl").write_text("".join(x + "\n" for x in checkpoint_lines))
    code, _, err = _main(capsys, *_CMP_STATS, "--out-dir", str(tmp_path / "out"), "--resume")
    assert code == 0, err
    lines = (tmp_path / "out" / "episodes.jsonl").read_text().splitlines()
    assert lines == checkpoint_lines


# Issue 15, class 4: sizes refused before allocation, everywhere, with an estimate of the
# memory they would need.


@pytest.mark.parametrize(
    "argv, toml, needle",
    [
        (["simulate", "--controller", "mpc"], "[controller.mpc]\nhorizon = 1e6\n",
         "the MPC's horizon of 50000000 intervals"),
        (["bound", "--duration", "3000"], "", "the bound's problem of 300000 intervals"),
        (["sweep", "--n", "9000000", "--controller", "pd", "--out", "x.jsonl"], "",
         "--n 9000000 episodes"),
        (["compare", "--episodes", "9000000", "--out-dir", "c"], "", "episode runs"),
        (["simulate", "--duration", "1e7"], "", "10000000000 ticks"),
    ],
    ids=["mpc-horizon", "bound-grid", "sweep-episodes", "compare-episodes", "run-ticks"],
)  # fmt: skip
def test_23_sizes_past_memory_are_refused_before_allocation_with_an_estimate(
    tmp_path, capsys, monkeypatch, argv, toml, needle
):
    monkeypatch.chdir(tmp_path)
    extra = ["--scenario", _scenario(tmp_path, toml)] if toml else []
    start = time.monotonic()
    code, _, err = _main(capsys, *argv, *extra)
    line = check_error(code, err, argv[0])
    assert code == 2 and needle in line and "of memory" in line, line
    assert re.search(r"about [0-9.]+ [KMGT]iB", line), line
    assert time.monotonic() - start < 10
    assert not [p for p in tmp_path.iterdir() if p.suffix != ".toml"]


# Issue 15, class 5: inputs read only from regular files of a sane size; each MJCF parsed
# once per run.

ARM_XML = (MODELS_DIR / "arm.xml").read_text()


def _arm_variant(tmp_path: Path, old: str, new: str, name: str = "arm.xml") -> str:
    """A copy of the shipped arm with one piece of its text replaced, and a scenario on it."""
    assert old in ARM_XML
    (tmp_path / name).write_text(ARM_XML.replace(old, new))
    return _scenario(tmp_path, f'[plant]\nmodel = "{name}"\n', name=f"{name}.toml")


@pytest.mark.parametrize("case", ["fifo-scenario", "dev-zero", "fifo-include", "huge-scenario"])
def test_24_inputs_that_are_not_regular_files_or_too_large_are_refused_at_once(tmp_path, case):
    if case == "fifo-scenario":
        os.mkfifo(tmp_path / "s.toml")
        scenario, needle = "s.toml", "named pipe"
    elif case == "dev-zero":
        scenario, needle = "/dev/zero", "device"
    elif case == "fifo-include":
        (tmp_path / "scene.xml").write_text('<mujoco>\n  <include file="inc.xml"/>\n</mujoco>\n')
        os.mkfifo(tmp_path / "inc.xml")
        scenario = _scenario(tmp_path, '[plant]\nmodel = "scene.xml"\n')
        needle = "inc.xml: is a named pipe"
    else:
        scenario = _scenario(tmp_path, "# " + "x" * (2 << 20) + "\n[run]\nduration = 1.0\n")
        needle = "bytes, more than"
    done = run_cli([*SIM, "--scenario", scenario], tmp_path, timeout=60)
    line = check_error(done.returncode, done.stderr, "simulate")
    assert done.returncode == 2 and needle in line, line


def test_25_each_mjcf_file_is_parsed_once_per_run(tmp_path, capsys, monkeypatch):
    """13 full parses of a 50 MB MJCF (6 minutes) came from a hash recomputed at every
    resolve: now each file is parsed once, in one call, and compiled once."""
    import xml.etree.ElementTree as ET

    import mujoco

    (tmp_path / "arm.xml").write_text(ARM_XML)
    (tmp_path / "scene.xml").write_text(
        '<mujoco>\n  <!-- a comment -->\n  <include file="arm.xml"/>\n</mujoco>\n'
    )
    scenario = _scenario(tmp_path, '[plant]\nmodel = "scene.xml"\n')
    parses: list[str] = []
    for name in ("parse", "fromstring", "iterparse", "XML"):
        real = getattr(ET, name)

        def counted(*args, _real=real, _name=name, **kw):  # type: ignore[no-untyped-def]
            parses.append(_name)
            return _real(*args, **kw)

        monkeypatch.setattr(ET, name, counted)
    compiles: list[str] = []
    real_compile = mujoco.MjModel.from_xml_path

    def compile_counted(path, *args, **kw):  # type: ignore[no-untyped-def]
        compiles.append(str(path))
        return real_compile(path, *args, **kw)

    monkeypatch.setattr(mujoco.MjModel, "from_xml_path", compile_counted)
    argv = [*SIM, "--scenario", scenario, "--json", str(tmp_path / "r.json"),
            "--plot", str(tmp_path / "r.png"), "--rrd", str(tmp_path / "r.rrd")]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 0, err
    assert len(parses) == 2, parses  # scene.xml and arm.xml, once each
    assert len(compiles) == 1, compiles


def test_25b_an_edited_mjcf_is_read_again(tmp_path, capsys):
    """The parse-once caches are keyed by the files' stat: an edit is seen."""
    scenario = _arm_variant(tmp_path, 'ctrlrange="-11 11"', 'ctrlrange="-11 11"')
    code, out, _ = _main(capsys, *SIM, "--scenario", scenario)
    assert code == 0 and "umax 11 N m" in out
    time.sleep(0.01)
    (tmp_path / "arm.xml").write_text(ARM_XML.replace('ctrlrange="-11 11"', 'ctrlrange="-7 7"'))
    code, out, _ = _main(capsys, *SIM, "--scenario", scenario)
    assert code == 0 and "umax 7 N m" in out, out


# Issue 15, class 6: the remaining defects, each with its test.


@pytest.mark.parametrize("out_dir", ["sub/..", "."])
def test_26_compare_into_the_working_folder_is_refused_before_it_runs(
    tmp_path, capsys, monkeypatch, out_dir
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "mine.txt").write_text("mine")
    start = time.monotonic()
    code, out, err = _main(capsys, *CMP, "--out-dir", out_dir, "--force")
    line = check_error(code, err, "compare")
    assert code == 2 and "working folder" in line, line
    assert "scenario " not in out  # refused before any work
    assert time.monotonic() - start < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt", "sub"]


def test_27_an_arm_mujoco_keeps_resetting_is_a_divergence_with_its_json(tmp_path, capsys):
    scenario = _scenario(tmp_path, '[disturbance]\nkind = "step"\namplitude = 1e300\n')
    out = tmp_path / "r.json"
    code, _, err = _main(capsys, *SIM, "--scenario", scenario, "--json", str(out))
    line = check_error(code, err, "simulate")
    assert code == 1 and "diverged" in line and "unexpected" not in line, line
    r = check_file(out)
    assert r["status"] == "diverged" and "reset" in r["reason"], r


def test_27b_a_run_diverged_at_t0_with_video_reports_the_divergence(tmp_path, capsys):
    # A start past the 100 rad rule is refused at load now (issue 24, #23): a command past
    # 1e10 at the first tick diverges there instead.
    scenario = _scenario(tmp_path, "[controller.pd]\nkp = 1e12\n")
    argv = [*SIM, "--scenario", scenario, "--json", str(tmp_path / "r.json"),
            "--video", str(tmp_path / "r.mp4")]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "simulate")
    assert code == 1 and "diverged at t = 0.000 s" in line, line
    assert "--video" in err and "not written" in err  # a one-line warning
    assert check_file(tmp_path / "r.json")["status"] == "diverged"
    assert not (tmp_path / "r.mp4").exists()


def test_28_a_motor_forcerange_is_honoured(tmp_path, capsys):
    scenario = _arm_variant(tmp_path, 'ctrlrange="-11 11"', 'ctrlrange="-11 11" forcerange="-5 5"')
    out = tmp_path / "r.json"
    code, stdout, err = _main(capsys, *SIM, "--scenario", scenario, "--json", str(out))
    assert code == 0, err
    assert "umax 5 N m" in stdout, stdout
    r = check_file(out)
    assert r["umax"] == 5.0 and r["metrics"]["max_abs_u"] <= 5.0 + 1e-9, r["metrics"]


@pytest.mark.parametrize(
    "forcerange, toml, needle",
    [
        ("-5 5", "umax = 11.0\n", "more than the motor's forcerange allows"),
        ("-5 3", "", "forcerange must be symmetric"),
    ],
    ids=["umax-past-forcerange", "asymmetric"],
)
def test_28b_a_forcerange_the_run_cannot_keep_is_refused(
    tmp_path, capsys, forcerange, toml, needle
):
    (tmp_path / "arm.xml").write_text(
        ARM_XML.replace('ctrlrange="-11 11"', f'ctrlrange="-11 11" forcerange="{forcerange}"')
    )
    scenario = _scenario(tmp_path, f'[plant]\nmodel = "arm.xml"\n{toml}')
    code, _, err = _main(capsys, *SIM, "--scenario", scenario)
    line = check_error(code, err, "simulate")
    assert code == 2 and needle in line, line


def test_29a_an_overlong_path_component_is_bad_input(tmp_path, capsys):
    out = tmp_path / ("x" * 300 + ".json")
    code, out_text, err = _main(capsys, *SIM, "--json", str(out))
    line = check_error(code, err, "simulate")
    assert code == 2 and "longer than 255 bytes" in line, line
    assert "scenario " not in out_text


def test_29b_video_temp_files_are_hidden_and_a_full_disk_names_the_output(
    tmp_path, capsys, monkeypatch
):
    import errno

    from arm_control.outputs import video

    seen: list[str] = []

    def full_disk(tmp, *args, **kw):  # type: ignore[no-untyped-def]
        seen.append(tmp)
        Path(tmp).write_bytes(b"half a video")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(video, "_encode_mp4", full_disk)
    out = tmp_path / "v.mp4"
    code, _, err = _main(capsys, *SIM, "--video", str(out))
    line = check_error(code, err, "simulate")
    assert code == 2 and f"{out}: cannot write (No space left on device)" in line, line
    assert seen and Path(seen[0]).name.startswith(".v.mp4."), seen
    assert seen[0] not in line
    assert list(tmp_path.iterdir()) == []


def test_29c_a_reversed_ctrlrange_is_named_as_such(tmp_path, capsys):
    scenario = _arm_variant(tmp_path, 'ctrlrange="-11 11"', 'ctrlrange="11 -11"')
    code, _, err = _main(capsys, *SIM, "--scenario", scenario)
    line = check_error(code, err, "simulate")
    assert code == 2 and "ctrlrange [11, -11] is not a range" in line, line


def test_29d_a_folder_given_as_weights_is_named_a_folder(tmp_path, capsys):
    (tmp_path / "w").mkdir()
    argv = [
        "simulate",
        "--controller",
        "afsmc",
        "--duration",
        "0.05",
        "--weights",
        str(tmp_path / "w"),
    ]
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "simulate")
    assert code == 2 and "is a folder, not a weights file" in line, line


def test_29e_a_sweep_on_a_full_disk_names_its_results_file(tmp_path, capsys, monkeypatch):
    import errno

    calls = [0]
    real = os.fsync

    def fsync(fd):  # type: ignore[no-untyped-def]
        calls[0] += 1
        if calls[0] > 1:  # the header is written, the first chunk's lines are not
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    code, _, err = _main(capsys, *_sweep_argv(tmp_path))
    lines = [x for x in err.splitlines() if x.startswith("arm-control sweep: error:")]
    assert code == 2 and len(lines) == 1, err
    assert str(tmp_path / "s.jsonl") in lines[0] and "No space left" in lines[0], lines[0]
    assert "unexpected" not in err


def test_29f_a_renderer_that_cannot_start_is_found_before_the_run(tmp_path, capsys, monkeypatch):
    import mujoco

    def no_gl(*args, **kw):  # type: ignore[no-untyped-def]
        raise RuntimeError("no OpenGL here")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    out = tmp_path / "v.mp4"
    code, stdout, err = _main(capsys, *SIM, "--video", str(out), "--json", str(tmp_path / "r.json"))
    line = check_error(code, err, "simulate")
    assert code == 2 and "cannot render offscreen" in line, line
    assert "steps" not in stdout  # nothing was simulated
    assert list(tmp_path.iterdir()) == []


def test_29g_an_out_dir_that_is_a_symlink_keeps_its_link_and_leaves_nothing(tmp_path, capsys):
    real = tmp_path / "real"
    real.mkdir()
    (real / "old.txt").write_text("old")
    link = tmp_path / "link"
    link.symlink_to(real)
    code, _, err = _main(capsys, *CMP, "--out-dir", str(link), "--force")
    assert code == 0, err
    assert link.is_symlink() and link.resolve() == real
    assert not (real / "old.txt").exists() and (real / "report.md").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_29h_a_symlink_loop_above_an_output_is_refused_up_front(tmp_path, capsys):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    code, stdout, err = _main(capsys, *SIM, "--json", str(tmp_path / "a" / "r.json"))
    line = check_error(code, err, "simulate")
    assert code == 2 and "symbolic links" in line, line
    assert "scenario " not in stdout


# Issue 15, class 7: Ray's local start-up handles signals like the rest and leaves no
# process behind.


class _FakeRay:
    """A ray module whose init starts a process (as Ray starts gcs_server and raylet) and
    is then cut by `cut` (a KeyboardInterrupt, or Ray's SIGTERM handler's SystemExit)."""

    def __init__(self, cut: BaseException):
        self.cut = cut
        self.started: subprocess.Popen | None = None

    def init(self, **kw: object) -> None:
        self.started = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        # Ray puts in its own SIGTERM handler at the start of init.
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))
        raise self.cut

    def is_initialized(self) -> bool:
        return False


@pytest.mark.parametrize(
    "cut", [KeyboardInterrupt(), SystemExit(signal.SIGTERM)], ids=["SIGINT", "SIGTERM"]
)
def test_30_a_ray_start_cut_short_leaves_no_process_and_reports_the_signal(monkeypatch, cut):
    from arm_control.experiments import distributed

    fake = _FakeRay(cut)
    monkeypatch.setitem(sys.modules, "ray", fake)
    got: list[int] = []

    def cli_sigterm(signum, frame):  # type: ignore[no-untyped-def]
        got.append(signum)
        raise KeyboardInterrupt  # the CLI's Terminated

    previous = signal.signal(signal.SIGTERM, cli_sigterm)
    try:
        with pytest.raises(KeyboardInterrupt):
            distributed.connect("local", num_cpus=1)
        assert signal.getsignal(signal.SIGTERM) is cli_sigterm
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert fake.started is not None
    assert fake.started.wait(timeout=5) == -signal.SIGKILL  # ended, not left behind
    # SIGTERM through Ray's handler reaches the CLI's (exit 143, the resume hint), not exit 15.
    assert got == ([signal.SIGTERM] if isinstance(cut, SystemExit) else [])


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_30b_a_signal_while_ray_starts_ends_the_sweep_and_leaves_no_process(tmp_path, sig):
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("ray")
    for i, delay in enumerate(_delays("ray-start", sig, 2, 1.5)):
        out = tmp_path / f"r{i}.jsonl"
        argv = ["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
                "--quiet", "--out", str(out), "--ray", "local"]  # fmt: skip
        child = Child(argv, tmp_path)
        child.wait_for(["scenario "])
        time.sleep(delay)
        seen: set[int] = set()

        def snap(child: Child = child, seen: set[int] = seen) -> None:
            with contextlib.suppress(psutil.Error):
                seen.update(p.pid for p in psutil.Process(child.proc.pid).children(recursive=True))

        snap()
        sent = child.signal(sig)
        while child.proc.poll() is None:
            snap()
            time.sleep(0.02)
        code = child.finish()
        _check_signalled(child, code, sig)
        if code != 0:
            assert time.monotonic() - sent < 2.0 and "resume with" in child.stderr, child.stderr
        time.sleep(2)
        left = []
        for pid in seen:
            with contextlib.suppress(psutil.Error):
                if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                    left.append(pid)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert not left, f"Ray processes left behind: {left}"


def _solve_in_a_worker(n: int, built: str) -> int:
    """In a pool's worker: n bound solves (seconds each), each inside interrupts.held; the
    file `built` is made once the NLP is built (a C++ call no signal reaches) and solved
    once, so that what follows is IPOPT iterating."""
    from arm_control.optimal import bound
    from arm_control.scenario import spec

    problem = bound.problem_of(spec.load(None))
    bound.solve(problem)
    Path(built).touch()
    for _ in range(n):
        bound.solve(problem)
    return os.getpid()


def test_20d_a_pools_worker_stops_its_solve_when_the_parent_asks(tmp_path):
    """The pattern for solves in worker processes: the parent's stop_workers sends SIGINT,
    the worker's IPOPT stops at its next iteration and the task ends in KeyboardInterrupt."""
    import concurrent.futures
    import multiprocessing

    from arm_control import interrupts

    built = tmp_path / "built"
    ctx = multiprocessing.get_context("fork")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        future = pool.submit(_solve_in_a_worker, 50, str(built))
        # Timed from IPOPT's iterations, not from the build (seconds on a loaded machine).
        waited = time.monotonic()
        while not built.exists() and not future.done() and time.monotonic() - waited < 120:
            time.sleep(0.05)
        time.sleep(0.3)
        assert not future.done()
        pids = list(pool._processes)  # the pool's workers
        sent = time.monotonic()
        interrupts.stop_workers(pids)
        with pytest.raises(KeyboardInterrupt):
            future.result(timeout=10)
        assert time.monotonic() - sent < 2.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "long, short, out",
    [
        (["compare", "--scenarios", "nominal,disturbance", "--controllers", "pd,smc,oracle",
          "--no-bound", "--duration", "300", "--quiet", "--no-rrd", "--out-dir", "out"],
         [*CMP, "--out-dir", "out", "--force"], "out"),
        (["identify", "--generations", "20000", "--population", "32",
          "--out", "w.safetensors"],
         ["identify", "--generations", "2", "--population", "4", "--quiet",
          "--out", "w.safetensors", "--force"], "w.safetensors"),
    ],
    ids=["compare", "identify"],
)  # fmt: skip
def test_17c_a_short_run_into_a_long_runs_output_is_refused(tmp_path, long, short, out):
    """The issue's case with two real processes: a long compare (identify) running, then a
    short one into the same output, which used to finish first and be replaced."""
    first = Child(long, tmp_path)
    try:
        # The long run holds its output once its lock file is there (it prints nothing
        # before its work starts when its output is not a terminal).
        held = files.lock_file(tmp_path / out)
        end = time.monotonic() + 120
        while not held.exists() and first.proc.poll() is None and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(1.0)
        assert first.proc.poll() is None, first.stderr
        second = run_cli(short, tmp_path)
        line = check_error(second.returncode, second.stderr, short[0])
        assert second.returncode == 2 and f"PID {first.proc.pid}" in line, line
    finally:
        first.signal(signal.SIGINT)
        first.finish()
