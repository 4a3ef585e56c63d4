"""The MJCF arm against the analytic plant of eq. (30), and the model checks."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from arm_control.errors import ModelError
from arm_control.plant.analytic import AnalyticArm
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.plant.params import ArmParams, drift, input_gain, saturate
from arm_control.resources import MODELS_DIR
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant

SCENE = MODELS_DIR / "scene.xml"

# A small inline arm for unit tests: a point mass on a massless rod, hinge about -y.
INLINE = """
<mujoco>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link">
      <joint name="j" type="hinge" axis="0 -1 0" damping="{damping}"/>
      <inertial pos="{l} 0 0" mass="{m}" diaginertia="0.001 0.001 0.001"/>
    </body>
  </worldbody>
  <actuator><motor name="mot" joint="j" gear="{gear}" ctrlrange="-5 5"/></actuator>
</mujoco>
"""


def _write(tmp_path: Path, text: str, name: str = "arm.xml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_paper_arm_parameters_are_read_from_the_mjcf():
    arm = MujocoArm(SCENE)
    p = arm.nominal
    assert_allclose(
        [p.mass, p.length, p.inertia, p.damping, p.gravity, p.umax],
        [2.0, 0.4, 4 / 3 * 2.0 * 0.4**2, 4.0, 9.8, 11.0],
        rtol=1e-12,
    )


def test_mjcf_qacc_equals_the_analytic_acceleration():
    arm = MujocoArm(SCENE)
    m, d = arm.model, arm.data
    rng = np.random.default_rng(0)
    theta = rng.uniform(-3, 3, 200)
    omega = rng.uniform(-5, 5, 200)
    ctrl = rng.uniform(-20, 20, 200)
    qacc = np.empty(200)
    force = np.empty(200)
    for i in range(200):
        d.qpos[0], d.qvel[0], d.ctrl[0] = theta[i], omega[i], ctrl[i]
        mujoco.mj_forward(m, d)
        qacc[i], force[i] = d.qacc[0], d.actuator_force[0]
    u = np.clip(ctrl, -11, 11)
    analytic = AnalyticArm(arm.nominal, cos=np.cos).accel(theta, omega, u, np.zeros(200))
    assert_allclose(qacc, analytic, rtol=1e-9, atol=1e-9 * np.max(np.abs(analytic)))
    # The applied force never exceeds umax, while the command does.
    assert np.max(np.abs(force)) <= 11.0
    assert np.max(np.abs(ctrl)) > 11.0
    assert_allclose(force, u, rtol=0, atol=1e-12)


def test_inline_arm_with_gear_reads_its_own_parameters(tmp_path):
    path = _write(tmp_path, INLINE.format(damping=0.5, l=0.3, m=1.5, gear=2))
    arm = MujocoArm(path)
    p = arm.nominal
    assert_allclose([p.mass, p.length, p.damping, p.gravity], [1.5, 0.3, 0.5, 9.81], rtol=1e-12)
    assert_allclose(p.inertia, 1.5 * 0.3**2 + 0.001, rtol=1e-12)
    assert p.umax == pytest.approx(10.0)  # ctrlrange 5 times gear 2
    assert arm.umax_source == "mjcf" and arm.timestep_source == "mjcf"
    assert arm.gear == 2.0


def test_umax_and_timestep_overrides():
    arm = MujocoArm(SCENE, umax=7.5, timestep=0.002)
    assert arm.nominal.umax == 7.5
    assert arm.timestep == 0.002
    assert tuple(arm.model.actuator_ctrlrange[0]) == (-7.5, 7.5)
    assert arm.umax_source == "scenario" and arm.timestep_source == "scenario"


def test_umax_override_is_at_the_joint_whatever_the_gear(tmp_path):
    arm = MujocoArm(_write(tmp_path, INLINE.format(damping=0.5, l=0.3, m=1.5, gear=2)), umax=6.0)
    assert arm.nominal.umax == 6.0
    assert tuple(arm.model.actuator_ctrlrange[0]) == (-3.0, 3.0)  # actuator units: 6 / gear


def test_mjcf_torque_is_the_analytic_one_with_gear_and_gain(tmp_path):
    # A motor of gear 2 and gain 1.5: the joint torque is 3 x ctrl, clipped at 3 x 5 N m.
    text = INLINE.format(damping=0.5, l=0.3, m=1.5, gear=2).replace(
        '<motor name="mot" joint="j" gear="2" ctrlrange="-5 5"/>',
        '<general name="mot" joint="j" gear="2" ctrlrange="-5 5" gainprm="1.5"/>',
    )
    arm = MujocoArm(_write(tmp_path, text))
    assert arm.gear == pytest.approx(3.0) and arm.nominal.umax == pytest.approx(15.0)
    m, d = arm.model, arm.data
    for ctrl in (-9.0, -2.0, 0.5, 4.0, 7.0):
        d.ctrl[0] = ctrl
        mujoco.mj_forward(m, d)
        assert d.qfrc_actuator[0] == pytest.approx(float(np.clip(3.0 * ctrl, -15, 15)))


def test_analytic_rk4_is_fourth_order():
    plant = AnalyticArm(ArmParams())
    th0, om0, u, tau = 0.3, 0.1, 2.0, 0.0

    def run(h: float) -> float:
        th, om = th0, om0
        for _ in range(int(round(0.2 / h))):
            th, om = plant.rk4(th, om, u, tau, h)
        return th

    ref = run(1e-4)
    e1, e2 = abs(run(0.02) - ref), abs(run(0.01) - ref)
    assert 12 < e1 / e2 < 20  # 2^4 = 16


def test_paper_gain_vanishes_on_the_line():
    p = ArmParams()
    assert input_gain(p, np.array([-0.4]), np.array([-0.6]), "paper")[0] == pytest.approx(0.0)
    assert input_gain(p, 0.2, 0.1, "physical") == pytest.approx(1 / p.inertia)
    # Floats and arrays give the same numbers: the single-arm and batch paths agree.
    assert drift(p, 0.3, 0.2) == pytest.approx(
        float(drift(p, np.array([0.3]), np.array([0.2]), np.cos)[0])
    )
    with pytest.raises(ValueError, match="gain"):
        input_gain(p, 0.0, 0.0, "other")


def test_saturation_is_eq_2():
    assert saturate(12.0, 11.0, np.clip) == 11.0
    assert saturate(-3.0, 11.0, np.clip) == -3.0
    v = np.array([-20.0, 0.5, 20.0])
    assert list(saturate(v, np.array([5.0, 5.0, 6.0]), np.clip)) == [-5.0, 0.5, 6.0]


def test_arm_params_hold_arrays_for_a_batch_with_the_same_arithmetic():
    p = ArmParams()
    ms, ds = np.array([0.8, 1.2]), np.array([1.0, 0.5])
    batch = p.scaled(ms, ds)
    for b in range(2):
        one = p.scaled(float(ms[b]), float(ds[b]))
        assert batch.mass[b] == one.mass and batch.gravity_torque[b] == one.gravity_torque
    with pytest.raises(ValueError, match="mass"):
        ArmParams(mass=np.array([1.0, -1.0]))


def test_make_plant_applies_mismatch_to_every_kind():
    base = scenario.load()
    for kind in ("mujoco", "analytic", "analytic-paper-gain"):
        sc = base.replace(plant={"kind": kind, "mass_scale": 1.2, "damping_scale": 0.75})
        pl = make_plant(sc)
        assert pl.params.mass == pytest.approx(2.4)
        assert pl.params.inertia == pytest.approx(1.2 * 4 / 3 * 2 * 0.16)
        assert pl.params.damping == pytest.approx(3.0)
        assert pl.nominal.mass == pytest.approx(2.0)
    # The MuJoCo arm really carries the scaled mass: read it back from the model.
    arm = make_plant(base.replace(plant={"mass_scale": 1.2}))
    assert isinstance(arm, MujocoArm)
    rebuilt = MujocoArm.__new__(MujocoArm)
    rebuilt.model, rebuilt.path, rebuilt.joint_id = arm.model, arm.path, arm.joint_id
    rebuilt.dof = arm.dof
    assert rebuilt._read_params(11.0).mass == pytest.approx(2.4)


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "<mujoco><worldbody><body><joint type='hinge'/><geom size='.1'/></body></worldbody>"
            "</mujoco>",
            "exactly one actuator",
        ),
        (
            "<mujoco><worldbody><body><joint type='slide'/><geom size='.1'/></body></worldbody>"
            "</mujoco>",
            "exactly one joint, a hinge",
        ),
        ("<mujoco><worldbody/></mujoco>", "exactly one joint, a hinge; joints are: none"),
        (
            "<mujoco><worldbody><body><joint name='a' type='hinge' axis='0 -1 0'/>"
            "<geom size='.1' pos='.2 0 0'/></body></worldbody>"
            "<actuator><motor joint='a'/></actuator></mujoco>",
            "no ctrlrange",
        ),
        (
            "<mujoco><worldbody><body><joint name='a' type='hinge' axis='0 0 1'/>"
            "<geom size='.1' pos='.2 0 0'/></body></worldbody>"
            "<actuator><motor joint='a' ctrlrange='-1 1'/></actuator></mujoco>",
            "not horizontal",
        ),
        (
            "<mujoco><worldbody><body><joint name='a' type='hinge' axis='0 -1 0'/>"
            "<geom size='.1' pos='0 0 -.2'/></body></worldbody>"
            "<actuator><motor joint='a' ctrlrange='-1 1'/></actuator></mujoco>",
            "not level",
        ),
        (
            "<mujoco><worldbody><body><joint name='a' type='hinge' axis='0 1 0'/>"
            "<geom size='.1' pos='.2 0 0'/></body></worldbody>"
            "<actuator><motor joint='a' ctrlrange='-1 1'/></actuator></mujoco>",
            "lowers the arm",
        ),
        ("<mujoco><worldbody><body", "cannot compile MJCF"),
    ],
)
def test_bad_models_are_refused_with_what_is_wrong(tmp_path, text, message):
    with pytest.raises(ModelError, match=message):
        MujocoArm(_write(tmp_path, text))


def test_missing_model_file(tmp_path):
    with pytest.raises(ModelError, match="MJCF file not found"):
        MujocoArm(tmp_path / "nope.xml")


def test_home_keyframe_is_pi_over_20():
    arm = MujocoArm(SCENE)
    key = arm.model.key("home")
    assert key.qpos[0] == pytest.approx(math.pi / 20)


# ---- n hinges (issue 18) --------------------------------------------------------------


def test_the_shipped_two_and_seven_link_arms_read_their_hinges_and_limits():
    two = MujocoArm(MODELS_DIR / "two_link_scene.xml")
    assert two.n_joints == 2 and two.joint_names == ("shoulder", "elbow")
    assert_allclose(two.umax, [14.0, 3.0]) and two.umax_source == "mjcf"
    m = two.model
    assert [m.body(b).name for link in two.link_bodies for b in link] == ["upper_arm", "forearm"]
    seven = MujocoArm(MODELS_DIR / "seven_link_scene.xml")
    assert seven.joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert_allclose(seven.umax, [320, 320, 176, 176, 110, 40, 40])  # the iiwa 14's limits
    for arm in (two, seven):
        n = arm.n_joints
        for i in range(n):
            a = int(arm.actuator_ids[i])
            assert arm.model.actuator_trnid[a, 0] == arm.joint_ids[i]
            assert arm.qpos_adrs[i] == arm.model.jnt_qposadr[arm.joint_ids[i]]
            assert arm.dofs[i] == arm.model.jnt_dofadr[arm.joint_ids[i]]
        assert_allclose(arm.gears, np.ones(n))


def test_single_hinge_attributes_are_refused_on_more_hinges():
    two = MujocoArm(MODELS_DIR / "two_link_scene.xml")
    for name in ("joint_id", "qpos_adr", "dof", "actuator_id", "gear", "nominal", "params"):
        with pytest.raises(ModelError, match=r"single-hinge arm; two_link_scene.xml has n = 2"):
            getattr(two, name)
    with pytest.raises(ModelError, match="single-hinge"):
        two.set_params(ArmParams())


def test_umax_override_per_joint_sets_each_ctrlrange(tmp_path):
    text = (
        (MODELS_DIR / "two_link.xml").read_text().replace('<motor gear="1"/>', '<motor gear="2"/>')
    )
    path = _write(tmp_path, text, "two_link.xml")
    arm = MujocoArm(path)
    assert_allclose(arm.gears, [2, 2]) and assert_allclose(arm.umax, [28, 6])
    arm = MujocoArm(path, umax=[10.0, 4.0])
    assert_allclose(arm.umax, [10, 4]) and arm.umax_source == "scenario"
    assert_allclose(arm.model.actuator_ctrlrange, [[-5, 5], [-2, 2]])
    assert arm.mjcf_umax_per_joint == (28.0, 6.0)
    assert_allclose(MujocoArm(path, umax=5.0).umax, [5, 5])
    with pytest.raises(ModelError, match=r"\[plant\] umax has 3 values; the arm has n = 2 hinges"):
        MujocoArm(path, umax=[1.0, 2.0, 3.0])
    with pytest.raises(ModelError, match=r"umax\[1\] must be a finite number > 0, got -2"):
        MujocoArm(path, umax=[1.0, -2.0])


def test_reset_sets_each_joint_and_link_scales_start_from_the_file():
    arm = MujocoArm(MODELS_DIR / "two_link_scene.xml")
    arm.reset([0.3, -0.2], [1.0, 2.0])
    assert_allclose(arm.data.qpos, [0.3, -0.2]) and assert_allclose(arm.data.qvel, [1, 2])
    with pytest.raises(ValueError, match="q must be a number or 2 numbers"):
        arm.reset([0.1, 0.2, 0.3])
    upper, fore = arm.link_bodies[0][0], arm.link_bodies[1][0]
    arm.set_link_mass_scales([1.5, 0.5])
    arm.set_link_mass_scales([1.5, 0.5])  # from the file's masses, not compounded
    assert arm.model.body_mass[upper] == 3.0 and arm.model.body_mass[fore] == 0.5
    assert_allclose(arm.model.body_inertia[fore], 0.5 * arm.file_body_inertia[fore])
    assert arm.model.body_subtreemass[upper] == pytest.approx(3.5)  # mj_setConst ran
    for bad in ([1.0], [1.0, 0.0], [1.0, np.nan]):
        with pytest.raises(ValueError, match="link mass scale"):
            arm.set_link_mass_scales(bad)


def test_a_single_hinge_link_scale_updates_its_constants():
    arm = MujocoArm(SCENE)
    arm.set_link_mass_scales([1.25])
    assert arm.params.mass == pytest.approx(2.5) and arm.nominal.mass == 2.0
    assert arm.params.inertia == pytest.approx(1.25 * arm.nominal.inertia)
