"""Identification (section IV.A): data alignment, determinism, guards, CLI and the numbers."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control import bench
from arm_control.cli import main as cli
from arm_control.identification import de, excitation, weights
from arm_control.identification import fit as identify
from arm_control.identification.excitation import ExcitationError, ExcitationOptions
from arm_control.identification.fit import IdentifyOptions
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import drift, input_gain
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant

SHIPPED = scenario.MODELS_DIR / "paper_weights.safetensors"
SMALL = ExcitationOptions(rollouts=40, duration=0.04, hold=0.01, stride=5)


@pytest.fixture(scope="module")
def paper() -> scenario.Scenario:
    return scenario.load(None)


def _random_rollout(plant, n=30, nstep=25, seed=0):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    theta0 = rng.uniform(-1.3, 1.3, n)
    omega0 = rng.uniform(-3, 3, n)
    v = rng.uniform(-30, 30, (n, nstep))
    return v, excitation.rollout(plant, theta0, omega0, v), theta0, omega0


def test_mujoco_rollout_rows_pair_the_pre_step_state_with_its_acceleration(paper):
    arm = make_plant(paper)
    assert isinstance(arm, MujocoArm)
    v, rec, theta0, omega0 = _random_rollout(arm)
    th, om, u, acc = rec["theta"], rec["omega"], rec["u"], rec["acc"]
    assert_array_equal(th[:, 0], theta0)
    assert_array_equal(om[:, 0], omega0)
    assert_allclose(u, np.clip(v, -11.0, 11.0), rtol=0, atol=1e-12)
    # qacc describes the state before the step with the applied u (eq. 30) ...
    expected = drift(arm.params, th, om, np.cos) + input_gain(arm.params, th, om, "physical") * u
    assert_allclose(acc, expected, rtol=0, atol=1e-9)
    # ... and the next row's state is that step's result: MuJoCo's semi-implicit Euler
    # moves qpos by h times the new velocity.
    h = arm.timestep
    assert_allclose(th[:, 1:] - th[:, :-1], h * om[:, 1:], rtol=0, atol=1e-12)
    # One row off would be far outside that tolerance.
    shifted = drift(arm.params, th[:, 1:], om[:, 1:], np.cos) + u[:, :-1] / arm.params.inertia
    assert np.max(np.abs(acc[:, :-1] - shifted)) > 1e-3


def test_analytic_rollout_pairs_states_with_rk4_steps(paper):
    plant = make_plant(paper.replace(plant={"kind": "analytic-paper-gain"}))
    assert isinstance(plant, AnalyticArm)
    v, rec, _, _ = _random_rollout(plant, n=10, nstep=8)
    th, om, u, acc = rec["theta"], rec["omega"], rec["u"], rec["acc"]
    assert_allclose(acc, plant.accel(th, om, u, np.zeros_like(u)), rtol=0, atol=1e-12)
    t1, w1 = plant.rk4(th[:, 3], om[:, 3], u[:, 3], np.zeros(10), plant.timestep)
    assert_array_equal(th[:, 4], t1)
    assert_array_equal(om[:, 4], w1)


def test_collect_covers_the_region_and_splits_by_rollout(paper):
    data = excitation.collect(paper, SMALL)
    tr, ho = data.train, data.heldout
    assert not set(tr.rollout) & set(ho.rollout)
    assert len(set(ho.rollout)) == 8  # 20% of 40
    reg = data.region
    assert reg.theta_lo == pytest.approx(-1.3, abs=1e-6)
    assert reg.theta_hi == pytest.approx(1.3, abs=1e-6)
    assert reg.omega_max == pytest.approx(2.5)
    assert reg.v_max == pytest.approx(2.5 * 11.0)
    sat = np.abs(tr.v) > 11.0
    assert 0.3 < sat.mean() < 0.9
    assert_allclose(tr.u, np.clip(tr.v, -11, 11), atol=1e-12)
    assert np.all(np.abs(tr.v) <= reg.v_max)


def test_collect_is_deterministic(paper):
    a = excitation.collect(paper, SMALL)
    b = excitation.collect(paper, SMALL)
    c = excitation.collect(paper, dataclasses.replace(SMALL, seed=1))
    for name in ("theta", "omega", "v", "u", "acc", "rollout"):
        assert_array_equal(getattr(a.train, name), getattr(b.train, name))
        assert_array_equal(getattr(a.heldout, name), getattr(b.heldout, name))
    assert not np.array_equal(a.train.v, c.train.v)


def test_noisy_velocity_is_differentiated_segment_by_segment(paper):
    clean = excitation.collect(paper, dataclasses.replace(SMALL, hold=0.02, duration=0.06))
    noisy = excitation.collect(
        paper, dataclasses.replace(SMALL, hold=0.02, duration=0.06, noise=0.002)
    )
    assert_array_equal(clean.train.theta, noisy.train.theta)
    # Held-out data are the plant's own; training data are what the sensor gives.
    assert_array_equal(clean.heldout.acc, noisy.heldout.acc)
    err = noisy.train.acc - clean.train.acc
    rms = float(np.sqrt(np.mean(err**2)))
    # MuJoCo's Euler treats damping implicitly, so the velocity's slope is qacc scaled by
    # I / (I + h d): about 1% below, well inside this bound; noise adds ~0.1 rad/s^2.
    assert 0.0 < rms < 0.03 * float(np.std(clean.train.acc)) + 0.5
    assert float(np.sqrt(np.mean((noisy.train.omega - clean.train.omega) ** 2))) < 0.002


def test_an_arm_that_cannot_be_excited_raises_one_line(paper):
    tiny = paper.replace(plant={"umax": 1e-7})
    with pytest.raises(ExcitationError, match="torque explains") as err:
        excitation.collect(tiny, SMALL)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="v_factor"):
        ExcitationOptions(v_factor=1.0)


def test_identify_is_deterministic_and_improves_on_the_initial_population(paper):
    opts = IdentifyOptions(generations=15, population=8, excitation=SMALL)
    a = identify.identify(paper, opts)
    b = identify.identify(paper, opts)
    assert_array_equal(a.network.params, b.network.params)
    assert [g.best for g in a.result.trace] == [g.best for g in b.result.trace]
    assert a.result.fun < a.result.trace[0].best
    assert a.result.evaluations == 8 * 16
    c = identify.identify(paper, dataclasses.replace(opts, seed=1))
    assert not np.array_equal(a.network.params, c.network.params)


def test_faithful_mode_evolves_every_weight(paper):
    opts = IdentifyOptions(mode="faithful", generations=5, population=6, excitation=SMALL)
    ident = identify.identify(paper, opts)
    assert ident.result.x.shape == (opts.arch.size,)
    assert_array_equal(ident.network.params, ident.result.x)
    lo, hi = identify.bounds("faithful", opts.arch)
    assert lo.shape == (opts.arch.size,) and np.all(ident.result.x >= lo)
    assert identify.bounds("hybrid", opts.arch)[0].shape == (opts.arch.n_nonlinear,)


def test_the_final_j_is_the_training_mean_square_error(paper):
    ident = identify.identify(
        paper, IdentifyOptions(generations=10, population=6, excitation=SMALL)
    )
    tr = ident.data.train
    p = ident.network.predict(tr.theta, tr.omega, tr.v)
    # J = mean(e_m^2) / var(x_ddot) on the training samples (eq. 14, as a mean square).
    assert_allclose(
        ident.result.fun, np.mean((tr.acc - p["acc_hat"]) ** 2) / np.var(tr.acc), rtol=1e-6
    )
    assert ident.metrics["nmse_train"] == pytest.approx(ident.result.fun, rel=1e-6)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"mode": "greedy"}, "mode must be one of"),
        ({"population": 3}, "population must be an integer >= 4"),
        ({"F": 0.0}, "F must be a finite number in"),
        ({"C": 2.0}, "C must be a finite number in"),
        ({"generations": 0}, "generations must be an integer >= 1"),
        ({"noise": -1.0}, "noise"),
        ({"hidden": 0}, "hidden"),
    ],
)
def test_bad_identify_options_raise_option_errors(change, match):
    from arm_control.errors import OptionError

    with pytest.raises(OptionError, match=match):
        IdentifyOptions(**change)


def test_cli_writes_weights_json_and_plot(tmp_path, capsys):
    out, js, png = tmp_path / "w.safetensors", tmp_path / "r.json", tmp_path / "p.png"
    args = [
        "identify",
        "--generations",
        "4",
        "--population",
        "6",
        "--quiet",
        "--out",
        str(out),
        "--json",
        str(js),
        "--plot",
        str(png),
        "--compare-modes",
    ]
    assert cli.main(args) == 0
    report = json.loads(js.read_text())
    for key in (
        "nmse_heldout",
        "f_rel_rmse",
        "g_rel_rmse",
        "phi_rmse_over_umax",
        "generations",
        "evaluations",
        "wall_s",
        "final_J",
        "trace",
        "mode",
        "seed",
    ):
        assert key in report
    assert report["mode"] == "hybrid" and report["other_mode"]["mode"] == "faithful"
    assert report["generations"] == 4 and len(report["trace"]) == 5
    assert png.stat().st_size > 10_000
    net = weights.load(out, scenario.load(None))
    h = IdentifyOptions().hidden  # W1 (2 H), b1 (H), rho (1), alpha and beta (H + 1 each)
    assert_array_equal(net.params.shape, (5 * h + 3,))
    # An existing --out is kept unless --force.
    assert cli.main(args) == 2
    assert "exists and holds results; pass --force" in capsys.readouterr().err
    assert cli.main([*args, "--force"]) == 0


def test_ctrl_c_in_the_search_writes_the_weights_and_json_and_names_the_plot(
    tmp_path, capsys, interrupt_at
):
    # The plot of an interrupted search is not drawn: it takes 4-5 s (matplotlib imported
    # already, at load 9), and an exit after a signal must come within 2 s (issue 24,
    # defect 13). The JSON lists it as not written; the weights and the JSON are written.
    interrupt_at(identify.Objective, "__call__", 5)  # at the fourth generation
    out, js, png = tmp_path / "w.safetensors", tmp_path / "r.json", tmp_path / "p.png"
    args = [
        "identify",
        "--generations",
        "50",
        "--population",
        "6",
        "--quiet",
        "--out",
        str(out),
        "--json",
        str(js),
        "--plot",
        str(png),
    ]
    assert cli.main(args) == 130
    assert "interrupted" in capsys.readouterr().err
    report = json.loads(js.read_text())
    assert report["status"] == "interrupted" and report["generations"] == 3
    assert weights.metadata(out)["status"] == "interrupted"
    assert report["not_written"] == [f"--plot {png}"] and not png.exists()


def test_cli_bad_option_is_one_line_and_exit_2(capsys):
    assert cli.main(["identify", "--population", "3", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "population must be an integer >= 4" in err


def test_time_generation_reports_ours_and_scipy(paper):
    t = bench.time_generation(paper, population=8, generations=2)
    assert t["ours_s"] > 0 and t["scipy_s"] > 0
    h = IdentifyOptions().hidden  # hybrid evolves W1 (2 H), b1 (H) and rho (1)
    assert t["population"] == 8 and t["dimension"] == 3 * h + 1


@pytest.fixture(scope="module")
def shipped_run(paper) -> tuple[identify.Identification, dict]:  # type: ignore[type-arg]
    """The identification with the shipped file's seed and settings, run once."""
    meta = weights.metadata(SHIPPED)
    opts = IdentifyOptions.from_dict(meta["options"])
    return identify.identify(paper, opts), meta


@pytest.mark.slow
def test_the_default_identification_meets_the_numbers(shipped_run):
    ident, _ = shipped_run
    m = ident.metrics
    assert ident.options == IdentifyOptions()  # the shipped file uses the defaults
    assert m["nmse_heldout"] <= 1e-3
    assert m["f_rel_rmse"] <= 0.02
    assert m["g_rel_rmse"] <= 0.02
    assert m["phi_rmse_over_umax"] <= 0.02
    # Aimed well past the floors: these hold with a wide margin.
    assert m["nmse_heldout"] <= 1e-6 and m["f_rel_rmse"] <= 2e-3
    assert math.isclose(m["umax_hat"], 11.0, rel_tol=2e-3)
    assert ident.result.status is de.Status.MAX_GENERATIONS


@pytest.mark.slow
def test_identify_reproduces_the_shipped_weights(shipped_run):
    ident, meta = shipped_run
    shipped = weights.load(SHIPPED, scenario.load(None))
    assert_allclose(ident.network.params, shipped.params, rtol=0, atol=1e-6)
    for k, v in vars(shipped.norm).items():
        assert getattr(ident.network.norm, k) == pytest.approx(v, rel=1e-12)
    assert ident.result.fun == pytest.approx(meta["final_J"], rel=1e-6)
    assert Path(SHIPPED).stat().st_size < 100_000


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--hidden", "3000000"], "--hidden 3000000"),  # tried 1.47 TB after 10 s
        (["--rollouts", "100000000"], "--rollouts 100000000"),  # "unexpected MemoryError"
        (["--generations", "1000000000"], "--generations 1000000000"),
        (["--population", "10000", "--hidden", "2000"], "--population 10000"),
        (["--mode", "faithful", "--hidden", "100000", "--rollouts", "4000"], "faithful mode"),
    ],
)
def test_an_identification_too_large_for_memory_is_refused_before_it_starts(
    monkeypatch, capsys, argv, named
):
    from arm_control import sizes
    from arm_control.identification import excitation

    monkeypatch.setattr(sizes, "memory", lambda: 16 * 2**30)

    def never(*args, **kwargs):
        raise AssertionError("the excitation ran")

    monkeypatch.setattr(excitation, "collect", never)
    assert cli.main(["identify", *argv, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err
    assert "needs about" in err and "more than the 8 GiB a run may use" in err


def test_the_memory_estimate_passes_the_defaults_and_grows_with_each_size(paper):
    from arm_control.errors import OptionError
    from arm_control.identification import fit

    base = fit.IdentifyOptions()
    need = fit.memory_need(base, 1, 0.001)[0]
    assert need < 64 * 2**20  # the shipped settings: a few MiB
    ex = dataclasses.replace(base.excitation, rollouts=4000)
    for bigger in (
        dataclasses.replace(base, hidden=40),
        dataclasses.replace(base, population=160),
        dataclasses.replace(base, generations=10**7),
        dataclasses.replace(base, excitation=ex),
    ):
        assert fit.memory_need(bigger, 1, 0.001)[0] > need
    # The API checks too, also on data already collected.
    data = excitation.collect(paper, ExcitationOptions(rollouts=20))
    with pytest.raises(OptionError, match="needs about"):
        fit.identify(None, dataclasses.replace(base, hidden=3_000_000), data=data)


def test_identify_warns_of_a_network_that_fits_poorly(tmp_path, capsys):
    # Two generations of four members: far from a fit, which the run must say.
    out = tmp_path / "w.safetensors"
    argv = ["identify", "--generations", "2", "--population", "4", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    from arm_control.identification import weights as weights_mod
    from arm_control.scenario import spec as spec_mod

    why = weights_mod.poor_reason(weights_mod.metadata(out), spec_mod.load())
    assert why is not None
    lines = [x for x in err.splitlines() if "warning:" in x]
    assert len(lines) == 1 and "fits the arm poorly" in lines[0] and "contacts off" in lines[0]


def test_a_rollout_mujoco_resets_is_refused_not_taken_as_data(paper):
    # The rollout of a start MuJoCo resets gave finite rows: omega 1e300 paired with the
    # reset arm's acceleration, silently part of the training data.
    plant = make_plant(paper)
    with pytest.raises(ExcitationError, match=r"bad state in 1 of 3 excitation rollouts"):
        excitation.rollout(plant, np.zeros(3), np.array([0.0, 1e300, 0.0]), np.zeros((3, 10)))
    excitation.rollout(plant, np.zeros(3), np.zeros(3), np.zeros((3, 10)))


def test_the_summary_line_shows_no_nan(paper):
    # A network whose normal equations were singular has no error: an en dash, not "nan".
    from arm_control.cli import identify as identify_cli

    ident = identify.identify(paper, IdentifyOptions(generations=1, population=4))
    metrics = dict(ident.metrics, nmse_heldout=math.nan)
    metrics["metrics_per_joint"] = dict(metrics["metrics_per_joint"], level=[math.inf])
    line = identify_cli._line(dataclasses.replace(ident, metrics=metrics))
    assert "nan" not in line and "inf" not in line and "nmse_heldout \u2013" in line


def test_cli_path_rollouts_start_near_the_reference_and_report_the_errors_along_it(
    tmp_path, capsys
):
    out, js = tmp_path / "w.safetensors", tmp_path / "r.json"
    args = ["identify", "--generations", "2", "--population", "4", "--rollouts", "40"]
    assert cli.main([*args, "--path-rollouts", "30", "--out", str(out), "--json", str(js)]) == 0
    line = capsys.readouterr().out
    assert "along the reference f_rel_rmse" in line and "G_rel_rmse" in line
    report = json.loads(js.read_text())
    for key in ("f_rel_rmse_path", "g_rel_rmse_path", "G_rel_rmse_path"):
        assert math.isfinite(report[key]) and report[key] == max(report["metrics_per_joint"][key])
    meta = weights.metadata(out)
    assert meta["options"]["excitation"]["path_rollouts"] == 30
    # The weights' options give the same excitation back.
    assert IdentifyOptions.from_dict(meta["options"]).excitation.path_rollouts == 30
    # 32 of the 40 box rollouts and 24 of the 30 path ones train, 6 samples each.
    assert report["samples"]["train"] == (32 + 24) * 6
    assert cli.main([*args, "--path-rollouts", "-1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--path-rollouts must be an integer >= 0" in err


def test_closed_loop_rounds_identify_again_on_the_states_the_controller_visited(tmp_path, capsys):
    from arm_control.experiments import refine

    out, js = tmp_path / "w.safetensors", tmp_path / "r.json"
    args = ["identify", "--generations", "2", "--population", "4", "--rollouts", "40"]
    args += ["--path-rollouts", "20", "--closed-loop", "afsmc", "--rounds", "2"]
    assert cli.main([*args, "--out", str(out), "--json", str(js)]) == 0
    said = capsys.readouterr().out
    assert "round 1: afsmc on the network before ran ok" in said and "round 2:" in said
    report = json.loads(js.read_text())
    loop = report["closed_loop"]
    assert loop["controller"] == "afsmc" and len(loop["rounds"]) == 2
    # The top level is the network --out holds: the last round's.
    assert report["final_J"] == loop["rounds"][1]["final_J"] != loop["first"]["final_J"]
    assert weights.metadata(out)["closed_loop"] == {"controller": "afsmc", "rounds": 2}
    # Round 1 is afsmc on the first network, then the same options on the reference and the
    # states that run visited, the box's rollouts unchanged.
    sc = scenario.load(None)
    first = identify.identify(sc, IdentifyOptions.from_dict(weights.metadata(out)["options"]))
    assert first.result.fun == loop["first"]["final_J"]
    trace = refine.run_on(sc, "afsmc", first.network)
    from arm_control.closed_loop.metrics import of_trace

    assert loop["rounds"][0]["run_iae"] == of_trace(trace)["iae"]
    th, om = refine.visited_states(trace)
    assert loop["rounds"][0]["visited_states"] == len(th) == 10000
    ex = first.options.excitation_options()
    plant = make_plant(sc)
    reg = excitation.scenario_region(sc, ex, plant)
    path = reg.on_path(np.concatenate([reg.path_theta, th]), np.concatenate([reg.path_omega, om]))
    again = identify.identify(None, first.options, data=excitation.collect_from(plant, path, ex))
    assert again.result.fun == loop["rounds"][0]["final_J"]
    box = again.data.from_box(again.data.train).theta
    assert_array_equal(box, first.data.from_box(first.data.train).theta)


@pytest.mark.parametrize("call", [4, 5])
def test_a_ctrl_c_in_a_closed_loop_round_keeps_the_network_before_it(
    tmp_path, capsys, interrupt_at, call
):
    # The first search runs Objective 3 times (its start and 2 generations); the 4th call
    # is round 1's start (no member yet), the 5th its first generation.
    interrupt_at(identify.Objective, "__call__", call)
    out, js, png = tmp_path / "w.safetensors", tmp_path / "r.json", tmp_path / "p.png"
    args = ["identify", "--generations", "2", "--population", "4", "--rollouts", "40", "--quiet"]
    args += ["--path-rollouts", "20", "--closed-loop", "pd", "--out", str(out), "--json", str(js)]
    assert cli.main([*args, "--plot", str(png)]) == 130
    assert f"not written after the interrupt: --plot {png}" in capsys.readouterr().err
    report = json.loads(js.read_text())
    loop = report["closed_loop"]
    assert loop["interrupted"] is True and report["not_written"] == [f"--plot {png}"]
    assert len(loop["rounds"]) == 1 and loop["rounds"][0]["saved"] is False
    assert loop["rounds"][0]["status"] == "interrupted"
    # --out and the top level are the first search's network, complete.
    meta = weights.metadata(out)
    assert meta["status"] == report["status"] == "max_generations" and "closed_loop" not in meta
    assert meta["final_J"] == loop["first"]["final_J"] == report["final_J"]
    assert not png.exists()
