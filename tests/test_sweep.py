"""The batched sweep: against the single-arm loop, determinism, resume, bad input, divergence."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.cli import main as cli
from arm_control.closed_loop import batched, metrics
from arm_control.closed_loop import core as loop
from arm_control.control import laws
from arm_control.control.batch_estimators import BatchModelEstimator
from arm_control.control.estimators import ModelEstimator
from arm_control.experiments import factory as controllers
from arm_control.experiments import sweep
from arm_control.identification import network
from arm_control.plant.mujoco_arm import make_plant
from arm_control.scenario import spec as scenario

LAWS = controllers.CONTROLLERS


@pytest.fixture(scope="module")
def short():
    return scenario.load().replace(run={"duration": 0.5})


def _fallback(plant):
    # The network laws run on the shipped network, in both paths.
    return controllers.network_estimator(scenario.load(), None)


def _single(name, sc, base=None):
    """loop.simulate of the law `name` on the single-arm scenario `sc` of sweep `base`."""
    plant = make_plant(sc)
    if name == "oracle":
        law = laws.Oracle(sc.controller.oracle, plant.params)
    else:
        # The sweep builds the untrained network once, on the nominal scenario.
        untrained = network.untrained_estimator(base or sc, controllers.UNTRAINED_SEED)
        law = controllers.build(name, sc, plant, estimator=_fallback(plant), untrained=untrained)
    return loop.simulate(sc, law, plant=plant)


def _chunk(name, sc, eps, **kw):
    plant = batched.nominal_plant(sc)
    law = batched.make_law(name, sc, plant, eps, estimator=_fallback(plant))
    return batched.run_chunk(sc, law, eps, plant=plant, threads=kw.pop("threads", 1), **kw)


VARIANTS = {
    "plain": {},
    # Five physics steps per tick with velocity noise: rollout's per-substep disturbance and
    # each episode's own noise stream.
    "substeps_noise": {"run": {"control_dt": 0.005}, "sensor": {"velocity_noise": 0.02}},
    # A payload mid-run: the masses change in the batch and the oracle is told.
    "payload": {"payload": {"mass_scale": 1.4, "time": 0.2}},
}


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name", LAWS)
def test_batched_chunk_equals_the_single_loop(short, name, variant):
    sc = short.replace(**VARIANTS[variant])
    eps = batched.draw_episodes(sc, 3, seed=11)
    tr = _chunk(name, sc, eps)
    ms = batched.chunk_metrics(sc, tr, 11.0)
    for b in range(3):
        ref = _single(name, batched.episode_scenario(sc, eps, b), sc)
        assert ref.status == "ok" and tr.reason[b] is None
        assert tr.done[b] == len(ref.t)
        assert_allclose(tr.t, ref.t, rtol=0, atol=1e-12)
        for channel in ("theta", "omega", "v", "u"):
            assert_allclose(getattr(tr, channel)[:, b], getattr(ref, channel), rtol=0, atol=1e-9,
                            err_msg=f"{name} {variant} arm {b} {channel}")  # fmt: skip
        want = metrics.of_trace(ref)
        for key in ("iae", "ise", "max_abs_u", "saturation_fraction"):
            assert ms[b][key] == pytest.approx(want[key], abs=1e-9)
        assert (ms[b]["t_reach"] is None) == (want["t_reach"] is None)


def test_episode_scenario_applies_every_drawn_parameter(short):
    eps = batched.draw_episodes(short, 4, seed=3)
    sc = batched.episode_scenario(short, eps, 2)
    p = eps.params(2)
    assert sc.plant.mass_scale == p["mass_scale"] and sc.plant.damping_scale == p["damping_scale"]
    assert sc.initial.theta == p["theta0"]
    assert (sc.disturbance.kind, sc.disturbance.amplitude) == ("sine", p["dist_amplitude"])
    assert sc.disturbance.omega == p["dist_omega"] and sc.run.seed == p["noise_seed"]


def test_draws_lie_in_their_ranges_and_are_a_prefix(short):
    eps = batched.draw_episodes(short, 500, seed=1)
    assert np.all((eps.mass_scale >= 0.8) & (eps.mass_scale <= 1.2))
    assert np.all((eps.damping_scale >= 0.7) & (eps.damping_scale <= 1.3))
    assert np.all(np.abs(eps.theta0 - short.initial.theta) <= 0.3)
    assert np.all((eps.dist_amplitude >= 0) & (eps.dist_amplitude <= 2))
    assert np.all((eps.dist_omega >= 0.5) & (eps.dist_omega <= 5))
    assert len(set(eps.noise_seed.tolist())) == 500
    # Episode i's parameters depend on the seed and i only, not on n.
    few = batched.draw_episodes(short, 7, seed=1)
    for name in batched._EPISODE_FIELDS:
        assert_array_equal(getattr(few, name), getattr(eps, name)[:7])
    other = batched.draw_episodes(short, 7, seed=2)
    assert not np.array_equal(other.mass_scale, few.mass_scale)


def test_batch_model_estimator_is_the_model_estimator_arm_by_arm():
    nominal = make_plant(scenario.load()).nominal
    ms, ds = np.array([0.8, 1.0, 1.17]), np.array([1.3, 0.9, 0.7])
    est = BatchModelEstimator.from_scales(nominal, ms, ds)
    rng = np.random.default_rng(0)
    theta, omega, v = rng.normal(size=3), rng.normal(size=3), 20 * rng.normal(size=3)
    f, g = est.fg(theta, omega)
    phi = est.phi(theta, omega, v)
    heavier = est.scaled_mass(1.5)
    for b in range(3):
        params = nominal.scaled(ms[b], ds[b])
        one = ModelEstimator(params, knows_saturation=True)
        fb, gb = one.fg(theta[b : b + 1], omega[b : b + 1])
        assert_array_equal([f[b], g[b]], [fb[0], gb[0]])
        assert phi[b] == one.phi(theta[b : b + 1], omega[b : b + 1], v[b : b + 1])[0]
        after = params.scaled(1.5)
        assert (heavier.mass[b], heavier.inertia[b], heavier.gravity_torque[b]) == (
            after.mass,
            after.inertia,
            after.gravity_torque,
        )


class _Wild(laws.PD):
    """PD, except that from tick 20 arm `arm` is commanded `value` (N m)."""

    name = "wild"

    def __init__(self, gains, arm, value):
        super().__init__(gains)
        self.arm, self.value = arm, value

    def reset(self, n, dt, scalar=False):
        super().reset(n, dt, scalar)
        self.k = 0

    def step(self, theta, omega, acc, xd, xd_dot, xd_ddot):
        v = super().step(theta, omega, acc, xd, xd_dot, xd_ddot)
        if self.k >= 20:
            v = np.array(v)
            v[self.arm] = self.value
        self.k += 1
        return v


@pytest.mark.parametrize(
    ("value", "why"),
    [
        (np.nan, "command not finite"),
        (1e8, "theta"),  # the arm spins past 100 rad
        (1e11, "MuJoCo"),  # qacc beyond MuJoCo's limit: it warns and resets the arm
    ],
)
def test_a_diverging_arm_does_not_poison_its_neighbours(short, tmp_path, monkeypatch, value, why):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT here
    sc = short.replace(plant={"umax": 1e12})
    eps = batched.draw_episodes(sc, 3, seed=4)
    plant = batched.nominal_plant(sc)
    tr = batched.run_chunk(sc, _Wild(sc.controller.pd, 1, value), eps, plant=plant, threads=2)
    assert tr.reason[1] is not None and why in tr.reason[1]
    assert 20 <= tr.done[1] <= 25
    assert tr.reason[0] is None and tr.reason[2] is None
    assert list(tr.done[[0, 2]]) == [500, 500]
    ref = batched.run_chunk(sc, laws.PD(sc.controller.pd), eps.subset([0, 2]), plant=plant)
    for channel in ("theta", "omega", "v", "u"):
        assert_array_equal(getattr(tr, channel)[:, [0, 2]], getattr(ref, channel))
    ms = batched.chunk_metrics(sc, tr, 1e12)
    assert all(np.isfinite(m["iae"]) for m in ms)


# ---------------------------------------------------------------------------------------
# The command


def _sweep(capsys, tmp_path, *extra, out="s.jsonl"):
    argv = ["sweep", "--n", "6", "--chunk", "2", "--duration", "0.2", "--controller", "pd,oracle",
            "--quiet", "--out", str(tmp_path / out), *extra]  # fmt: skip
    code = cli.main(argv)
    o, e = capsys.readouterr()
    return code, o, e


def test_sweep_writes_lines_json_and_plot(tmp_path, capsys):
    j, png = tmp_path / "out" / "sweep.json", tmp_path / "out" / "sweep.png"
    code, out, _ = _sweep(capsys, tmp_path, "--json", str(j), "--plot", str(png))
    assert code == 0
    assert "oracle" in out and "iae_mean" in out and "us per arm-step" in out
    lines = [json.loads(x) for x in (tmp_path / "s.jsonl").read_text().splitlines()]
    head, rows = lines[0], lines[1:]
    assert head["type"] == "header" and head["n"] == 6 and head["controllers"] == ["pd", "oracle"]
    assert len(rows) == 12
    assert {(r["episode"], r["controller"]) for r in rows} == {
        (i, c) for i in range(6) for c in ("pd", "oracle")
    }
    assert set(rows[0]["metrics"]) == set(metrics.METRIC_KEYS)
    assert set(rows[0]["params"]) == {
        "mass_scale", "damping_scale", "theta0", "dist_amplitude", "dist_omega", "noise_seed"
    }  # fmt: skip
    s = json.loads(j.read_text())
    assert s["n"] == 6 and s["seed"] == 0 and s["complete"] is True
    assert s["us_per_arm_step"] > 0
    for name in ("pd", "oracle"):
        c = s["controllers"][name]
        assert c["episodes"] == 6 and c["diverged_fraction"] == 0.0
        assert c["iae_mean"] <= c["iae_worst"] and c["iae_median"] <= c["iae_p95"] <= c["iae_worst"]
        assert 0.0 <= c["reach_fraction"] <= 1.0
        assert c["max_abs_u"] <= 11.0 + 1e-12
    assert png.stat().st_size > 10_000


def test_out_defaults_beside_json(tmp_path, capsys):
    j = tmp_path / "r" / "sw.json"
    code = cli.main(["sweep", "--n", "2", "--duration", "0.1", "--controller", "pd", "--quiet",
                     "--json", str(j)])  # fmt: skip
    capsys.readouterr()
    assert code == 0 and (tmp_path / "r" / "sw.jsonl").exists()


def test_same_seed_same_lines_other_seed_other_lines(tmp_path, capsys):
    _sweep(capsys, tmp_path, out="a.jsonl")
    _sweep(capsys, tmp_path, "--threads", "1", out="b.jsonl")
    _sweep(capsys, tmp_path, "--seed", "1", out="c.jsonl")
    a, b, c = ((tmp_path / f"{x}.jsonl").read_bytes() for x in "abc")
    assert a == b
    rows_a, rows_c = a.splitlines()[1:], c.splitlines()[1:]
    assert len(rows_a) == len(rows_c) and all(x != y for x, y in zip(rows_a, rows_c, strict=True))


def test_resume_after_a_cut_file_gives_the_uninterrupted_results(tmp_path, capsys):
    _sweep(capsys, tmp_path, out="full.jsonl")
    full = (tmp_path / "full.jsonl").read_bytes()
    _sweep(capsys, tmp_path, out="cut.jsonl")
    lines = full.splitlines(keepends=True)
    # The header, the first chunk of both controllers, and half a line torn by the stop.
    cut = b"".join(lines[:5]) + lines[5][:30]
    (tmp_path / "cut.jsonl").write_bytes(cut)
    code, out, _ = _sweep(capsys, tmp_path, "--resume", out="cut.jsonl")
    assert code == 0
    assert (tmp_path / "cut.jsonl").read_bytes() == full


def test_ctrl_c_keeps_finished_chunks_and_resume_finishes(tmp_path, capsys, monkeypatch):
    _sweep(capsys, tmp_path, out="full.jsonl")
    real = batched.run_chunk
    calls = {"n": 0}

    def interrupted(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(sweep, "run_chunk", interrupted)
    code, _, err = _sweep(capsys, tmp_path, out="run.jsonl")
    assert code == 130
    assert "4 of 12 episodes" in err and "--resume" in err
    assert len((tmp_path / "run.jsonl").read_text().splitlines()) == 5
    monkeypatch.setattr(sweep, "run_chunk", real)
    code, out, _ = _sweep(capsys, tmp_path, "--resume", out="run.jsonl")
    assert code == 0 and "8 episodes run" in out
    assert (tmp_path / "run.jsonl").read_bytes() == (tmp_path / "full.jsonl").read_bytes()
    # A finished file resumes to nothing.
    code, out, _ = _sweep(capsys, tmp_path, "--resume", out="run.jsonl")
    assert code == 0 and "nothing to run" in out


def _one_line_error(code, err, *needles):
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("arm-control sweep: error:")
    for needle in needles:
        assert needle in err


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--n", "0"], ["--n must be >= 1"]),
        (["--n", "-4"], ["--n must be >= 1"]),
        (["--controller", "lqr"], ["unknown controller 'lqr'", "pd", "all"]),
        (["--chunk", "0"], ["--chunk"]),
        (["--threads", "-1"], ["--threads"]),
        (["--duration", "0"], ["--duration"]),
        (["--resume"], ["does not exist"]),
    ],
)
def test_bad_input_is_a_one_line_error(tmp_path, capsys, argv, needles):
    code = cli.main(["sweep", "--quiet", "--out", str(tmp_path / "none.jsonl"), *argv])
    _, err = capsys.readouterr()
    _one_line_error(code, err, *needles)


@pytest.mark.parametrize(
    ("extra", "needles"),
    [
        (["--seed", "3"], ["seed 0, not 3"]),
        (["--n", "5"], ["--n 6, not 5"]),
        (["--duration", "0.3"], ["duration 0.2, not 0.3"]),
        (["--controller", "pd"], ["controllers pd,oracle, not pd"]),
    ],
)
def test_resume_refuses_a_file_of_another_sweep(tmp_path, capsys, extra, needles):
    _sweep(capsys, tmp_path)
    argv = ["sweep", "--n", "6", "--chunk", "2", "--duration", "0.2", "--controller", "pd,oracle",
            "--quiet", "--out", str(tmp_path / "s.jsonl"), "--resume"]  # fmt: skip
    # The later option wins in argparse, so `extra` overrides the sweep's own.
    code = cli.main(argv + extra)
    _, err = capsys.readouterr()
    _one_line_error(code, err, "was written for", *needles)


def test_resume_refuses_another_scenario(tmp_path, capsys):
    _sweep(capsys, tmp_path)
    text = scenario.DEFAULT_SCENARIO.read_text().replace("umax = 11.0", "umax = 12.0")
    other = tmp_path / "paper.toml"
    other.write_text(text)
    code, _, err = _sweep(capsys, tmp_path, "--resume", "--scenario", str(other))
    _one_line_error(code, err, "another scenario")


def test_resume_refuses_a_file_that_is_not_a_sweep(tmp_path, capsys):
    (tmp_path / "s.jsonl").write_text("hello\n")
    code, _, err = _sweep(capsys, tmp_path, "--resume")
    _one_line_error(code, err, "not a sweep results file")


def test_sweep_refuses_an_analytic_plant(tmp_path, capsys):
    text = scenario.DEFAULT_SCENARIO.read_text().replace('kind = "mujoco"', 'kind = "analytic"')
    other = tmp_path / "analytic.toml"
    other.write_text(text)
    code, _, err = _sweep(capsys, tmp_path, "--scenario", str(other))
    _one_line_error(code, err, "MuJoCo arm")


def test_importing_sweep_does_not_import_torch():
    code = "import sys, arm_control.experiments.sweep; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
