"""The n-hinge plant on arms nobody tuned (tests/arms.py): what it reads, and what it refuses."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from arms import LAYOUTS, random_arm
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.errors import ModelError
from arm_control.plant.mujoco_arm import MujocoArm, scale_links

SEEDS = range(40)


def _body_names(arm: MujocoArm, bodies: tuple[int, ...]) -> tuple[str, ...]:
    return tuple(arm.model.body(b).name for b in bodies)


def test_the_random_arms_cover_every_link_count_and_layout():
    arms = [random_arm(s) for s in SEEDS]
    assert {a.n for a in arms} == set(range(1, 8))
    assert {a.layout for a in arms} == set(LAYOUTS)
    assert any(len(b) == 2 for a in arms for b in a.link_bodies)  # a welded tool
    assert any(r is not None for a in arms for r in a.ranges)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_plant_reads_what_the_random_arm_wrote(tmp_path, seed):
    spec = random_arm(seed)
    arm = MujocoArm(spec.write(tmp_path))
    m = arm.model
    assert arm.n_joints == spec.n and arm.joint_names == spec.joints
    assert_allclose(arm.gears, spec.gears, rtol=1e-15)
    assert_allclose(arm.umax, spec.umax, rtol=1e-15)
    assert arm.umax.shape == arm.gears.shape == (spec.n,)
    for i in range(spec.n):
        assert m.actuator(int(arm.actuator_ids[i])).name == spec.motors[i]
        assert m.joint(int(arm.joint_ids[i])).name == spec.joints[i]
        assert arm.qpos_adrs[i] == m.jnt_qposadr[arm.joint_ids[i]]
        assert arm.dofs[i] == m.jnt_dofadr[arm.joint_ids[i]]
    assert list(arm.dofs) == sorted(arm.dofs)  # dof order
    # The links, each with its welded tool, as written; together, every moving body once.
    assert tuple(_body_names(arm, link) for link in arm.link_bodies) == spec.link_bodies
    flat = [b for link in arm.link_bodies for b in link]
    assert len(flat) == len(set(flat))
    moved = {b for b in range(m.nbody) if any(_moves(m, int(j), b) for j in arm.joint_ids)}
    assert set(flat) == moved == set(arm.moving_bodies)
    # The single hinge keeps the constants of eq. (30); more hinges have none.
    if spec.n == 1:
        assert arm.nominal.mass == pytest.approx(sum(spec.masses.values()), rel=1e-12)
        assert arm.nominal.umax == pytest.approx(float(spec.umax[0]), rel=1e-15)
    else:
        with pytest.raises(ModelError, match=f"has n = {spec.n} hinges"):
            _ = arm.nominal


def _moves(m: mujoco.MjModel, joint: int, body: int) -> bool:
    """Whether `joint` moves `body`: the joint's body is the body or one of its ancestors."""
    root = int(m.jnt_bodyid[joint])
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return False


@pytest.mark.parametrize("seed", range(0, 40, 3))
def test_link_mass_scales_scale_exactly_each_links_bodies(tmp_path, seed):
    spec = random_arm(seed)
    arm = MujocoArm(spec.write(tmp_path))
    m = arm.model
    scales = np.random.default_rng(seed).uniform(0.5, 2.0, spec.n)
    arm.set_link_mass_scales(scales)
    want_mass = arm.file_body_mass.copy()
    for i, link in enumerate(arm.link_bodies):
        for b in link:
            name = m.body(b).name
            assert m.body_mass[b] == arm.file_body_mass[b] * scales[i]
            assert m.body_mass[b] == pytest.approx(spec.masses[name] * scales[i], rel=1e-12)
            assert_array_equal(m.body_inertia[b], arm.file_body_inertia[b] * scales[i])
            want_mass[b] *= scales[i]
    assert_array_equal(m.body_mass, want_mass)  # nothing else moved
    # mj_setConst ran: the subtree masses follow.
    root = int(m.jnt_bodyid[arm.joint_ids[0]])
    assert m.body_subtreemass[root] == pytest.approx(
        sum(want_mass[b] for b in arm.moving_bodies if _moves(m, int(arm.joint_ids[0]), b))
    )
    # The batch's arithmetic: row b of a (B, n) scale is the single arm of scales[b].
    masses = np.tile(arm.file_body_mass, (2, 1))
    inertias = np.tile(arm.file_body_inertia, (2, 1, 1))
    scale_links(masses, inertias, arm.link_bodies, np.stack([scales, np.ones(spec.n)]))
    assert_array_equal(masses[0], m.body_mass)
    assert_array_equal(inertias[0], m.body_inertia)
    assert_array_equal(masses[1], arm.file_body_mass)


@pytest.mark.parametrize("seed", range(5))
def test_the_arm_moves_under_each_motor(tmp_path, seed):
    spec = random_arm(seed, n=int(np.clip(seed + 2, 2, 7)))
    arm = MujocoArm(spec.write(tmp_path))
    q = np.random.default_rng(seed).uniform(-0.3, 0.3, spec.n)
    arm.reset(q, np.zeros(spec.n))
    assert_array_equal(arm.data.qpos[arm.qpos_adrs], q)
    m, d = arm.model, arm.data
    # A unit ctrl on motor i is gears[i] N m at joint i and nothing elsewhere (below the
    # ctrlrange, which is >= 1).
    for i in range(spec.n):
        d.ctrl[:] = 0
        d.ctrl[arm.actuator_ids[i]] = 1.0
        mujoco.mj_forward(m, d)
        want = np.zeros(spec.n)
        want[i] = arm.gears[i]
        assert_allclose(d.qfrc_actuator[arm.dofs], want, rtol=1e-14)


def _refused(tmp_path, xml: str, *pieces: str) -> str:
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(ModelError) as info:
        MujocoArm(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg
    for piece in pieces:
        assert piece in msg, msg
    return msg


@pytest.mark.parametrize("seed", range(3))
def test_what_is_not_an_arm_of_motor_driven_hinges_is_refused_naming_it(tmp_path, seed):
    spec = random_arm(seed + 100, n=3)
    j, mot = spec.joints[1], spec.motors[1]
    line = spec.motor_line(1)
    x = spec.xml
    _refused(tmp_path, x.replace(line, ""), f"hinge '{j}' has no motor")
    second = line.replace(f'name="{mot}"', 'name="extra"')
    _refused(tmp_path, x.replace(line, line + "\n" + second), f"hinge '{j}'", "2 motors")
    position = f'    <position name="servo" joint="{j}" kp="10" ctrlrange="-1 1"/>'
    _refused(tmp_path, x.replace(line, position), "actuator 'servo'", "not a plain motor")
    velocity = f'    <velocity name="vel" joint="{j}" kv="3" ctrlrange="-1 1"/>'
    _refused(tmp_path, x.replace(line, velocity), "actuator 'vel'", "not a plain motor")
    biased = line.replace("<motor", "<general").replace("/>", ' biastype="affine"/>')
    _refused(tmp_path, x.replace(line, biased), f"actuator '{mot}'", "not a plain motor")
    slide = x.replace(f'name="{j}" type="hinge"', f'name="{j}" type="slide"')
    _refused(tmp_path, slide, f"joint '{j}' is a slide joint")
    ball = x.replace("<worldbody>", '<worldbody><body name="wrist"><joint name="cup" '
                     'type="ball"/><geom size="0.1"/></body>')  # fmt: skip
    _refused(tmp_path, ball, "joint 'cup' is a ball joint")
    free = x.replace("<worldbody>", '<worldbody><body name="loose"><freejoint name="fly"/>'
                     '<geom size="0.1"/></body>')  # fmt: skip
    _refused(tmp_path, free, "joint 'fly' is a free joint")
    c = f"{spec.ctrl[1]:.17g}"
    asym = x.replace(line, line.replace(f'ctrlrange="-{c} {c}"', f'ctrlrange="-1 {c}"'))
    _refused(tmp_path, asym, f"hinge '{j}'", "ctrlrange must be symmetric")
    unlimited = x.replace(line, line.replace(f' ctrlrange="-{c} {c}"', ""))
    _refused(tmp_path, unlimited, f"hinge '{j}'", "no ctrlrange")
    gear = f"{spec.gears[1]:.17g}"
    _refused(
        tmp_path,
        x.replace(line, line.replace(gear, "0")),
        f"gear of the motor '{mot}'",
        "must be a finite number > 0",
    )


def test_more_than_seven_hinges_are_refused(tmp_path):
    spec = random_arm(7, n=8, layout="chain3d")
    _refused(tmp_path, spec.xml, "8 hinges", "at most 7", spec.joints[0])
    assert MujocoArm(random_arm(7, n=7, layout="chain3d").write(tmp_path)).n_joints == 7


def test_a_model_without_joints_or_motors_is_refused(tmp_path):
    _refused(tmp_path, "<mujoco><worldbody/></mujoco>", "joints are: none")


def test_the_mjcf_hash_covers_an_n_link_model_and_its_include(tmp_path):
    from arm_control.plant.mujoco_arm import mjcf_sha256, mjcf_signature
    from arm_control.resources import MODELS_DIR

    for name in ("two_link.xml", "two_link_scene.xml"):
        (tmp_path / name).write_text((MODELS_DIR / name).read_text())
    scene = tmp_path / "two_link_scene.xml"
    before, sig = mjcf_sha256(scene), mjcf_signature(scene)
    assert before == mjcf_sha256(MODELS_DIR / "two_link_scene.xml")
    arm = tmp_path / "two_link.xml"
    arm.write_text(arm.read_text().replace('ctrlrange="-3 3"', 'ctrlrange="-3.5 3.5"'))
    assert mjcf_sha256(scene) != before and mjcf_signature(scene) != sig
    assert MujocoArm(scene).umax[1] == 3.5
