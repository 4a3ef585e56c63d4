"""Scenario files: the default loads, and every bad key or value gets a precise error."""

from __future__ import annotations

import math
import tomllib

import pytest

from arm_control.errors import ModelError, ScenarioError
from arm_control.resources import MINIMAL_SCENARIO, MODELS_DIR
from arm_control.scenario import spec as scenario


def test_default_scenario_is_the_paper():
    sc = scenario.load()
    assert sc.name == "paper"
    assert sc.plant.kind == "mujoco" and sc.plant.umax == 11.0 and sc.plant.timestep is None
    assert sc.umax == 11.0 and sc.arm.umax_source == "scenario"
    assert sc.timestep == 0.001 and sc.arm.timestep_source == "mjcf"
    assert sc.initial.theta == pytest.approx(math.pi / 20, abs=1e-5)
    assert sc.reference.kind == "sine" and sc.reference.amplitude == 1.0
    assert sc.run.duration == 10.0 and sc.run.control_dt == 0.001
    assert sc.controller.smc.c == 8.0
    assert sc.model_path == MODELS_DIR / "scene.xml"
    d = sc.to_dict()
    assert d["plant"]["model_path"].endswith("models/scene.xml")
    # The resolved scenario says where each value came from.
    assert (d["plant"]["umax"], d["plant"]["umax_source"]) == (11.0, "scenario")
    assert (d["plant"]["timestep"], d["plant"]["timestep_source"]) == (0.001, "mjcf")


def test_absent_umax_and_timestep_are_the_mjcf_own(tmp_path):
    text = (MODELS_DIR / "arm.xml").read_text()
    text = text.replace('ctrlrange="-11 11"', 'ctrlrange="-5 5"').replace(
        'timestep="0.001"', 'timestep="0.0005"'
    )
    (tmp_path / "arm5.xml").write_text(text)
    f = tmp_path / "s.toml"
    f.write_text('[plant]\nmodel = "arm5.xml"\n[run]\ncontrol_dt = 0.001\n')
    sc = scenario.load(f)
    assert sc.umax == 5.0 and sc.arm.umax_source == "mjcf"
    assert sc.timestep == 0.0005 and sc.arm.timestep_source == "mjcf"
    assert sc.steps_per_tick == 2
    f.write_text('[plant]\nmodel = "arm5.xml"\numax = 8.0\ntimestep = 0.001\n')
    sc = scenario.load(f)
    assert (sc.umax, sc.arm.umax_source, sc.timestep) == (8.0, "scenario", 0.001)


def test_model_path_resolves_against_the_scenario_folder_first(tmp_path):
    (tmp_path / "scene.xml").write_text((MODELS_DIR / "arm.xml").read_text())
    f = tmp_path / "s.toml"
    f.write_text('[plant]\nmodel = "scene.xml"\n')
    assert scenario.load(f).model_path == tmp_path / "scene.xml"
    f.write_text('[plant]\nmodel = "arm.xml"\n')
    assert scenario.load(f).model_path == MODELS_DIR / "arm.xml"
    f.write_text('[plant]\nmodel = "nowhere.xml"\n')
    with pytest.raises(ModelError, match="not found"):
        scenario.load(f)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[plant]\nfoo = 1\n", r"unknown key \[plant\]\.foo; known keys are: kind, model"),
        ("[plnt]\n", r"unknown table \[plnt\]"),
        ("[controller.lqr]\n", r"unknown table \[controller\.lqr\]"),
        ("[controller.smc]\nk = 1\n", r"unknown key \[controller\.smc\]\.k"),
        ('[plant]\numax = "11"\n', r"\[plant\]\.umax must be a number, got '11'"),
        ("[plant]\numax = true\n", r"\[plant\]\.umax must be a number, got True"),
        ("[run]\nseed = 1.5\n", r"\[run\]\.seed must be an integer"),
        ("[plant]\numax = 0\n", r"\[plant\]: umax must be a finite number > 0, got 0"),
        ("[plant]\numax = -3\n", r"umax must be a finite number > 0"),
        ("[run]\nduration = 0\n", r"\[run\]: duration must be a finite number > 0"),
        ("[run]\nduration = -1.0\n", r"duration must be a finite number > 0"),
        ("[run]\ncontrol_dt = 0.0015\n", r"control_dt = 0.0015 is not a whole multiple"),
        ("[run]\nduration = 0.0002\n", r"shorter than one control tick"),
        ('name = "x"\n[plant]\ntimestep = 0\n', r"timestep must be a finite number > 0"),
        ("[run]\ncontrol_dt = 0.0005\n", r"not a whole multiple"),
        ('[plant]\nkind = "pendulum"\n', r"kind must be one of mujoco, analytic"),
        ('[reference]\nkind = "ramp"\n', r"\[reference\]: kind must be one of sine"),
        ("[plant]\numax = nan\n", r"umax must be a finite number"),
        ("[controller.afsmc]\nlambda_a = 0\n", r"lambda_a must be a finite number > 0"),
        ("[controller.afsmc]\neps = -1\n", r"eps must be a finite number > 0"),
        ("plant = 3\n", r"\[plant\] must be a table"),
        ("[plant\n", r"not valid TOML"),
    ],
)
def test_bad_scenarios_name_the_file_key_and_value(tmp_path, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        scenario.load(f)
    assert str(f.resolve()) in str(info.value) or str(f) in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        scenario.load(tmp_path / "none.toml")


def test_a_binary_file_or_a_folder_is_one_line(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(ScenarioError, match="not a text file"):
        scenario.load(f)
    with pytest.raises(ScenarioError, match="is a directory"):
        scenario.load(tmp_path)


def test_an_empty_file_is_refused_rather_than_run_on_defaults(tmp_path):
    # Decided: an empty file is more likely a mistake than a wish for every default.
    for text in ("", "\n# only a comment\n"):
        f = tmp_path / "empty.toml"
        f.write_text(text)
        with pytest.raises(ScenarioError, match="empty"):
            scenario.load(f)
    f.write_text('name = "defaults"\n')
    assert scenario.load(f).name == "defaults"


def test_control_dt_multiple_is_accepted(tmp_path):
    f = tmp_path / "ok.toml"
    f.write_text("[run]\ncontrol_dt = 0.005\n")
    sc = scenario.load(f)
    assert sc.steps_per_tick == 5


def test_replace_keeps_the_checks():
    sc = scenario.load()
    with pytest.raises(ValueError, match="umax"):
        sc.replace(plant={"umax": -1.0})


@pytest.mark.parametrize(("timestep", "override"), [("0.002", None), ("0.004", None),
                                                     ("0.002", 0.0025)])  # fmt: skip
def test_an_absent_control_dt_is_the_arm_s_own_timestep(tmp_path, timestep, override):
    # An arm file with a 2 ms timestep (as public model collections ship many) runs without
    # editing the scenario: the law then acts at every physics step.
    text = (
        (MODELS_DIR / "arm.xml").read_text().replace('timestep="0.001"', f'timestep="{timestep}"')
    )
    (tmp_path / "arm2.xml").write_text(text)
    f = tmp_path / "s.toml"
    plant = '[plant]\nmodel = "arm2.xml"\n' + (f"timestep = {override}\n" if override else "")
    f.write_text(plant + "[run]\nduration = 1.0\n")
    sc = scenario.load(f)
    h = override if override else float(timestep)
    assert sc.run.control_dt == h and sc.steps_per_tick == 1 and sc.ticks == round(1.0 / h)
    # Given, it is kept, and one that is not a multiple is refused with the fix.
    f.write_text(plant + "[run]\ncontrol_dt = 0.001\n")
    with pytest.raises(ScenarioError, match=r"set control_dt to a multiple of .*leave it out"):
        scenario.load(f)


def test_the_scenario_init_copies_leaves_control_dt_to_the_arm():
    assert "control_dt" not in tomllib.loads(MINIMAL_SCENARIO.read_text())["run"]
