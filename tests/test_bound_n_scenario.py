"""The n-hinge limit of a scenario (`bound_n.of_scenario`, `arm-control bound`): the scenario's
own reference, disturbance, start and arm, measured on the control clock, replayed by MuJoCo."""

from __future__ import annotations

import json

import numpy as np
import pytest
from arms import random_arm, random_scenario
from cli_contract import run_cli

from arm_control import api
from arm_control.errors import ModelError, OptionError
from arm_control.optimal import bound_n as bn
from arm_control.resources import SCENARIOS_DIR

TWO_LINK = SCENARIOS_DIR / "two_link.toml"


def _two_link(duration: float = 0.3, **changes: object):
    sc = api.load_scenario(str(TWO_LINK), duration=duration)
    return sc.replace(**changes) if changes else sc


def test_two_link_bound_knows_the_disturbance_and_replays_through_mujoco():
    calm = bn.of_scenario(_two_link())
    pushed = bn.of_scenario(_two_link(disturbance={"kind": "sine", "amplitude": [3.0, 0.8]}))
    for b in (calm, pushed):
        r = b.result
        assert r.success, r.status
        # MuJoCo, stepping the optimum's torques with the scenario's disturbance on
        # qfrc_applied, meets the transcription's IAE to rounding.
        np.testing.assert_allclose(b.replay_iae_per_joint, r.iae_per_joint, rtol=1e-9)
        d = b.to_dict()
        assert d["n_joints"] == 2 and d["joints"] == ["shoulder", "elbow"]
        assert d["iae"] == pytest.approx(sum(d["iae_per_joint"]), rel=1e-12)
        assert d["ise"] == pytest.approx(sum(d["ise_per_joint"]), rel=1e-12)
        assert len(b.trajectory["t"]) == 300 and b.trajectory["q"].shape == (300, 2)
    # A known disturbance is a different problem, hence a different optimum.
    assert abs(pushed.result.iae - calm.result.iae) > 1e-4 * calm.result.iae


def test_warm_start_reaches_the_same_optimum():
    warm = bn.of_scenario(_two_link(duration=0.2))
    cold = bn.of_scenario(_two_link(duration=0.2), warm_start=False)
    assert warm.warm_start == "inverse dynamics" and cold.warm_start == "zero"
    np.testing.assert_allclose(warm.result.iae, cold.result.iae, rtol=1e-7)


@pytest.mark.parametrize("seed", [8, 12, pytest.param(26, marks=pytest.mark.slow)])
def test_random_arm_scenario_limit_is_measured_on_the_control_clock(tmp_path, seed):
    arm = random_arm(seed, n=2 + seed % 2)
    path = random_scenario(arm, tmp_path, duration=0.12)
    sc = api.load_scenario(str(path))
    b = bn.of_scenario(sc, grid_dt=sc.run.control_dt * 2)
    assert b.result.success, b.result.status
    np.testing.assert_allclose(b.replay_iae_per_joint, b.result.iae_per_joint, rtol=1e-9)
    # The error is taken once per control tick, as the loop takes it.
    ticks = round(sc.run.duration / sc.run.control_dt)
    assert len(b.trajectory["t"]) == ticks
    np.testing.assert_allclose(np.diff(b.trajectory["t"]), sc.run.control_dt, rtol=1e-9)


def test_limit_refuses_what_it_does_not_model(tmp_path):
    # Friction loss is a constraint of MuJoCo's solver, which the transcription does not
    # model: refused, naming the joint (random arm 0 has it on its first hinge).
    arm = random_arm(0, n=2)
    sc = api.load_scenario(str(random_scenario(arm, tmp_path, duration=0.12)))
    with pytest.raises(ModelError, match=f"joint '{arm.joints[0]}' has frictionloss"):
        bn.of_scenario(sc)
    with pytest.raises(OptionError, match="inside a 0.01 s hold"):
        bn.of_scenario(_two_link(payload={"mass_scale": 1.3, "time": 0.105}))
    with pytest.raises(OptionError, match="whole number of control_dt"):
        bn.of_scenario(_two_link(), grid_dt=0.0105)
    with pytest.raises(OptionError, match="whole number of --grid-dt"):
        bn.of_scenario(_two_link(duration=0.305))


def test_cli_bound_on_two_links_reports_each_joint(tmp_path):
    out = tmp_path / "b.json"
    r = run_cli(
        ["bound", "--scenario", str(TWO_LINK), "--duration", "0.2", "--json", str(out),
         "--plot", str(tmp_path / "b.png")],
        tmp_path,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    # One row a joint, in the terminal's aligned style.
    rows = {line.split()[0] for line in r.stdout.splitlines() if line.strip()}
    assert {"shoulder", "elbow"} <= rows and "|" not in r.stdout, r.stdout
    d = json.loads(out.read_text())
    assert d["status"] == "ok" and d["n_joints"] == 2
    np.testing.assert_allclose(d["replay_iae_per_joint"], d["iae_per_joint"], rtol=1e-9)
    assert (tmp_path / "b.png").stat().st_size > 10_000
    bad = run_cli(["bound", "--scenario", str(TWO_LINK), "--duration", "0.2",
                   "--grid-dt", "0.0105"], tmp_path)  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "--grid-dt" in bad.stderr


def test_payload_on_the_last_link_is_known_to_the_limit_and_replayed_by_the_loop():
    # The payload lands on the elbow's link at 0.1 s: the limit solves the arm before and
    # after it, and the closed loop (which lands it at the same tick) meets the same IAE.
    sc = _two_link(duration=0.3, payload={"mass_scale": 1.6, "time": 0.1})
    heavy = bn.of_scenario(sc)
    calm = bn.of_scenario(_two_link(duration=0.3))
    for b in (heavy, calm):
        assert b.result.success, b.result.status
        np.testing.assert_allclose(b.replay_iae_per_joint, b.result.iae_per_joint, rtol=1e-9)
    assert abs(heavy.result.iae - calm.result.iae) > 1e-4 * calm.result.iae


@pytest.mark.parametrize("seed", [12, pytest.param(18, marks=pytest.mark.slow)])
def test_random_arm_episode_limit_knows_its_links_and_keys_its_content(tmp_path, seed):
    from arm_control.experiments import episodes as episodes_mod
    from arm_control.optimal import bound as bound_mod

    arm = random_arm(seed, n=2 + seed % 2)
    sc = api.load_scenario(str(random_scenario(arm, tmp_path, duration=0.12)))
    sc = sc.replace(payload={"mass_scale": 1.5, "time": 0.06})
    eps = episodes_mod.draw(sc, 2, 0, "mismatch")
    problems = [bound_mod.episode_problem(sc, eps, b, sc.run.control_dt * 2) for b in (0, 1)]
    summaries = [bound_mod.bound_summary(p) for p in problems]
    for p, s in zip(problems, summaries, strict=True):
        assert s["status"] == "ok", s["message"]
        assert s["key"] == bound_mod.summary_key(p) and len(s["iae_per_joint"]) == arm.n
        # The closed loop, given this episode's arm (link masses, damping, payload), meets
        # the limit's IAE: the limit solved that arm, not the scenario's.
        assert s["replay_iae"] == pytest.approx(s["iae"], rel=1e-9)
    # Other link masses are another problem: another key and another optimum.
    assert problems[0].key() != problems[1].key()
    assert summaries[0]["iae"] != summaries[1]["iae"]
    again = bound_mod.episode_problem(sc, eps, 0, sc.run.control_dt * 2)
    assert again.key() == problems[0].key()


@pytest.mark.slow
def test_ctrl_c_stops_a_seven_link_limit_whose_iterations_take_seconds(tmp_path):
    # Over 1 s an IPOPT iteration of the seven-link limit takes about 2 s, longer than a
    # signal may wait between iterations: the solve runs in a worker that Ctrl-C kills.
    import signal
    import time

    from cli_contract import Child

    assert bn.iteration_s(7, 100) > bn.ISOLATE_ABOVE_S
    out = tmp_path / "b.json"
    child = Child(["bound", "--scenario", str(SCENARIOS_DIR / "seven_link.toml"),
                   "--duration", "1", "--json", str(out)], tmp_path)  # fmt: skip
    assert child.wait_for(["scenario seven_link"])
    time.sleep(8)  # the worker started, the NLP built, IPOPT iterating
    sent = child.signal(signal.SIGINT)
    code = child.finish()
    assert time.monotonic() - sent < 2.0, child.stderr
    assert code == 130, child.stderr
    assert json.loads(out.read_text())["status"] == "interrupted"


def test_a_limit_too_large_for_memory_is_refused_before_it_is_built(monkeypatch, capsys):
    # `bound` of two links over 10 000 s built a million-interval transcription for minutes.
    from arm_control import sizes
    from arm_control.cli import main as cli

    monkeypatch.setattr(sizes, "memory", lambda: 16 * 2**30)
    with pytest.raises(OptionError, match=r"1000000 intervals x 10 physics steps .* needs about"):
        bn.of_scenario(_two_link(duration=1e4))
    code = cli.main(["bound", "--scenario", str(TWO_LINK), "--duration", "1e4"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "2-hinge limit's problem" in err
    # The shipped run is far inside: a few MiB.
    need = bn.BYTES_PER_VARIABLE * bn.variables(2, 1000, 10)
    assert need < 2**30


def test_an_episodes_limit_key_holds_what_the_limit_reads_and_not_the_gains():
    # `tune` writes [controller] gains into the scenario; the limit never reads them, so its
    # cached solves must survive (the controllers' starts are keyed apart, summary_key).
    import dataclasses

    from arm_control.control.gains import PDGains
    from arm_control.experiments import episodes as episodes_mod

    sc = _two_link(duration=0.2)
    arms = episodes_mod.draw(sc, 1, 0, "mismatch").arms(sc)
    base = bn.EpisodeProblem(sc, arms).key()
    tuned = sc.replace(controller=dataclasses.replace(sc.controller, pd=PDGains(kp=1.0)))
    assert bn.EpisodeProblem(tuned, arms).key() == base
    longer = sc.replace(run={"duration": 0.3})
    assert bn.EpisodeProblem(longer, arms).key() != base
    assert bn.EpisodeProblem(sc, arms, grid_dt=0.02).key() != base


def test_compare_refuses_an_arm_its_limit_cannot_model_before_any_run(
    tmp_path, monkeypatch, capsys
):
    # Random arm 0 has friction loss on its first hinge: the limit refuses it, and compare
    # says so at once, not after its controllers' runs (176 s on a random two-link arm).
    from arm_control.cli import compare as compare_cli
    from arm_control.cli import main as cli

    arm = random_arm(0, n=2)
    path = random_scenario(arm, tmp_path, duration=0.12)

    class Reached(Exception):
        pass

    def never(*args, **kwargs):
        raise Reached

    monkeypatch.setattr(compare_cli, "compare", never)
    args = ["compare", "--scenario", str(path), "--controllers", "pd", "--scenarios", "nominal"]
    args += ["--out-dir", str(tmp_path / "out"), "--quiet", "--no-rrd"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"joint '{arm.joints[0]}' has frictionloss" in err
    assert "or pass --no-bound" in err and not (tmp_path / "out").exists()
    # Without the limit the comparison goes ahead (to the stand-in, which the command
    # reports as an unexpected error).
    cli.main([*args, "--no-bound"])
    assert "unexpected Reached" in capsys.readouterr().err


def test_api_compare_refuses_an_arm_its_limit_cannot_model_before_any_run(tmp_path, monkeypatch):
    # The same check in the library's comparison, which api.compare and scripts call: no
    # controller runs first.
    from arm_control.experiments import ladder

    arm = random_arm(0, n=2)
    sc = api.load_scenario(str(random_scenario(arm, tmp_path, duration=0.12)))

    class Reached(Exception):
        pass

    def never(*args, **kwargs):
        raise Reached

    monkeypatch.setattr(ladder, "run_grid", never)
    with pytest.raises(ModelError, match=f"joint '{arm.joints[0]}' has frictionloss") as info:
        api.compare(sc, ["pd"], scenarios=["nominal"])
    assert str(info.value).endswith("the limit needs it gone, or set bound=False")
    with pytest.raises(Reached):
        api.compare(sc, ["pd"], scenarios=["nominal"], bound=False)
