"""scripts/bench_identify.py: the multi-seed benchmark of the identification's optimisers."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location(
        "bench_identify", ROOT / "scripts" / "bench_identify.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up there
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        del sys.modules[spec.name]


def test_quantile_matches_numpy_and_ranks_never_last(bench):
    xs = [3.0, 1.0, 4.0, 1.5, 9.0, 2.6]
    for q in (0.0, 0.25, 0.5, 0.75, 1.0):
        assert bench.quantile(xs, q) == pytest.approx(float(np.quantile(xs, q)), rel=1e-12)
    assert bench.quantile([1.0, None, 2.0], 0.5) == 2.0
    assert bench.quantile([1.0, None, None], 0.5) is None
    assert bench.quantile([1.0, 2.0, None], 0.75) is None  # interpolates towards "never"
    s = bench.spread([1.0, None, 3.0, 2.0])
    assert (s["median"], s["min"], s["max"], s["never"]) == (2.5, 1.0, None, 1)


@pytest.mark.parametrize(
    "argv",
    [
        ["--seeds", "0"],
        ["--generations", "0"],
        ["--population", "3"],
        ["--methods", "ours-hybrid,nope"],
        ["--target", "-1"],
        ["--bogus"],
    ],
)
def test_bad_options_are_one_line_errors(bench, argv, capsys):
    try:
        code = bench.main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("bench_identify: error:")


@pytest.mark.slow
def test_quick_run_reports_every_seed_and_consistent_summaries(bench, tmp_path, capsys):
    out = tmp_path / "bench.json"
    # A loose target, so that "time to reach" has both reached and never-reached seeds.
    assert bench.main(["--quick", "--target", "0.05", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    table = capsys.readouterr().out
    st = report["settings"]
    assert st["seeds"] == [0, 1, 2] and st["quick"] is True
    assert st["budget_evaluations"] == st["population"] * (st["generations"] + 1)
    assert [m["method"] for m in report["methods"]] == [m.name for m in bench.METHODS]
    for m in report["methods"]:
        assert m["label"] in table
        runs = m["runs"]
        assert [r["seed"] for r in runs] == st["seeds"]
        for r in runs:
            assert r["evaluations"] == st["budget_evaluations"]
            assert math.isfinite(r["final_J"]) and r["nmse_heldout"] > 0 and r["wall_s"] > 0
            if r["reach_s"] is None:
                assert r["reach_evaluations"] is None and r["final_J"] > st["target"]
            else:
                assert 0 < r["reach_s"] <= r["wall_s"] and r["final_J"] <= st["target"]
                assert 0 < r["reach_evaluations"] <= r["evaluations"]
        for key, s in m["summary"].items():
            values = [r[key] for r in runs]
            finite = sorted(v for v in values if v is not None)
            assert s["never"] == len(values) - len(finite)
            for q in ("q25", "median", "q75"):
                if s[q] is None:  # falls on a "never"
                    assert s["never"] > 0
                else:
                    assert finite[0] <= s[q] <= finite[-1]
            if s["median"] is None:
                assert s["never"] >= len(values) / 2
            if s["q25"] is not None and s["median"] is not None:
                assert s["q25"] <= s["median"]
            if s["median"] is not None and s["q75"] is not None:
                assert s["median"] <= s["q75"]
    # Our hybrid DE on a seed is `identify` with that seed: the same data and search stream.
    from arm_control.identification import fit
    from arm_control.scenario import spec

    opts = fit.IdentifyOptions(seed=1, generations=st["generations"])
    ident = fit.identify(spec.load(None), opts)
    ours = next(m for m in report["methods"] if m["method"] == "ours-hybrid")
    assert ours["runs"][1]["final_J"] == ident.result.fun


def test_the_gradient_fit_script_is_seeded_and_reports_each_width(tmp_path, capsys):
    from script_module import load

    gradient = load("gradient_fit")
    argv = ["--rollouts", "20", "--hidden", "2,3", "--steps", "5", "--json"]
    assert gradient.main([*argv, str(tmp_path / "a.json")]) == 0
    assert gradient.main([*argv, str(tmp_path / "b.json")]) == 0
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert [f["hidden"] for f in a["fits"]] == [2, 3]
    for fa, fb in zip(a["fits"], b["fits"], strict=True):
        fa.pop("wall_s"), fb.pop("wall_s")
        assert fa == fb
        assert all(len(fa[k]) == 1 for k in gradient.FIGURES)  # the paper's one joint
    assert gradient.main(["--scenario", str(tmp_path / "none.toml")]) == 2
    assert "gradient_fit: error:" in capsys.readouterr().err
    # A --json whose folder is missing is refused before the fits, not after them.
    with pytest.raises(SystemExit) as exc:
        gradient.main([*argv, str(tmp_path / "gone" / "c.json")])
    assert exc.value.code == 2 and "its folder does not exist" in capsys.readouterr().err
