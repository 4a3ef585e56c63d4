"""An arm as public model collections ship it (position servos, meshes, a gripper) turned
into one the package accepts: torque motors on 1 to 7 hinges, and a scenario sized to it.

`convert(MODEL.xml)` reads the MJCF with `mujoco.MjSpec` and returns the files of an arm
folder (name -> bytes): `arm.xml`, `scenario.toml` and `assets/` (the mesh and texture
files, copied). The conversions it makes:

- each actuator on a hinge (a `position`, `velocity` or affine `general` servo, or a plain
  motor) becomes a `<motor>` on the same joint, gear 1, whose ctrlrange is the servo's
  force limit at the joint (forcerange x gear, narrowed by the joint's actuatorfrcrange);
  its kp and kv (gain and bias) and activation dynamics are dropped: they are the
  controller's job now. A servo without a force limit is refused;
- the joints' own damping, armature and friction stay; an actuator's own damping and
  armature move to its joint (x gear^2), where they act the same;
- every other joint (a gripper's slides, a hinge no actuator drives, a free base) is
  welded at the keyframe "home" (or qpos0): the joint is removed and its body fixed where
  the keyframe puts it. The tendons, equality constraints, actuators and sensors of those
  parts go with them. A tendon or constraint that couples the arm's own links is refused;
- contacts are disabled and the integrator is Euler: the package's rigid-body dynamics
  (the bound, the MPC) have no contacts and transcribe Euler;
- the mesh, height-field and texture files are copied into `assets/`, their sizes checked.

The scenario gives each joint a sine around the keyframe, inside the joint's range, sized
by the arm's own inverse dynamics (`mj_inverse` along it) so that its peak need is about
NEED_RATIO x its limit, as in the paper's single-joint case (1.08 x).
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from arm_control import files
from arm_control.errors import ModelError
from arm_control.plant import rigid_body
from arm_control.plant.hinges import MAX_JOINTS, plain_name, read_hinges
from arm_control.scenario import spec as scenario_spec
from arm_control.sizes import human

#: The peak joint torque the written reference needs, as a multiple of the joint's limit.
NEED_RATIO = 1.1
#: How close to NEED_RATIO the sizing stops (absolute, on the ratio).
NEED_TOLERANCE = 0.01
#: The most bytes of mesh, height-field and texture files copied into DIR/assets.
MAX_ASSET_BYTES = 64 << 20
#: The largest MJCF read (as the plant's loader).
MAX_MJCF_BYTES = 256 << 20
#: The folder in DIR that holds the copied assets.
ASSET_DIR = "assets"
#: The written reference: its duration, s; each joint's base frequency, rad/s (joint i
#: runs at OMEGA0 + OMEGA_STEP i, so that no two joints move in step), and the most it is
#: raised to, rad/s, where the largest amplitude the range allows is not enough.
DURATION = 10.0
OMEGA0, OMEGA_STEP, OMEGA_MAX = 1.0, 0.2, 3.0
#: The largest amplitude, rad (the paper's sine), and the margin kept to a joint's range,
#: as a fraction of the range.
AMPLITUDE_MAX, RANGE_MARGIN = 1.0, 0.05
#: The smallest intensity (amplitude, rad) the sizing tries: the arm held nearly still.
P_MIN = 1e-3
#: The start of each joint off its reference's start, rad (pi/20, as the paper's x(0)).
START_OFFSET = math.pi / 20

_JOINT = mujoco.mjtObj.mjOBJ_JOINT
_ACT = mujoco.mjtObj.mjOBJ_ACTUATOR
_TENDON = mujoco.mjtObj.mjOBJ_TENDON
_BODY = mujoco.mjtObj.mjOBJ_BODY
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_JOINT_TRN = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
_KINDS = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}


@dataclass(frozen=True)
class Motor:
    """One converted actuator: what it was and the motor it became.

    Attributes:
        joint, actuator: the names.
        was: what it was, as the table says it ("position servo, kp 2000, kv 400").
        limit: the motor's ctrlrange bound, N m at the joint (gear 1).
        source: where the limit came from ("forcerange x gear", "joint actuatorfrcrange").
    """

    joint: str
    actuator: str
    was: str
    limit: float
    source: str


@dataclass(frozen=True)
class JointReference:
    """The written reference of one joint and what it needs (mj_inverse along it).

    Attributes:
        offset, amplitude, omega: rad, rad, rad/s.
        limit: the limit the scenario runs the joint at, N m.
        peak: the peak |torque| the reference needs, N m.
        beyond: the fraction of the run where the need exceeds the limit.
        overridden: whether `limit` is a scenario override (the arm's own limit was out of
            reach of a reference this fast and this large).
    """

    offset: float
    amplitude: float
    omega: float
    limit: float
    peak: float
    beyond: float
    overridden: bool

    @property
    def ratio(self) -> float:
        """Peak need / limit."""
        return self.peak / self.limit


@dataclass(frozen=True)
class Converted:
    """The arm folder `convert` made.

    Attributes:
        files: path in DIR (posix, relative) -> contents: arm.xml, scenario.toml, assets/...
        motors: the converted actuators, in dof order.
        references: the scenario's reference per joint, in dof order.
        notes: one line each: what was welded, removed, dropped or changed.
        key: where the reference is centred ("keyframe 'home'" or "qpos0").
        timestep: the arm's timestep, s.
        welded: the joints welded, by name.
    """

    files: dict[str, bytes]
    motors: tuple[Motor, ...]
    references: tuple[JointReference, ...]
    notes: tuple[str, ...]
    key: str
    timestep: float
    welded: tuple[str, ...] = field(default=())


def convert(source: str | Path, *, name: str | None = None) -> Converted:
    """Read an MJCF as public collections ship arms and return the files of an arm folder.

    Args:
        source: the MJCF file (a scene that includes the arm is fine: includes are
            flattened into the one arm.xml written).
        name: the scenario's name; the model's own name when None.

    Raises:
        ModelError: one line naming what cannot be converted and what to change: a file
            that is missing or does not compile, a servo without a force limit, a hinge
            with two actuators, a tendon or equality constraint coupling the arm's links,
            more than MAX_JOINTS driven hinges or none, assets too large or missing.
    """
    path = Path(source).expanduser()
    files.check_input(path, "MJCF file", MAX_MJCF_BYTES, ModelError)
    if not path.is_file():
        raise ModelError(f"{path}: MJCF file not found")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        m0 = spec.compile()
    except ValueError as exc:
        raise ModelError(f"{path}: cannot compile MJCF ({_first_line(exc)})") from None
    return _Conversion(path, spec, m0, name).run()


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "unknown error"


def _comment(text: str) -> str:
    """Text safe inside an XML comment (no "--")."""
    return re.sub(r"-{2,}", "-", text)


class _Conversion:
    """The steps of one conversion, on the spec (edited) and its original compiled model."""

    def __init__(self, path: Path, spec: mujoco.MjSpec, m0: mujoco.MjModel, name: str | None):
        self.path, self.spec, self.m0 = path, spec, m0
        self.name = name or spec.modelname or path.stem
        self.notes: list[str] = []
        self.label = path.name
        #: actuator -> what was moved off it onto its joint, for its comment.
        self.moved: dict[str, list[str]] = {}
        # The spec's elements by their compiled ids (the spec was just compiled).
        self.bodies = {int(b.id): b for b in spec.bodies}
        self.joints = {int(j.id): j for j in spec.joints}
        self.actuators = {int(a.id): a for a in spec.actuators}
        self.tendons = {int(t.id): t for t in spec.tendons}
        self.equalities = {int(e.id): e for e in spec.equalities}

    # -- the pose everything is welded at ------------------------------------------------

    def _key(self) -> tuple[np.ndarray, str]:
        m = self.m0
        for k in range(m.nkey):
            if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_KEY, k) == "home":
                return m.key_qpos[k].copy(), "keyframe 'home'"
        return m.qpos0.copy(), "qpos0"

    # -- which joints are the arm --------------------------------------------------------

    def _classify(self) -> tuple[list[int], dict[int, int], list[int]]:
        """(arm joints in dof order, arm joint -> its actuator, joints to weld)."""
        m = self.m0
        on: dict[int, list[int]] = {}
        for a in range(m.nu):
            if int(m.actuator_trntype[a]) in _JOINT_TRN:
                on.setdefault(int(m.actuator_trnid[a, 0]), []).append(a)
        arm, weld = [], []
        for j in range(m.njnt):
            if int(m.jnt_type[j]) == _HINGE and on.get(j):
                arm.append(j)
            else:
                weld.append(j)
        for j in arm:
            if len(on[j]) > 1:
                both = ", ".join(repr(plain_name(m, _ACT, a)) for a in on[j])
                raise ModelError(
                    f"{self.label}: hinge {plain_name(m, _JOINT, j)!r} has {len(on[j])} "
                    f"actuators ({both}); the arm needs one on each hinge: remove all but one"
                )
        if not arm:
            raise ModelError(
                f"{self.label}: no hinge is driven by an actuator on the joint; the arm needs "
                f"1 to {MAX_JOINTS}; joints are: {self._kinds()}"
            )
        if len(arm) > MAX_JOINTS:
            raise ModelError(
                f"{self.label}: {len(arm)} hinges are driven by actuators; the arm may have "
                f"at most {MAX_JOINTS}: remove the actuators of the hinges to weld"
            )
        arm.sort(key=lambda j: int(m.jnt_dofadr[j]))
        return arm, {j: on[j][0] for j in arm}, weld

    def _kinds(self) -> str:
        m = self.m0
        return ", ".join(
            f"{plain_name(m, _JOINT, j)} ({_KINDS.get(int(m.jnt_type[j]), '?')})"
            for j in range(m.njnt)
        )

    def _link_of(self, arm: list[int]) -> np.ndarray:
        """body -> the arm link it moves with: the nearest body at or above it that carries
        an arm joint (0, the world, for bodies no arm joint moves)."""
        m = self.m0
        carries = {int(m.jnt_bodyid[j]) for j in arm}
        link = np.zeros(m.nbody, dtype=np.int64)
        for b in range(1, m.nbody):  # parents come before children
            link[b] = b if b in carries else link[int(m.body_parentid[b])]
        return link

    # -- the motors ----------------------------------------------------------------------

    def _limit(self, a: int) -> tuple[float, str]:
        """The actuator's force limit at its joint, N m, and where it came from."""
        m = self.m0
        act, joint = repr(plain_name(m, _ACT, a)), int(m.actuator_trnid[a, 0])
        gear = float(m.actuator_gear[a, 0])
        lo, hi, source = -math.inf, math.inf, ""
        if m.actuator_forcelimited[a]:
            t = sorted(float(f) * gear for f in m.actuator_forcerange[a])
            lo, hi, source = t[0], t[1], "forcerange" + (f" x gear {gear:g}" if gear != 1 else "")
        plain = int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE)
        if plain and m.actuator_ctrllimited[a]:  # a motor: ctrl x gain x gear
            t = sorted(
                float(c) * gear * float(m.actuator_gainprm[a, 0]) for c in m.actuator_ctrlrange[a]
            )
            if t[1] - t[0] < hi - lo:
                lo, hi, source = t[0], t[1], "ctrlrange x gear"
        if m.jnt_actfrclimited[joint]:
            jl, jh = (float(v) for v in m.jnt_actfrcrange[joint])
            if jh - jl < hi - lo:
                lo, hi, source = max(lo, jl), min(hi, jh), "joint actuatorfrcrange"
        if not math.isfinite(hi - lo):
            kind = "a motor without ctrlrange" if plain else "a servo"
            raise ModelError(
                f"{self.label}: actuator {act} ({kind}) on joint "
                f"{plain_name(m, _JOINT, joint)!r} has no force limit; add "
                'forcerange="-F F" to it (its peak torque in N m), or actuatorfrcrange to '
                "the joint"
            )
        if not math.isclose(-lo, hi, rel_tol=1e-9) or hi <= 0:
            raise ModelError(
                f"{self.label}: actuator {act} has the force limit [{lo:g}, {hi:g}] N m at its "
                "joint; the arm needs a symmetric one: make forcerange symmetric"
            )
        return hi, source

    def _was(self, a: int) -> str:
        """What an actuator is, as the table says it."""
        m = self.m0
        gain, bias = m.actuator_gainprm[a], m.actuator_biasprm[a]
        gt, bt = int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])
        if gt != int(mujoco.mjtGain.mjGAIN_FIXED) or bt not in (
            int(mujoco.mjtBias.mjBIAS_NONE),
            int(mujoco.mjtBias.mjBIAS_AFFINE),
        ):
            raise ModelError(
                f"{self.label}: actuator {plain_name(m, _ACT, a)!r} has a "
                f"{mujoco.mjtGain(gt).name[7:].lower()} gain and a "
                f"{mujoco.mjtBias(bt).name[7:].lower()} bias (a muscle or a user actuator); "
                "only position, velocity, affine general servos and motors convert: replace it "
                "with one of those"
            )
        if bt == int(mujoco.mjtBias.mjBIAS_NONE):
            return "motor" + (
                f", gear {m.actuator_gear[a, 0]:g}" if m.actuator_gear[a, 0] != 1 else ""
            )
        kp, kv = -float(bias[1]) + 0.0, -float(bias[2]) + 0.0  # + 0.0: no "-0"
        if float(gain[0]) == 0:
            what = "servo of no gain"
        elif kp != 0 and math.isclose(kp, float(gain[0])):
            what = "position servo"
        elif kp == 0 and math.isclose(kv, float(gain[0])):
            what = "velocity servo"
        else:
            what = "affine general servo"
        dyn = int(m.actuator_dyntype[a])
        if dyn != int(mujoco.mjtDyn.mjDYN_NONE):
            what += f" with {mujoco.mjtDyn(dyn).name[6:].lower()} activation"
        return f"{what}, kp {kp:g}, kv {kv:g}"

    # -- the steps -----------------------------------------------------------------------

    def run(self) -> Converted:
        m0 = self.m0
        qkey, key_label = self._key()
        arm, motor_of, weld = self._classify()
        motors = []
        for j in arm:
            a = motor_of[j]
            was = self._was(a)
            limit, source = self._limit(a)
            motors.append(
                Motor(plain_name(m0, _JOINT, j), plain_name(m0, _ACT, a), was, limit, source)
            )
        link = self._link_of(arm)
        drop_tendons = self._tendons(arm, link)
        drop_eqs = self._equalities(arm, link, drop_tendons)
        drop_acts = [a for a in range(m0.nu) if a not in motor_of.values()]
        self._weld(weld, qkey)
        self._edit_actuators(motor_of, motors)
        welded_names = [plain_name(m0, _JOINT, j) for j in weld]
        removed = self._remove(weld, drop_acts, drop_tendons, drop_eqs)
        if weld:
            self.notes.append(
                f"welded at the {key_label}: {self._named(weld, _JOINT)} (not motor-driven "
                f"hinges){removed}"
            )
        self._keys(arm, qkey)
        self._plain_defaults()
        self._options()
        assets = self._assets()
        xml = self._xml(motors)
        m1 = self._compile_written(xml, assets)
        self._check_against_original(m1, arm, qkey)
        try:
            refs = _size_reference(m1, qkey[[m0.jnt_qposadr[j] for j in arm]])
        except ModelError as exc:
            raise ModelError(f"{self.label}: {exc}") from None
        overridden = [
            f"{mt.joint} ({r.limit:.4g} of its {mt.limit:g} N m)"
            for mt, r in zip(motors, refs, strict=True)
            if r.overridden
        ]
        if overridden:
            self.notes.append(
                "the scenario's [plant] umax lowers the limit of "
                + ", ".join(overridden)
                + f": its own is out of reach of a sine of at most {AMPLITUDE_MAX:g} rad at "
                f"{OMEGA_MAX:g} rad/s, so its reference is the gentle sine at its base frequency"
            )
        self._limit_note(m1)
        scenario = _scenario_text(self.name, self.label, key_label, m1, motors, refs)
        out = {"arm.xml": xml.encode(), "scenario.toml": scenario.encode()}
        out.update(assets)
        self._load_as_written(out)
        return Converted(
            files=out,
            motors=tuple(motors),
            references=tuple(refs),
            notes=tuple(self.notes),
            key=key_label,
            timestep=float(m1.opt.timestep),
            welded=tuple(welded_names),
        )

    def _named(self, ids: list[int], obj: mujoco.mjtObj) -> str:
        return ", ".join(plain_name(self.m0, obj, i) for i in ids)

    def _tendons(self, arm: list[int], link: np.ndarray) -> list[int]:
        """The tendons to remove; one coupling the arm's links is refused."""
        m, arm_set = self.m0, set(arm)
        for t in range(m.ntendon):
            adr, num = int(m.tendon_adr[t]), int(m.tendon_num[t])
            links: set[int] = set()
            for w in range(adr, adr + num):
                kind, obj = int(m.wrap_type[w]), int(m.wrap_objid[w])
                if kind == int(mujoco.mjtWrap.mjWRAP_JOINT):
                    if obj in arm_set:
                        links.add(-1 - obj)  # an arm joint: always coupling
                elif kind == int(mujoco.mjtWrap.mjWRAP_SITE):
                    links.add(int(link[m.site_bodyid[obj]]))
                elif kind in (
                    int(mujoco.mjtWrap.mjWRAP_SPHERE),
                    int(mujoco.mjtWrap.mjWRAP_CYLINDER),
                ):
                    links.add(int(link[m.geom_bodyid[obj]]))
            if len(links) > 1 or any(v < 0 for v in links):
                raise ModelError(
                    f"{self.label}: tendon {plain_name(m, _TENDON, t)!r} spans the arm's own "
                    "joints or links; the arm has no tendons: remove it (and what uses it)"
                )
        return list(range(m.ntendon))

    def _equalities(self, arm: list[int], link: np.ndarray, tendons: list[int]) -> list[int]:
        """The equality constraints to remove; one coupling the arm is refused."""
        m, arm_set = self.m0, set(arm)
        eq_t = mujoco.mjtEq
        out = []
        for e in range(m.neq):
            kind = int(m.eq_type[e])
            o1, o2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            label = repr(plain_name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e))
            couples = False
            if kind == int(eq_t.mjEQ_JOINT):
                couples = o1 in arm_set or o2 in arm_set
            elif kind in (int(eq_t.mjEQ_CONNECT), int(eq_t.mjEQ_WELD)):
                objtype = int(m.eq_objtype[e])
                if objtype == int(mujoco.mjtObj.mjOBJ_SITE):
                    b1, b2 = int(m.site_bodyid[o1]), int(m.site_bodyid[o2])
                else:
                    b1, b2 = o1, o2
                couples = int(link[b1]) != int(link[b2])
            elif kind != int(eq_t.mjEQ_TENDON):
                couples = True
            if couples:
                raise ModelError(
                    f"{self.label}: equality constraint {label} couples the arm's own joints "
                    "or links; the arm is an open chain of hinges: remove it"
                )
            out.append(e)
        return out

    def _weld(self, weld: list[int], qkey: np.ndarray) -> None:
        """Fix each body of a welded joint where the keyframe puts it, relative to its
        parent (its geoms, sites and children move with its own frame, so they follow)."""
        m0 = self.m0
        d = mujoco.MjData(m0)
        d.qpos[:] = qkey
        mujoco.mj_kinematics(m0, d)
        for b in sorted({int(m0.jnt_bodyid[j]) for j in weld}):
            p = int(m0.body_parentid[b])
            rot_p = d.xmat[p].reshape(3, 3)
            pos = rot_p.T @ (d.xpos[b] - d.xpos[p])
            conj, quat = np.zeros(4), np.zeros(4)
            mujoco.mju_negQuat(conj, d.xquat[p])
            mujoco.mju_mulQuat(quat, conj, d.xquat[b])
            body = self.bodies[b]
            if body.frame is not None:
                raise ModelError(
                    f"{self.label}: body {plain_name(m0, _BODY, b)!r} to weld sits in a "
                    "<frame>; move its pos and quat onto the body itself"
                )
            # Rounded at 1e-12 (m, and for the quaternion, which MuJoCo normalises), so that
            # no 2.7755575615628914e-17 of rounding noise is written.
            body.pos = np.round(pos, 12) + 0.0
            body.quat = np.round(quat / np.linalg.norm(quat), 12) + 0.0
            body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT

    def _edit_actuators(self, motor_of: dict[int, int], motors: list[Motor]) -> None:
        m0 = self.m0
        for j, mt in zip(motor_of, motors, strict=True):
            a = motor_of[j]
            act = self.actuators[a]
            joint = self.joints[j]
            gear = float(m0.actuator_gear[a, 0])
            # An actuator's own damping and armature act on its joint through the gear:
            # moved there, they act the same on the motor of gear 1.
            moved = []
            if np.any(m0.actuator_dampingpoly[a]):
                raise ModelError(
                    f"{self.label}: actuator {mt.actuator!r} has nonlinear damping; remove "
                    "its dampingpoly"
                )
            damping, armature = float(m0.actuator_damping[a]), float(m0.actuator_armature[a])
            if damping or armature:
                joint.damping = [float(joint.damping[0]) + gear**2 * damping, *joint.damping[1:]]
                joint.armature = float(joint.armature) + gear**2 * armature
                moved.append("its damping and armature moved to the joint (x gear^2)")
            act.set_to_motor()
            act.classname = self.spec.default
            act.gear = [1.0, 0, 0, 0, 0, 0]
            act.ctrlrange = [-mt.limit, mt.limit]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.forcerange = [0.0, 0.0]
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
            act.actrange = [0.0, 0.0]
            act.actlimited = mujoco.mjtLimited.mjLIMITED_AUTO
            act.damping = [0.0] * len(act.damping)
            act.armature = 0.0
            act.delay = 0.0
            act.actdim = -1
            self.moved[mt.actuator] = moved

    def _remove(self, weld: list[int], acts: list[int], tendons: list[int], eqs: list[int]) -> str:
        """Delete the welded parts' elements and the sensors on them; what went, for the note."""
        m0, spec = self.m0, self.spec
        names = {
            _JOINT: {plain_name(m0, _JOINT, j) for j in weld},
            _ACT: {plain_name(m0, _ACT, a) for a in acts},
            _TENDON: {plain_name(m0, _TENDON, t) for t in tendons},
        }
        gone = {k: set(v) for k, v in names.items()}
        sensors = []
        for s in list(spec.sensors):
            obj = int(s.objtype)
            if (
                (obj == int(_JOINT) and s.objname in gone[_JOINT])
                or (obj == int(_ACT) and s.objname in gone[_ACT])
                or (obj == int(_TENDON) and s.objname in gone[_TENDON])
            ):
                sensors.append(s.name or "?")
                spec.delete(s)
        for e in eqs:
            spec.delete(self.equalities[e])
        for a in acts:
            spec.delete(self.actuators[a])
        for t in tendons:
            spec.delete(self.tendons[t])
        for j in weld:
            spec.delete(self.joints[j])
        parts = []
        if acts:
            parts.append(f"actuators {self._named(acts, _ACT)}")
        if tendons:
            parts.append(f"tendons {self._named(tendons, _TENDON)}")
        if eqs:
            parts.append(f"equality constraints {self._named(eqs, mujoco.mjtObj.mjOBJ_EQUALITY)}")
        if sensors:
            parts.append(f"sensors {', '.join(sensors)}")
        return "; removed with them: " + "; ".join(parts) if parts else ""

    def _plain_defaults(self) -> None:
        """Every default class's actuator settings back to a plain motor's, so that no servo
        gain, bias or force range is left in the written file for a new actuator to take."""
        try:
            written = self.spec.to_xml()
        except ValueError as exc:
            raise ModelError(
                f"{self.label}: the converted arm does not compile ({_first_line(exc)})"
            ) from None
        names = re.findall(r'<default class="([^"]+)"', written)
        classes = [self.spec.default] + [self.spec.find_default(n) for n in names]
        for d in classes:
            if d is None:
                continue
            act = d.actuator
            act.set_to_motor()
            act.gear = [1.0, 0, 0, 0, 0, 0]
            act.gainprm = [1.0] + [0.0] * (len(act.gainprm) - 1)
            act.biasprm = [0.0] * len(act.biasprm)
            act.dynprm = [1.0] + [0.0] * (len(act.dynprm) - 1)
            act.forcerange = [0.0, 0.0]
            act.ctrlrange = [0.0, 0.0]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_AUTO
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_AUTO

    def _keys(self, arm: list[int], qkey: np.ndarray) -> None:
        """Every keyframe keeps the arm's joints (and its mocap poses); ctrl is zero, since
        a servo's setpoint is no torque. A model without "home" gets one at the pose used."""
        m0, spec = self.m0, self.spec
        adrs = [int(m0.jnt_qposadr[j]) for j in arm]
        dofs = [int(m0.jnt_dofadr[j]) for j in arm]
        has_home = False
        for k, key in enumerate(spec.keys):
            has_home |= key.name == "home"
            key.qpos = m0.key_qpos[k][adrs].tolist()
            key.qvel = m0.key_qvel[k][dofs].tolist()
            key.act = []
            key.ctrl = [0.0] * len(arm)
        if not has_home:
            key = spec.add_key()
            key.name = "home"
            key.qpos = qkey[adrs].tolist()

    def _options(self) -> None:
        m0, opt = self.m0, self.spec.option
        collides = bool(np.any(m0.geom_contype) or np.any(m0.geom_conaffinity) or m0.npair)
        contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if collides and not m0.opt.disableflags & contact:
            opt.disableflags = int(opt.disableflags) | contact
            self.notes.append(
                'contacts disabled (<flag contact="disable"/>): the package\'s rigid-body '
                "dynamics have none"
            )
        for pair in list(self.spec.pairs):
            self.spec.delete(pair)
        if int(m0.opt.integrator) != int(mujoco.mjtIntegrator.mjINT_EULER):
            was = mujoco.mjtIntegrator(int(m0.opt.integrator)).name[6:]
            opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
            self.notes.append(
                f"integrator {was} -> Euler: the package's rigid-body dynamics transcribe Euler"
            )

    def _assets(self) -> dict[str, bytes]:
        """Copy every mesh, height-field and texture file into assets/, renamed where two
        share a name; refused where one is missing or all pass MAX_ASSET_BYTES."""
        spec = self.spec
        base = Path(spec.modelfiledir or self.path.parent)
        mesh_dir = base / (spec.meshdir or "")
        tex_dir = base / (spec.texturedir or "")
        out: dict[str, bytes] = {}
        sources: dict[Path, str] = {}
        total = 0

        def take(src_name: str, folder: Path, what: str) -> str:
            nonlocal total
            src = Path(src_name)
            src = (src if src.is_absolute() else folder / src).resolve()
            if src in sources:
                return sources[src]
            files.check_input(src, f"{what} file", MAX_ASSET_BYTES, ModelError)
            if not src.is_file():
                raise ModelError(f"{self.label}: {what} file {src} not found")
            total += src.stat().st_size
            if total > MAX_ASSET_BYTES:
                raise ModelError(
                    f"{self.label}: the mesh and texture files pass {MAX_ASSET_BYTES >> 20} MiB "
                    f"at {src.name}; simplify the meshes (or drop visual-only ones) first"
                )
            stem, suffix, name, i = src.stem, src.suffix, src.name, 1
            while f"{ASSET_DIR}/{name}" in out:
                i += 1
                name = f"{stem}_{i}{suffix}"
            out[f"{ASSET_DIR}/{name}"] = src.read_bytes()
            sources[src] = name
            return name

        for mesh in spec.meshes:
            if mesh.file:
                mesh.file = take(mesh.file, mesh_dir, "mesh")
        for hfield in spec.hfields:
            if hfield.file:
                hfield.file = take(hfield.file, mesh_dir, "height field")
        for tex in spec.textures:
            if tex.file:
                tex.file = take(tex.file, tex_dir, "texture")
            cube = [c for c in tex.cubefiles if c]
            if cube:
                tex.cubefiles = [take(c, tex_dir, "texture") if c else "" for c in tex.cubefiles]
        for skin in spec.skins:
            if skin.file:
                raise ModelError(
                    f"{self.label}: skin {skin.name!r} is read from a file; remove it (skins "
                    "are for looks only)"
                )
        spec.meshdir = ASSET_DIR
        spec.texturedir = ASSET_DIR
        spec.assets = dict(out)  # compiled from these bytes, not from the source folder
        if out:
            self.notes.append(f"{len(out)} asset files ({human(total)}) copied into {ASSET_DIR}/")
        return out

    def _xml(self, motors: list[Motor]) -> str:
        """The spec as MJCF, the converted actuators written as <motor>, with comments."""
        try:
            self.spec.compile()
        except ValueError as exc:
            raise ModelError(
                f"{self.label}: the converted arm does not compile ({_first_line(exc)})"
            ) from None
        xml = _full_precision(self.spec.to_xml(), self.spec)
        for mt in motors:
            pattern = re.compile(rf'^(\s*)<general name="{re.escape(mt.actuator)}"', re.M)
            note = f"was: {mt.was}; limit +-{mt.limit:g} N m from its {mt.source}"
            if self.moved.get(mt.actuator):
                note += "; " + "; ".join(self.moved[mt.actuator])
            found = pattern.search(xml)
            if found is None:
                raise ModelError(
                    f"{self.label}: actuator {mt.actuator!r} not found in the written arm"
                )
            indent = found.group(1)
            motor = f'{indent}<!-- {_comment(note)} -->\n{indent}<motor name="{mt.actuator}"'
            xml = xml[: found.start()] + motor + xml[found.end() :]
        header = [
            f"Converted from {self.label} by arm-control init (its from option).",
            "Each servo on a hinge is now a torque motor on the same joint, gear 1: ctrl is the",
            "joint torque in N m and ctrlrange its limit (the servo's force limit). The servos'",
            "kp and kv are dropped: they are the controller's job now. The joints' own damping",
            "and armature stay.",
            *self.notes,
        ]
        block = "\n".join(f"  {_comment(line)}" for line in header)
        head_end = xml.index(">", xml.index("<mujoco")) + 1
        return xml[:head_end] + f"\n  <!--\n{block}\n  -->" + xml[head_end:]

    def _compile_written(self, xml: str, assets: dict[str, bytes]) -> mujoco.MjModel:
        try:
            m1 = mujoco.MjModel.from_xml_string(xml, assets)
        except ValueError as exc:
            raise ModelError(
                f"{self.label}: the written arm does not compile ({_first_line(exc)})"
            ) from None
        read_hinges(m1)  # the arm the package accepts, or its own one-line refusal
        return m1

    def _check_against_original(self, m1: mujoco.MjModel, arm: list[int], qkey: np.ndarray) -> None:
        """Every body sits where the original's does at the keyframe."""
        m0 = self.m0
        d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
        d0.qpos[:] = qkey
        d1.qpos[:] = qkey[[m0.jnt_qposadr[j] for j in arm]]
        mujoco.mj_kinematics(m0, d0)
        mujoco.mj_kinematics(m1, d1)
        if m1.nbody != m0.nbody or not np.allclose(d0.xpos, d1.xpos, atol=1e-9):
            raise ModelError(f"{self.label}: the welded bodies moved; report this model")

    def _load_as_written(self, out: dict[str, bytes]) -> None:
        """Load the folder as `init` will write it, as the plant and the scenario loader
        read it: what they refuse (a single hinge that is not eq. (30)'s arm) is refused
        here, before anything is written."""
        with tempfile.TemporaryDirectory(prefix="arm-control-convert-") as tmp:
            for name, data in out.items():
                target = Path(tmp) / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            try:
                scenario_spec.load(Path(tmp) / "scenario.toml")
            except (ModelError, ValueError) as exc:
                reason = str(exc).replace(str(Path(tmp).resolve()) + "/", "").replace(tmp + "/", "")
                raise ModelError(
                    f"{self.label}: converted, the arm is still refused: {reason}"
                ) from None

    def _limit_note(self, m1: mujoco.MjModel) -> None:
        """Say so where the bound and the MPC will refuse the arm (a feature they omit)."""
        try:
            rigid_body.hinge_tree(m1)
        except ModelError as exc:
            self.notes.append(f"the limit (bound) and the MPC will refuse this arm: {exc}")


#: The attributes written again at full precision, per element: XML name -> spec field
#: (and the index of a vector field's first entry, for damping and stiffness).
_EXACT: dict[str, dict[str, tuple[str, int | None]]] = {
    "body": {"pos": ("pos", None), "quat": ("quat", None)},
    "inertial": {
        "pos": ("ipos", None),
        "quat": ("iquat", None),
        "mass": ("mass", None),
        "diaginertia": ("inertia", None),
        "fullinertia": ("fullinertia", None),
    },
    "joint": {
        "pos": ("pos", None),
        "axis": ("axis", None),
        "range": ("range", None),
        "ref": ("ref", None),
        "springref": ("springref", None),
        "stiffness": ("stiffness", 0),
        "damping": ("damping", 0),
        "armature": ("armature", None),
        "frictionloss": ("frictionloss", None),
        "actuatorfrcrange": ("actfrcrange", None),
    },
    "geom": {"pos": ("pos", None), "quat": ("quat", None), "size": ("size", None)},
    "site": {"pos": ("pos", None), "quat": ("quat", None), "size": ("size", None)},
}


def _shortest(v: float) -> str:
    """The shortest text that reads back as v exactly."""
    text = repr(float(v))
    return text[:-2] if text.endswith(".0") else text


def _exact(element: ET.Element, obj: object, fields: dict[str, tuple[str, int | None]]) -> None:
    """Rewrite the element's numbers from the spec object's doubles, where it has them and
    they agree with what MuJoCo's writer printed (at its 6 significant digits)."""
    for attr, (name, index) in fields.items():
        written = element.get(attr)
        if written is None:
            continue
        value = getattr(obj, name)
        values = np.atleast_1d(np.asarray(value, dtype=float))
        if index is not None:
            values = values[index : index + 1]
        shown = np.array(written.split(), dtype=float)
        values = values[: len(shown)]
        if len(values) == len(shown) and np.allclose(values, shown, rtol=1e-5, atol=1e-12):
            element.set(attr, " ".join(_shortest(v) for v in values))


def _exact_body(element: ET.Element, body: mujoco.MjsBody) -> None:
    """A body element and everything in it, matched to the spec body by tag and order."""
    if element.find("frame") is not None:
        return  # its children are split between frames: leave them as written
    if element.tag == "body":
        _exact(element, body, _EXACT["body"])
        inertial = element.find("inertial")
        if inertial is not None:
            full = np.asarray(body.fullinertia, dtype=float)
            if body.explicitinertial and np.isfinite(full).all():
                # The writer gives a full inertia as the compiled principal axes and moments
                # (6 digits): the file's own six numbers instead, which compile to the same.
                for attr in ("quat", "diaginertia"):
                    inertial.attrib.pop(attr, None)
                inertial.set("fullinertia", " ".join(_shortest(v) for v in full))
            _exact(inertial, body, _EXACT["inertial"])
    for tag, objs in (("joint", body.joints), ("geom", body.geoms), ("site", body.sites)):
        elements = element.findall(tag)
        if len(elements) == len(objs):
            for e, o in zip(elements, objs, strict=True):
                _exact(e, o, _EXACT[tag])
    children = element.findall("body")
    if len(children) == len(body.bodies):
        for e, b in zip(children, body.bodies, strict=True):
            _exact_body(e, b)


def _full_precision(xml: str, spec: mujoco.MjSpec) -> str:
    """MuJoCo's XML writer prints 6 significant digits (a mass of 1.225946 kg as 1.22595):
    write the worldbody's numbers, the motors' ranges and the keyframes again from the
    spec's doubles, so that the written arm is the original to the last bit."""
    root = ET.fromstring(xml, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    world = root.find("worldbody")
    if world is not None:
        _exact_body(world, spec.worldbody)
    acts = root.find("actuator")
    if acts is not None and len(acts) == len(spec.actuators):
        for e, a in zip(acts, spec.actuators, strict=True):
            _exact(e, a, {"ctrlrange": ("ctrlrange", None), "gear": ("gear", None)})
    keys = root.find("keyframe")
    if keys is not None and len(keys) == len(spec.keys):
        for e, k in zip(keys, spec.keys, strict=True):
            _exact(e, k, {"qpos": ("qpos", None), "qvel": ("qvel", None), "ctrl": ("ctrl", None)})
    option = root.find("option")
    if option is not None:
        _exact(option, spec.option, {"timestep": ("timestep", None), "gravity": ("gravity", None)})
    return ET.tostring(root, encoding="unicode") + "\n"


# -- the scenario ----------------------------------------------------------------------


def _need(
    m: mujoco.MjModel, d: mujoco.MjData, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray
) -> np.ndarray:
    """Joint torques, N m, (ticks, n), that the motion x(t) needs: mj_inverse along it."""
    tau = np.empty_like(x)
    for k in range(len(x)):
        d.qpos[:], d.qvel[:], d.qacc[:] = x[k], xd[k], xdd[k]
        mujoco.mj_inverse(m, d)
        tau[k] = d.qfrc_inverse
    return tau


def _sine(
    t: np.ndarray, offset: np.ndarray, amp: np.ndarray, omega: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s, c = np.sin(np.outer(t, omega)), np.cos(np.outer(t, omega))
    return offset + amp * s, amp * omega * c, -amp * omega**2 * s


def _size_reference(m: mujoco.MjModel, home: np.ndarray) -> list[JointReference]:
    """A sine per joint around `home` (rad, in dof order), inside the joint ranges, whose
    peak need (mj_inverse along it) is NEED_RATIO x each joint's limit.

    Joint i's intensity p_i sets its amplitude (up to the most its range allows) and, past
    that, its frequency up to OMEGA_MAX (amplitude x omega^2 grows as p_i). A secant step
    per joint on the peak ratio, all joints at once (they couple), runs until each ratio is
    within NEED_TOLERANCE of NEED_RATIO or its intensity is at its largest. A joint whose
    own limit is out of reach even then gets the gentle sine (the largest amplitude at its
    base frequency), and the scenario lowers its limit to its peak need / NEED_RATIO; the
    others are sized again around it, until no more joints fall out of reach.
    """
    n = m.nu
    hinges = read_hinges(m)
    limit = np.array([float(m.actuator_ctrlrange[a, 1]) for a in hinges.actuator_ids])
    offset, amp_max = np.empty(n), np.empty(n)
    for i, j in enumerate(hinges.joint_ids):
        lo, hi = (float(v) for v in m.jnt_range[j]) if m.jnt_limited[j] else (-np.inf, np.inf)
        span = hi - lo
        margin = RANGE_MARGIN * span if math.isfinite(span) else 0.0
        a_max = min(AMPLITUDE_MAX, (span / 2 - margin) if math.isfinite(span) else AMPLITUDE_MAX)
        # The keyframe, moved inwards only as far as that amplitude needs.
        offset[i] = float(np.clip(home[i], lo + margin + a_max, hi - margin - a_max))
        amp_max[i] = a_max
    offset = np.round(offset, 5)
    omega0 = OMEGA0 + OMEGA_STEP * np.arange(n)
    p_max = amp_max * (OMEGA_MAX / omega0) ** 2
    dt = float(m.opt.timestep)
    t = np.arange(round(DURATION / dt)) * dt
    d = mujoco.MjData(m)

    def shape(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Rounded as the scenario writes them, so that what is measured is what is written.
        amp = np.round(np.minimum(p, amp_max), 4)
        omega = np.round(omega0 * np.sqrt(np.maximum(p / amp_max, 1.0)), 4)
        return amp, omega

    def need(p: np.ndarray) -> np.ndarray:
        return np.abs(_need(m, d, *_sine(t, offset, *shape(p))))

    def ratio(p: np.ndarray) -> np.ndarray:
        return need(p).max(axis=0) / limit

    still = ratio(np.full(n, P_MIN))  # the arm held (nearly) still at the offsets
    if np.any(still > NEED_RATIO):
        i = int(np.argmax(still / NEED_RATIO))
        raise ModelError(
            f"joint {hinges.joint_names[i]!r} needs {still[i] * limit[i]:.4g} N m to hold the arm "
            f"still at the keyframe, {still[i]:.3g} x its limit of {limit[i]:.4g} N m: the arm "
            "cannot hold itself there; raise its forcerange, or give a keyframe 'home' where it can"
        )
    gentle = np.zeros(n, dtype=bool)  # joints whose own limit is out of reach
    p = 0.3 * amp_max
    for _ in range(n + 1):
        p = np.where(gentle, amp_max, p)
        r = ratio(p)
        prev_p, prev_r = p.copy(), r.copy()
        p = np.where(gentle, p, np.clip(p * np.clip(NEED_RATIO / r, 0.25, 4.0), P_MIN, p_max))
        for _ in range(40):
            r = ratio(p)
            done = gentle | (np.abs(r - NEED_RATIO) < NEED_TOLERANCE)
            done |= (p >= p_max) & (r < NEED_RATIO)
            if done.all():
                break
            dp = p - prev_p
            slope = (r - prev_r) / np.where(dp != 0, dp, np.nan)
            secant = np.isfinite(slope) & (slope > 0)
            step = np.where(
                secant,
                (NEED_RATIO - r) / np.where(secant, slope, 1.0),
                p * (np.clip(NEED_RATIO / r, 0.5, 2.0) - 1),
            )
            prev_p, prev_r = p.copy(), r.copy()
            new = np.clip(p + np.clip(step, -0.5 * p, p), P_MIN, p_max)
            p = np.where(done, p, new)
        out_of_reach = ~gentle & (r < NEED_RATIO - NEED_TOLERANCE)
        if not out_of_reach.any():
            break
        gentle |= out_of_reach
    p = np.where(gentle, amp_max, p)
    amp, omega = shape(p)
    tau = need(p)
    peak = tau.max(axis=0)
    out = []
    for i in range(n):
        lim = float(f"{peak[i] / NEED_RATIO:.4g}") if gentle[i] else float(limit[i])
        out.append(
            JointReference(
                offset=float(offset[i]),
                amplitude=float(amp[i]),
                omega=float(omega[i]),
                limit=lim,
                peak=float(peak[i]),
                beyond=float((tau[:, i] > lim).mean()),
                overridden=bool(gentle[i]),
            )
        )
    return out


def _fmt(values: list[float], digits: int = 5) -> str:
    return "[" + ", ".join(f"{round(v, digits):g}" for v in values) + "]"


def _scenario_text(
    name: str,
    source: str,
    key: str,
    m: mujoco.MjModel,
    motors: list[Motor],
    refs: list[JointReference],
) -> str:
    """scenario.toml for the converted arm, its measurement in the comments."""
    hinges = read_hinges(m)
    joints = list(hinges.joint_names)
    starts = []
    for i, j in enumerate(hinges.joint_ids):
        x0 = refs[i].offset  # the sine starts at its offset
        lo, hi = (float(v) for v in m.jnt_range[j]) if m.jnt_limited[j] else (-np.inf, np.inf)
        # Off towards the side with more room, by at most half of it (a narrow range).
        up, down = hi - x0, x0 - lo
        starts.append(
            x0 + min(START_OFFSET, up / 2) if up >= down else x0 - min(START_OFFSET, down / 2)
        )
    dt = float(m.opt.timestep)
    rows = "\n".join(
        f"#   {mt.joint:<20} {mt.limit:>8.4g} {r.limit:>9.4g} {r.amplitude:>6.3f} "
        f"{r.omega:>7.3f} {r.peak:>9.4g} {r.ratio:>7.3f} {100 * r.beyond:>7.1f}"
        for mt, r in zip(motors, refs, strict=True)
    )
    any_over = any(r.overridden for r in refs)
    umax = (
        f"umax = {_fmt([r.limit for r in refs], 4)}  # N m, the limits above; delete the line "
        "for the arm's own\n"
        if any_over
        else "# umax absent: the motors' ctrlrange (the servos' force limits), N m per joint.\n"
    )
    shown = json.dumps(source)[1:-1]  # a line break in the file name stays on the line
    return f"""\
# The arm converted by `arm-control init --from {shown}` (arm.xml beside this file),
# tracking a sine per joint around its {key}. Every per-joint number is a list in dof
# order: {", ".join(joints)}.
#
# As in the paper's single-joint case (peak need 1.08 x umax), the reference asks a little
# more than the motors give: each joint's amplitude, up to {AMPLITUDE_MAX:g} rad and what its
# range allows, then its frequency, up to {OMEGA_MAX:g} rad/s, was sized so that the arm's own
# inverse dynamics along the reference (mj_inverse, gravity, damping and armature included,
# contacts off) peak at about {NEED_RATIO:g} x the joint's limit. Where the arm's own limit
# ("own", the servo's force limit) is out of that reach, the joint keeps its gentlest
# sine ({AMPLITUDE_MAX:g} rad at its base frequency) and [plant] umax lowers its limit to
# that sine's peak need / {NEED_RATIO:g}. Measured on this arm at its timestep ({dt:g} s):
#
#   joint                 own N m limit N m  A rad w rad/s  peak N m  peak/limit beyond %
{rows}
name = {json.dumps(name)}

[plant]
kind = "mujoco"
model = "arm.xml"
{umax}
[initial]
theta = {_fmt(starts)}  # rad, each joint pi/20 off its reference's start (less in a narrow range)
omega = 0.0                # rad/s, every joint

[reference]
kind = "sine"              # x_d,i = offset_i + amplitude_i sin(omega_i t)
amplitude = {_fmt([r.amplitude for r in refs])}  # rad
omega = {_fmt([r.omega for r in refs])}  # rad/s
offset = {_fmt([r.offset for r in refs])}  # rad: the {key}, inside each joint's range

[run]
duration = {DURATION:g}            # s
# control_dt absent: the law runs at the arm's timestep, {dt:g} s.
seed = 0
"""
