"""The arm as any MJCF whose joints are 1 to 7 hinges, each driven by one motor, read from
the compiled model; for one hinge, also the constants of eq. (30)."""

from __future__ import annotations

import copy
import hashlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import mujoco
import numpy as np

from arm_control import checks, files
from arm_control.errors import ModelError
from arm_control.plant.hinges import quoted_name, read_hinges
from arm_control.plant.joints import per_joint
from arm_control.plant.params import ArmParams

#: The largest MJCF file (or included file) read: MuJoCo compiles a 50 MB file in 0.13 s,
#: so the limit is about memory, not time.
MAX_MJCF_BYTES = 256 << 20
#: The largest file an MJCF names (a mesh, texture, height field, skin), bytes: a binary
#: STL of a million triangles is 50 MB.
MAX_ASSET_BYTES = 64 << 20
#: Compiled models by the signature of their files, copied out (MujocoArm edits its copy).
_MODELS: dict[tuple[object, ...], mujoco.MjModel] = {}
_MODELS_KEPT = 8


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file, turning MuJoCo's errors into one-line ModelErrors.

    Each file (the main one and every include) must be a regular file of a sane size; a
    file set already compiled in this process, unchanged since, is copied, not parsed again.
    """
    p = Path(path)
    files.check_input(p, "MJCF file", MAX_MJCF_BYTES, ModelError)
    if not p.is_file():
        raise ModelError(f"{p}: MJCF file not found")
    included = mjcf_files(p)
    for f in included[1:]:
        files.check_input(f, "file an MJCF includes", MAX_MJCF_BYTES, ModelError)
    for f in asset_files(p):
        # Before anything is written: no output of the run may destroy the arm it reads.
        files.not_an_output(f, "file an MJCF names")
        # Before MuJoCo reads it, in C, where no signal reaches: a FIFO would hang the run
        # for good, a device or a huge mesh would be read until memory runs out.
        files.check_input(f, "file an MJCF names", MAX_ASSET_BYTES, ModelError)
    key = _signature(included)
    model = _MODELS.get(key)
    if model is None:
        try:
            model = mujoco.MjModel.from_xml_path(str(p))
        except ValueError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
            raise ModelError(f"{p}: cannot compile MJCF ({first})") from None
        if len(_MODELS) >= _MODELS_KEPT:
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = model
    return copy.copy(model)


#: Where an arm's saturation and timestep came from: the MJCF itself, or an override.
FROM_MJCF = "mjcf"
FROM_OVERRIDE = "scenario"

T = TypeVar("T")


class _SingleHinge(Generic[T]):
    """An attribute of the single-hinge arm (joint_id, dof, gear, ...), kept while code that
    reads it remains: on an arm of n > 1 hinges reading it is refused in one line, so that
    single-hinge code never silently drives joint 0 of a longer arm."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> T:
        if obj is None:
            return self  # type: ignore[return-value]
        n = obj.__dict__.get("n_joints", 1)
        if n != 1:
            raise ModelError(single_hinge_message(f"MujocoArm.{self.name}", obj.path, n))
        return obj.__dict__["_" + self.name]  # type: ignore[no-any-return]

    def __set__(self, obj: Any, value: T) -> None:
        obj.__dict__["_" + self.name] = value


def single_hinge_message(what: str, path: str | Path, n: int) -> str:
    """The one line that refuses an n-hinge arm to code that runs on a single hinge."""
    return f"{what} runs on a single-hinge arm; {Path(path).name} has n = {n} hinges"


class MujocoArm:
    """Any MJCF whose joints are n hinges (1 <= n <= 7), each driven by one motor.

    The joints may form any kinematic tree in 3D; gravity, damping, armature and friction
    loss are the MJCF's, simulated by MuJoCo. Joint i (in dof order) is driven by the motor
    `actuator_ids[i]`; `umax[i]` is its limit at the joint, N m: ctrlrange x gear (x the
    motor's gain), narrowed by a forcerange.

    For one hinge the arm is also the arm of eq. (30): `nominal` and `params` hold m, l,
    I, d and umax read from the compiled model (m the mass the hinge moves, l the distance
    from the hinge to its centre of mass, I the joint's inertia with its armature, d the
    damping). theta must then be measured from the horizontal: at qpos = 0 the centre of
    mass lies level with the hinge, so gravity's torque is -m g l cos(theta). For n > 1
    there are no such constants: reading `nominal`, `params` or the other single-hinge
    attributes (joint_id, qpos_adr, dof, actuator_id, gear, mjcf_umax) is refused in one
    line, and per-link mass scales (`set_link_mass_scales`) do the work of `set_params`.

    Units: `umax`, commands v and applied torques u are joint torques, N m. MuJoCo's
    `ctrl` is in actuator units, v / gear; the applied joint torque is `qfrc_actuator`.

    Args:
        path: the MJCF file.
        umax: the saturation at each joint, N m, overriding ctrlrange x gear: one number for
            every joint or one per joint (in dof order); None keeps the MJCF's.
        timestep: the physics timestep, s, overriding `<option timestep>`; None keeps it.

    Raises:
        ModelError: naming the joint or actuator that is not what the arm needs.
    """

    # The single-hinge attributes, refused on n > 1 hinges (see _SingleHinge).
    joint_id = _SingleHinge[int]()
    qpos_adr = _SingleHinge[int]()
    dof = _SingleHinge[int]()
    actuator_id = _SingleHinge[int]()
    gear = _SingleHinge[float]()
    mjcf_umax = _SingleHinge["float | None"]()
    #: The constants of eq. (30), of the model file's arm and of the simulated one.
    nominal = _SingleHinge[ArmParams]()
    params = _SingleHinge[ArmParams]()

    def __init__(
        self,
        path: str | Path,
        *,
        umax: float | Sequence[float] | np.ndarray | None = None,
        timestep: float | None = None,
    ):
        self.path = Path(path)
        self.model = load_model(self.path)
        m = self.model
        try:
            hinges = read_hinges(m)
        except ModelError as exc:
            raise ModelError(f"{self.path}: {exc}") from None
        n = hinges.n
        self.n_joints = n
        self.joint_ids = hinges.joint_ids
        self.joint_names = hinges.joint_names
        self.qpos_adrs = hinges.qpos_adrs
        self.dofs = hinges.dofs
        self.actuator_ids = hinges.actuator_ids
        #: Joint torque per unit of ctrl, N m: the gear times the motor's gain.
        self.gears = hinges.gears
        joints = [int(j) for j in hinges.joint_ids]
        motors = [int(a) for a in hinges.actuator_ids]
        for i, a in enumerate(motors):
            motor = quoted_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
            what = f"{self.path}: the gear of the motor {motor} of hinge '{self.joint_names[i]}'"
            checks.number(float(self.gears[i]), what, above=0, error=ModelError)
        overrides = _per_joint_umax(umax, self.path, self.joint_names)
        limits = [self._saturation(i, overrides[i]) for i in range(n)]
        #: The saturation at each joint, N m (n,).
        self.umax = np.array([u for u, _ in limits])
        #: The model file's own saturation at each joint, N m: ctrlrange x gear, narrowed by
        #: a forcerange (None: no symmetric ctrlrange), kept so that an override that differs
        #: from it can be pointed out.
        self.mjcf_umax_per_joint: tuple[float | None, ...] = tuple(f for _, f in limits)
        self.umax_source = FROM_MJCF if umax is None else FROM_OVERRIDE
        if timestep is None:
            self.timestep_source = FROM_MJCF
        else:
            checks.number(timestep, f"{self.path}: timestep", above=0, error=ModelError)
            m.opt.timestep = timestep
            self.timestep_source = FROM_OVERRIDE
        #: For joint i, the bodies it moves that the next joint down the tree does not:
        #: link i with whatever is welded to it. Together they are the moving bodies.
        self.link_bodies = _links(m, joints)
        #: The bodies the hinges move: a mass mismatch scales them.
        self.moving_bodies = tuple(sorted(b for link in self.link_bodies for b in link))
        #: The bodies a payload scales: the last link's (for one hinge, the moving bodies).
        self.payload_bodies = self.link_bodies[-1]
        #: The model file's masses and inertias, which per-link scales multiply.
        self.file_body_mass = m.body_mass.copy()
        self.file_body_inertia = m.body_inertia.copy()
        self.gain = "physical"
        self.data = mujoco.MjData(m)
        if n == 1:
            self.joint_id = joints[0]
            self.qpos_adr = int(self.qpos_adrs[0])
            self.dof = int(self.dofs[0])
            self.actuator_id = motors[0]
            self.gear = float(self.gears[0])
            self.mjcf_umax = self.mjcf_umax_per_joint[0]
            self.nominal = self._read_params(float(self.umax[0]))
            self.params = self.nominal
        self.reset()

    def _saturation(self, i: int, override: float | None) -> tuple[float, float | None]:
        """Joint i's saturation, N m, and the model file's own (None: it has none); an
        override is written into the motor's ctrlrange, +-umax / gear."""
        m, aid, gear = self.model, int(self.actuator_ids[i]), float(self.gears[i])
        motor = "the motor" if self.n_joints == 1 else f"the motor of hinge '{self.joint_names[i]}'"
        # A forcerange clamps the actuator's force (before the gear): honoured, as the
        # saturation when it is narrower than the ctrlrange, never silently dropped.
        force_umax = math.inf
        if m.actuator_forcelimited[aid]:
            flo, fhi = (float(v) for v in m.actuator_forcerange[aid])
            if not (np.isclose(flo, -fhi) and fhi > 0):
                raise ModelError(
                    f"{self.path}: {motor}'s forcerange must be symmetric around 0, "
                    f"got [{flo:g}, {fhi:g}]"
                )
            force_umax = fhi * abs(float(m.actuator_gear[aid, 0]))
        lo, hi = (float(v) for v in m.actuator_ctrlrange[aid])
        limited = bool(m.actuator_ctrllimited[aid])
        mjcf_umax = (
            min(hi * gear, force_umax)
            if limited and np.isclose(lo, -hi) and hi > 0
            else (force_umax if force_umax < math.inf else None)
        )
        if override is None:
            if not limited:
                if force_umax < math.inf:
                    return force_umax, mjcf_umax
                if lo != 0.0 or hi != 0.0:
                    raise ModelError(
                        f"{self.path}: {motor}'s ctrlrange [{lo:g}, {hi:g}] is not a range "
                        "(the lower end must be below the upper); write it as -umax umax"
                    )
                raise ModelError(
                    f"{self.path}: {motor} has no ctrlrange, so there is no saturation "
                    "umax; add ctrlrange to the motor or set [plant] umax"
                )
            if not np.isclose(lo, -hi) or hi <= 0:
                raise ModelError(
                    f"{self.path}: {motor}'s ctrlrange must be symmetric, got [{lo}, {hi}]"
                )
            return min(hi * gear, force_umax), mjcf_umax
        if override > force_umax * (1 + 1e-12):
            raise ModelError(
                f"{self.path}: [plant] umax {override:g} N m is more than {motor}'s "
                f"forcerange allows ({force_umax:g} N m at the joint); lower umax or "
                "widen the forcerange"
            )
        m.actuator_ctrllimited[aid] = 1
        m.actuator_ctrlrange[aid] = (-override / gear, override / gear)
        return override, mjcf_umax

    def _read_params(self, umax: float) -> ArmParams:
        m, d = self.model, mujoco.MjData(self.model)
        jid = self.joint_id
        body = m.jnt_bodyid[jid]
        mujoco.mj_forward(m, d)
        mass = float(m.body_subtreemass[body])
        if not mass > 0:  # NaN too
            raise ModelError(f"{self.path}: the bodies moved by the hinge have no mass")
        axis = d.xaxis[jid]
        anchor = d.xanchor[jid]
        com = d.subtree_com[body] - anchor
        arm = com - np.dot(com, axis) * axis  # lever arm, normal to the axis
        length = float(np.linalg.norm(arm))
        gvec = m.opt.gravity
        gravity = float(np.linalg.norm(gvec))
        if not (np.all(np.isfinite(axis)) and math.isfinite(length)):
            raise ModelError(f"{self.path}: the hinge axis or the arm's geometry is not finite")
        if length <= 0:
            raise ModelError(f"{self.path}: the centre of mass lies on the hinge axis (l = 0)")
        if not math.isfinite(gravity):
            raise ModelError(f"{self.path}: gravity is not finite")
        if gravity <= 0:
            raise ModelError(f"{self.path}: gravity is zero")
        if abs(np.dot(axis, gvec)) > 1e-9 * gravity:
            raise ModelError(f"{self.path}: the hinge axis is not horizontal")
        if abs(np.dot(arm, gvec)) > 1e-9 * gravity * length:
            raise ModelError(
                f"{self.path}: at qpos = 0 the centre of mass is not level with the hinge, "
                "so theta is not measured from the horizontal"
            )
        # The sign convention: positive theta must lift the centre of mass.
        lift = np.dot(np.cross(axis, arm), -gvec)
        if lift <= 0:
            raise ModelError(f"{self.path}: positive theta lowers the arm; flip the hinge axis")
        inertia = float(m.dof_M0[self.dof]) if hasattr(m, "dof_M0") else float(d.qM[0])
        try:
            return ArmParams(
                mass=mass,
                length=length,
                inertia=inertia,
                damping=float(m.dof_damping[self.dof]),
                gravity=gravity,
                umax=umax,
            )
        except ValueError as exc:  # a constant out of range (a NaN or a negative damping)
            raise ModelError(f"{self.path}: {exc}") from None

    @property
    def timestep(self) -> float:
        """The physics timestep, s."""
        return float(self.model.opt.timestep)

    def mass_ratio(self, params: ArmParams) -> float:
        """The factor that takes the simulated arm's masses to `params`' mass."""
        return params.mass / self.params.mass

    def set_params(self, params: ArmParams) -> None:
        """Make the single-hinge arm have `params`' mass, inertia and damping.

        Every moving body's mass and inertia are scaled by one ratio, which scales m, I
        and m g l together; derived constants follow through mj_setConst.
        """
        m = self.model
        scale_bodies(m.body_mass, m.body_inertia, self.moving_bodies, self.mass_ratio(params))
        m.dof_damping[self.dof] = params.damping
        # mj_setConst works at qpos0; a scratch MjData keeps the running state untouched.
        mujoco.mj_setConst(m, mujoco.MjData(m))
        self.params = params

    def set_link_mass_scales(self, scales: Sequence[float] | np.ndarray) -> None:
        """Make link i's mass and inertia `scales[i]` times the model file's, for every i.

        Each link is `link_bodies[i]`; derived constants (the armature-free joint inertias,
        the subtree masses) follow through mj_setConst. For one hinge `params` follows too.

        Raises:
            ValueError: scales is not n finite numbers > 0.
        """
        s = self.check_link_scales(scales)
        m = self.model
        m.body_mass[:] = self.file_body_mass
        m.body_inertia[:] = self.file_body_inertia
        scale_links(m.body_mass, m.body_inertia, self.link_bodies, s)
        mujoco.mj_setConst(m, mujoco.MjData(m))
        if self.n_joints == 1:
            self.params = self._read_params(float(self.umax[0]))

    def check_link_scales(self, scales: Sequence[float] | np.ndarray) -> np.ndarray:
        """`scales` as an (n,) array of finite numbers > 0, or a one-line ValueError."""
        s = np.asarray(scales, dtype=np.float64)
        if s.shape != (self.n_joints,):
            raise ValueError(
                f"link mass scales must be {self.n_joints} numbers (one per link of "
                f"{self.path.name}), got shape {s.shape}"
            )
        return checks.numbers(s, "link mass scale", above=0)

    def reset(self, q: Any = 0.0, qd: Any = 0.0) -> None:
        """Zero the data, set the joint angles q (rad) and velocities qd (rad/s), each one
        number for every joint or (n,), and compute everything at them (qacc included)."""
        n = self.n_joints
        qa, qda = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        for name, a in (("q", qa), ("qd", qda)):
            if a.shape not in ((), (n,)):
                raise ValueError(f"reset: {name} must be a number or {n} numbers, got {a.shape}")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adrs] = qa
        self.data.qvel[self.dofs] = qda
        mujoco.mj_forward(self.model, self.data)


def _per_joint_umax(
    umax: float | Sequence[float] | np.ndarray | None, path: Path, joints: tuple[str, ...]
) -> list[float | None]:
    """An umax override as one value per joint (None: the MJCF's); refused in one line when
    it is not one number or n finite numbers > 0."""
    n = len(joints)
    if umax is None:
        return [None] * n
    checks.numbers(umax, f"{path}: umax", above=0, error=ModelError)
    try:
        a = per_joint(umax, n, "[plant] umax", joints)
    except ValueError as exc:
        raise ModelError(f"{path}: {exc}") from None
    return [float(v) for v in a]


def _links(m: mujoco.MjModel, joints: list[int]) -> tuple[tuple[int, ...], ...]:
    """For each joint (in the order given), the bodies it moves that no joint further down
    the tree moves.

    A body belongs to the last joint on the nearest body, itself or an ancestor, that has a
    joint: welded bodies join their parent's link, and of two hinges on one body the first's
    link is empty (it moves nothing the second does not).
    """
    owner: dict[int, int] = {}
    for b in range(1, m.nbody):
        a = b
        while a > 0 and m.body_jntnum[a] == 0:
            a = int(m.body_parentid[a])
        if a > 0:
            owner[b] = int(m.body_jntadr[a] + m.body_jntnum[a] - 1)
    return tuple(tuple(b for b in sorted(owner) if owner[b] == j) for j in joints)


def scale_bodies(
    body_mass: np.ndarray, body_inertia: np.ndarray, bodies: tuple[int, ...], ratio: object
) -> None:
    """Scale the masses and inertias of `bodies` by `ratio`, in place.

    For one model, arrays (nbody,) and (nbody, 3) with a float ratio; for a batch, the
    expanded (B, nbody) and (B, nbody, 3) with a (B,) ratio. One arithmetic for both, so
    that a batch's arm b is bit for bit the single arm of the same ratio.
    """
    r = np.asarray(ratio, dtype=np.float64)
    for b in bodies:
        body_mass[..., b] *= r
        body_inertia[..., b, :] *= r[..., None]


def scale_links(
    body_mass: np.ndarray,
    body_inertia: np.ndarray,
    link_bodies: tuple[tuple[int, ...], ...],
    scales: object,
) -> None:
    """Scale each link's bodies by its own factor, in place: `scales` (n,) for one model
    ((nbody,) and (nbody, 3) arrays), (B, n) for a batch's expanded (B, nbody) and
    (B, nbody, 3); link i by scales[..., i], with `scale_bodies`' arithmetic."""
    s = np.asarray(scales, dtype=np.float64)
    for i, bodies in enumerate(link_bodies):
        scale_bodies(body_mass, body_inertia, bodies, s[..., i])


def _stat_key(p: Path) -> tuple[int, ...] | None:
    """What changes when a file is edited or replaced: device, inode, size, mtime."""
    try:
        st = p.stat()
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _signature(paths: list[Path]) -> tuple[object, ...]:
    """The files and their stat keys: equal as long as none was edited."""
    return tuple((str(f), _stat_key(f)) for f in paths)


#: mjcf_files' answers by main file, with the signature they were read at.
_FILES: dict[Path, tuple[tuple[object, ...], list[Path]]] = {}
#: mjcf_sha256's answers by signature.
_SHAS: dict[tuple[object, ...], str] = {}


def mjcf_files(path: str | Path) -> list[Path]:
    """The MJCF file and the files it `<include>`s, recursively, in reading order.

    Included paths are resolved against the main file's folder, as MuJoCo does. Each file
    is parsed once per process while it is unchanged (the answer is kept with the files'
    stat keys); a file that is not regular (a FIFO would block) is listed, not read.
    """
    main = Path(path).resolve()
    kept = _FILES.get(main)
    if kept is not None and _signature(kept[1]) == kept[0] and kept[0] in _ASSETS:
        return list(kept[1])
    seen: list[Path] = []
    roots: list[ET.Element] = []

    def visit(p: Path) -> None:
        if p in seen:
            return
        seen.append(p)
        if not p.is_file() or p.stat().st_size > MAX_MJCF_BYTES:
            return
        try:
            # The whole text in one call: expat (before 2.6) fed in chunks, as ET.parse
            # does, rescans a large token (a 50 MB comment) at every chunk, which took
            # 27 s for that file where this takes 0.3 s.
            root = ET.fromstring(p.read_bytes())
        except (ET.ParseError, OSError):
            return
        roots.append(root)
        for inc in root.iter("include"):
            name = inc.get("file")
            if name:
                visit((main.parent / name).resolve())

    visit(main)
    signature = _signature(seen)
    _FILES[main] = (signature, seen)
    # The asset files too, from the same parse (`asset_files`).
    _ASSETS[signature] = _assets_of(main, roots)
    return list(seen)


#: asset_files' answers by the signature of the MJCF's files (found by mjcf_files' parse).
_ASSETS: dict[tuple[object, ...], list[Path]] = {}
#: The attributes of MJCF asset elements that name a file, by element.
ASSET_FILES = {
    "mesh": ("file",),
    "texture": ("file", "fileright", "fileleft", "fileup", "filedown", "filefront",
                "fileback"),
    "hfield": ("file",),
    "skin": ("file",),
    "model": ("file",),
}  # fmt: skip
#: The compiler attribute that roots each element's files ("assetdir" roots them all).
ASSET_DIRS = {"mesh": "meshdir", "skin": "meshdir", "hfield": "meshdir", "texture": "texturedir"}


def asset_files(path: str | Path) -> list[Path]:
    """The files an MJCF's assets name (meshes, textures, height fields, skins, models),
    in any of its files, resolved as MuJoCo resolves them: against the main file's folder,
    under the compiler's meshdir, texturedir or assetdir. Read in `mjcf_files`' one parse
    of each file; a file that cannot be parsed names none (the compile says why).
    """
    included = mjcf_files(path)
    return list(_ASSETS[_signature(included)])


def _assets_of(main: Path, roots: list[ET.Element]) -> list[Path]:
    """The asset files the parsed MJCF files `roots` name (see `asset_files`)."""
    dirs: dict[str, str] = {}
    for root in roots:
        for comp in root.iter("compiler"):
            for attr in ("assetdir", "meshdir", "texturedir"):
                value = comp.get(attr)
                if value is not None:
                    dirs[attr] = value
    out: list[Path] = []
    for root in roots:
        for tag, attrs in ASSET_FILES.items():
            sub = ASSET_DIRS.get(tag)
            folder = dirs.get(sub, dirs.get("assetdir", "")) if sub else ""
            for el in root.iter(tag):
                for attr in attrs:
                    name = el.get(attr)
                    p = (main.parent / folder / name).resolve() if name else None
                    if p is not None and p not in out:
                        out.append(p)
    return out


def mjcf_sha256(path: str | Path) -> str:
    """sha256 of an MJCF file and its includes: each file's name (relative to the main
    file's folder) and contents, in reading order. Computed once while they are unchanged."""
    paths = mjcf_files(path)
    key = _signature(paths)
    if key in _SHAS:
        return _SHAS[key]
    base = paths[0].parent
    h = hashlib.sha256()
    for f in paths:
        try:
            rel = f.relative_to(base).as_posix()
        except ValueError:
            rel = f.as_posix()
        h.update(rel.encode() + b"\0")
        h.update(f.read_bytes() if f.is_file() else b"<missing>")
        h.update(b"\0")
    _SHAS[key] = h.hexdigest()
    return _SHAS[key]


def mjcf_signature(path: str | Path) -> tuple[object, ...]:
    """A cheap key of an MJCF's files as they are now (stat only, no read): equal while
    none of them was edited, for caches that would otherwise hash the files every time."""
    return _signature(mjcf_files(path))
