"""A scenario's MJCF, read once per file content and overrides, and where each value came from."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from arm_control.errors import ModelError, ScenarioError
from arm_control.plant import contacts
from arm_control.plant.joints import per_joint
from arm_control.plant.mujoco_arm import MujocoArm, mjcf_signature, single_hinge_message
from arm_control.plant.params import ArmParams

#: MuJoCo's integrators by their enum value, as named in MJCF.
_INTEGRATORS = {
    int(v): k.removeprefix("mjINT_").lower() for k, v in mujoco.mjtIntegrator.__members__.items()
}


@dataclass(frozen=True, eq=False)
class ResolvedArm:
    """What a scenario's MJCF says, with the scenario's overrides applied.

    Attributes:
        joints: the hinges' names, in dof order (n of them).
        umax_per_joint: the saturation at each joint, N m, (n,) (read only).
        umax_source: "mjcf" (ctrlrange x gear) or "scenario" ([plant] umax).
        timestep: the physics timestep, s.
        timestep_source: "mjcf" (`<option timestep>`) or "scenario" ([plant] timestep).
        gears: joint torque per unit of ctrl at each joint, N m, (n,) (read only).
        integrator: MuJoCo's integrator, e.g. "euler", "rk4", "implicitfast".
        mjcf_umax_per_joint: each joint's saturation in the model file itself, N m (None:
            its motor has none).
        joint_ranges: each joint's (lower, upper) range, rad, or None where it is unlimited.
        model: the MJCF's file name, for messages.
        eq30: m, l, I, d, g and umax of the model-file arm for a single hinge, else None.
        contacts: the pairs of bodies whose geoms can collide (`plant.contacts`), by name.

    `nominal`, `umax`, `gear` and `mjcf_umax` are the single hinge's; on an arm of n > 1
    hinges reading them is refused in one line (see `single_hinge_message`).
    """

    joints: tuple[str, ...]
    umax_per_joint: np.ndarray
    umax_source: str
    timestep: float
    timestep_source: str
    gears: np.ndarray
    integrator: str
    mjcf_umax_per_joint: tuple[float | None, ...]
    joint_ranges: tuple[tuple[float, float] | None, ...]
    model: str = ""
    eq30: ArmParams | None = None
    contacts: tuple[tuple[str, str], ...] = ()

    @property
    def n_joints(self) -> int:
        """The number of hinges, n."""
        return len(self.joints)

    def _single(self, what: str) -> None:
        if self.n_joints != 1:
            raise ModelError(single_hinge_message(what, self.model, self.n_joints))

    @property
    def nominal(self) -> ArmParams:
        """m, l, I, d, g and umax of the model-file single-hinge arm (umax at the joint, N m)."""
        self._single("the constants m, l, I, d of eq. (30)")
        assert self.eq30 is not None
        return self.eq30

    @property
    def umax(self) -> float:
        """The single hinge's saturation, N m."""
        self._single("one saturation umax for the whole arm")
        return float(self.umax_per_joint[0])

    @property
    def gear(self) -> float:
        """The single hinge's joint torque per unit of ctrl, N m."""
        self._single("one gear for the whole arm")
        return float(self.gears[0])

    @property
    def mjcf_umax(self) -> float | None:
        """The single hinge's saturation in the model file, N m (None: it has none)."""
        self._single("one model-file umax for the whole arm")
        return self.mjcf_umax_per_joint[0]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _digest(path: Path) -> object:
    """The MJCF's files and their stat keys, so that an edited file is read again (a stat,
    not a parse or a hash: this runs at every resolve)."""
    return mjcf_signature(path) if path.is_file() else "missing"


@functools.lru_cache(maxsize=64)
def _read(
    path: str, digest: object, umax: float | tuple[float, ...] | None, timestep: float | None
) -> ResolvedArm:
    arm = MujocoArm(path, umax=umax, timestep=timestep)
    m = arm.model
    ranges = tuple(
        (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])) if m.jnt_limited[j] else None
        for j in arm.joint_ids
    )
    return ResolvedArm(
        joints=arm.joint_names,
        umax_per_joint=_frozen(arm.umax),
        umax_source=arm.umax_source,
        timestep=arm.timestep,
        timestep_source=arm.timestep_source,
        gears=_frozen(arm.gears),
        integrator=_INTEGRATORS.get(int(m.opt.integrator), "unknown"),
        mjcf_umax_per_joint=arm.mjcf_umax_per_joint,
        joint_ranges=ranges,
        model=Path(path).name,
        eq30=arm.nominal if arm.n_joints == 1 else None,
        contacts=contacts.colliding(m).pairs,
    )


def resolve(path: Path, umax: Any, timestep: float | None, label: str) -> ResolvedArm:
    """The arm of the MJCF at `path` with a scenario's [plant] umax and timestep applied,
    read once per file content and overrides.

    Args:
        path: the MJCF file.
        umax: [plant] umax: None (the MJCF's), a number, or one number per joint.
        timestep: [plant] timestep, s, or None (the MJCF's).
        label: the scenario, as messages name it.

    Raises:
        ModelError: the MJCF is missing, broken, or not an arm.
        ScenarioError: [plant] umax is a list that is not one number per joint.
    """
    key = hashable(umax)
    if isinstance(key, tuple):  # its length, checked against the arm's n, named as a key
        bare = _read(str(path), _digest(path), None, timestep)
        try:
            per_joint(key, bare.n_joints, "[plant] umax", bare.joints)
        except ValueError as exc:
            raise ScenarioError(f"{label}: {exc}") from None
    return _read(str(path), _digest(path), key, timestep)


def hashable(umax: Any) -> float | tuple[float, ...] | None:
    """[plant] umax as a cache key: None, a number, or a tuple of numbers."""
    if umax is None or isinstance(umax, (int, float)):
        return umax
    return tuple(float(v) for v in umax)
