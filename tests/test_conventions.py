"""The command line's conventions: --version, JSON on stdout, a closed pipe, did-you-mean,
examples in every --help, progress bars only on a terminal, units and en dashes in tables."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from arm_control import __version__
from arm_control.cli import common
from arm_control.cli import main as cli
from arm_control.cli.simulate import format_metrics
from arm_control.cli.sweep import format_table


def _run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_version(capsys):
    code, out, _ = _run(capsys, "--version")
    assert code == 0 and out.strip() == f"arm-control {__version__}"


def test_json_dash_writes_one_document_to_stdout_and_everything_else_to_stderr(capsys):
    code, out, err = _run(
        capsys, "simulate", "--controller", "pd", "--duration", "0.2", "--json", "-"
    )
    assert code == 0
    doc = json.loads(out)  # stdout is the JSON and nothing else
    assert doc["controller"] == "pd" and doc["status"] == "ok"
    assert "scenario paper" in err and "iae" in err


def test_json_dash_gives_one_document_when_a_command_writes_its_json_twice(capsys):
    # identify --compare-modes writes its report after each mode.
    code, out, _ = _run(
        capsys, "identify", "--generations", "2", "--population", "4", "--compare-modes",
        "--quiet", "--json", "-",
    )  # fmt: skip
    assert code == 0
    assert "other_mode" in json.loads(out)


@pytest.mark.parametrize("unbuffered", ["1", ""])
def test_a_closed_pipe_ends_quietly_and_loses_no_output(tmp_path, unbuffered):
    # The reader is gone before the first line (as `simulate | head -0`), buffered or not:
    # no message, exit 141, and the files asked for are written all the same.
    out = tmp_path / "run.json"
    cmd = [sys.executable, "-m", "arm_control", "simulate", "--controller", "pd", "--duration",
           "0.5", "--json", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": unbuffered}
    r, w = os.pipe()
    os.close(r)
    try:
        done = subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, env=env, timeout=120)
    finally:
        os.close(w)
    assert done.stderr.decode() == "" and done.returncode == cli.EXIT_BROKEN_PIPE
    assert json.loads(out.read_text())["status"] == "ok"


def test_head_1_reads_the_header_line():
    # `simulate | head -1`: the first line is the header, and the command ends quietly
    # (141 if it printed after the reader left, 0 if everything fit in the pipe first).
    cmd = [sys.executable, "-m", "arm_control", "simulate", "--controller", "pd", "--duration", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    code = proc.wait(timeout=120)
    assert first.startswith(b"scenario paper")
    assert err == "" and code in (0, cli.EXIT_BROKEN_PIPE)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulat"], "unknown command 'simulat'; did you mean 'simulate'?"),
        (["comprae"], "did you mean 'compare'?"),
        (["xyzzy"], "commands are: simulate"),
        (["simulate", "--controller", "afsm"], "did you mean 'afsmc'?"),
        (["compare", "--controllers", "pd,nnsm"], "did you mean 'nnsmc'?"),
        (["sweep", "--controllers", "orcale"], "did you mean 'oracle'?"),
    ],
)
def test_did_you_mean(capsys, argv, needle):
    code, _, err = _run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and needle in err, err


@pytest.mark.parametrize("command", list(cli.COMMANDS))
def test_every_help_has_examples_that_parse(capsys, command):
    code, out, _ = _run(capsys, command, "--help")
    assert code == 0 and "examples:" in out
    for _, line in cli.EXAMPLES[command]:
        assert line in out
        # Each example is a valid command line for the parser (its shell part cut off).
        words = line.split("|")[0].split()[1:]
        cli.build_parser(words[0]).parse_args(words)


def test_one_meaning_per_flag_name():
    # --force replaces existing results wherever it is listed; accepting weights of another
    # arm is --force-weights; --controllers takes a list and --controller one name.
    for command in ("simulate", "compare", "sweep"):
        p = cli.build_parser(command)
        sub = next(a for a in p._actions if a.dest == "command").choices[command]
        shown = {s: a for a in sub._actions if a.help != "==SUPPRESS==" for s in a.option_strings}
        assert "--force-weights" in shown
        if "--force" in shown:
            assert "replace" in shown["--force"].help
        assert ("--controller" in shown) == (command == "simulate")
        assert ("--controllers" in shown) == (command != "simulate")


def test_the_old_spellings_still_work(capsys):
    args = cli.build_parser("sweep").parse_args(["sweep", "--controller", "pd"])
    assert args.controllers == "pd"
    args = cli.build_parser("simulate").parse_args(["simulate", "--force"])
    assert args.force is True  # the old spelling of --force-weights, hidden and silent
    assert capsys.readouterr().err == ""


def test_identify_draws_no_progress_bar_when_stderr_is_a_file(tmp_path):
    err = tmp_path / "err.txt"
    with open(err, "w") as f:
        code = subprocess.run(
            [sys.executable, "-m", "arm_control", "identify", "--generations", "30",
             "--population", "4"],
            stdout=subprocess.DEVNULL, stderr=f, timeout=300,
        ).returncode  # fmt: skip
    assert code == 0
    text = err.read_text()
    assert "DE" not in text and "\r" not in text, text


def test_progress_is_drawn_on_a_terminal_only(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert common.progress(3, False, "x").disable
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    bar = common.progress(3, False, "x")
    assert not bar.disable
    bar.close()


def test_tables_carry_units_and_show_times_that_never_happened_as_never():
    text = format_metrics(
        {"pd": {"status": "ok", "metrics": {"iae": 1.5, "t_reach": None, "t_settle": None}}}
    )
    header, units, row = text.splitlines()
    assert header.split()[:4] == ["controller", "status", "iae", "rms_error_after_1s"]
    assert units.split() == ["rad", "s", "rad", "rad", "s", "s", "share", "N", "m"]
    # A time that never happened is "never" (issue 24, #24); any other missing figure an
    # en dash.
    assert row.split()[3:7] == ["\u2013", "\u2013", "never", "never"] and "None" not in text
    text = format_table({"controllers": {"pd": {"episodes": 3, "iae_mean": 0.5}}})
    assert text.splitlines()[1].split()[:2] == ["rad", "s"]


def test_json_dash_on_sweep_keeps_its_results_file_where_it_was(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(
        capsys, "sweep", "--n", "2", "--chunk", "2", "--duration", "0.05", "--controllers", "pd",
        "--quiet", "--json", "-",
    )  # fmt: skip
    assert code == 0 and json.loads(out)["n"] == 2
    assert (tmp_path / "runs" / "sweep.jsonl").is_file() and not (tmp_path / "-.jsonl").exists()
