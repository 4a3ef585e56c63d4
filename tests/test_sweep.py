"""Batched runs and sweeps: against the single-arm loop, determinism, resume, divergence."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control.cli import main as cli
from arm_control.closed_loop import metrics
from arm_control.closed_loop.core import run_batch, simulate
from arm_control.control import ops
from arm_control.control.pd import PD
from arm_control.experiments import episodes, factory, sweep
from arm_control.resources import DEFAULT_SCENARIO
from arm_control.scenario import spec as scenario

LAWS = factory.BATCHED


@pytest.fixture(scope="module")
def short():
    return scenario.load().replace(run={"duration": 0.5})


@pytest.fixture(scope="module")
def models(short):
    return factory.Models.load(short)


VARIANTS = {
    "plain": {},
    # Five physics steps per tick with velocity noise: rollout's per-substep disturbance,
    # the first-substep pairing and each episode's own noise stream.
    "substeps_noise": {"run": {"control_dt": 0.005}, "sensor": {"velocity_noise": 0.02}},
    # A payload mid-run: the masses change in the batch and the oracle is told.
    "payload": {"payload": {"mass_scale": 1.4, "time": 0.2}},
    # A scenario disturbance and mismatch, which the episodes add to and scale.
    "mismatch_disturbance": {
        "plant": {"mass_scale": 1.2, "damping_scale": 0.75},
        "disturbance": {"kind": "sine", "amplitude": 1.5, "omega": 3.0},
    },
}


def _batch_and_each_alone(sc, name, models, seed, family="randomised", **batch):
    """Three arms drawn from `sc` (episodes of `family`) run as one batch of law `name`
    (run_batch's options in `batch`), and each of them alone through `simulate`, with its
    own truth for the oracle."""
    arms = episodes.draw(sc, 3, seed=seed, family=family).arms(sc)
    law = factory.build(name, sc, models, truth=arms.params(models.nominal, single=False))
    tr = run_batch(sc, law, arms, threads=1, **batch)
    alone = []
    for b in range(3):
        one = arms.subset([b])
        single = factory.build(name, sc, models, truth=one.params(models.nominal, single=True))
        alone.append(simulate(sc, single, arm=one))
    return tr, alone


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name", LAWS)
def test_the_batch_equals_the_single_loop_law_by_law(short, models, name, variant):
    sc = short.replace(**VARIANTS[variant])
    # ops.ARRAY: the batch on libm's transcendental functions, as the float path.
    tr, alone = _batch_and_each_alone(sc, name, models, 11, full=True, ops=ops.ARRAY)
    for b, ref in enumerate(alone):
        assert ref.status == "ok" and tr.reason[b] is None
        assert tr.done[b] == len(ref.t)
        arm = tr.arm(b)
        for channel in ("t", "theta", "omega", "v", "u", "s", "v_fa", "f_hat", "g_hat"):
            # The same code on the same numbers: equal to 1e-9, in fact bit for bit.
            a, r = getattr(arm, channel), getattr(ref, channel)
            assert np.allclose(a, r, rtol=0, atol=1e-9, equal_nan=True), (name, variant, b, channel)
        want = metrics.of_trace(ref)
        got = metrics.of_trace(arm)
        for key in ("iae", "ise", "max_abs_u", "saturation_fraction"):
            assert got[key] == pytest.approx(want[key], abs=1e-9)


@pytest.mark.parametrize("name", ["oracle", "afsmc"])
def test_each_arm_of_a_batch_meets_its_own_payload_as_it_does_alone(short, models, name):
    # The payload family: every arm's payload is its own; the oracle is told each arm's.
    sc = short.replace(payload={"mass_scale": 1.4, "time": 0.2})
    scales = episodes.draw(sc, 3, seed=11, family="payload").arms(sc).payload_scale
    assert scales is not None and len(set(scales.tolist())) == 3
    tr, alone = _batch_and_each_alone(sc, name, models, 11, "payload", full=True, ops=ops.ARRAY)
    for b, ref in enumerate(alone):
        assert ref.status == "ok" and tr.reason[b] is None and tr.done[b] == len(ref.t)
        for channel in ("theta", "omega", "u", "f_hat", "g_hat"):
            a, r = getattr(tr.arm(b), channel), getattr(ref, channel)
            assert np.array_equal(a, r, equal_nan=True), (name, b, channel)
    # The per-arm scale is live: the scenario's one payload for all gives other runs.
    same, _ = _batch_and_each_alone(sc, name, models, 11, "nominal", full=True, ops=ops.ARRAY)
    assert not np.array_equal(same.arm(0).theta, tr.arm(0).theta)


def _within_numpy_tolerance(got, want, where):
    for key, tol in ops.NUMPY_TOLERANCE.items():
        g, w = got[key], want[key]
        if g is None or w is None:
            assert g == w, (*where, key)
            continue
        bound = tol if key in ops.NUMPY_ABSOLUTE else tol * abs(w) + 1e-12
        assert abs(g - w) <= bound, (*where, key, g, w)


#: The laws whose sliding mode chatters with the default gains: the untrained network's.
CHATTERING = ("nnsmc_no_de",)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name", LAWS)
def test_the_numpy_batch_gives_the_single_loop_metrics_to_the_stated_tolerance(
    short, models, name, variant
):
    # The default batch (ops.NUMPY) rounds its tanh and erf otherwise than libm: the
    # metrics agree to ops.NUMPY_TOLERANCE, and to NUMPY_SMOOTH_RTOL where nothing chatters.
    sc = short.replace(**VARIANTS[variant])
    tr, alone = _batch_and_each_alone(sc, name, models, 11)
    for b, ref in enumerate(alone):
        assert tr.done[b] == len(ref.t) and tr.reason[b] is None
        want, got = metrics.of_trace(ref), metrics.of_trace(tr.arm(b))
        _within_numpy_tolerance(got, want, (name, variant, b))
        if name not in CHATTERING:
            assert got["iae"] == pytest.approx(want["iae"], rel=ops.NUMPY_SMOOTH_RTOL)


@pytest.mark.parametrize("name", ["afsmc", "nnsmc", "smc"])
def test_the_numpy_tolerance_holds_where_the_sliding_mode_chatters(short, models, name):
    # A thin boundary layer, a high switching gain and velocity noise: the runs part (the
    # command flips between the saturation levels at other ticks), the metrics stay close.
    sc = short.replace(run={"duration": 1.5}, sensor={"velocity_noise": 0.05})
    c = sc.controller
    chatter = {"eps": 1e-4, "K": 30.0}
    sc = sc.replace(
        controller=dataclasses.replace(
            c,
            smc=dataclasses.replace(c.smc, **chatter),
            afsmc=dataclasses.replace(c.afsmc, **chatter),
        )
    )
    tr, alone = _batch_and_each_alone(sc, name, models, 5)
    for b, ref in enumerate(alone):
        _within_numpy_tolerance(metrics.of_trace(tr.arm(b)), metrics.of_trace(ref), (name, b))


def test_episodes_scale_and_add_to_their_scenario(short):
    sc = short.replace(
        plant={"mass_scale": 1.2}, disturbance={"kind": "step", "amplitude": 0.5, "start": 0.1}
    )
    eps = episodes.draw(sc, 4, seed=3)
    arms = eps.arms(sc)
    p = eps.params(2)
    assert arms.mass_scale[2] == 1.2 * p["mass_scale"]
    assert arms.damping_scale[2] == p["damping_scale"]
    assert arms.theta0[2] == p["theta0"]
    own, drawn = arms.disturbances[2]
    assert own == sc.disturbance
    assert (drawn.kind, drawn.amplitude, drawn.omega) == (
        "sine",
        p["dist_amplitude"],
        p["dist_omega"],
    )
    assert arms.noise_seeds[2] == p["noise_seed"]


def test_draws_lie_in_their_ranges_and_are_a_prefix(short):
    eps = episodes.draw(short, 500, seed=1)
    assert np.all((eps.mass_scale >= 0.8) & (eps.mass_scale <= 1.2))
    assert np.all((eps.damping_scale >= 0.7) & (eps.damping_scale <= 1.3))
    assert np.all(np.abs(eps.theta0 - short.initial.theta) <= 0.3)
    assert np.all((eps.dist_amplitude >= 0) & (eps.dist_amplitude <= 2))
    assert np.all((eps.dist_omega >= 0.5) & (eps.dist_omega <= 5))
    assert len(set(eps.noise_seed.tolist())) == 500
    # Episode i's parameters depend on the seed and i only, not on n.
    few = episodes.draw(short, 7, seed=1)
    for name in episodes._FIELDS:
        assert_array_equal(getattr(few, name), getattr(eps, name)[:7])
    other = episodes.draw(short, 7, seed=2)
    assert not np.array_equal(other.mass_scale, few.mass_scale)


class _Wild(PD):
    """PD, except that from tick 20 arm `arm` is commanded `value` (N m)."""

    name = "wild"

    def __init__(self, gains, arm, value):
        super().__init__(gains)
        self.arm, self.value = arm, value

    def reset(self, n, dt, o=ops.ARRAY):
        super().reset(n, dt, o)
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
        (5e9, "MuJoCo"),  # qacc beyond MuJoCo's limit (1e10): it warns and resets the arm
        (1e11, "beyond 1e10"),  # a ctrl MuJoCo would zero with a warning
    ],
)
def test_a_diverging_arm_does_not_poison_its_neighbours(short, value, why):
    sc = short.replace(plant={"umax": 1e12})
    arms = episodes.draw(sc, 3, seed=4).arms(sc)
    tr = run_batch(sc, _Wild(sc.controller.pd, 1, value), arms, threads=2)
    assert tr.reason[1] is not None and why in tr.reason[1]
    assert 20 <= tr.done[1] <= 25
    assert tr.reason[0] is None and tr.reason[2] is None
    assert list(tr.done[[0, 2]]) == [500, 500]
    ref = run_batch(sc, PD(sc.controller.pd), arms.subset([0, 2]))
    for channel in ("theta", "omega", "v", "u"):
        assert_array_equal(getattr(tr, channel)[:, [0, 2]], getattr(ref, channel))
    assert tr.status == ["ok", "diverged", "ok"]
    assert np.isfinite(metrics.of_trace(tr.arm(1))["iae"])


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
        "mass_scale", "damping_scale", "theta0", "dist_amplitude", "dist_omega", "noise_seed",
        "payload_scale",
    }  # fmt: skip
    s = json.loads(j.read_text())
    assert s["n"] == 6 and s["seed"] == 0 and s["complete"] is True
    assert s["us_per_arm_step"] > 0
    for name in ("pd", "oracle"):
        c = s["controllers"][name]
        assert c["episodes"] == 6 and c["diverged_fraction"] == 0.0
        # The summary against numpy's statistics of the records written beside it.
        iae = np.array([r["metrics"]["iae"] for r in rows if r["controller"] == name])
        assert c["iae_mean"] == pytest.approx(iae.mean(), rel=1e-12)
        assert c["iae_median"] == pytest.approx(np.median(iae), rel=1e-12)
        assert c["iae_worst"] == pytest.approx(iae.max(), rel=1e-12)
        reach = [r["metrics"]["t_reach"] for r in rows if r["controller"] == name]
        assert c["reach_fraction"] == pytest.approx(np.mean([t is not None for t in reach]))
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


def test_an_episodes_record_does_not_depend_on_the_chunk_size(tmp_path, capsys):
    # The network's heads on numpy arrays are summed unit by unit: a matrix product's
    # order of additions follows its BLAS kernel, which follows the batch size, and gave
    # records that differed in the last bits between --chunk 1, 3 and 8.
    def records(chunk: int) -> dict:
        out = tmp_path / f"c{chunk}.jsonl"
        argv = ["sweep", "--n", "8", "--chunk", str(chunk), "--duration", "0.3", "--controller",
                "afsmc,nnsmc_no_de,smc", "--quiet", "--out", str(out)]  # fmt: skip
        assert cli.main(argv) == 0
        capsys.readouterr()
        rows = [json.loads(x) for x in out.read_text().splitlines()[1:]]
        return {(r["episode"], r["controller"]): r["metrics"] for r in rows}

    whole = records(8)
    assert len(whole) == 24
    for chunk in (1, 3):
        assert records(chunk) == whole, f"--chunk {chunk}"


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


def test_ctrl_c_keeps_finished_chunks_and_resume_finishes(tmp_path, capsys, interrupt_at):
    _sweep(capsys, tmp_path, out="full.jsonl")
    cut = interrupt_at(sweep, "run_chunk", 3)
    code, _, err = _sweep(capsys, tmp_path, out="run.jsonl")
    assert code == 130
    assert "4 of 12 episodes" in err and "--resume" in err
    assert len((tmp_path / "run.jsonl").read_text().splitlines()) == 5
    cut.restore()
    code, out, _ = _sweep(capsys, tmp_path, "--resume", out="run.jsonl")
    assert code == 0 and "8 episodes run" in out
    assert (tmp_path / "run.jsonl").read_bytes() == (tmp_path / "full.jsonl").read_bytes()
    # A finished file resumes to nothing.
    code, out, _ = _sweep(capsys, tmp_path, "--resume", out="run.jsonl")
    assert code == 0 and "nothing to run" in out


def _one_line_error(code, err, *needles):
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("arm-control sweep: error:"), err
    for needle in needles:
        assert needle in err


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--n", "0"], ["--n must be an integer >= 1"]),
        (["--n", "-4"], ["--n must be an integer >= 1"]),
        (["--n", "1e11"], ["--n", "invalid int value"]),
        (["--n", "100000000000"], ["more than the"]),
        (["--json", "x.jsonl"], ["--json", "extension '.jsonl'"]),
        (["--plot", "noext"], ["--plot", "no extension"]),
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


@pytest.mark.parametrize("value", [3, None, {"pd": 1}, [1, 2], "pd", True])
def test_resume_refuses_a_header_whose_controllers_are_not_names(tmp_path, capsys, value):
    # Found by hypothesis: a header with `"controllers": 3` ended in "unexpected TypeError:
    # 'int' object is not iterable" instead of a refusal.
    _sweep(capsys, tmp_path)
    path = tmp_path / "s.jsonl"
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    header["controllers"] = value
    path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    before = path.read_bytes()
    code, _, err = _sweep(capsys, tmp_path, "--resume")
    _one_line_error(code, err, "was written for", f"controllers {json.dumps(value)}")
    assert path.read_bytes() == before


def test_resume_refuses_another_scenario(tmp_path, capsys):
    _sweep(capsys, tmp_path)
    text = DEFAULT_SCENARIO.read_text().replace("umax = 11.0", "umax = 12.0")
    other = tmp_path / "paper.toml"
    other.write_text(text)
    code, _, err = _sweep(capsys, tmp_path, "--resume", "--scenario", str(other))
    _one_line_error(code, err, "another scenario")


def test_resume_refuses_a_file_that_is_not_a_sweep(tmp_path, capsys):
    (tmp_path / "s.jsonl").write_text("hello\n")
    code, _, err = _sweep(capsys, tmp_path, "--resume")
    _one_line_error(code, err, "not a sweep results file")


def test_sweep_refuses_an_analytic_plant(tmp_path, capsys):
    text = DEFAULT_SCENARIO.read_text().replace('kind = "mujoco"', 'kind = "analytic"')
    other = tmp_path / "analytic.toml"
    other.write_text(text)
    code, _, err = _sweep(capsys, tmp_path, "--scenario", str(other))
    _one_line_error(code, err, "MuJoCo arm")


def test_a_rerun_without_resume_never_truncates_results(tmp_path, capsys):
    _sweep(capsys, tmp_path)
    before = (tmp_path / "s.jsonl").read_bytes()
    code, _, err = _sweep(capsys, tmp_path)
    _one_line_error(code, err, "--resume", "--force")
    assert (tmp_path / "s.jsonl").read_bytes() == before
    code, _, err = _sweep(capsys, tmp_path, "--json", str(tmp_path / "s.jsonl"))
    _one_line_error(code, err, "the same path")
    assert (tmp_path / "s.jsonl").read_bytes() == before
    code, _, _ = _sweep(capsys, tmp_path, "--force")
    assert code == 0 and (tmp_path / "s.jsonl").read_bytes() == before  # same seed, same lines


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda rows: rows + [rows[1]], "there twice"),
        (
            lambda rows: rows[:1] + [{**rows[1], "episode": 99}],
            "episode must be an integer in [0, 5], got 99",
        ),
        (
            lambda rows: rows[:1] + [{k: v for k, v in rows[1].items() if k != "episode"}],
            "lacks episode",
        ),
        (lambda rows: rows[:1] + [{**rows[1], "controller": "lqr"}], "controller 'lqr'"),
        (lambda rows: rows[:1] + [{**rows[1], "metrics": {}}], "metrics (the metrics lacks iae"),
    ],
)
def test_resume_refuses_records_that_are_not_this_sweeps(tmp_path, capsys, edit, needle):
    _sweep(capsys, tmp_path)
    path = tmp_path / "s.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in edit(rows)))
    before = path.read_bytes()
    code, _, err = _sweep(capsys, tmp_path, "--resume")
    _one_line_error(code, err, needle)
    assert path.read_bytes() == before


def test_importing_sweep_does_not_import_torch():
    code = "import sys, arm_control.experiments.sweep; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_sweeps_oracle_meets_each_arms_own_disturbance_bound(short, models):
    # A sweep's episodes carry their own disturbance; its oracle is the fair one, whose
    # switching gain K + D / I is each arm's (the K = 3 law would be another controller).
    spec = sweep.SweepSpec(scenario=short, controllers=("oracle",), n=3, seed=5, chunk=3)
    got = sweep.run_chunk(spec, 0, "oracle", models=models, threads=1).records
    eps = spec.episodes()
    arms = eps.arms(short)
    assert np.all(eps.dist_amplitude > 0)
    for b, rec in enumerate(got):
        one = arms.subset([b])
        fair = factory.build(
            "oracle", short, models, truth=one.params(models.nominal, single=True), arms=one
        )
        unfair = factory.build(
            "oracle", short, models, truth=one.params(models.nominal, single=True)
        )
        assert fair.K > unfair.K
        iae = metrics.of_trace(simulate(short, fair, arm=one))["iae"]
        assert rec["metrics"]["iae"] == pytest.approx(iae, rel=1e-9)
