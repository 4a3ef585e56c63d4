"""Gains per joint (a number, or a list of n in the TOML, resolved against the arm at the
law's reset) and the coupled AFSMC as a named law (`afsmc_coupled`) of the command line."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.cli import main as cli
from arm_control.closed_loop import core, metrics
from arm_control.control import ops
from arm_control.control.afsmc import AFSMC
from arm_control.control.estimators import RigidBodyEstimator, WithoutPhi
from arm_control.control.gains import AFSMCGains, PDGains, SMCGains
from arm_control.control.law import joint_gains
from arm_control.control.pd import PD
from arm_control.control.smc import SMC
from arm_control.errors import OptionError, ScenarioError
from arm_control.experiments import factory, sweep
from arm_control.resources import SCENARIOS_DIR
from arm_control.scenario import spec as scenario
from tests.arms import random_arm, random_scenario
from tests.test_laws_n import _model, _run

TWO_LINK = SCENARIOS_DIR / "two_link.toml"
#: The gains of each [controller.*] table that take a list.
TABLES = {"pd": PDGains, "smc": SMCGains, "oracle": SMCGains, "afsmc": AFSMCGains}
PER_JOINT = [(law, key) for law, cls in TABLES.items() for key in cls.PER_JOINT]


def _with_gains(path, folder, tables, name="s.toml", duration=None):
    """The scenario file `path` with [controller.*] tables appended (and a duration), in
    `folder`, its model found beside it or in models/. A table the file already has (the
    shipped scenarios' tuned gains) is dropped first: TOML refuses a table declared twice."""
    kept, drop = [], False
    for line in path.read_text().splitlines(keepends=True):
        if line.startswith("["):
            drop = line.strip() in {f"[controller.{law}]" for law in tables}
        if not drop:
            kept.append(line)
    text = "".join(kept)
    if duration is not None:
        text = text.replace("duration = 10.0", f"duration = {duration}")
        text = text.replace("duration = 0.5", f"duration = {duration}")
    for law, keys in tables.items():
        text += f"\n[controller.{law}]\n" + "".join(
            f"{k} = {json.dumps(v)}\n" for k, v in keys.items()
        )
    out = folder / name
    out.write_text(text)
    return out


@pytest.mark.parametrize("law, key", PER_JOINT)
def test_every_per_joint_gain_takes_a_number_or_a_list_of_n(tmp_path, law, key):
    v = float(getattr(TABLES[law](), key)) or 1.0
    for value, want in ((v, [v, v]), ([v, 2 * v], [v, 2 * v])):
        sc = scenario.load(_with_gains(TWO_LINK, tmp_path, {law: {key: value}}))
        gains = getattr(sc.controller, law)
        assert_array_equal(np.broadcast_to(getattr(joint_gains(gains, 2), key), 2), want)
    for bad in ([v], [v, v, v]):
        f = _with_gains(TWO_LINK, tmp_path, {law: {key: bad}})
        with pytest.raises(ScenarioError) as info:
            scenario.load(f)
        msg = str(info.value)
        assert f"[controller.{law}] {key} has {len(bad)} values; the arm has n = 2 hinges" in msg
        assert "(shoulder, elbow)" in msg and "\n" not in msg
    # Each entry meets the range check of the number it stands for, and the bad one is named.
    with pytest.raises(
        ScenarioError, match=rf"\[controller\.{law}\]: {key}\[1\] must be a finite number"
    ):
        scenario.load(_with_gains(TWO_LINK, tmp_path, {law: {key: [v, -1.0]}}))


@pytest.mark.parametrize("key", ["leak", "accel_filter_hz", "phi_iterations", "fuzzy"])
def test_the_settings_of_the_whole_law_take_no_list(tmp_path, key):
    f = _with_gains(TWO_LINK, tmp_path, {"afsmc": {key: [1, 2]}})
    with pytest.raises(ScenarioError, match=rf"\[controller\.afsmc\]\.{key} must be "):
        scenario.load(f)


def test_gains_made_in_code_are_checked_per_entry_and_against_the_arm():
    with pytest.raises(ValueError, match=r"^K\[1\] must be a finite number >= 0, got -1.0"):
        AFSMCGains(K=(1.0, -1.0))
    with pytest.raises(ValueError, match=r"^c must be one or more finite numbers"):
        SMCGains(c=())
    law = PD(PDGains(kp=(1.0, 2.0)))
    with pytest.raises(ValueError, match=r"^PDGains.kp has 2 values; the arm has n = 3 hinges"):
        law.reset((1, 3), 1e-3)
    # One hinge reads plain floats, whatever the gains were written as.
    one = joint_gains(AFSMCGains(c=(8.0,), v_fa_max=(2.0,)), 1)
    assert type(one.c) is float and one.c == 8.0 and type(one.v_fa_max) is float
    g = AFSMCGains()
    assert joint_gains(g, 1) is g and joint_gains(g, 7) is g


def test_a_list_of_one_on_the_single_hinge_gives_the_numbers_bits(tmp_path):
    sc = scenario.load().replace(run={"duration": 1.0})
    models = factory.Models.load(sc, ["afsmc"])
    lists = {k: (float(getattr(sc.controller.afsmc, k)),) for k in AFSMCGains.PER_JOINT}
    listed = sc.replace(
        controller=dataclasses.replace(
            sc.controller, afsmc=dataclasses.replace(sc.controller.afsmc, **lists)
        )
    )
    runs = [core.simulate(s, factory.build("afsmc", s, models)) for s in (sc, listed)]
    for ch in ("theta", "v", "u", "s", "v_fa"):
        assert_array_equal(getattr(runs[0], ch), getattr(runs[1], ch), err_msg=ch)


def _per_joint_gains(cls, n, rng):
    """Each per-joint gain of `cls` as n different valid values (a bound of 0, unbounded,
    on joint 0)."""
    out = {}
    for key in cls.PER_JOINT:
        base = float(getattr(cls(), key)) or 2.0
        values = base * rng.uniform(0.3, 3.0, n)
        if key == "v_fa_max":
            values[0] = 0.0
        out[key] = tuple(float(x) for x in values)
    return out


@pytest.mark.parametrize("name", ["pd", "smc", "afsmc", "afsmc_faithful"])
def test_each_joint_runs_as_its_scalar_gains_make_it_run(name):
    # The decentralised law, the same inputs: joint j of the law with gains per joint is
    # joint j of the law with every gain at joint j's value.
    m = _model(9)
    n = m.nv
    est = RigidBodyEstimator([m], np.arange(n), m.jnt_qposadr[:n], umax=np.full(n, 2.0))
    cls = {"pd": PDGains, "smc": SMCGains}.get(name, AFSMCGains)
    lists = _per_joint_gains(cls, n, np.random.default_rng(4))

    def law(gains):
        g = cls(**gains)
        if name == "pd":
            return PD(g)
        if name == "smc":
            return SMC(g, WithoutPhi(est))
        return AFSMC(g.paper_faithful() if name == "afsmc_faithful" else g, est)

    whole = _run(law(lists), n, 60, seed=5)
    for j in range(n):
        alone = _run(law({k: v[j] for k, v in lists.items()}), n, 60, seed=5)
        assert_allclose(whole[:, :, j], alone[:, :, j], rtol=0, atol=1e-9, err_msg=str(j))
    assert not np.allclose(whole, _run(law({}), n, 60, seed=5))


def test_a_zero_pd_gain_leaves_that_joint_of_the_two_link_arm_without_command(tmp_path):
    f = _with_gains(TWO_LINK, tmp_path, {"pd": {"kp": [60.0, 0.0], "kd": [10.0, 0.0]}},
                    duration=0.3)  # fmt: skip
    sc = scenario.load(f)
    tr = core.simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])))
    assert np.all(tr.v[:, 1] == 0.0) and np.any(tr.v[:, 0] != 0.0)


@pytest.mark.parametrize("seed", [3, 8])
def test_list_gains_reach_every_law_on_a_random_arm(tmp_path, seed):
    arm = random_arm(seed, n=int(3 + seed % 5))
    n = arm.n
    j = seed % n
    rng = np.random.default_rng(seed)
    kp = [0.0 if i == j else float(x) for i, x in enumerate(rng.uniform(5, 50, n))]
    kd = [0.0 if i == j else float(x) for i, x in enumerate(rng.uniform(1, 5, n))]
    smc = {k: list(v) for k, v in _per_joint_gains(SMCGains, n, rng).items()}
    f = _with_gains(random_scenario(arm, tmp_path), tmp_path,
                    {"pd": {"kp": kp, "kd": kd}, "smc": smc, "oracle": smc}, name="g.toml",
                    duration=0.1)  # fmt: skip
    sc = scenario.load(f)
    models = factory.Models.load(sc, ["pd", "smc", "oracle"])
    pd = core.simulate(sc, factory.build("pd", sc, models))
    assert pd.status == "ok" and np.all(pd.v[:, j] == 0.0)
    assert all(np.any(pd.v[:, i] != 0.0) for i in range(n) if i != j)
    for name in ("smc", "oracle"):
        law = factory.build(name, sc, models)
        tr = core.simulate(sc, law)
        assert tr.status == "ok", name
        assert_array_equal(law.joint_gains.c, smc["c"])  # what the step read
        # Against the same law on the scalar defaults: the lists changed the run.
        plain = sc.replace(controller=dataclasses.replace(sc.controller, **{name: SMCGains()}))
        assert not np.allclose(tr.v, core.simulate(plain, factory.build(name, plain, models)).v)


def test_the_seven_link_scenario_gives_its_afsmc_gains_per_joint():
    sc = scenario.load(SCENARIOS_DIR / "seven_link.toml").replace(run={"duration": 0.01})
    law = factory.build("afsmc", sc, factory.Models.load(sc, ["afsmc"]))
    assert core.simulate(sc, law).status == "ok"
    for key in ("c", "K", "lambda_a"):
        assert_array_equal(getattr(law.joint_gains, key), getattr(sc.controller.afsmc, key))
        assert len(set(getattr(sc.controller.afsmc, key))) > 1


# --- The coupled AFSMC as a named law -----------------------------------------------------


def test_afsmc_coupled_is_the_coupled_afsmc_on_the_trained_network():
    sc = scenario.load(TWO_LINK).replace(run={"duration": 0.3})
    models = factory.Models.load(sc, ["afsmc_coupled"])
    law = factory.build("afsmc_coupled", sc, models)
    assert isinstance(law, AFSMC) and law.coupled and law.name == "afsmc_coupled"
    named = core.simulate(sc, law)
    by_hand = core.simulate(sc, AFSMC(sc.controller.afsmc, models.trained, coupled=True))
    for ch in ("theta", "v", "u", "v_fa"):
        assert_array_equal(getattr(named, ch), getattr(by_hand, ch), err_msg=ch)
    plain = core.simulate(sc, factory.build("afsmc", sc, models))
    assert not np.allclose(named.v, plain.v)
    assert "afsmc_coupled" in factory.CONTROLLERS and "afsmc_coupled" not in factory.LADDER


def test_simulate_and_sweep_name_afsmc_coupled_on_n_hinges(tmp_path, capsys):
    out = tmp_path / "run.json"
    argv = ["--scenario", str(TWO_LINK), "--duration", "0.2"]
    assert cli.main(["simulate", *argv, "--controller", "afsmc_coupled", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["controller"] == "afsmc_coupled" and len(d["metrics_per_joint"]["iae"]) == 2
    js = tmp_path / "sweep.json"
    code = cli.main(["sweep", *argv, "--n", "2", "--controllers", "afsmc,afsmc_coupled",
                     "--json", str(js), "--quiet"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert "afsmc_coupled" in js.read_text()


def _coupled_batch_against_alone(gains: AFSMCGains | None) -> None:
    """A sweep's batched afsmc_coupled against each of its episodes run alone, over 0.2 s:
    the same IAE to 1e-9, on the scenario's gains or on `gains`."""
    sc = scenario.load(TWO_LINK).replace(run={"duration": 0.2})
    if gains is not None:
        sc = sc.replace(controller=dataclasses.replace(sc.controller, afsmc=gains))
    models = factory.Models.load(sc, ["afsmc_coupled"])
    spec = sweep.SweepSpec(scenario=sc, controllers=("afsmc_coupled",), n=3, seed=2, chunk=3)
    got = sweep.run_chunk(spec, 0, "afsmc_coupled", models=models, threads=1).records
    arms = spec.episodes().arms(sc)
    for b, rec in enumerate(got):
        one = arms.subset([b])
        alone = core.simulate(sc, factory.build("afsmc_coupled", sc, models, arms=one), arm=one)
        assert rec["metrics"]["iae"] == pytest.approx(metrics.of_trace(alone)["iae"], rel=1e-9)


def test_a_sweeps_afsmc_coupled_is_each_episode_alone():
    # On the default gains, which this test was written on.
    _coupled_batch_against_alone(AFSMCGains())


def test_a_sweeps_afsmc_coupled_on_the_shipped_gains_is_each_episode_alone():
    # On the tuned gains (K 49.5 and 215 rad/s^2) the loop chatters between saturated
    # commands: one ulp of theta0 moves a lone 0.2 s run's IAE by 4e-5 relative (measured;
    # 1e-16 on the default gains), so the sweep's ops.NUMPY batch (numpy's tanh in the
    # network) parts from the lone runs (libm's) at 1.3e-6, which ops.NUMPY_TOLERANCE
    # allows. The rows are independent all the same: on ops.ARRAY the batch is each episode
    # run alone, bit for bit.
    sc = scenario.load(TWO_LINK).replace(run={"duration": 0.2})
    models = factory.Models.load(sc, ["afsmc_coupled"])
    spec = sweep.SweepSpec(scenario=sc, controllers=("afsmc_coupled",), n=3, seed=2, chunk=3)
    arms = spec.episodes().arms(sc)
    law = factory.build("afsmc_coupled", sc, models, arms=arms)
    batch = core.run_batch(sc, law, arms, threads=1, ops=ops.ARRAY)
    records = sweep.run_chunk(spec, 0, "afsmc_coupled", models=models, threads=1).records
    for b, rec in enumerate(records):
        one = arms.subset([b])
        alone = core.simulate(sc, factory.build("afsmc_coupled", sc, models, arms=one), arm=one)
        for name in ("theta", "omega", "u"):
            assert_array_equal(batch.channels[name][:, b], getattr(alone, name), err_msg=name)
        iae = metrics.of_trace(alone)["iae"]
        assert rec["metrics"]["iae"] == pytest.approx(iae, rel=ops.NUMPY_TOLERANCE["iae"])


def test_afsmc_coupled_is_refused_on_one_hinge_in_one_line(capsys):
    code = cli.main(["simulate", "--controller", "afsmc_coupled", "--duration", "0.1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "afsmc_coupled runs on an arm of n > 1 hinges; scene.xml has one" in err
    sc = scenario.load()
    with pytest.raises(OptionError, match="afsmc_coupled runs on an arm of n > 1 hinges"):
        sweep.SweepSpec(scenario=sc, controllers=("afsmc", "afsmc_coupled"), n=2, seed=0)
    with pytest.raises(OptionError, match="afsmc_coupled runs on an arm of n > 1 hinges"):
        factory.build("afsmc_coupled", sc, factory.Models.load(sc, ["afsmc"]))
