"""An MJCF arm as the recording and the video draw it: its hinges, its geoms, how MuJoCo's
kinematics move each body, and the reach that a camera must frame. Any number of hinges."""

from __future__ import annotations

import functools
import os
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from arm_control.errors import ModelError
from arm_control.plant.hinges import hinge_ids

# Geom types drawn; planes, height fields and SDFs are left out.
SHAPES = {
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
HIDDEN_GROUP = 3  # MuJoCo's viewer hides geom groups 3 and up (collision geometry, by habit)
PARALLEL_ATOL = 1e-9  # hinge axes whose unit vectors differ by less are parallel: a planar arm


def hinges(model: mujoco.MjModel) -> np.ndarray:
    """The ids of the model's joints, all hinges, in dof order (the trace's joint order).

    Raises:
        ModelError: the model has no joint, or a joint that is not a hinge (named).
    """
    return np.array(hinge_ids(model, "the drawing poses hinges only"), dtype=np.int64)


def joint_columns(a: npt.ArrayLike, n: int) -> np.ndarray:
    """A per-tick quantity as (ticks, joints): a (T,) channel of one hinge is (T, 1), a
    (T, n) one stays, and an empty one is (0, n)."""
    x = np.asarray(a, dtype=np.float64)
    x = x.reshape(-1) if x.ndim == 0 else x
    if x.size == 0:
        return np.zeros((len(x), n))
    return x.reshape(len(x), -1)


def per_joint(value: npt.ArrayLike, n: int) -> np.ndarray:
    """A per-joint number as (n,): one number for every joint, or n of them (umax, ...)."""
    return np.broadcast_to(np.asarray(value, dtype=np.float64).reshape(-1), (n,))


def _quat_xyzw(wxyz: npt.ArrayLike) -> np.ndarray:
    q = np.asarray(wxyz, dtype=np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of quaternions (w, x, y, z), broadcast over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_matrix(xyzw: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices of unit quaternions (x, y, z, w), shape (..., 3, 3)."""
    x, y, z, w = np.moveaxis(np.asarray(xyzw, dtype=np.float64), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


@dataclass(frozen=True, eq=False)
class Shape:
    """One MJCF geom as it is drawn, at qpos = 0.

    Attributes:
        name: the geom's name ("geom<id>" where it has none), fit for an entity path.
        geom: its id in the model.
        body: the id of its body.
        kind: "capsule", "cylinder", "box", "sphere", "ellipsoid" or "mesh".
        pos: its centre relative to the pivot, in world axes (m), shape (3,).
        quat: its orientation in the world, (x, y, z, w), shape (4,).
        size: MuJoCo's geom_size (m): radius and half-length of a capsule or cylinder
            (along its local z), half-sizes of a box or an ellipsoid, radius of a sphere.
        rgba: its colour, 0-255.
        vertices: a mesh's vertices in the geom's frame (m), shape (v, 3); else (0, 3).
        faces: a mesh's triangles, indices into vertices, shape (f, 3); else (0, 3).
    """

    name: str
    geom: int
    body: int
    kind: str
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray
    rgba: tuple[int, int, int, int]
    vertices: np.ndarray
    faces: np.ndarray

    @property
    def frame(self) -> np.ndarray:
        """Its rotation matrix: its local axes as columns, in world axes, shape (3, 3)."""
        return quat_matrix(self.quat)

    def extent(self, center: np.ndarray, project: np.ndarray) -> float:
        """The largest |project (x - center)| over its points x (m).

        Exact for spheres, boxes, meshes and capsules or cylinders normal to the projection's
        null space (e.g. a planar arm's hinge axis); otherwise an upper bound.
        """
        frame = self.frame
        if self.kind == "box":
            signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            points, pad = self.pos + (signs * self.size) @ frame.T, 0.0
        elif self.kind in ("capsule", "cylinder"):
            half = self.size[1] * frame[:, 2]
            points, pad = np.stack([self.pos - half, self.pos + half]), float(self.size[0])
        elif self.kind == "sphere":
            points, pad = self.pos[None, :], float(self.size[0])
        elif self.kind == "mesh":
            points, pad = self.pos + self.vertices @ frame.T, 0.0
        else:
            points, pad = self.pos[None, :], float(np.max(self.size))
        return float(np.max(np.linalg.norm((points - center) @ project.T, axis=1))) + pad


@dataclass(frozen=True, eq=False)
class Arm:
    """An MJCF arm as it is drawn: its hinges, its shapes, and the reach of its motion.

    Everything is read at qpos = 0 and placed relative to the pivot, in world axes. A body
    moves by the rigid motion that takes it from its pose at qpos = 0 to its pose at the
    joint angles (`motions`), as MuJoCo's kinematics place it.

    Attributes:
        model: the compiled model.
        joints: the hinges' names in dof order, the order of a trace's joint columns.
        qpos_adrs: the hinges' qpos addresses, shape (n,).
        pivot: the first hinge's anchor in the world (m), shape (3,).
        axis: the first hinge's axis in the world, a unit vector, shape (3,).
        up: the unit vector against gravity (world +z without gravity), made normal to
            `axis` for a planar arm, shape (3,).
        planar: every hinge axis is parallel to `axis`: the arm moves in planes normal to it.
        bodies: the ids of the bodies some hinge moves, in model order.
        body_names: their names, fit for entity paths (unique).
        moving: the geoms of those bodies.
        fixed: the geoms of the other bodies, the world body's (floor, walls) excepted.
        reach: the radius about the pivot that holds every moving point at any angle (m),
            measured normal to `axis` for a planar arm (the swing's circle), in 3D
            otherwise (a sphere).
    """

    model: mujoco.MjModel
    joints: tuple[str, ...]
    qpos_adrs: np.ndarray
    pivot: np.ndarray
    axis: np.ndarray
    up: np.ndarray
    planar: bool
    bodies: tuple[int, ...]
    body_names: tuple[str, ...]
    moving: tuple[Shape, ...]
    fixed: tuple[Shape, ...]
    reach: float
    _rest_xpos: np.ndarray  # (nbody, 3), world, qpos = 0
    _rest_xquat: np.ndarray  # (nbody, 4), (w, x, y, z), qpos = 0

    @property
    def n_joints(self) -> int:
        """The number of hinges."""
        return len(self.joints)

    @property
    def project(self) -> np.ndarray:
        """The projection `reach` is measured with: normal to `axis` if planar, else I."""
        eye = np.eye(3)
        return eye - np.outer(self.axis, self.axis) if self.planar else eye

    def angles(self, q: npt.ArrayLike, what: str = "joint angles") -> np.ndarray:
        """Joint angles as (m, n): a trace's (m,) channel for one hinge, or (m, n).

        Raises:
            ModelError: the columns are not one per hinge.
        """
        a = joint_columns(q, self.n_joints)
        if a.shape[1] != self.n_joints:
            raise ModelError(
                f"{what}: {a.shape[1]} columns, the model has {self.n_joints} hinges "
                f"({', '.join(self.joints)})"
            )
        return a

    def motions(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The rigid motion of each moving body at each row of joint angles.

        A point x of body b, drawn at its qpos = 0 place x0 (relative to the pivot, world
        axes), is at t[k, b] + R[k, b] x0 at row k, with R the rotation of quat[k, b]:
        R = R_b(q) R_b(0)^T and t = (x_b(q) - pivot) - R (x_b(0) - pivot), from MuJoCo's
        body poses x_b, R_b of `mj_kinematics` with qpos set to the row.

        Args:
            q: joint angles (rad), shape (m, n), or (m,) for one hinge.

        Returns:
            (translations (m, len(bodies), 3) in m, quaternions (x, y, z, w) of the
            same leading shape).
        """
        rows = self.angles(q)
        model = self.model
        data = mujoco.MjData(model)
        ids = list(self.bodies)
        # Every body's pose at each row, copied whole (one contiguous copy a row, a
        # fraction of the cost of picking the moving bodies there), picked once after.
        all_xpos = np.empty((len(rows), model.nbody, 3))
        all_xquat = np.empty((len(rows), model.nbody, 4))
        qpos, body_xpos, body_xquat = data.qpos, data.xpos, data.xquat
        adrs = self.qpos_adrs
        kinematics = mujoco.mj_kinematics
        for k, row in enumerate(rows):
            qpos[adrs] = row
            kinematics(model, data)
            all_xpos[k] = body_xpos
            all_xquat[k] = body_xquat
        xpos, xquat = all_xpos[:, ids], all_xquat[:, ids]
        rest = self._rest_xquat[ids]
        # q(row) * conj(q(0)): mj_kinematics composes each hinge's quaternion from
        # cos(angle / 2), so for one hinge this is its rotation with the angle's own sign.
        rel = _quat_mul(xquat, rest * np.array([1.0, -1.0, -1.0, -1.0]))
        quat = _quat_xyzw(rel)
        rot = quat_matrix(quat)
        x0 = self._rest_xpos[ids] - self.pivot
        trans = (xpos - self.pivot) - np.einsum("kbij,bj->kbi", rot, x0)
        return trans, quat

    def geom_poses(
        self, shapes: tuple[Shape, ...], trans: np.ndarray, quat: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World centres (m) and rotation matrices of shapes moved by `motions` output.

        Returns:
            (centres (m, len(shapes), 3), matrices (m, len(shapes), 3, 3)), in the world.
        """
        index = {b: i for i, b in enumerate(self.bodies)}
        cols = [index[s.body] for s in shapes]
        rot = quat_matrix(quat[:, cols])
        pos = np.stack([s.pos for s in shapes])
        frames = np.stack([s.frame for s in shapes])
        centres = self.pivot + trans[:, cols] + np.einsum("kgij,gj->kgi", rot, pos)
        return centres, np.einsum("kgij,gjl->kgil", rot, frames)


def _rgba(model: mujoco.MjModel, g: int) -> tuple[int, int, int, int]:
    rgba = model.geom_rgba[g]
    mat = int(model.geom_matid[g])
    # A geom with a material and MuJoCo's default rgba takes the material's colour.
    if mat >= 0 and np.allclose(rgba, (0.5, 0.5, 0.5, 1.0)):
        rgba = model.mat_rgba[mat]
    r, gr, b, a = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba)
    return r, gr, b, a


def entity_name(name: str) -> str:
    """A name made fit for one part of a rerun entity path."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "_"


def _shapes(
    model: mujoco.MjModel, data: mujoco.MjData, bodies: set[int], pivot: np.ndarray
) -> tuple[Shape, ...]:
    out = []
    for g in range(model.ngeom):
        kind = SHAPES.get(int(model.geom_type[g]))
        if kind is None or int(model.geom_bodyid[g]) not in bodies:
            continue
        if model.geom_group[g] >= HIDDEN_GROUP or model.geom_rgba[g][3] == 0:
            continue
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
        vertices, faces = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
        if kind == "mesh":
            m = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
            f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
            vertices = model.mesh_vert[v0 : v0 + nv].astype(np.float64)
            faces = model.mesh_face[f0 : f0 + nf].astype(np.int64)
        out.append(
            Shape(
                name=entity_name(
                    mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
                ),
                geom=g,
                body=int(model.geom_bodyid[g]),
                kind=kind,
                pos=data.geom_xpos[g] - pivot,
                quat=_quat_xyzw(quat),
                size=model.geom_size[g].copy(),
                rgba=_rgba(model, g),
                vertices=vertices,
                faces=faces,
            )
        )
    return tuple(out)


def _chain(model: mujoco.MjModel, body: int) -> list[int]:
    """The hinges that move `body`, the nearest first (a body's later joints act last)."""
    out: list[int] = []
    b = body
    while b > 0:
        start, count = int(model.body_jntadr[b]), int(model.body_jntnum[b])
        out += list(range(start + count - 1, start - 1, -1)) if count else []
        b = int(model.body_parentid[b])
    return out


def _reach(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    shapes: tuple[Shape, ...],
    pivot: np.ndarray,
    project: np.ndarray,
) -> float:
    """A radius about the pivot (after `project`) that holds every moving point at any angle.

    A point p moved by hinges j1 (nearest), ..., jm (the root of its chain) keeps its
    distance from j1's anchor, each anchor its distance from the next one's, and, for a
    planar arm, these distances normal to the common axis: the triangle inequality bounds
    |P(p - pivot)| by their sum. For one hinge this is the swing's radius itself.
    """
    anchors = data.xanchor - pivot
    best = 0.0
    for s in shapes:
        chain = _chain(model, s.body)
        if not chain:
            continue
        links = sum(
            float(np.linalg.norm(project @ (anchors[a] - anchors[b])))
            for a, b in zip(chain, chain[1:], strict=False)
        )
        root = float(np.linalg.norm(project @ anchors[chain[-1]]))
        best = max(best, s.extent(anchors[chain[0]], project) + links + root)
    if best <= 0.0:
        # Nothing drawn moves (a model of unsupported geoms): the bodies' origins.
        for b in range(1, model.nbody):
            if _chain(model, b):
                best = max(best, float(np.linalg.norm(project @ (data.xpos[b] - pivot))))
    return best if best > 0.0 else 1.0


@functools.lru_cache(maxsize=16)
def _arm(path: str, digest: str) -> Arm:
    from arm_control.plant.mujoco_arm import load_model

    return arm_of_model(load_model(Path(path)))


def arm_of_model(model: mujoco.MjModel) -> Arm:
    """The drawing of a compiled model (see `Arm`).

    Raises:
        ModelError: the model has no joint, or a joint that is not a hinge.
    """
    ids = hinges(model)
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(model, data)
    j0 = int(ids[0])
    pivot = data.xanchor[j0].copy()
    axes = data.xaxis[ids] / np.linalg.norm(data.xaxis[ids], axis=1, keepdims=True)
    axis = axes[0]
    planar = bool(np.all(np.abs(axes @ axis) >= 1.0 - PARALLEL_ATOL))
    gravity = np.asarray(model.opt.gravity, dtype=np.float64)
    up = -gravity if np.linalg.norm(gravity) > 0 else np.array([0.0, 0.0, 1.0])
    if planar:
        up = up - (up @ axis) * axis
        if np.linalg.norm(up) < 1e-9:  # a horizontal swing: any direction in its plane
            up = np.cross(axis, np.eye(3)[int(np.argmin(np.abs(axis)))])
    up = up / np.linalg.norm(up)
    moving_set = {b for b in range(1, model.nbody) if _chain(model, b)}
    bodies = tuple(sorted(moving_set))
    names: list[str] = []
    for b in bodies:
        name = entity_name(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}")
        names.append(name if name not in names else f"{name}_{b}")
    moving = _shapes(model, data, moving_set, pivot)
    fixed = _shapes(model, data, set(range(1, model.nbody)) - moving_set, pivot)
    eye3 = np.eye(3)
    project = eye3 - np.outer(axis, axis) if planar else eye3
    return Arm(
        model=model,
        joints=tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(j)) or f"joint{int(j)}"
            for j in ids
        ),
        qpos_adrs=model.jnt_qposadr[ids].astype(np.int64),
        pivot=pivot,
        axis=axis,
        up=up,
        planar=planar,
        bodies=bodies,
        body_names=tuple(names),
        moving=moving,
        fixed=fixed,
        reach=_reach(model, data, moving, pivot, project),
        _rest_xpos=data.xpos.copy(),
        _rest_xquat=data.xquat.copy(),
    )


def arm(path: str | os.PathLike[str]) -> Arm:
    """The drawing of an MJCF file (compiled once per file content).

    Raises:
        ModelError: the file is missing or broken, or its joints are not hinges.
    """
    from arm_control.plant.mujoco_arm import mjcf_sha256

    p = Path(path)
    return _arm(str(p), mjcf_sha256(p) if p.is_file() else "missing")
