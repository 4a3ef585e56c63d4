"""The casadi rigid-body dynamics against MuJoCo itself, on the shipped arms and random ones."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest
from random_arms import random_arm_xml

from arm_control.errors import ModelError
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

SHIPPED = (
    "arm.xml",
    "two_link.xml",
    "seven_link.xml",
    "two_link_scene.xml",
    "seven_link_scene.xml",
)
RANDOM_SEEDS = range(12)
#: The relative agreement asked of every check (forward dynamics and the Euler replay).
RTOL = 1e-9


def _models() -> list[tuple[str, mujoco.MjModel]]:
    out = [(f, mujoco.MjModel.from_xml_path(str(MODELS_DIR / f))) for f in SHIPPED]
    out += [
        (f"random-{s}", mujoco.MjModel.from_xml_string(random_arm_xml(s))) for s in RANDOM_SEEDS
    ]
    return out


MODELS = _models()
IDS = [name for name, _ in MODELS]


def _random_state(model: mujoco.MjModel, tree: rb.HingeTree, rng: np.random.Generator):
    """A state inside the joint ranges (where no limit acts) and torques within the motors'."""
    lo = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited, model.jnt_range[:, 1], np.pi)
    q = rng.uniform(lo, hi)
    v = rng.normal(scale=2.0, size=tree.n)
    tau = rng.uniform(tree.tau_min, tree.tau_max)
    return q, v, tau


def _ctrl(model: mujoco.MjModel, tree: rb.HingeTree, tau: np.ndarray) -> np.ndarray:
    """The ctrl vector (actuator order) that applies joint torques tau (dof order)."""
    ctrl = np.zeros(model.nu)
    for d, name in enumerate(tree.actuators):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        ctrl[a] = tau[d] / tree.torque_per_ctrl[d]
    return ctrl


def _forward_at_random_state(
    model: mujoco.MjModel, tree: rb.HingeTree, data: mujoco.MjData, rng: np.random.Generator
):
    """`_random_state` set into `data` and run through mj_forward, where no constraint acts;
    returns (q, v, tau)."""
    q, v, tau = _random_state(model, tree, rng)
    data.qpos[:], data.qvel[:], data.ctrl[:] = q, v, _ctrl(model, tree, tau)
    mujoco.mj_forward(model, data)
    assert data.nefc == 0, "a constraint acts: the state is not one the check is about"
    return q, v, tau


def _symbols(n: int):
    return ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("tau", n)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize(("name", "model"), MODELS, ids=IDS)
def test_mass_matrix_bias_and_forward_dynamics_match_mujoco(name, model):
    tree = rb.hinge_tree(model)
    q, v, tau = _symbols(tree.n)
    f = ca.Function(
        "f",
        [q, v, tau],
        [rb.mass_matrix(tree, q), rb.bias_forces(tree, q, v), rb.forward_dynamics(tree, q, v, tau)],
    )
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    full = np.zeros((model.nv, model.nv))
    worst = 0.0
    for _ in range(20):
        qn, vn, tn = _forward_at_random_state(model, tree, data, rng)
        mujoco.mj_fullM(model, data, full)
        m_, b_, a_ = (np.array(x) for x in f(qn, vn, tn))
        np.testing.assert_allclose(m_, full, rtol=RTOL, atol=RTOL * np.abs(full).max())
        np.testing.assert_allclose(
            b_.ravel(),
            data.qfrc_bias,
            rtol=RTOL,
            atol=RTOL * max(np.abs(data.qfrc_bias).max(), 1e-12),
        )
        np.testing.assert_allclose(
            a_.ravel(), data.qacc, rtol=RTOL, atol=RTOL * np.abs(data.qacc).max()
        )
        worst = max(worst, _rel(a_.ravel(), data.qacc))
    print(f"{name}: n = {tree.n}, worst relative qacc error {worst:.2e}")


@pytest.mark.parametrize(("name", "model"), MODELS, ids=IDS)
def test_casadi_euler_replay_matches_mj_step(name, model):
    tree = rb.hinge_tree(model)
    rb.require_euler(model)
    step = rb.step_function(tree)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    q0, v0, _ = _random_state(model, tree, rng)
    # Start mid-range and slow, so that the 100 steps stay inside the joint ranges.
    lo = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited, model.jnt_range[:, 1], np.pi)
    q0 = 0.5 * (lo + hi) + 0.25 * (q0 - 0.5 * (lo + hi))
    v0 = 0.25 * v0
    data.qpos[:], data.qvel[:] = q0, v0
    q, v = q0.copy(), v0.copy()
    worst = 0.0
    for _ in range(100):
        tau = rng.uniform(tree.tau_min, tree.tau_max) * 0.3
        data.ctrl[:] = _ctrl(model, tree, tau)
        mujoco.mj_step(model, data)
        assert data.nefc == 0
        qn, vn = step(q, v, tau)
        q, v = np.array(qn).ravel(), np.array(vn).ravel()
        worst = max(worst, _rel(q, data.qpos), _rel(v, data.qvel))
    np.testing.assert_allclose(q, data.qpos, rtol=RTOL, atol=RTOL * np.abs(data.qpos).max())
    np.testing.assert_allclose(v, data.qvel, rtol=RTOL, atol=RTOL * np.abs(data.qvel).max())
    assert worst < RTOL
    print(f"{name}: n = {tree.n}, worst relative state error over 100 steps {worst:.2e}")


#: The relative agreement asked of the articulated-body algorithm against CRBA and MuJoCo.
ABA_RTOL = 1e-10


@pytest.mark.parametrize("algorithm", ["aba", "aba_local"])
@pytest.mark.parametrize(("name", "model"), MODELS, ids=IDS)
def test_aba_gives_crba_and_mujoco_qacc_and_the_same_euler_step(name, model, algorithm):
    """ABA (armature and damping in each hinge's pivot), in world coordinates and in the
    hinges' own frames, against CRBA plus the L D L^T solve and MuJoCo's mj_forward, and
    the Euler step (damping implicit, or not where the model disables eulerdamp) against
    the CRBA step, at random states."""
    tree = rb.hinge_tree(model)
    q, v, tau = _symbols(tree.n)
    crba_step = rb.euler_step(tree, q, v, tau, algorithm="crba")
    aba_step = rb.euler_step(tree, q, v, tau, algorithm=algorithm)
    aba = (
        rb.forward_dynamics_aba(tree, q, v, tau)
        if algorithm == "aba"
        else rb.forward_dynamics(tree, q, v, tau, algorithm=algorithm)
    )
    f = ca.Function(
        "f",
        [q, v, tau],
        [
            rb.forward_dynamics(tree, q, v, tau, algorithm="crba"),
            aba,
            ca.vertcat(*crba_step),
            ca.vertcat(*aba_step),
        ],
    )
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(20):
        qn, vn, tn = _forward_at_random_state(model, tree, data, rng)
        a_crba, a_aba, x_crba, x_aba = (np.array(x).ravel() for x in f(qn, vn, tn))
        scale = np.abs(data.qacc).max()
        np.testing.assert_allclose(a_aba, data.qacc, rtol=ABA_RTOL, atol=ABA_RTOL * scale)
        np.testing.assert_allclose(a_aba, a_crba, rtol=ABA_RTOL, atol=ABA_RTOL * scale)
        np.testing.assert_allclose(
            x_aba, x_crba, rtol=ABA_RTOL, atol=ABA_RTOL * np.abs(x_crba).max()
        )
        worst = max(worst, _rel(a_aba, data.qacc), _rel(x_aba, x_crba))
    print(f"{name}: n = {tree.n}, worst relative {algorithm} error {worst:.2e}")


@pytest.mark.parametrize("algorithm", ["aba", "aba_local"])
@pytest.mark.parametrize("name", ["two_link.xml", "seven_link.xml", "random-0", "random-7"])
def test_aba_euler_replay_matches_mj_step(name, algorithm):
    model = dict(MODELS)[name]
    tree = rb.hinge_tree(model)
    step = rb.step_function(tree, substeps=5, algorithm=algorithm)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    lo = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.pi)
    hi = np.where(model.jnt_limited, model.jnt_range[:, 1], np.pi)
    q, v = 0.5 * (lo + hi), rng.normal(scale=0.3, size=tree.n)
    data.qpos[:], data.qvel[:] = q, v
    for _ in range(20):
        tau = rng.uniform(tree.tau_min, tree.tau_max) * 0.3
        data.ctrl[:] = _ctrl(model, tree, tau)
        for _ in range(5):
            mujoco.mj_step(model, data)
            assert data.nefc == 0
        qn, vn = step(q, v, tau)
        q, v = np.array(qn).ravel(), np.array(vn).ravel()
    np.testing.assert_allclose(q, data.qpos, rtol=RTOL, atol=RTOL * np.abs(data.qpos).max())
    np.testing.assert_allclose(v, data.qvel, rtol=RTOL, atol=RTOL * np.abs(data.qvel).max())


def test_an_unknown_algorithm_is_refused_by_name():
    tree = rb.hinge_tree(dict(MODELS)["two_link.xml"])
    q, v, tau = _symbols(tree.n)
    message = "algorithm must be one of crba, aba, aba_local, got 'rnea'"
    with pytest.raises(ModelError, match=message):
        rb.forward_dynamics(tree, q, v, tau, algorithm="rnea")
    with pytest.raises(ModelError, match="algorithm must be one of"):
        rb.step_function(tree, algorithm="ABA")


def test_substeps_hold_the_torque():
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml"))
    tree = rb.hinge_tree(model)
    one, ten = rb.step_function(tree), rb.step_function(tree, substeps=10)
    q, v, tau = np.array([0.3, -0.2]), np.array([0.5, 1.0]), np.array([4.0, -2.0])
    qk, vk = q, v
    for _ in range(10):
        qk, vk = one(qk, vk, tau)
    q10, v10 = ten(q, v, tau)
    np.testing.assert_allclose(np.array(q10), np.array(qk), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(np.array(v10), np.array(vk), rtol=1e-13, atol=1e-15)
    with pytest.raises(ModelError, match="substeps must be an integer >= 1"):
        rb.step_function(tree, substeps=0)


def test_torque_limits_are_ctrlrange_times_gear_narrowed_by_forcerange():
    xml = """<mujoco><worldbody>
      <body name="a"><joint name="j0" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 .5 0 0" size=".02" contype="0" conaffinity="0"/>
        <body name="b" pos=".5 0 0"><joint name="j1" type="hinge" axis="0 1 0"
              actuatorfrcrange="-3 2"/>
          <geom type="capsule" fromto="0 0 0 .5 0 0" size=".02" contype="0" conaffinity="0"/>
        </body></body></worldbody>
      <actuator><motor name="m1" joint="j1" gear="-2" ctrlrange="-4 4"/>
        <motor name="m0" joint="j0" gear="3" ctrlrange="-5 5" forcerange="-4 1"/></actuator>
    </mujoco>"""
    tree = rb.hinge_tree(mujoco.MjModel.from_xml_string(xml))
    assert tree.joints == ("j0", "j1") and tree.actuators == ("m0", "m1")
    np.testing.assert_array_equal(tree.torque_per_ctrl, [3.0, -2.0])
    np.testing.assert_array_equal(tree.tau_min, [-12.0, -3.0])
    np.testing.assert_array_equal(tree.tau_max, [3.0, 2.0])


def _refusal(body: str, actuators: str, extra: str = "") -> str:
    return (
        f"<mujoco>{extra}<worldbody><body name='link'>{body}"
        "<geom name='rod' type='capsule' fromto='0 0 0 .5 0 0' size='.02' "
        "contype='0' conaffinity='0'/></body></worldbody>"
        f"<actuator>{actuators}</actuator></mujoco>"
    )


@pytest.mark.parametrize(
    ("xml", "message"),
    [
        (
            _refusal("<joint name='slider' type='slide'/>", "<motor joint='slider'/>"),
            "joint 'slider' is a slide joint",
        ),
        (_refusal("<freejoint name='loose'/>", ""), "joint 'loose' is a free joint"),
        (_refusal("<joint name='idle' type='hinge'/>", ""), "hinge 'idle' has no motor"),
        (
            _refusal(
                "<joint name='a' type='hinge'/><joint name='b' type='hinge' axis='1 0 0'/>",
                "<motor joint='a'/>",
            ),
            "hinge 'b' has no motor",
        ),
        (
            _refusal(
                "<joint name='servo' type='hinge'/>", "<position name='pos' joint='servo' kp='10'/>"
            ),
            "actuator 'pos' on joint 'servo' is not a plain motor",
        ),
        (
            _refusal(
                "<joint name='j' type='hinge'/>",
                "<motor name='one' joint='j'/><motor name='two' joint='j'/>",
            ),
            r"hinge 'j' has 2 motors \('one', 'two'\)",
        ),
        (
            _refusal(
                "<joint name='sticky' type='hinge' frictionloss='0.1'/>", "<motor joint='sticky'/>"
            ),
            "joint 'sticky' has frictionloss",
        ),
        (
            _refusal(
                "<joint name='spring' type='hinge' stiffness='3'/>", "<motor joint='spring'/>"
            ),
            "joint 'spring' has a spring",
        ),
        (
            # The link's bumper can touch the floor (a geom alone, with nothing it could
            # touch, is no contact).
            _refusal(
                "<joint name='j' type='hinge'/><geom name='bumper' size='.05'/>",
                "<motor joint='j'/>",
            ).replace("<worldbody>", "<worldbody><geom name='floor' type='plane' size='1 1 .1'/>"),
            "bodies 'world' and 'link' can touch",
        ),
        (_refusal("", ""), "the model has no joint"),
    ],
)
def test_refuses_what_it_does_not_model_naming_it(xml, message):
    with pytest.raises(ModelError, match=message) as info:
        rb.hinge_tree(mujoco.MjModel.from_xml_string(xml))
    assert "\n" not in str(info.value)


def test_require_euler_refuses_another_integrator():
    xml = _refusal(
        "<joint name='j' type='hinge'/>", "<motor joint='j'/>", "<option integrator='RK4'/>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    rb.hinge_tree(model)  # the dynamics themselves do not depend on the integrator
    with pytest.raises(ModelError, match="integrator is RK4"):
        rb.require_euler(model)


def test_shipped_models_are_what_models_readme_says():
    two = rb.hinge_tree(mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml")))
    assert two.joints == ("shoulder", "elbow")
    np.testing.assert_array_equal(two.mass, [0.0, 2.0, 1.0])
    seven = rb.hinge_tree(mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seven_link.xml")))
    assert seven.n == 7
    np.testing.assert_array_equal(seven.tau_max, [320, 320, 176, 176, 110, 40, 40])
    np.testing.assert_array_equal(seven.tau_min, -seven.tau_max)
    np.testing.assert_allclose(seven.mass[1:], [5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2])
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seven_link.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    flange = data.site("flange").xpos
    # Straight up at qpos = 0: A2 at 0.36 m, A4 at 0.78 m, A6 at 1.18 m, flange 1.306 m.
    np.testing.assert_allclose(flange, [0, 0, 1.306], atol=1e-12)
    for body, z in (("link2", 0.36), ("link4", 0.78), ("link6", 1.18)):
        np.testing.assert_allclose(data.body(body).xpos, [0, 0, z], atol=1e-12)


@pytest.mark.parametrize(
    "flag",
    [mujoco.mjtDisableBit.mjDSBL_GRAVITY, mujoco.mjtDisableBit.mjDSBL_DAMPER],
    ids=["no-gravity", "no-damper"],
)
def test_disable_flags_are_read_as_mujoco_reads_them(flag):
    model = mujoco.MjModel.from_xml_string(random_arm_xml(3))
    model.opt.disableflags |= flag
    tree = rb.hinge_tree(model)
    q, v, tau = _symbols(tree.n)
    f = ca.Function("f", [q, v, tau], [rb.forward_dynamics(tree, q, v, tau)])
    step = rb.step_function(tree)
    data = mujoco.MjData(model)
    qn, vn, tn = _random_state(model, tree, np.random.default_rng(5))
    data.qpos[:], data.qvel[:], data.ctrl[:] = qn, vn, _ctrl(model, tree, tn)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(np.array(f(qn, vn, tn)).ravel(), data.qacc, rtol=RTOL,
                               atol=RTOL * np.abs(data.qacc).max())  # fmt: skip
    mujoco.mj_step(model, data)
    q1, v1 = (np.array(x).ravel() for x in step(qn, vn, tn))
    np.testing.assert_allclose(v1, data.qvel, rtol=RTOL, atol=RTOL * np.abs(data.qvel).max())
    np.testing.assert_allclose(q1, data.qpos, rtol=RTOL, atol=RTOL * np.abs(data.qpos).max())
