"""Scenarios per joint: numbers or lists of n, resolved against the arm, checked against the
joint ranges; the signals on (ticks, n); the shipped n-link scenarios."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest
from arms import random_arm, random_scenario
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.errors import ModelError, ScenarioError
from arm_control.plant.joints import per_joint
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.resources import DEFAULT_SCENARIO, MODELS_DIR, REPO_ROOT
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant
from arm_control.signals import disturbance, reference
from arm_control.signals.disturbance import DisturbanceSpec
from arm_control.signals.reference import REFERENCE_KINDS, ReferenceSpec

SCENARIOS = DEFAULT_SCENARIO.parent
TWO = SCENARIOS / "two_link.toml"
SEVEN = SCENARIOS / "seven_link.toml"

#: Every key that may hold one number per joint, with a valid value for it.
PER_JOINT_KEYS = {
    ("initial", "theta"): 0.1,
    ("initial", "omega"): 0.0,
    ("reference", "amplitude"): 0.5,
    ("reference", "omega"): 1.0,
    ("reference", "phase"): 0.2,
    ("reference", "offset"): 0.1,
    ("disturbance", "amplitude"): 0.5,
    ("disturbance", "omega"): 2.0,
    ("plant", "umax"): 3.0,
}


def test_per_joint_resolves_a_number_or_n_and_refuses_another_length():
    assert_array_equal(per_joint(2.5, 3, "k"), [2.5, 2.5, 2.5])
    assert_array_equal(per_joint((1.0, 2.0), 2, "k"), [1.0, 2.0])
    with pytest.raises(
        ValueError, match=r"^\[x\] y has 3 values; the arm has n = 2 hinges \(a, b\)"
    ):
        per_joint([1, 2, 3], 2, "[x] y", ("a", "b"))


def _scenario_file(tmp_path, model: str, tables: dict[str, dict[str, object]]):
    lines = [f'[plant]\nmodel = "{model}"']
    for table, keys in tables.items():
        if table != "plant":
            lines.append(f"[{table}]")
        for k, v in keys.items():
            lines.append(f"{k} = {json.dumps(v)}")
    f = tmp_path / "s.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.parametrize("table, key", list(PER_JOINT_KEYS))
def test_every_per_joint_key_takes_a_number_or_a_list_of_n(tmp_path, table, key):
    v = PER_JOINT_KEYS[(table, key)]
    extra = {"kind": "sine"} if table == "disturbance" else {}
    for value, want in ((v, [v, v]), ([v, 2 * v + 0.1], [v, 2 * v + 0.1])):
        f = _scenario_file(tmp_path, "two_link_scene.xml", {table: {**extra, key: value}})
        sc = scenario.load(f)
        got = sc.arm.umax_per_joint if table == "plant" else sc.per_joint(table, key)
        assert_allclose(got, want, rtol=0)
    for bad in ([v], [v, v, v]):
        f = _scenario_file(tmp_path, "two_link_scene.xml", {table: {**extra, key: bad}})
        with pytest.raises(ScenarioError) as info:
            scenario.load(f)
        msg = str(info.value)
        assert f"[{table}] {key} has {len(bad)} values; the arm has n = 2 hinges" in msg
        assert "(shoulder, elbow)" in msg and str(f.resolve()) in msg and "\n" not in msg
    f = _scenario_file(tmp_path, "two_link_scene.xml", {table: {**extra, key: [v, "x"]}})
    with pytest.raises(ScenarioError, match=rf"\[{table}\]\.{key} must be a number or a list"):
        scenario.load(f)


def test_a_list_on_a_single_hinge_is_that_hinge_and_the_default_dict_does_not_move():
    sc = scenario.load()
    one = sc.replace(reference={"amplitude": (1.0,)}, initial={"theta": (0.15708,)})
    assert_array_equal(one.per_joint("reference", "amplitude"), [1.0])
    with pytest.raises(ScenarioError, match=r"\[initial\] theta has 2 values; the arm has n = 1"):
        sc.replace(initial={"theta": (0.1, 0.2)})
    # The resolved default scenario is the one each committed comparison was made from, as
    # far as that comparison reads it: the gains of a law it did not run (afsmc_plan's in
    # compare.json, which came before the plan's angle fit) are not part of its runs.
    for name in ("compare.json", "plan_compare.json"):
        committed = json.loads((REPO_ROOT / "docs" / "results" / name).read_text())
        base, now = committed["base_scenario"], sc.to_dict()
        for d in (base, now):
            d.pop("path"), d["plant"].pop("model_path")
            for law in list(d["controller"]):
                if law not in committed["controllers"]:
                    del d["controller"][law]
        # A key the scenario gained after the comparison was made, absent from its record,
        # is held at the value that runs what the comparison ran, and only then left out.
        for (law, key), value in ADDED_SINCE.items():
            if law in now["controller"] and key not in base["controller"].get(law, {}):
                assert now["controller"][law].pop(key) == value, (name, law, key)
        assert now == base, name


#: Gains the scenario gained after the committed comparisons, with the value that runs what
#: those comparisons ran: the MPC's solver, IPOPT with the exact Hessian; the plan's inner
#: AFSMC on [controller.afsmc]'s gains (its own inner gains then unread).
ADDED_SINCE = {
    ("mpc", "solver"): "ipopt",
    ("afsmc_plan", "inner"): "afsmc",
    ("afsmc_plan", "inner_c"): 8.0,
    ("afsmc_plan", "inner_K"): 3.0,
    ("afsmc_plan", "inner_lambda_a"): 200.0,
}


def test_replace_takes_a_per_joint_list_as_a_table_gives_it():
    # As a JSON record holds gains: a list, which the laws' arithmetic needs as a tuple.
    sc = scenario.load(REPO_ROOT / "scripts" / "scenarios" / "two_link.toml")
    sc = sc.replace(controller={"pd": {"kp": [100.0, 30.0]}}, run={"duration": 0.01})
    assert sc.controller.pd.kp == (100.0, 30.0)
    from arm_control.closed_loop.core import simulate
    from arm_control.experiments import factory

    assert simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"]))).status == "ok"


def test_the_plans_own_inner_gains_are_per_joint_and_checked_against_n(tmp_path):
    f = _scenario_file(tmp_path, "two_link_scene.xml", {})
    f.write_text(f.read_text() + '[controller.afsmc_plan]\ninner = "own"\ninner_c = [3.0, 5.0]\n')
    plan = scenario.load(f).controller.afsmc_plan
    assert plan.inner_c == (3.0, 5.0) and plan.inner_K == 3.0
    f.write_text(f.read_text().replace("[3.0, 5.0]", "[3.0, 5.0, 7.0]"))
    with pytest.raises(ScenarioError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert "[controller.afsmc_plan] inner_c has 3 values; the arm has n = 2 hinges" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("kind", REFERENCE_KINDS)
def test_the_reference_per_joint_is_each_joints_own_bit_for_bit(kind):
    t = np.arange(2000) * 0.005
    step = kind == "step"
    spec = ReferenceSpec(
        kind=kind,
        amplitude=(0.8, -0.3, 1.1),
        omega=(1.7, 0.9, 2.2),
        offset=(0.1, 0.0, -0.4),
        phase=0.0 if step else (0.0, 0.7, -1.2),
        start=0.5,
        rise_time=0.6,
    )
    x, xd, xdd = reference.evaluate(spec, t, 3)
    assert x.shape == xd.shape == xdd.shape == (len(t), 3)
    for i in range(3):
        one = ReferenceSpec(
            kind=kind,
            amplitude=spec.amplitude[i],  # type: ignore[index]
            omega=spec.omega[i],  # type: ignore[index]
            offset=spec.offset[i],  # type: ignore[index]
            phase=0.0 if step else spec.phase[i],  # type: ignore[index]
            start=0.5,
            rise_time=0.6,
        )
        for a, b in zip((x, xd, xdd), reference.evaluate(one, t, 1), strict=True):
            assert_array_equal(a[:, i], b[:, 0])
    # One joint of plain numbers: today's arithmetic, bit for bit, with or without n.
    plain = ReferenceSpec(kind=kind, amplitude=0.8, omega=1.7, offset=0.1)
    for a, b in zip(reference.evaluate(plain, t), reference.evaluate(plain, t, 1), strict=True):
        assert_array_equal(a, b[:, 0])
    with pytest.raises(ValueError, match="per joint"):
        reference.evaluate(spec, t)


def test_the_phase_shifts_the_sine_and_is_refused_on_a_step():
    t = np.linspace(0, 5, 101)
    x, xd, _ = reference.evaluate(ReferenceSpec(amplitude=0.5, omega=2.0, phase=0.3), t, 1)
    assert_allclose(x[:, 0], 0.5 * np.sin(2 * t + 0.3), atol=1e-15)
    assert_allclose(xd[:, 0], np.cos(2 * t + 0.3), atol=1e-15)
    with pytest.raises(ValueError, match="phase applies to sine and multisine"):
        ReferenceSpec(kind="step", phase=0.1)


def test_the_disturbance_per_joint():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    sine = DisturbanceSpec(kind="sine", amplitude=(1.5, -2.0), omega=(3.0, 1.0))
    tau = disturbance.torque(sine, t, 2)
    assert tau.shape == (4, 2)
    assert_array_equal(tau[:, 0], disturbance.torque(DisturbanceSpec("sine", 1.5, 3.0), t))
    assert_array_equal(tau[:, 1], disturbance.torque(DisturbanceSpec("sine", -2.0, 1.0), t))
    step = DisturbanceSpec(kind="step", amplitude=(2.0, 1.0), start=1.0)
    assert_array_equal(disturbance.torque(step, t, 2), [[0, 0], [0, 0], [2, 1], [2, 1]])
    assert_array_equal(disturbance.torque(DisturbanceSpec(), t, 3), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"omega\[1\] must be a finite number > 0, got 0.0"):
        DisturbanceSpec(kind="sine", omega=(1.0, 0.0))


def test_references_and_initial_angles_are_checked_against_the_joint_ranges(tmp_path):
    sc = scenario.load(SEVEN)
    amp = list(sc.reference.amplitude)  # type: ignore[arg-type]
    amp[1] = 1.6  # joint2's range is +-2.094 rad; offset 0.6 + 1.6 passes it
    with pytest.raises(ScenarioError) as info:
        sc.replace(reference={"amplitude": tuple(amp)})
    msg = str(info.value)
    assert "joint 'joint2'" in msg and "[-1, 2.2] rad" in msg and "[-2.0944, 2.0944]" in msg
    assert "seven_link_scene.xml" in msg and "\n" not in msg
    # The multisine's envelope is its amplitude; the step's, offset to offset + amplitude.
    sc.replace(reference={"kind": "multisine"})
    with pytest.raises(ScenarioError, match="joint 'joint4'"):
        sc.replace(reference={"kind": "step", "phase": 0.0, "amplitude": -1.5})
    theta = list(sc.initial.theta)  # type: ignore[arg-type]
    theta[6] = 3.2
    with pytest.raises(ScenarioError, match=r"\[initial\] theta of joint 'joint7' is 3.2 rad"):
        sc.replace(initial={"theta": tuple(theta)})
    # A joint without a range takes any reference.
    scenario.load(TWO).replace(reference={"amplitude": 10.0})


def test_the_shipped_n_link_scenarios_resolve():
    two, seven = scenario.load(TWO), scenario.load(SEVEN)
    assert two.arm.joints == ("shoulder", "elbow") and two.arm.umax_source == "mjcf"
    assert_array_equal(two.arm.umax_per_joint, [14.0, 3.0])
    assert seven.arm.n_joints == 7 and seven.arm.umax_source == "scenario"
    assert_allclose(seven.arm.umax_per_joint, 0.22 * np.array([320, 320, 176, 176, 110, 40, 40]))
    for sc in (two, seven):
        n = sc.arm.n_joints
        d = sc.to_dict()
        assert len(d["plant"]["umax"]) == n and d["plant"]["joints"] == list(sc.arm.joints)
        json.dumps(d)
        for table, key in PER_JOINT_KEYS:
            if table != "plant":
                assert sc.per_joint(table, key).shape == (n,)
        x, _, _ = reference.evaluate(sc.reference, np.arange(sc.ticks) * sc.run.control_dt, n)
        assert x.shape == (sc.ticks, n)
        with pytest.raises(ModelError, match=rf"has n = {n} hinges$"):
            _ = sc.umax
        with pytest.raises(ModelError, match="single-hinge"):
            _ = sc.arm.nominal


def _need(sc: scenario.Scenario) -> np.ndarray:
    """The joint torques the reference needs, N m, (ticks, n): mj_inverse along it."""
    arm = MujocoArm(sc.model_path, umax=sc.plant.umax)
    m, d = arm.model, arm.data
    t = np.arange(sc.ticks) * sc.run.control_dt
    x, xd, xdd = reference.evaluate(sc.reference, t, arm.n_joints)
    tau = np.empty_like(x)
    for k in range(len(t)):
        d.qpos[arm.qpos_adrs], d.qvel[arm.dofs], d.qacc[arm.dofs] = x[k], xd[k], xdd[k]
        mujoco.mj_inverse(m, d)
        tau[k] = d.qfrc_inverse[arm.dofs]
    return tau


@pytest.mark.parametrize(
    "path, saturating", [(TWO, [True, True]), (SEVEN, [False, True] + [False] * 5)]
)
def test_the_n_link_scenarios_ask_a_little_more_than_their_limits(path, saturating):
    # As the paper's arm (its sine needs 1.08 x umax at the peak, 11 % of the run beyond):
    # the saturating joints need 1.02 to 1.15 x umax at the peak, beyond it 3 to 20 % of
    # the run; the others stay below 0.9 x umax.
    sc = scenario.load(path)
    tau = np.abs(_need(sc))
    umax = sc.arm.umax_per_joint
    peak, beyond = tau.max(axis=0) / umax, (tau > umax).mean(axis=0)
    for i, sat in enumerate(saturating):
        if sat:
            assert 1.02 < peak[i] < 1.15 and 0.03 < beyond[i] < 0.2, (i, peak[i], beyond[i])
        else:
            assert peak[i] < 0.9, (i, peak[i])
    # The figures the TOML comments and models/README.md quote.
    if path == TWO:
        assert_array_equal(np.round(peak, 2), [1.08, 1.10])
        assert_array_equal(np.round(100 * beyond, 1), [8.8, 7.9])
        assert_array_equal(np.round(tau.max(axis=0), 2), [15.11, 3.31])
    else:
        assert_array_equal(np.round(tau.max(axis=0), 1), [7.7, 75.9, 14.6, 25.1, 1.5, 1.9, 1.4])
        assert round(peak[1], 2) == 1.08 and round(100 * beyond[1]) == 14
        assert round(float(np.delete(peak, 1).max()), 2) == 0.65


def test_make_plant_scales_every_link_of_an_n_link_arm():
    sc = scenario.load(TWO)
    arm = make_plant(sc.replace(plant={"mass_scale": 1.5, "damping_scale": 0.5}))
    assert isinstance(arm, MujocoArm)
    moving = list(arm.moving_bodies)
    assert_allclose(arm.model.body_mass[moving], 1.5 * arm.file_body_mass[moving])
    assert_allclose(arm.model.dof_damping, [0.5, 0.25])
    with pytest.raises(ScenarioError, match=r"kind = 'analytic' runs on a single-hinge arm"):
        sc.replace(plant={"kind": "analytic"})
    bare = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, kind="analytic"))
    with pytest.raises(ModelError, match=r"kind = 'analytic' runs on a single-hinge arm"):
        make_plant(bare)  # unchecked, the plant refuses it too


@pytest.mark.parametrize("seed", range(0, 30, 4))
def test_a_scenario_per_joint_resolves_on_random_arms(tmp_path, seed):
    spec = random_arm(seed)
    spec.write(tmp_path, "arm.xml")
    n = spec.n
    rng = np.random.default_rng(seed)
    amp = rng.uniform(0.05, 0.5, n)
    tables = {
        "plant": {"umax": list(spec.umax * 0.5)},
        "initial": {"theta": [0.0] * n},
        "reference": {"amplitude": list(amp), "omega": list(rng.uniform(0.5, 2, n))},
        "run": {"control_dt": 0.002},
    }
    sc = scenario.load(_scenario_file(tmp_path, "arm.xml", tables))
    assert sc.arm.joints == spec.joints
    assert_allclose(sc.arm.umax_per_joint, spec.umax * 0.5)
    assert_allclose(sc.per_joint("reference", "amplitude"), amp)
    if n > 1:
        tables["reference"]["amplitude"] = list(amp) + [0.1]
        with pytest.raises(ScenarioError, match=rf"has {n + 1} values; the arm has n = {n}"):
            scenario.load(_scenario_file(tmp_path, "arm.xml", tables))


def test_single_hinge_code_takes_one_number_or_refuses_an_n_link_arm():
    sc = scenario.load()
    assert sc.single("initial", "theta") == sc.initial.theta
    assert isinstance(sc.single("reference", "amplitude"), float)
    with pytest.raises(ModelError, match=r"\[initial\] theta as one number runs on a single-"):
        scenario.load(TWO).single("initial", "theta")


def test_lists_given_in_code_are_kept_as_tuples_and_the_payload_is_the_last_link():
    sc = scenario.load(TWO).replace(plant={"umax": [10.0, 2.0]}, initial={"theta": [0.1, 0.2]})
    assert sc.plant.umax == (10.0, 2.0) and sc.initial.theta == (0.1, 0.2)
    assert_array_equal(sc.arm.umax_per_joint, [10.0, 2.0])
    assert ReferenceSpec(amplitude=np.array([0.1, 0.2])).amplitude == (0.1, 0.2)
    arm = MujocoArm(sc.model_path)
    assert arm.payload_bodies == arm.link_bodies[-1] == (arm.model.body("forearm").id,)
    one = MujocoArm(MODELS_DIR / "scene.xml")
    assert one.payload_bodies == one.moving_bodies


@pytest.mark.parametrize("seed", range(40))
def test_the_random_scenarios_load_on_every_random_arm(tmp_path, seed):
    arm = random_arm(seed)
    sc = scenario.load(random_scenario(arm, tmp_path))
    n = arm.n
    assert sc.arm.joints == arm.joints and sc.arm.umax_source == "scenario"
    assert_allclose(sc.arm.umax_per_joint, 0.8 * arm.umax, rtol=1e-15)
    assert sc.timestep == arm.timestep and sc.steps_per_tick in (1, 2, 3, 4)
    for table, key in PER_JOINT_KEYS:
        if table != "plant":
            assert sc.per_joint(table, key).shape == (n,)
    t = np.arange(sc.ticks) * sc.run.control_dt
    assert reference.evaluate(sc.reference, t, n)[0].shape == (sc.ticks, n)
    assert disturbance.torque(sc.disturbance, t, n).shape == (sc.ticks, n)


def test_the_velocity_noise_per_joint_is_each_arms_own_stream():
    from arm_control.signals.sensor import SensorSpec, noise_table

    spec = SensorSpec(velocity_noise=0.02)
    flat, one, three = (noise_table(spec, 50, [7, 8], n) for n in (None, 1, 3))
    assert flat is not None and one is not None and three is not None
    assert three.shape == (50, 2, 3)
    assert_array_equal(one[:, :, 0], flat)  # n = 1 draws today's numbers
    assert_array_equal(three[:, 1], np.random.default_rng(8).normal(0, 0.02, (50, 3)))


def _set(path, table: str, offset: int, line: str) -> None:
    """Replace the line `offset` lines below `table` in a random_scenario file."""
    lines = path.read_text().splitlines()
    lines[lines.index(table) + offset] = line
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("what", ["servo", "length", "range"])
def test_the_command_line_refuses_a_bad_n_link_arm_or_scenario_in_one_line(tmp_path, capsys, what):
    from arm_control.cli import main as cli

    spec = random_arm(11, n=3, layout="chain3d")
    path = random_scenario(spec, tmp_path)
    if what == "servo":
        j = spec.joints[2]
        spec.write(tmp_path, xml=spec.xml.replace(
            spec.motor_line(2), f'<position name="pos" joint="{j}" kp="5" ctrlrange="-1 1"/>'
        ))  # fmt: skip
        want = "actuator 'pos' on joint"
    elif what == "length":
        _set(path, "[initial]", 2, "omega = [0.1, 0.2]")
        want = "[initial] omega has 2 values; the arm has n = 3 hinges"
    else:
        _set(path, "[reference]", 2, "amplitude = 9.0")
        want = "outside joint '"
    code = cli.main(["simulate", "--scenario", str(path), "--controller", "pd"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and want in err, err
    assert err.startswith("arm-control simulate: error:")
