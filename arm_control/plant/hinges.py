"""The motor-driven hinges of a compiled MjModel, read in one place for the MuJoCo arm
(`plant.mujoco_arm`) and the rigid-body dynamics (`plant.rigid_body`).

An arm is 1 to MAX_JOINTS hinges (no other joint), each driven by exactly one plain motor:
an actuator on the joint with a fixed gain, no bias and no activation dynamics, so that the
joint torque is ctrl x gear x gain. What is not is refused in one line naming the joint or
actuator, with the model's joints or actuators listed where that helps find it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from arm_control.errors import ModelError

#: The most hinges an arm may have (a 7-DOF research arm).
MAX_JOINTS = 7
#: What the arm needs of a model's joints and motors, as refusals say it.
ARM_NEEDS = f"the arm needs 1 to {MAX_JOINTS} motors, each on exactly one joint, a hinge"

_JOINT = mujoco.mjtObj.mjOBJ_JOINT
_ACTUATOR = mujoco.mjtObj.mjOBJ_ACTUATOR

JOINT_KINDS = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}


def quoted_name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    """An element's name as messages show it: its own, quoted, or #i when it has none."""
    name = mujoco.mj_id2name(model, obj, i)
    return f"'{name}'" if name else f"#{i}"


def plain_name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    """An element's own name, or #i when it has none."""
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def listing(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> str:
    """The names of a model's first `count` elements of one kind, "none" for none."""
    return ", ".join(plain_name(model, obj, i) for i in range(count)) or "none"


@dataclass(frozen=True)
class Hinges:
    """The n hinges of an arm and their motors, in dof order (joint i drives dof `dofs[i]`).

    Attributes:
        joint_ids, qpos_adrs, dofs, actuator_ids: (n,) the model's indices; the motor of
            joint i is actuator `actuator_ids[i]`.
        joint_names, actuator_names: the names (#id for an unnamed one).
        gears: (n,) joint torque per unit of the motor's ctrl, N m: gear x gain.
    """

    joint_ids: np.ndarray
    qpos_adrs: np.ndarray
    dofs: np.ndarray
    actuator_ids: np.ndarray
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    gears: np.ndarray

    @property
    def n(self) -> int:
        """The number of hinges."""
        return len(self.joint_names)


def read_hinges(model: mujoco.MjModel) -> Hinges:
    """The hinges of a compiled model and the motor on each.

    Raises:
        ModelError: one line naming what is not 1 to MAX_JOINTS hinges each driven by one
            plain motor: a model without joints, a free, ball or slide joint, more than
            MAX_JOINTS hinges, an actuator that drives no joint or is not a plain motor, a
            hinge without a motor or with two.
    """
    joints = hinge_ids(model, ARM_NEEDS)
    if len(joints) > MAX_JOINTS:
        raise ModelError(
            f"the model has {len(joints)} hinges; the arm may have at most {MAX_JOINTS}; "
            f"joints are: {_kinds(model)}"
        )
    motors = _motors(model, joints)
    return Hinges(
        joint_ids=np.array(joints, dtype=np.int64),
        qpos_adrs=np.array([model.jnt_qposadr[j] for j in joints], dtype=np.int64),
        dofs=np.array([model.jnt_dofadr[j] for j in joints], dtype=np.int64),
        actuator_ids=np.array(motors, dtype=np.int64),
        joint_names=tuple(plain_name(model, _JOINT, j) for j in joints),
        actuator_names=tuple(plain_name(model, _ACTUATOR, a) for a in motors),
        gears=np.array(
            [float(model.actuator_gear[a, 0] * model.actuator_gainprm[a, 0]) for a in motors]
        ),
    )


def _kinds(m: mujoco.MjModel) -> str:
    """The model's joints, each with its kind: "elbow (hinge), rail (slide)"."""
    return ", ".join(
        f"{plain_name(m, _JOINT, j)} ({JOINT_KINDS.get(int(m.jnt_type[j]), '?')})"
        for j in range(m.njnt)
    )


def hinge_ids(m: mujoco.MjModel, need: str) -> list[int]:
    """The ids of the model's joints, every one a hinge, in dof order.

    Args:
        need: what the caller needs, said in the refusal ("the drawing poses hinges only").

    Raises:
        ModelError: the model has no joint, or a joint that is not a hinge (named).
    """
    if m.njnt == 0:
        raise ModelError(f"the model has no joint; {need}; joints are: none")
    for j in range(m.njnt):
        kind = JOINT_KINDS.get(int(m.jnt_type[j]), "unknown")
        if kind == "free":
            raise ModelError(
                f"joint {quoted_name(m, _JOINT, j)} is a free joint: the arm's base must be "
                f"fixed to the world; {need}; joints are: {_kinds(m)}"
            )
        if kind != "hinge":
            raise ModelError(
                f"joint {quoted_name(m, _JOINT, j)} is a {kind} joint; {need}; "
                f"joints are: {_kinds(m)}"
            )
    return sorted(range(m.njnt), key=lambda j: int(m.jnt_dofadr[j]))


def _motors(m: mujoco.MjModel, joints: list[int]) -> list[int]:
    """The motor of each hinge; refused naming an actuator that is not a plain motor on a
    hinge, a hinge without one, or a hinge with two."""
    on: dict[int, list[int]] = {j: [] for j in joints}
    for a in range(m.nu):
        label = quoted_name(m, _ACTUATOR, a)
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ModelError(
                f"actuator {label} does not drive a joint (a tendon, site or body "
                "transmission); the arm needs one motor on each hinge"
            )
        plain = (
            m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        )
        joint = quoted_name(m, _JOINT, int(m.actuator_trnid[a, 0]))
        if not plain:
            raise ModelError(
                f"actuator {label} on joint {joint} is not a plain motor (a position or "
                "velocity servo, or a gain, bias or activation of its own); the arm needs "
                "torque motors, ctrl x gear"
            )
        on[int(m.actuator_trnid[a, 0])].append(a)
    for j in joints:
        joint = quoted_name(m, _JOINT, j)
        if not on[j]:
            raise ModelError(
                f"hinge {joint} has no motor; the arm needs exactly one actuator, a motor on "
                f"each hinge; actuators are: {listing(m, _ACTUATOR, m.nu)}"
            )
        if len(on[j]) > 1:
            both = ", ".join(quoted_name(m, _ACTUATOR, a) for a in on[j])
            raise ModelError(
                f"hinge {joint} has {len(on[j])} motors ({both}); the arm needs exactly one "
                "actuator, a motor on each hinge"
            )
    return [on[j][0] for j in joints]
