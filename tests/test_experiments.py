"""The comparative experiment: the paper's numbers, the demo's files, the README's table."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from arm_control.cli import main as cli
from arm_control.experiments import compare, factory, ladder
from arm_control.experiments.factory import ABLATIONS, LADDER
from arm_control.experiments.ladder import SCENARIOS
from arm_control.outputs import report
from arm_control.scenario import spec as scenario

ROOT = Path(__file__).resolve().parent.parent


def _update_readme():
    spec = importlib.util.spec_from_file_location(
        "update_readme", ROOT / "scripts" / "update_readme.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def full():
    """compare --ablation on the default scenario with the shipped weights."""
    base = scenario.load()
    models = factory.Models.load(base, ablation=True)
    cmp = compare.compare(base, models, compare.CompareOptions(ablation=True))
    assert not cmp.interrupted
    return cmp.result


@pytest.mark.slow
def test_the_numbers_of_the_issue_hold(full):
    t = full["scenarios"]
    nom, dist = t["nominal"], t["disturbance"]
    assert nom["afsmc"]["t_reach"] <= 0.3
    assert nom["afsmc"]["iae"] <= 1.5 * nom["oracle"]["iae"]
    assert nom["afsmc"]["iae"] <= nom["nnsmc_no_de"]["iae"] / 3
    assert nom["afsmc"]["iae"] < nom["pd"]["iae"]
    assert dist["afsmc"]["iae"] < dist["nnsmc"]["iae"]
    assert dist["afsmc"]["iae"] <= 1.5 * dist["oracle"]["iae"]
    umax = scenario.load().umax
    for name, row in t.items():
        assert row["afsmc"]["iae"] <= 1.05 * row["nnsmc"]["iae"], name
        for ctrl, m in row.items():
            assert m["status"] == "ok", (name, ctrl)
            assert m["max_abs_u"] <= umax + 1e-9, (name, ctrl)


@pytest.mark.slow
def test_the_ablation_runs_every_switch_on_every_scenario(full):
    abl = full["ablation"]
    assert set(abl) == set(SCENARIOS)
    for row in abl.values():
        assert set(row) == set(ABLATIONS)
    # Removing phi_hat lets v_FA wind up under saturation: the probe's pitfall 3.
    assert abl["nominal"]["no_phi_hat"]["iae"] > 5 * abl["nominal"]["afsmc"]["iae"]


@pytest.mark.slow
def test_readme_results_are_what_compare_produces(full):
    upd = _update_readme()
    readme = (ROOT / "README.md").read_text()
    assert upd.block_of(readme) == report.results_markdown(full).strip("\n"), (
        "README.md's results block is stale: run .venv/bin/python scripts/update_readme.py"
    )


def test_demo_writes_every_file_it_promises(tmp_path, capsys):
    from arm_control.cli import demo

    out = tmp_path / "latest"
    assert cli.main(["demo", "--out-dir", str(out), "--quiet"]) == 0
    for name in demo.DEMO_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    result = json.loads((out / "metrics.json").read_text())
    assert set(result["scenarios"]["nominal"]) == set(LADDER)
    text = capsys.readouterr().out
    assert str(out) in text and "afsmc" in text
    assert "![fig05-08_afsmc_nominal.png]" in (out / "report.md").read_text()


def test_compare_json_has_the_documented_shape(tmp_path, capsys):
    j = tmp_path / "c.json"
    code = cli.main(
        [
            "compare",
            "--scenarios",
            "nominal,noise",
            "--controllers",
            "pd,oracle",
            "--duration",
            "1",
            "--json",
            str(j),
            "--out-dir",
            str(tmp_path / "o"),
            "--quiet",
            "--no-rrd",
        ]
    )
    assert code == 0
    r = json.loads(j.read_text())
    assert set(r["scenarios"]) == {"nominal", "noise"}
    assert set(r["scenarios"]["noise"]) == {"pd", "oracle"}
    assert {"iae", "t_reach", "status"} <= set(r["scenarios"]["noise"]["pd"])
    assert (tmp_path / "o" / "error_noise.png").is_file()


def test_a_diverging_controller_does_not_stop_the_comparison(tmp_path, capsys):
    # On this scenario PD diverges; the oracle still runs and finishes.
    code = cli.main(
        [
            "compare",
            "--scenario",
            str(ROOT / "tests" / "data" / "diverges.toml"),
            "--scenarios",
            "nominal",
            "--controllers",
            "pd,oracle",
            "--force",
            "--json",
            str(tmp_path / "d.json"),
            "--out-dir",
            str(tmp_path / "o"),
            "--quiet",
            "--no-rrd",
        ]
    )
    r = json.loads((tmp_path / "d.json").read_text())["scenarios"]["nominal"]
    assert code == 0
    assert r["pd"]["status"] == "diverged" and r["oracle"]["status"] == "ok"
    assert "diverged at" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenarios", "nominal,storm"], "unknown scenario 'storm'"),
        (["--controllers", "pd,lqr"], "unknown controller 'lqr'"),
        (["--scenarios", ","], "no scenario given"),
        (["--controllers", "pd,pd"], "named more than once: pd"),
    ],
)
def test_bad_names_get_one_line(tmp_path, capsys, argv, message):
    code = cli.main(["compare", "--out-dir", str(tmp_path), "--quiet", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0]


def test_weights_of_another_arm_are_refused_unless_forced(tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text('[plant]\nkind = "analytic-paper-gain"\n')
    argv = [
        "compare",
        "--scenario",
        str(other),
        "--scenarios",
        "nominal",
        "--controllers",
        "afsmc",
        "--duration",
        "0.5",
        "--out-dir",
        str(tmp_path / "o"),
        "--quiet",
        "--no-rrd",
    ]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "belong to another arm" in err[0] and "--force-weights" in err[0]
    with pytest.warns(UserWarning):
        assert cli.main([*argv, "--force-weights"]) == 0


@pytest.mark.parametrize("key, value", [("lambda_a", "0.0"), ("eps", "-0.1")])
def test_bad_gains_get_one_line(tmp_path, capsys, key, value):
    f = tmp_path / "g.toml"
    f.write_text(f"[controller.afsmc]\n{key} = {value}\n")
    code = cli.main(["compare", "--scenario", str(f), "--out-dir", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and key in err[0]


def test_ctrl_c_during_compare_keeps_the_runs_that_finished(tmp_path, capsys, monkeypatch):
    real = ladder.simulate
    calls = []

    def interrupted(*args, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(ladder, "simulate", interrupted)
    out = tmp_path / "o"
    code = cli.main(
        [
            "compare",
            "--scenarios",
            "nominal",
            "--controllers",
            "pd,smc,oracle",
            "--duration",
            "0.5",
            "--out-dir",
            str(out),
            "--quiet",
        ]
    )
    assert code == 130
    r = json.loads((out / "metrics.json").read_text())
    assert r["interrupted"] is True
    assert set(r["scenarios"]["nominal"]) == {"pd", "smc"}
    assert (out / "compare.rrd").is_file() and "Interrupted" in (out / "report.md").read_text()
