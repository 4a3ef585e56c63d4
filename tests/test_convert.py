"""`arm-control init DIR --from MODEL.xml`: arms as public collections ship them (servos with
forcerange, meshes, a keyframe, a gripper on slides) converted into torque-motor arms whose
passive dynamics are the original's with its servos off, and a scenario sized to them."""

from __future__ import annotations

import re
import shutil
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from arm_control.cli import main as cli
from arm_control.errors import ModelError
from arm_control.plant import rigid_body
from arm_control.plant.hinges import read_hinges
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario import convert
from arm_control.scenario import spec as scenario
from arm_control.signals import reference

DATA = Path(__file__).parent / "data"
UR5E = DATA / "ur5e_like" / "scene.xml"  # includes ur5e_like.xml, adds a floor
PANDA = DATA / "panda_like" / "panda_like.xml"
UR5E_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


def _run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _servos_off(path: Path) -> mujoco.MjModel:
    """The original model with its servos off: every actuator's gain and bias zero (kp, kv
    and the motor gain), so that no actuator pushes; contacts off, as in the converted arm."""
    m = mujoco.MjModel.from_xml_path(str(path))
    m.actuator_gainprm[:] = 0
    m.actuator_biasprm[:] = 0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return m


def _random_states(m: mujoco.MjModel, rng: np.random.Generator, count: int):
    """(qpos, qvel) of the model's joints, inside their ranges by a margin (no limit is
    active), velocities up to 2 rad/s."""
    for _ in range(count):
        q = np.empty(m.njnt)
        for j in range(m.njnt):
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
            pad = 0.05 * (hi - lo)
            q[j] = rng.uniform(lo + pad, hi - pad)
        yield q, rng.uniform(-2, 2, m.nv)


def _assert_passive_dynamics_equal(original: Path, converted: Path, seed: int = 0) -> None:
    """qacc of the converted arm (zero control, mj_forward) equals the original's with its
    servos off at 50 random states; the original's welded joints held at the keyframe at
    rest (qacc of the arm's dofs with the others held: M_aa qacc_a = qfrc_smooth_a)."""
    m0, m1 = _servos_off(original), mujoco.MjModel.from_xml_path(str(converted))
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    key = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_KEY, "home")
    q_home = m0.key_qpos[key] if key >= 0 else m0.qpos0
    names = [mujoco.mj_id2name(m1, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m1.njnt)]
    ids = [mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    adrs = [int(m0.jnt_qposadr[j]) for j in ids]
    dofs = [int(m0.jnt_dofadr[j]) for j in ids]
    rng = np.random.default_rng(seed)
    for q, v in _random_states(m1, rng, 50):
        d0.qpos[:], d0.qvel[:] = q_home, 0.0
        d0.qpos[adrs], d0.qvel[dofs] = q, v
        d1.qpos[:], d1.qvel[:], d1.ctrl[:] = q, v, 0.0
        mujoco.mj_forward(m0, d0)
        mujoco.mj_forward(m1, d1)
        full = np.zeros((m0.nv, m0.nv))
        mujoco.mj_fullM(m0, d0, full)
        held = np.linalg.solve(full[np.ix_(dofs, dofs)], d0.qfrc_smooth[dofs])
        assert_allclose(d1.qacc, held, rtol=1e-9, atol=1e-9)
        if m0.nv == m1.nv:  # nothing welded: the original's own forward dynamics too
            assert_allclose(d1.qacc, d0.qacc, rtol=1e-9, atol=1e-9)


def _need(sc: scenario.Scenario) -> np.ndarray:
    """|joint torque| the scenario's reference needs, N m, (ticks, n): mj_inverse along it,
    on the arm the scenario loads (an independent recomputation of the written figures)."""
    arm = MujocoArm(sc.model_path, umax=sc.plant.umax)
    m, d = arm.model, arm.data
    t = np.arange(sc.ticks) * sc.run.control_dt
    x, xd, xdd = reference.evaluate(sc.reference, t, arm.n_joints)
    tau = np.empty_like(x)
    for k in range(len(t)):
        d.qpos[arm.qpos_adrs], d.qvel[arm.dofs], d.qacc[arm.dofs] = x[k], xd[k], xdd[k]
        mujoco.mj_inverse(m, d)
        tau[k] = d.qfrc_inverse[arm.dofs]
    return np.abs(tau)


def _table(text: str) -> dict[str, list[float]]:
    """The measurement the scenario's comment gives:
    joint -> [own limit, limit, A, w, peak, peak / limit, beyond %]."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"#\s+(\w+)((?:\s+[\d.e+-]+){7})$", line)
        if m:
            rows[m.group(1)] = [float(v) for v in m.group(2).split()]
    return rows


def _check_scenario(folder: Path) -> scenario.Scenario:
    """The written scenario loads on the written arm, and its comment's figures are what
    mj_inverse along its reference gives: each joint's peak need 1.1 x its limit."""
    sc = scenario.load(folder / "scenario.toml")
    text = (folder / "scenario.toml").read_text()
    tomllib.loads(text)
    tau = _need(sc)
    umax = sc.arm.umax_per_joint
    peak = tau.max(axis=0)
    assert_allclose(peak / umax, convert.NEED_RATIO, atol=convert.NEED_TOLERANCE)
    rows = _table(text)
    assert list(rows) == list(sc.arm.joints)
    own = MujocoArm(sc.model_path).mjcf_umax_per_joint
    for i, (mine, limit, _, _, written_peak, ratio, beyond) in enumerate(rows.values()):
        assert mine == pytest.approx(own[i], rel=1e-3)
        assert limit == pytest.approx(umax[i], rel=1e-3)
        assert written_peak == pytest.approx(peak[i], rel=1e-3)
        assert ratio == pytest.approx(peak[i] / umax[i], abs=1e-3)
        assert beyond == pytest.approx(100 * (tau[:, i] > umax[i]).mean(), abs=0.051)
    return sc


def test_a_ur5e_as_collections_ship_it_becomes_torque_motors_with_its_own_limits(tmp_path, capsys):
    folder = tmp_path / "ur5e"
    code, out, err = _run(capsys, "init", folder, "--from", UR5E)
    assert code == 0, err
    assert "note: contacts disabled" in out and "note: integrator IMPLICITFAST -> Euler" in out
    m0 = mujoco.MjModel.from_xml_path(str(UR5E))
    m1 = mujoco.MjModel.from_xml_path(str(folder / "arm.xml"))
    hinges = read_hinges(m1)  # the arm the package accepts
    assert hinges.actuator_names == UR5E_JOINTS
    assert_allclose(hinges.gears, 1.0)
    assert_allclose(m1.actuator_ctrlrange, [[-150, 150]] * 3 + [[-28, 28]] * 3)
    assert not m1.actuator_biastype.any() and not m1.actuator_forcelimited.any()
    # The joints' own damping and armature stay.
    assert_allclose(m1.dof_damping, m0.dof_damping)
    assert_allclose(m1.dof_armature, m0.dof_armature)
    assert m1.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    # ctrl is the joint torque, N m.
    d = mujoco.MjData(m1)
    d.ctrl[:] = [100, -50, 10, 5, -2, 1]
    mujoco.mj_forward(m1, d)
    assert_allclose(d.qfrc_actuator, d.ctrl)
    # The comments say what was dropped, per motor and for the file.
    xml = (folder / "arm.xml").read_text()
    assert "kp and kv are dropped: they are the controller's job now" in xml
    assert xml.count("was: position servo, kp 2000, kv 400; limit +-150 N m") == 3
    assert xml.count("was: position servo, kp 500, kv 100; limit +-28 N m") == 3
    assert xml.count("<motor ") == 6 and "<general" not in xml.split("</default>")[-1]
    # No servo setting is left, not even in a default class for a new actuator to take.
    for servo in ("biastype=", "biasprm=", "gainprm=", "forcerange=", "kp=", "kv="):
        assert servo not in xml, servo
    # The meshes and the texture, copied byte for byte and used from there.
    assets = DATA / "ur5e_like" / "assets"
    for f in assets.iterdir():
        assert (folder / "assets" / f.name).read_bytes() == f.read_bytes()
    assert m1.nmesh == 7 and m1.ntex == 2  # the meshes, the checker file and the floor's
    _assert_passive_dynamics_equal(UR5E, folder / "arm.xml")
    # The home keyframe, kept for the arm's joints; the limit and the MPC accept the arm.
    assert_allclose(m1.key_qpos[0], m0.key_qpos[0])
    rigid_body.hinge_tree(m1)
    sc = _check_scenario(folder)
    assert sc.arm.n_joints == 6
    code, out, err = _run(
        capsys, "simulate", "--scenario", folder / "scenario.toml", "--controller", "pd",
        "--duration", "1",
    )  # fmt: skip
    assert code == 0, err
    assert re.search(r"^pd\s+ok\s", out, re.M), out


def test_a_panda_with_a_gripper_on_slides_has_the_gripper_welded_at_home(tmp_path, capsys):
    folder = tmp_path / "panda"
    code, out, err = _run(capsys, "init", folder, "--from", PANDA)
    assert code == 0, err
    weld_note = next(line for line in out.splitlines() if line.startswith("note: welded"))
    for part in ("finger_joint1", "finger_joint2", "gripper", "split", "fingers", "finger_pos"):
        assert part in weld_note
    m0 = mujoco.MjModel.from_xml_path(str(PANDA))
    m1 = mujoco.MjModel.from_xml_path(str(folder / "arm.xml"))
    assert m1.njnt == m1.nu == 7 and m1.ntendon == m1.neq == 0
    assert read_hinges(m1).joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert_allclose(m1.actuator_ctrlrange[:, 1], [87] * 4 + [12] * 3)
    # Every body, the fingers included, sits where the original's does at home.
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    d0.qpos[:] = m0.key_qpos[0]
    d1.qpos[:] = m1.key_qpos[0]
    mujoco.mj_kinematics(m0, d0)
    mujoco.mj_kinematics(m1, d1)
    assert_allclose(d1.xpos, d0.xpos, atol=1e-12)
    assert_allclose(np.abs(d1.xquat), np.abs(d0.xquat), atol=1e-12)
    finger = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_BODY, "left_finger")
    hand = int(m0.body_parentid[finger])
    assert np.linalg.norm(d1.xpos[finger] - d1.xpos[hand]) > 0.06  # open by 0.04 m
    _assert_passive_dynamics_equal(PANDA, folder / "arm.xml")
    rigid_body.hinge_tree(m1)  # no tendon, equality or contact left for the limit to refuse
    _check_scenario(folder)
    code, out, err = _run(
        capsys, "simulate", "--scenario", folder / "scenario.toml", "--controller", "pd",
        "--duration", "1",
    )  # fmt: skip
    assert code == 0, err


def test_a_free_base_a_ball_and_an_undriven_hinge_are_welded_and_activations_dropped(
    tmp_path, capsys
):
    source = DATA / "convert" / "floating_base.xml"
    code, out, err = _run(capsys, "init", tmp_path / "out", "--from", source)
    assert code == 0, err
    assert "note: welded at the keyframe 'home': float, ball, free_hinge" in out
    xml = (tmp_path / "out" / "arm.xml").read_text()
    assert "was: position servo with integrator activation, kp 100, kv 0" in xml
    assert "was: position servo with filterexact activation, kp 50, kv 0" in xml
    assert "e-17" not in xml  # no rounding noise in the welded poses
    m1 = mujoco.MjModel.from_xml_path(str(tmp_path / "out" / "arm.xml"))
    assert m1.na == 0 and not m1.actuator_dyntype.any()
    _assert_passive_dynamics_equal(source, tmp_path / "out" / "arm.xml")
    _check_scenario(tmp_path / "out")


def test_a_folder_and_a_file_named_with_quotes_and_a_line_break_still_make_valid_toml(tmp_path):
    odd = tmp_path / 'my "arm"\nfile.xml'
    shutil.copy(DATA / "convert" / "floating_base.xml", odd)
    made = convert.convert(odd, name='my "arm"\\')
    text = made.files["scenario.toml"].decode()
    assert tomllib.loads(text)["name"] == 'my "arm"\\'


def test_init_from_into_a_folder_that_holds_its_files_needs_force(tmp_path, capsys):
    folder = tmp_path / "arm"
    source = DATA / "convert" / "floating_base.xml"
    assert _run(capsys, "init", folder, "--from", source)[0] == 0
    (folder / "scenario.toml").write_text("# mine\n")
    code, _, err = _run(capsys, "init", folder, "--from", source)
    assert code == 2 and "already holds arm.xml, scenario.toml" in err and "--force" in err
    assert (folder / "scenario.toml").read_text() == "# mine\n"  # not touched
    assert _run(capsys, "init", folder, "--from", source, "--force")[0] == 0
    assert (folder / "scenario.toml").read_text().startswith("# The arm converted by")


def _edited(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    """A copy of a test arm's folder with one edit to its MJCF."""
    folder = tmp_path / source.parent.name
    if not folder.exists():
        shutil.copytree(source.parent, folder)
    target = folder / source.name
    text = target.read_text()
    assert old in text, old
    target.write_text(text.replace(old, new, 1))
    return target


_REFUSALS = [
    # (which arm, edit from, to, what the one line must say)
    (
        UR5E.parent / "ur5e_like.xml",
        'biasprm="0 -500 -100" forcerange="-28 28"',
        'biasprm="0 -500 -100" forcelimited="false"',
        r"actuator 'wrist_1' \(a servo\) on joint 'wrist_1_joint' has no force limit; "
        r'add forcerange="-F F"',
    ),
    (
        UR5E.parent / "ur5e_like.xml",
        'forcerange="-28 28"',
        'forcerange="-28 30"',
        r"actuator 'wrist_1' has the force limit \[-28, 30\] N m .*make forcerange symmetric",
    ),
    (
        UR5E.parent / "ur5e_like.xml",
        '<general class="size1" name="wrist_3" joint="wrist_3_joint"/>',
        '<general class="size1" name="wrist_3" joint="wrist_3_joint"/>'
        '<motor name="extra" joint="wrist_3_joint" ctrlrange="-1 1"/>',
        r"hinge 'wrist_3_joint' has 2 actuators \('wrist_3', 'extra'\).*remove all but one",
    ),
    (
        UR5E.parent / "ur5e_like.xml",
        "</actuator>",
        '</actuator><equality><joint name="tie" joint1="wrist_1_joint" joint2="wrist_2_joint"/>'
        "</equality>",
        r"equality constraint 'tie' couples the arm's own joints or links.*remove it",
    ),
    (
        PANDA,
        '<joint joint="finger_joint2" coef="0.5"/>',
        '<joint joint="finger_joint2" coef="0.5"/><joint joint="joint7" coef="0.1"/>',
        r"tendon 'split' spans the arm's own joints or links.*remove it",
    ),
    (
        UR5E.parent / "ur5e_like.xml",
        '<general class="size1" name="wrist_3" joint="wrist_3_joint"/>',
        '<muscle name="wrist_3" joint="wrist_3_joint"/>',
        r"actuator 'wrist_3' has a muscle gain and a muscle bias",
    ),
]


@pytest.mark.parametrize("source, old, new, message", _REFUSALS)
def test_what_cannot_be_converted_is_refused_in_one_line_and_nothing_is_written(
    tmp_path, capsys, source, old, new, message
):
    model = _edited(tmp_path, source, old, new)
    with pytest.raises(ModelError, match=message):
        convert.convert(model)
    folder = tmp_path / "out"
    code, _, err = _run(capsys, "init", folder, "--from", model)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert re.search(message, err) and not folder.exists()


def test_assets_past_the_cap_and_a_missing_file_are_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(convert, "MAX_ASSET_BYTES", 1000)
    with pytest.raises(ModelError, match=r"the mesh and texture files pass .* simplify"):
        convert.convert(PANDA)
    monkeypatch.undo()
    with pytest.raises(ModelError, match=r"nothing\.xml: MJCF file not found"):
        convert.convert(tmp_path / "nothing.xml")
    broken = _edited(
        tmp_path, PANDA, '<mesh file="hand.obj"/>', '<mesh name="hand" file="gone.obj"/>'
    )
    with pytest.raises(ModelError, match=r"cannot compile MJCF \(.*gone\.obj"):
        convert.convert(broken)


def test_two_assets_of_one_name_in_two_folders_are_both_kept(tmp_path):
    folder = tmp_path / PANDA.parent.name
    shutil.copytree(PANDA.parent, folder)
    (folder / "other").mkdir()
    (folder / "other" / "hand.obj").write_text((folder / "assets" / "link7.obj").read_text())
    model = _edited(
        tmp_path, PANDA, '<mesh file="link7.obj"/>', '<mesh name="link7" file="../other/hand.obj"/>'
    )
    made = convert.convert(model)
    # link7's mesh, listed first, keeps the name; the hand's own file is renamed.
    assert made.files["assets/hand.obj"] == (folder / "other" / "hand.obj").read_bytes()
    assert made.files["assets/hand_2.obj"] == (folder / "assets" / "hand.obj").read_bytes()
    out = tmp_path / "out"
    for name, data in made.files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    _assert_passive_dynamics_equal(model, out / "arm.xml")


def test_a_single_hinge_that_is_not_the_papers_arm_is_refused_before_anything_is_written(
    tmp_path, capsys
):
    # One hinge must be eq. (30)'s arm (a horizontal axis, the centre of mass level with it
    # at qpos = 0): the plant refuses another, and so does the converter, in one line.
    model = tmp_path / "one.xml"
    model.write_text(
        '<mujoco><worldbody><body><joint name="j" axis="0 0 1" range="-2 2"/>'
        '<inertial pos="0.3 0 0" mass="1" diaginertia="0.01 0.01 0.01"/></body></worldbody>'
        '<actuator><position name="a" joint="j" kp="10" forcerange="-1 1"/></actuator></mujoco>'
    )
    code, _, err = _run(capsys, "init", tmp_path / "out", "--from", model)
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "out").exists()
    assert "one.xml: converted, the arm is still refused: arm.xml: the hinge axis is not" in err
    model.write_text(model.read_text().replace('axis="0 0 1"', 'axis="0 -1 0"'))
    # 1 N m cannot hold 1 kg at 0.3 m (2.943 N m): refused, naming the joint and the figures.
    code, _, err = _run(capsys, "init", tmp_path / "out", "--from", model)
    assert code == 2 and err.count("\n") == 1 and not (tmp_path / "out").exists()
    assert "joint 'j' needs 2.943 N m to hold the arm still at the keyframe" in err
    assert "raise its forcerange" in err
    model.write_text(model.read_text().replace('forcerange="-1 1"', 'forcerange="-10 10"'))
    code, out, err = _run(capsys, "init", tmp_path / "out", "--from", model)
    assert code == 0, err
    _assert_passive_dynamics_equal(model, tmp_path / "out" / "arm.xml")
    _check_scenario(tmp_path / "out")


# -- generated servo arms ---------------------------------------------------------------

_ACTUATORS = ("position", "velocity", "general", "motor")


@st.composite
def _servo_arms(draw) -> str:
    """An MJCF of 2 to 4 hinges in a chain (random axes, offsets, masses and centres of
    mass), each driven by a position, velocity, affine general servo or a motor with a gear,
    its force limit (1 to 3 x what holding the whole chain out straight would take) on the
    actuator or on the joint; perhaps an actuator's own damping and armature; and perhaps a
    slide at the tip with a servo of its own (to weld)."""
    n = draw(st.integers(2, 4))
    fl = st.floats(0.05, 0.5)
    offsets = [0.1] + [draw(fl) for _ in range(n - 1)]
    masses = [draw(st.floats(0.2, 5.0)) for _ in range(n)]
    coms = [draw(fl) for _ in range(n)]
    tip = draw(st.booleans())
    reach = sum(offsets) + sum(coms) + 0.1
    bodies, acts, close = [], [], []
    for i in range(n):
        axis = draw(st.sampled_from(["0 0 1", "0 1 0", "1 0 0", "0 0.6 0.8"]))
        damping, armature = draw(st.floats(0, 2)), draw(st.floats(0, 0.2))
        hold = 9.81 * (sum(masses[i:]) + 0.1 * tip) * reach
        limit = hold * draw(st.floats(1.0, 3.0))
        on_joint = draw(st.booleans())
        kind = draw(st.sampled_from(_ACTUATORS))
        gear = draw(st.sampled_from([1.0, 2.0, -1.5]))
        extra = ""
        if draw(st.booleans()):
            extra = (
                f' damping="{draw(st.floats(0, 1)):.3f}" armature="{draw(st.floats(0, 0.1)):.3f}"'
            )
        joint_limit = f' actuatorfrcrange="{-limit:.3f} {limit:.3f}"' if on_joint else ""
        force = (
            "" if on_joint else f' forcerange="{-limit / abs(gear):.3f} {limit / abs(gear):.3f}"'
        )
        bodies.append(
            f'<body name="b{i}" pos="0 0 {offsets[i]:.3f}"><joint name="j{i}" axis="{axis}" '
            f'range="-2 2" damping="{damping:.3f}" armature="{armature:.3f}"{joint_limit}/>'
            f'<inertial pos="{coms[i]:.3f} 0 0" mass="{masses[i]:.3f}" '
            'diaginertia="0.01 0.01 0.01"/>'
        )
        close.append("</body>")
        if kind == "position":
            body = f'kp="{draw(st.floats(1, 500)):.2f}" kv="{draw(st.floats(0, 50)):.2f}"'
        elif kind == "velocity":
            body = f'kv="{draw(st.floats(1, 50)):.2f}"'
        elif kind == "general":
            body = 'biastype="affine" gainprm="30" biasprm="1 -30 -3"'
        else:
            body = (
                f'ctrlrange="{-limit / abs(gear):.3f} {limit / abs(gear):.3f}"' if on_joint else ""
            )
        acts.append(f'<{kind} name="a{i}" joint="j{i}" gear="{gear}" {body}{force}{extra}/>')
    if tip:
        bodies.append(
            '<body name="tip" pos="0.1 0 0"><joint name="slide" type="slide" axis="1 0 0" '
            'range="0 0.05" damping="0.1"/><inertial pos="0 0 0" mass="0.1" '
            'diaginertia="0.001 0.001 0.001"/>'
        )
        close.append("</body>")
        acts.append('<position name="grip" joint="slide" kp="50" ctrlrange="0 0.05"/>')
    return (
        '<mujoco model="generated"><compiler angle="radian"/><option timestep="0.01"/>'
        "<worldbody>"
        + "".join(bodies)
        + "".join(close)
        + "</worldbody><actuator>"
        + "".join(acts)
        + "</actuator></mujoco>"
    )


@settings(max_examples=15, deadline=None)
@given(xml=_servo_arms())
def test_a_generated_servo_arm_converts_with_its_passive_dynamics_and_limits(xml, tmp_path_factory):
    folder = tmp_path_factory.mktemp("arm")
    (folder / "model.xml").write_text(xml)
    m0 = mujoco.MjModel.from_xml_path(str(folder / "model.xml"))
    made = convert.convert(folder / "model.xml")
    out = folder / "out"
    for name, data in made.files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    m1 = mujoco.MjModel.from_xml_path(str(out / "arm.xml"))
    hinges = read_hinges(m1)
    assert_allclose(hinges.gears, 1.0)
    # The limit at each joint: the force limit x |gear|, or the joint's own.
    for i, j in enumerate(hinges.joint_ids):
        a = int(np.flatnonzero(m0.actuator_trnid[:, 0] == j)[0])
        want = (
            m0.jnt_actfrcrange[j, 1]
            if m0.jnt_actfrclimited[j]
            else m0.actuator_forcerange[a, 1] * abs(m0.actuator_gear[a, 0])
        )
        assert m1.actuator_ctrlrange[i, 1] == pytest.approx(want, rel=1e-3)
    _assert_passive_dynamics_equal(folder / "model.xml", out / "arm.xml")
    for r in made.references:
        assert r.ratio == pytest.approx(convert.NEED_RATIO, abs=convert.NEED_TOLERANCE)
        assert r.overridden or r.limit == pytest.approx(
            m1.actuator_ctrlrange[made.references.index(r), 1]
        )
    scenario.load(out / "scenario.toml")  # inside the joint ranges, n lists of n
