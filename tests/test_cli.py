"""The command line: outputs, exit codes, and one-line errors for every bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from arm_control.cli import main as cli
from arm_control.closed_loop import metrics

DATA = Path(__file__).parent / "data"


def _run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_writes_json_with_every_key(tmp_path, capsys):
    j = tmp_path / "out" / "run.json"
    code, out, _ = _run(
        capsys, "simulate", "--controller", "oracle", "--duration", "2", "--json", str(j)
    )
    assert code == 0
    assert "oracle" in out and "iae" in out
    r = json.loads(j.read_text())
    for key in ("scenario", "controller", "status", "steps", "sim_time_s", "wall_s", "metrics"):
        assert key in r
    assert r["status"] == "ok" and r["steps"] == 2000 and r["sim_time_s"] == pytest.approx(2.0)
    assert set(r["metrics"]) == set(metrics.METRIC_KEYS)
    assert r["scenario"]["run"]["duration"] == 2.0
    assert r["metrics"]["max_abs_u"] <= 11.0


def test_seed_override_reaches_the_scenario(tmp_path, capsys):
    j = tmp_path / "r.json"
    _run(
        capsys,
        "simulate",
        "--controller",
        "pd",
        "--duration",
        "0.1",
        "--seed",
        "5",
        "--json",
        str(j),
    )
    assert json.loads(j.read_text())["scenario"]["run"]["seed"] == 5


def test_diverged_run_still_writes_its_outputs(tmp_path, capsys):
    j = tmp_path / "d.json"
    code, _, err = _run(
        capsys,
        "simulate",
        "--scenario",
        str(DATA / "diverges.toml"),
        "--controller",
        "pd",
        "--json",
        str(j),
    )
    assert code == 1
    r = json.loads(j.read_text())
    assert r["status"] == "diverged" and 0 < r["t_diverged"] < 10
    assert r["steps"] < 10_000 and "diverged at t =" in err


def _bad(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


BAD_MJCF = {
    "no_hinge.xml": "<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body>"
    "</worldbody></mujoco>",
    "no_motor.xml": "<mujoco><worldbody><body><joint type='hinge' axis='0 -1 0'/>"
    "<geom size='.1' pos='.2 0 0'/></body></worldbody></mujoco>",
    "broken.xml": "<mujoco><worldbody>",
}


@pytest.mark.parametrize(
    "scenario_text, extra, message",
    [
        ('[plant]\nmodel = "missing.xml"\n', [], "MJCF file not found"),
        ('[plant]\nmodel = "broken.xml"\n', [], "cannot compile MJCF"),
        ('[plant]\nmodel = "no_hinge.xml"\n', [], "exactly one joint, a hinge"),
        ('[plant]\nmodel = "no_motor.xml"\n', [], "exactly one actuator, a motor"),
        ("[plant]\ncolour = 1\n", [], "unknown key [plant].colour"),
        ('[run]\nduration = "10"\n', [], "[run].duration must be a number"),
        ("[plant]\numax = 0.0\n", [], "umax must be a finite number > 0"),
        ("[run]\nduration = 0.0\n", [], "duration must be a finite number > 0"),
        ("[run]\ncontrol_dt = 0.0025\n", [], "not a whole multiple"),
        ('name = "x"\n', ["--duration", "-1"], "--duration must be a finite number > 0"),
        ('name = "x"\n', ["--duration", "1e-5"], "shorter than one control tick"),
        ('name = "x"\n', ["--controller", "lqr"], "unknown controller 'lqr'"),
        ('name = "x"\n', ["--plot", "p.xyz"], "--plot"),
        ('name = "x"\n', ["--plot", "noext"], "no extension"),
        ('name = "x"\n', ["--json", "."], "is a folder"),
        ("", [], "the scenario file is empty"),
        ("[controller.afsmc]\nlambda_a = -1.0\n", [], "lambda_a must be a finite number > 0"),
        ("[controller.afsmc]\neps = 0.0\n", [], "eps must be a finite number > 0"),
    ],
)
def test_bad_input_gets_one_line_and_exit_2(tmp_path, capsys, scenario_text, extra, message):
    for name, text in BAD_MJCF.items():
        _bad(tmp_path, name, text)
    sc = _bad(tmp_path, "s.toml", scenario_text)
    code, out, err = _run(capsys, "simulate", "--scenario", sc, "--controller", "pd", *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert message in lines[0]
    assert lines[0].startswith("arm-control simulate: error:")


def test_missing_scenario_file(tmp_path, capsys):
    code, _, err = _run(capsys, "simulate", "--scenario", str(tmp_path / "none.toml"))
    assert code == 2 and "cannot read scenario file" in err


def test_the_installed_entry_point_prints_no_traceback(tmp_path):
    sc = _bad(tmp_path, "s.toml", "[plant]\numax = -1.0\n")
    r = subprocess.run(
        [sys.executable, "-m", "arm_control", "simulate", "--scenario", sc],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "umax" in r.stderr


def test_spawn_without_rrd_or_display_writes_a_file_and_says_why(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    code, out, err = _run(capsys, "simulate", "--controller", "pd", "--duration", "0.2", "--spawn")
    assert code == 0
    written = list(tmp_path.glob("arm-control-*.rrd"))
    assert len(written) == 1 and written[0].stat().st_size > 0
    assert "viewer" in err.lower() and "Traceback" not in err


def test_weights_a_law_does_not_use_are_a_warning_not_an_error(tmp_path, capsys):
    # A loop that passes the same flags to every controller keeps working: pd runs, and
    # one line says that --weights went unused.
    from arm_control.identification import weights
    from arm_control.scenario import spec

    shipped = str(weights.default_path(spec.load()))
    code, _, err = _run(capsys, "simulate", "--controller", "pd", "--duration", "0.05",
                        "--weights", shipped)  # fmt: skip
    lines = err.strip().splitlines()
    assert code == 0 and len(lines) == 1, err
    assert lines[0].startswith("arm-control simulate: warning: --weights") and "unused" in lines[0]


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["simulate", "--controler", "pd"], ["arm-control simulate: error:", "--controler",
                                             "did you mean --controller?"]),
        (["bound", "--grid-td", "0.01"], ["arm-control bound: error:", "did you mean --grid-dt?"]),
        (["simulate", "--controller", "PD"], ["unknown controller 'PD'", "did you mean 'pd'?"]),
        (["simulate", "--controller", "Afsmc"], ["did you mean 'afsmc'?"]),
    ],
)  # fmt: skip
def test_a_mistyped_option_or_name_gets_the_command_and_the_nearest_spelling(capsys, argv,
                                                                           needles):  # fmt: skip
    code = cli.main(argv)
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


def test_a_bare_arm_control_prints_the_help(capsys):
    assert cli.main([]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: arm-control") and "simulate" in out and "tune" in out
    assert err == ""


@pytest.mark.parametrize(
    ("simulated", "wall", "shown"),
    [(10, 0.055, "182x"), (1, 30, "0.033x"), (10, 250, "0.04x"), (1, 1, "1x"), (1, 0.4, "2.5x")],
)
def test_the_pace_of_a_run_is_never_shown_as_0x(simulated, wall, shown):
    from arm_control.cli.simulate import real_time

    assert real_time(simulated, wall) == f"{shown} real time"
