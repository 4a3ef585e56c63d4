"""The rigid-body dynamics of any hinge tree, as casadi expressions read from a compiled MjModel.

The arm is whatever the MJCF says: a kinematic tree of bodies, each moved by zero or more
hinges, every hinge driven by one motor. `hinge_tree` reads the numbers the dynamics need
from the compiled model (and refuses, naming the joint or actuator, what they do not model);
the functions below write, over casadi symbols (SX or MX) or numbers (DM):

    M(q) a + b(q, v) = tau - D v                          (forward dynamics)
    (M(q) + h D) a = tau - b(q, v) - D v,  v' = v + h a,  q' = q + h v'   (one Euler step)

with M the joint-space inertia (composite rigid bodies, plus the armature on its diagonal),
b the bias forces (recursive Newton-Euler: Coriolis, centrifugal and gravity, MuJoCo's
`qfrc_bias`), D = diag(dof_damping) and tau the joint torques. The step is MuJoCo's
`mj_Euler` exactly: it solves with M + h D, implicit in the joint damping, unless the model
disables `eulerdamp`, and then integrates the velocity before the position.

Spatial vectors are 6-vectors in world coordinates at the world origin, angular part first
(Featherstone's absolute coordinates): a motion (omega, v_O), a force (n_O, f). So no
frame is transformed on the way down or up the tree; each hinge's motion axis is
S = (a, r x a) for its world axis a through its world anchor r.

The dynamics hold while no constraint acts: joint limits (a limited hinge past its range
meets MuJoCo's limit constraint), contacts, friction loss and equality constraints are not
modelled, and models that have the last three are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import mujoco
import numpy as np

from arm_control import checks
from arm_control.errors import ModelError
from arm_control.plant import contacts
from arm_control.plant.hinges import plain_name, read_hinges

#: A casadi expression: SX or MX symbols, or DM numbers (casadi's own typing mixes them badly).
Expr = Any


@dataclass(frozen=True)
class HingeTree:
    """The numbers of a hinge tree that the dynamics need, read once from a compiled model.

    Bodies are the model's, world excluded (body k here is MuJoCo body k + 1); dofs are the
    model's dofs, one per hinge, in MuJoCo's order, which lists a parent's before its child's.

    Attributes:
        joints: the hinge names, in dof order.
        actuators: the name of the motor on each hinge, in dof order.
        parent: each body's parent body, -1 for the world.
        body_dofs: the dofs of each body, in the order MuJoCo applies them.
        body_pos: (nbody, 3) each body's frame origin in its parent's frame, m.
        body_rot: (nbody, 3, 3) each body's frame orientation in its parent's frame.
        com: (nbody, 3) each body's centre of mass in its own frame, m.
        inertia_rot: (nbody, 3, 3) the principal axes of inertia in the body's frame.
        inertia: (nbody, 3) the principal moments about the centre of mass, kg m^2.
        mass: (nbody,) kg.
        axis: (n, 3) each hinge's unit axis in its body's frame.
        anchor: (n, 3) a point of each hinge's axis in its body's frame, m.
        qpos0: (n,) the angle at which each hinge leaves its body where the MJCF put it, rad.
        damping: (n,) joint damping, N m s/rad.
        armature: (n,) rotor inertia added to the mass matrix's diagonal, kg m^2.
        gravity: (3,) m/s^2, zero if the model disables gravity.
        timestep: the physics timestep h, s.
        implicit_damping: whether the Euler step solves with M + h D (MuJoCo's eulerdamp).
        torque_per_ctrl: (n,) joint torque per unit of the motor's ctrl (gear x gain), N m.
        tau_min, tau_max: (n,) the joint torque each motor can apply, N m (ctrlrange x gear
            x gain, narrowed by the motor's forcerange and the joint's actuatorfrcrange).
    """

    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    parent: tuple[int, ...]
    body_dofs: tuple[tuple[int, ...], ...]
    body_pos: np.ndarray
    body_rot: np.ndarray
    com: np.ndarray
    inertia_rot: np.ndarray
    inertia: np.ndarray
    mass: np.ndarray
    axis: np.ndarray
    anchor: np.ndarray
    qpos0: np.ndarray
    damping: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    timestep: float
    implicit_damping: bool
    torque_per_ctrl: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray

    @property
    def n(self) -> int:
        """The number of hinges."""
        return len(self.joints)


def _quat_to_rot(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def _refuse_what_is_not_modelled(model: mujoco.MjModel) -> None:
    """Raise ModelError for the first feature of the model that the dynamics leave out."""
    joint = mujoco.mjtObj.mjOBJ_JOINT
    for j in range(model.njnt):
        if model.jnt_stiffness[j] != 0 or np.any(model.jnt_stiffnesspoly[j] != 0):
            raise ModelError(
                f"joint {plain_name(model, joint, j)!r} has a spring (stiffness), "
                "which the rigid-body dynamics do not model"
            )
    for d in range(model.nv):
        name = plain_name(model, joint, int(model.dof_jntid[d]))
        if model.dof_frictionloss[d] != 0:
            raise ModelError(
                f"joint {name!r} has frictionloss, a constraint that the "
                "rigid-body dynamics do not model"
            )
        if np.any(model.dof_dampingpoly[d] != 0):
            raise ModelError(
                f"joint {name!r} has nonlinear damping (dampingpoly), "
                "which the rigid-body dynamics do not model"
            )
    for b in range(1, model.nbody):
        if model.body_gravcomp[b] != 0:
            raise ModelError(
                f"body {plain_name(model, mujoco.mjtObj.mjOBJ_BODY, b)!r} has "
                "gravcomp, which the rigid-body dynamics do not model"
            )
    others = [
        ("tendons", model.ntendon),
        ("equality constraints", model.neq),
        ("flexes", model.nflex),
    ]
    for what, count in others:
        if count:
            raise ModelError(f"the model has {what}, which the rigid-body dynamics do not model")
    if model.opt.density != 0 or model.opt.viscosity != 0:
        raise ModelError(
            "the model has a fluid (density or viscosity), which the rigid-body "
            "dynamics do not model"
        )
    touch = contacts.colliding(model)
    if touch:
        raise ModelError(
            f"{touch.message()}: the rigid-body dynamics of the limit and the MPC have no contacts"
        )


def hinge_tree(model: mujoco.MjModel) -> HingeTree:
    """Read the hinge tree of a compiled model.

    Args:
        model: a compiled MjModel whose joints are all hinges, each driven by exactly one
            motor (an actuator on the joint with a fixed gain, no bias and no dynamics).

    Returns:
        The tree, its inertias, damping, armature, gravity, timestep and torque limits.

    Raises:
        ModelError: one line naming the joint, actuator or feature that is not a
            motor-driven hinge tree without constraints.
    """
    hinges = read_hinges(model)
    _refuse_what_is_not_modelled(model)
    act_obj = mujoco.mjtObj.mjOBJ_ACTUATOR
    for a in range(model.nu):
        if model.actuator_damping[a] != 0 or model.actuator_armature[a] != 0:
            raise ModelError(
                f"actuator {plain_name(model, act_obj, a)!r} has damping or armature of its own, "
                "which the rigid-body dynamics do not model; put them on the joint"
            )

    n = hinges.n
    dof_joint = [int(j) for j in hinges.joint_ids]
    acts = [int(a) for a in hinges.actuator_ids]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for d, a in enumerate(acts):
        force_lo, force_hi = -np.inf, np.inf
        if model.actuator_ctrllimited[a]:
            c = model.actuator_ctrlrange[a] * model.actuator_gainprm[a, 0]
            force_lo, force_hi = min(c), max(c)
        if model.actuator_forcelimited[a]:
            force_lo = max(force_lo, model.actuator_forcerange[a, 0])
            force_hi = min(force_hi, model.actuator_forcerange[a, 1])
        t = np.array([force_lo, force_hi]) * model.actuator_gear[a, 0]
        lo[d], hi[d] = np.nanmin(t), np.nanmax(t)
        j = dof_joint[d]
        if model.jnt_actfrclimited[j]:
            lo[d] = max(lo[d], model.jnt_actfrcrange[j, 0])
            hi[d] = min(hi[d], model.jnt_actfrcrange[j, 1])

    nbody = model.nbody - 1
    body_dofs: list[list[int]] = [[] for _ in range(nbody)]
    for d, j in enumerate(dof_joint):
        body_dofs[int(model.jnt_bodyid[j]) - 1].append(d)
    flags = model.opt.disableflags
    no_gravity = flags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    no_damper = flags & mujoco.mjtDisableBit.mjDSBL_DAMPER
    if flags & mujoco.mjtDisableBit.mjDSBL_ACTUATION:
        raise ModelError("the model disables actuation; the motors would apply no torque")
    return HingeTree(
        joints=hinges.joint_names,
        actuators=hinges.actuator_names,
        parent=tuple(int(model.body_parentid[b]) - 1 for b in range(1, model.nbody)),
        body_dofs=tuple(tuple(ds) for ds in body_dofs),
        body_pos=np.array(model.body_pos[1:], dtype=float),
        body_rot=np.array([_quat_to_rot(q) for q in model.body_quat[1:]]).reshape(nbody, 3, 3),
        com=np.array(model.body_ipos[1:], dtype=float),
        inertia_rot=np.array([_quat_to_rot(q) for q in model.body_iquat[1:]]).reshape(nbody, 3, 3),
        inertia=np.array(model.body_inertia[1:], dtype=float),
        mass=np.array(model.body_mass[1:], dtype=float),
        axis=np.array([model.jnt_axis[j] for j in dof_joint], dtype=float),
        anchor=np.array([model.jnt_pos[j] for j in dof_joint], dtype=float),
        qpos0=np.array([model.qpos0[model.jnt_qposadr[j]] for j in dof_joint], dtype=float),
        damping=np.zeros(n) if no_damper else np.array(model.dof_damping, dtype=float),
        armature=np.array(model.dof_armature, dtype=float),
        gravity=np.zeros(3) if no_gravity else np.array(model.opt.gravity, dtype=float),
        timestep=float(model.opt.timestep),
        implicit_damping=not flags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP,
        torque_per_ctrl=hinges.gears,
        tau_min=lo,
        tau_max=hi,
    )


def _skew(w: Expr) -> Expr:
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0)
    )


def _rotation(axis: np.ndarray, angle: Expr) -> Expr:
    """Rotation by `angle` about the unit `axis` (Rodrigues)."""
    k = ca.DM(_skew(ca.DM(axis)))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * ca.mtimes(k, k)


def _motion_cross(m: Expr, s: Expr) -> Expr:
    """m x s for motion vectors m = (w, v), s = (a, b): (w x a, w x b + v x a)."""
    return ca.vertcat(ca.cross(m[:3], s[:3]), ca.cross(m[:3], s[3:]) + ca.cross(m[3:], s[:3]))


def _force_cross(m: Expr, f: Expr) -> Expr:
    """m x* f for a motion m = (w, v) and a force f = (n, f): (w x n + v x f, w x f)."""
    return ca.vertcat(ca.cross(m[:3], f[:3]) + ca.cross(m[3:], f[3:]), ca.cross(m[:3], f[3:]))


@dataclass(frozen=True)
class _Inertia:
    """A spatial inertia about the world origin, kept as its parts: mass m, first moment
    h = m c (c the centre of mass) and rotational inertia about the origin
    J = I_c + m (|c|^2 1 - c c^T). It maps a motion (w, v) to the momentum
    (J w + h x v, m v - h x w); the parts of a subtree's bodies add."""

    m: float
    h: Expr
    j: Expr

    def __add__(self, other: _Inertia) -> _Inertia:
        return _Inertia(self.m + other.m, self.h + other.h, self.j + other.j)

    def times(self, s: Expr) -> Expr:
        w, v = s[:3], s[3:]
        return ca.vertcat(ca.mtimes(self.j, w) + ca.cross(self.h, v),
                          self.m * v - ca.cross(self.h, w))  # fmt: skip


@dataclass(frozen=True)
class _Kinematics:
    axes: list[Expr]  # each dof's motion axis S, a 6-vector
    inertias: list[_Inertia]  # each body's spatial inertia about the world origin


def _kinematics(tree: HingeTree, q: Expr) -> _Kinematics:
    """World motion axes of the hinges and spatial inertias of the bodies, as MuJoCo's
    mj_kinematics places them: a body's frame is its parent's moved by body_pos/body_quat,
    then turned by each of its hinges in order about the hinge's anchor."""
    rot: list[Expr] = []
    pos: list[Expr] = []
    axes: list[Expr] = [ca.DM.zeros(6, 1)] * tree.n
    inertias: list[_Inertia] = []
    for b, p in enumerate(tree.parent):
        r_parent = ca.DM.eye(3) if p < 0 else rot[p]
        x_parent = ca.DM.zeros(3, 1) if p < 0 else pos[p]
        r = ca.mtimes(r_parent, ca.DM(tree.body_rot[b]))
        x = x_parent + ca.mtimes(r_parent, ca.DM(tree.body_pos[b]))
        for d in tree.body_dofs[b]:
            anchor_local = ca.DM(tree.anchor[d])
            anchor = x + ca.mtimes(r, anchor_local)
            axis = ca.mtimes(r, ca.DM(tree.axis[d]))
            axes[d] = ca.vertcat(axis, ca.cross(anchor, axis))
            r = ca.mtimes(r, _rotation(tree.axis[d], q[d] - tree.qpos0[d]))
            x = anchor - ca.mtimes(r, anchor_local)
        rot.append(r)
        pos.append(x)
        c = x + ca.mtimes(r, ca.DM(tree.com[b]))
        ri = ca.mtimes(r, ca.DM(tree.inertia_rot[b]))
        i_com = ca.mtimes([ri, ca.DM(np.diag(tree.inertia[b])), ri.T])
        m = float(tree.mass[b])
        j: Expr = i_com + m * (ca.dot(c, c) * ca.DM.eye(3) - ca.mtimes(c, c.T))
        inertias.append(_Inertia(m, m * c, j))
    return _Kinematics(axes, inertias)


def inverse_dynamics(tree: HingeTree, q: Expr, v: Expr, a: Expr) -> Expr:
    """Recursive Newton-Euler: the joint torques of the rigid bodies alone,
    tau = M_rb(q) a + b(q, v), gravity included, armature and damping not.

    Spatial acceleration A_k = A_parent + S a_k + (V x S) v_k from A_world = (0, -g);
    body force f = I A + V x* (I V); tau_k = S . (sum of f over the subtree).

    Args:
        tree: the hinge tree.
        q, v, a: (n,) joint angles (rad), velocities (rad/s), accelerations (rad/s^2).

    Returns:
        (n, 1) joint torques, N m.
    """
    return _rnea(tree, _kinematics(tree, q), v, a)


def _rnea(tree: HingeTree, kin: _Kinematics, v: Expr, a: Expr) -> Expr:
    zero = ca.DM.zeros(6, 1)
    a_world = ca.vertcat(ca.DM.zeros(3, 1), ca.DM(-tree.gravity))
    vel: list[Expr] = []
    acc: list[Expr] = []
    force: list[Expr] = []
    for b, p in enumerate(tree.parent):
        vb = zero if p < 0 else vel[p]
        ab = a_world if p < 0 else acc[p]
        for d in tree.body_dofs[b]:
            s = kin.axes[d]
            ab = ab + s * a[d] + _motion_cross(vb, s) * v[d]
            vb = vb + s * v[d]
        vel.append(vb)
        acc.append(ab)
        i_b = kin.inertias[b]
        force.append(i_b.times(ab) + _force_cross(vb, i_b.times(vb)))
    tau: list[Expr] = [ca.DM(0)] * tree.n
    for b in reversed(range(len(tree.parent))):
        for d in tree.body_dofs[b]:
            tau[d] = ca.dot(kin.axes[d], force[b])
        if tree.parent[b] >= 0:
            force[tree.parent[b]] = force[tree.parent[b]] + force[b]
    return ca.vertcat(*tau)


def bias_forces(tree: HingeTree, q: Expr, v: Expr) -> Expr:
    """b(q, v): Coriolis, centrifugal and gravity torques (MuJoCo's qfrc_bias), N m, (n, 1)."""
    return inverse_dynamics(tree, q, v, ca.DM.zeros(tree.n, 1))


def _dofs_to_root(tree: HingeTree, b: int) -> list[int]:
    out: list[int] = []
    while b >= 0:
        out.extend(reversed(tree.body_dofs[b]))
        b = tree.parent[b]
    return out


def mass_matrix(tree: HingeTree, q: Expr) -> Expr:
    """M(q): the joint-space inertia by composite rigid bodies, armature on the diagonal.

    M_ij = S_i . (I_c S_j) for dof j on the path from dof i to the root (i itself
    included), I_c the composite inertia of the subtree that dof i moves.

    Args:
        tree: the hinge tree.
        q: (n,) joint angles, rad.

    Returns:
        (n, n) kg m^2, symmetric.
    """
    return _crba(tree, _kinematics(tree, q))


def _crba(tree: HingeTree, kin: _Kinematics) -> Expr:
    composite = list(kin.inertias)
    for b in reversed(range(len(tree.parent))):
        if tree.parent[b] >= 0:
            composite[tree.parent[b]] = composite[tree.parent[b]] + composite[b]
    entries: dict[tuple[int, int], Expr] = {}
    for b in range(len(tree.parent)):
        path = _dofs_to_root(tree, b)
        for i in tree.body_dofs[b]:
            f = composite[b].times(kin.axes[i])
            # Both dofs move the whole subtree of b, so I_c of b serves the pairs of i with
            # the dofs before it in b and above b; the dofs after i in b pair with i in
            # their own turn.
            for j in path[path.index(i) :]:
                entries[(i, j)] = ca.dot(kin.axes[j], f)
    rows = []
    for i in range(tree.n):
        row = []
        for j in range(tree.n):
            e: Expr = entries[(i, j)] if (i, j) in entries else entries.get((j, i), ca.DM(0))
            row.append(e + (float(tree.armature[i]) if i == j else 0.0))
        rows.append(ca.horzcat(*row))
    return ca.vertcat(*rows)


#: The ways of writing the forward dynamics: "crba" (the mass matrix by composite rigid
#: bodies, the bias by Newton-Euler, then an L D L^T solve), "aba" (Featherstone's
#: articulated-body algorithm, O(n), in world coordinates over the same kinematics) and
#: "aba_local" (the same algorithm in each hinge's own frame, where its axis and its
#: bodies' inertias are constants). All give MuJoCo's qacc to rounding; their sizes and
#: the limit's solves are measured by scripts/bench_dynamics.py (docs/limit.md).
ALGORITHMS = ("crba", "aba", "aba_local")
#: The form every caller gets unless it names one: CRBA, as before the ABAs were written
#: (the MPC's model). The n-hinge limit chooses its own per arm (`bound_n.dynamics_of`).
DEFAULT_ALGORITHM = "crba"


def _check_algorithm(algorithm: str) -> None:
    if algorithm not in ALGORITHMS:
        raise ModelError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")


def forward_dynamics(tree: HingeTree, q: Expr, v: Expr, tau: Expr,
                     algorithm: str = DEFAULT_ALGORITHM) -> Expr:  # fmt: skip
    """a = M(q)^-1 (tau - b(q, v) - D v): the acceleration MuJoCo's mj_forward gives as qacc
    while no constraint acts.

    Args:
        tree: the hinge tree.
        q, v: (n,) joint angles (rad) and velocities (rad/s).
        tau: (n,) joint torques, N m (the motors' torque at the joints, ctrl x gear x gain).
        algorithm: "crba" (mass matrix and solve), "aba" (articulated bodies in world
            coordinates) or "aba_local" (in each hinge's frame): `ALGORITHMS`.

    Returns:
        (n, 1) joint accelerations, rad/s^2.

    Raises:
        ModelError: for an unknown algorithm.
    """
    return _accelerate(tree, q, v, tau, implicit_step=0.0, algorithm=algorithm)


def forward_dynamics_aba(tree: HingeTree, q: Expr, v: Expr, tau: Expr) -> Expr:
    """`forward_dynamics` by the articulated-body algorithm (`algorithm="aba"`)."""
    return forward_dynamics(tree, q, v, tau, algorithm="aba")


def _spatial_matrix(i: _Inertia) -> Expr:
    """The 6 x 6 matrix of a spatial inertia: [[J, h x], [(h x)^T, m 1]]."""
    hx = _skew(i.h)
    return ca.vertcat(ca.horzcat(i.j, hx), ca.horzcat(hx.T, i.m * ca.DM.eye(3)))


def _dof_tree(tree: HingeTree) -> tuple[list[int], list[list[int]]]:
    """The hinges as a tree of their own: each dof's parent dof (-1: the world) and the
    bodies each dof carries (those it is the last hinge to move).

    A body with two hinges is a massless body between them; a body without hinges is
    welded to the body that carries its parent, and in world coordinates welding is the
    sum of the inertias. Bodies welded to the world move not and are left out."""
    parent_dof = [-1] * tree.n
    carried: list[list[int]] = [[] for _ in range(tree.n)]
    carrier: list[int] = []
    for b, p in enumerate(tree.parent):
        up = -1 if p < 0 else carrier[p]
        for d in tree.body_dofs[b]:
            parent_dof[d] = up
            up = d
        carrier.append(up)
        if up >= 0:
            carried[up].append(b)
    return parent_dof, carried


def _symmetric(rows: list[list[Expr]]) -> Expr:
    """The symmetric matrix of the upper triangle of `rows` (the lower one is not read)."""
    k = len(rows)
    return ca.vertcat(*[ca.horzcat(*[rows[min(i, j)][max(i, j)] for j in range(k)])
                        for i in range(k)])  # fmt: skip


def _aba(tree: HingeTree, kin: _Kinematics, v: Expr, tau: Expr, implicit_step: float) -> Expr:
    """a from (M + implicit_step D) a = tau - b(q, v) - D v by articulated bodies.

    Featherstone's ABA in absolute (world) coordinates, so no frame is transformed between
    a dof and its parent: the articulated inertia I^A and bias force p^A of a dof's
    subtree pass to its parent as they are. The armature and the implicit damping add to
    each hinge's D = S^T I^A S + armature + implicit_step damping, as they add to M's
    diagonal; the explicit damping is a joint torque, -damping v.
    """
    parent_dof, carried = _dof_tree(tree)
    n = tree.n
    zero = ca.DM.zeros(6, 1)
    a_world = ca.vertcat(ca.DM.zeros(3, 1), ca.DM(-tree.gravity))
    vel: list[Expr] = []
    bias_acc: list[Expr] = []  # c = V_parent x S v: the velocity-product acceleration
    art_inertia: list[Expr] = []
    art_bias: list[Expr] = []
    for d in range(n):
        s, up = kin.axes[d], parent_dof[d]
        v_up = zero if up < 0 else vel[up]
        bias_acc.append(_motion_cross(v_up, s) * v[d])
        vd = v_up + s * v[d]
        vel.append(vd)
        if carried[d]:
            body = carried[d][0]
            inertia = kin.inertias[body]
            for other in carried[d][1:]:
                inertia = inertia + kin.inertias[other]
            art_inertia.append(_spatial_matrix(inertia))
            art_bias.append(_force_cross(vd, inertia.times(vd)))
        else:  # a massless body between two hinges of one MJCF body
            art_inertia.append(ca.DM.zeros(6, 6))
            art_bias.append(zero)
    u_vec: list[Expr] = [zero] * n
    pivot: list[Expr] = [ca.DM(0)] * n
    torque: list[Expr] = [ca.DM(0)] * n
    for d in reversed(range(n)):
        s, ia = kin.axes[d], art_inertia[d]
        u_d: Expr = ca.mtimes(ia, s)
        extra = float(tree.armature[d]) + implicit_step * float(tree.damping[d])
        pivot[d] = ca.dot(s, u_d) + extra
        torque[d] = tau[d] - float(tree.damping[d]) * v[d] - ca.dot(s, art_bias[d])
        u_vec[d] = u_d
        up = parent_dof[d]
        if up < 0:
            continue
        inv = 1 / pivot[d]
        w = u_d * inv
        ia_up = _symmetric([[ia[i, j] - u_d[i] * w[j] if j >= i else ca.DM(0) for j in range(6)]
                            for i in range(6)])  # fmt: skip
        above = art_inertia[up]  # summed over the upper triangle only, as it is symmetric
        art_inertia[up] = _symmetric([[above[i, j] + ia_up[i, j] if j >= i else ca.DM(0)
                                       for j in range(6)] for i in range(6)])  # fmt: skip
        art_bias[up] = art_bias[up] + art_bias[d] + ca.mtimes(ia_up, bias_acc[d]) + w * torque[d]
    acc: list[Expr] = [zero] * n
    out: list[Expr] = [ca.DM(0)] * n
    for d in range(n):
        up = parent_dof[d]
        a_pre = (a_world if up < 0 else acc[up]) + bias_acc[d]
        out[d] = (torque[d] - ca.dot(u_vec[d], a_pre)) / pivot[d]
        acc[d] = a_pre + kin.axes[d] * out[d]
    return ca.vertcat(*out)


def _solve_spd(a: Expr, b: Expr) -> Expr:
    """x = A^-1 b for a symmetric positive definite A (n x n), by A = L D L^T.

    Written out rather than `ca.solve`, whose symbolic QR is about twice the expression
    for n = 7, and each operation counts inside the NLP's derivatives.
    """
    n = a.shape[0]
    low = [[ca.DM(0)] * n for _ in range(n)]
    diag: list[Expr] = [ca.DM(0)] * n
    for j in range(n):
        diag[j] = a[j, j] - sum((low[j][k] * low[j][k] * diag[k] for k in range(j)), ca.DM(0))
        for i in range(j + 1, n):
            acc = a[i, j] - sum((low[i][k] * low[j][k] * diag[k] for k in range(j)), ca.DM(0))
            low[i][j] = acc / diag[j]
    y: list[Expr] = [ca.DM(0)] * n
    for i in range(n):
        y[i] = b[i] - sum((low[i][k] * y[k] for k in range(i)), ca.DM(0))
    x: list[Expr] = [ca.DM(0)] * n
    for i in reversed(range(n)):
        x[i] = y[i] / diag[i] - sum((low[k][i] * x[k] for k in range(i + 1, n)), ca.DM(0))
    return ca.vertcat(*x)


def _skew_np(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


@dataclass(frozen=True)
class _LocalFrames:
    """Each hinge's frame F_d: its origin at the hinge's anchor, turned with the body by
    the hinge itself, so that the hinge's axis in it is the constant `tree.axis[d]`.

    up[d] is the parent dof (-1: the world); F_d is F_up turned by turn[d] (constant),
    then by the hinge's angle about its axis, with its origin at offset[d] in F_up's
    coordinates; inertia[d] is the constant 6 x 6 spatial inertia, in F_d, of the bodies
    the hinge carries."""

    up: list[int]
    turn: list[np.ndarray]
    offset: list[np.ndarray]
    inertia: list[np.ndarray]


def _local_frames(tree: HingeTree) -> _LocalFrames:
    """The frames of `_LocalFrames`, numbers read from the tree as `_kinematics` places
    the bodies (a body's frame: its parent's moved by body_pos/body_rot, then turned by
    each of its hinges in order about the hinge's anchor)."""
    n = tree.n
    up, turn = [-1] * n, [np.eye(3)] * n
    offset = [np.zeros(3)] * n
    inertia = [np.zeros((6, 6)) for _ in range(n)]
    # Per body: the dof whose frame it moves with, and its frame (rotation, origin) there.
    placed: list[tuple[int, np.ndarray, np.ndarray]] = []
    for b, p in enumerate(tree.parent):
        dof, rot, origin = (-1, np.eye(3), np.zeros(3)) if p < 0 else placed[p]
        origin = origin + rot @ tree.body_pos[b]
        rot = rot @ tree.body_rot[b]
        for d in tree.body_dofs[b]:
            up[d], turn[d], offset[d] = dof, rot, origin + rot @ tree.anchor[d]
            # After the hinge turns it, the body's frame in F_d: unturned, at -anchor.
            dof, rot, origin = d, np.eye(3), -np.asarray(tree.anchor[d], dtype=float)
        placed.append((dof, rot, origin))
        if dof < 0:
            continue  # welded to the world: it never moves
        c = origin + rot @ tree.com[b]
        ri = rot @ tree.inertia_rot[b]
        m = float(tree.mass[b])
        j = ri @ np.diag(tree.inertia[b]) @ ri.T + m * (c @ c * np.eye(3) - np.outer(c, c))
        hx = _skew_np(m * c)
        inertia[dof] = inertia[dof] + np.block([[j, hx], [hx.T, m * np.eye(3)]])
    return _LocalFrames(up, turn, offset, inertia)


def _aba_local(tree: HingeTree, q: Expr, v: Expr, tau: Expr, implicit_step: float) -> Expr:
    """a from (M + implicit_step D) a = tau - b(q, v) - D v by articulated bodies, each
    hinge's quantities in its own frame F_d (`_local_frames`).

    There the motion axis S = (axis, 0) and the carried bodies' inertia are constants, so
    no world kinematics are written; what is paid instead is the change of frame of each
    articulated inertia to its parent's, the rotation E = turn Rot(axis, q - qpos0) and the
    constant offset r: I_up += X^T I X with X (w, v) = (E^T w, E^T (v - r x w)).
    Armature, damping and gravity enter as in `_aba`.
    """
    fr = _local_frames(tree)
    n = tree.n
    rot = [ca.mtimes(ca.DM(fr.turn[d]), _rotation(tree.axis[d], q[d] - tree.qpos0[d]))
           for d in range(n)]  # fmt: skip
    shift = [ca.DM(_skew_np(fr.offset[d])) for d in range(n)]
    axis = [ca.DM(np.r_[tree.axis[d], 0.0, 0.0, 0.0]) for d in range(n)]

    def motion_in(d: int, m: Expr) -> Expr:  # a motion in F_up's coordinates, in F_d's
        w = m[:3]
        lin = m[3:] - ca.mtimes(shift[d], w)
        return ca.vertcat(ca.mtimes(rot[d].T, w), ca.mtimes(rot[d].T, lin))

    def force_out(d: int, f: Expr) -> Expr:  # a force in F_d's coordinates, in F_up's
        lin = ca.mtimes(rot[d], f[3:])
        return ca.vertcat(ca.mtimes(rot[d], f[:3]) + ca.mtimes(shift[d], lin), lin)

    def inertia_out(d: int, i6: Expr) -> Expr:  # X^T I X, in F_up's coordinates
        e, rx = rot[d], shift[d]
        a = ca.mtimes([e, i6[:3, :3], e.T])
        b = ca.mtimes([e, i6[:3, 3:], e.T])
        m = ca.mtimes([e, i6[3:, 3:], e.T])
        a = a - ca.mtimes(b, rx) + ca.mtimes(rx, b.T) - ca.mtimes([rx, m, rx])
        b = b + ca.mtimes(rx, m)
        rows = [[ca.vertcat(ca.horzcat(a, b), ca.horzcat(b.T, m))[i, j] for j in range(6)]
                for i in range(6)]  # fmt: skip
        return _symmetric(rows)

    zero = ca.DM.zeros(6, 1)
    vel: list[Expr] = []
    bias_acc: list[Expr] = []
    art_inertia: list[Expr] = []
    art_bias: list[Expr] = []
    for d in range(n):
        up = fr.up[d]
        vd = (zero if up < 0 else motion_in(d, vel[up])) + axis[d] * v[d]
        vel.append(vd)
        bias_acc.append(_motion_cross(vd, axis[d]) * v[d])
        i6 = ca.DM(fr.inertia[d])
        art_inertia.append(i6)
        art_bias.append(_force_cross(vd, ca.mtimes(i6, vd)))
    u_vec: list[Expr] = [zero] * n
    pivot: list[Expr] = [ca.DM(0)] * n
    torque: list[Expr] = [ca.DM(0)] * n
    for d in reversed(range(n)):
        ia = art_inertia[d]
        u_d: Expr = ca.mtimes(ia, axis[d])
        extra = float(tree.armature[d]) + implicit_step * float(tree.damping[d])
        pivot[d] = ca.dot(axis[d], u_d) + extra
        torque[d] = tau[d] - float(tree.damping[d]) * v[d] - ca.dot(axis[d], art_bias[d])
        u_vec[d] = u_d
        up = fr.up[d]
        if up < 0:
            continue
        w = u_d / pivot[d]
        ia_d = _symmetric([[ia[i, j] - u_d[i] * w[j] if j >= i else ca.DM(0) for j in range(6)]
                           for i in range(6)])  # fmt: skip
        moved = inertia_out(d, ia_d)
        above = art_inertia[up]
        art_inertia[up] = _symmetric([[above[i, j] + moved[i, j] if j >= i else ca.DM(0)
                                       for j in range(6)] for i in range(6)])  # fmt: skip
        pa = art_bias[d] + ca.mtimes(ia_d, bias_acc[d]) + w * torque[d]
        art_bias[up] = art_bias[up] + force_out(d, pa)
    a_world = ca.vertcat(ca.DM.zeros(3, 1), ca.DM(-tree.gravity))
    acc: list[Expr] = [zero] * n
    out: list[Expr] = [ca.DM(0)] * n
    for d in range(n):
        up = fr.up[d]
        a_pre = motion_in(d, a_world if up < 0 else acc[up]) + bias_acc[d]
        out[d] = (torque[d] - ca.dot(u_vec[d], a_pre)) / pivot[d]
        acc[d] = a_pre + axis[d] * out[d]
    return ca.vertcat(*out)


def _accelerate(tree: HingeTree, q: Expr, v: Expr, tau: Expr, implicit_step: float,
                algorithm: str = DEFAULT_ALGORITHM) -> Expr:  # fmt: skip
    """a from (M + implicit_step D) a = tau - b(q, v) - D v, the kinematics built once."""
    _check_algorithm(algorithm)
    if algorithm == "aba_local":
        return _aba_local(tree, q, v, tau, implicit_step)
    kin = _kinematics(tree, q)
    if algorithm == "aba":
        return _aba(tree, kin, v, tau, implicit_step)
    d = ca.DM(tree.damping)
    lhs = _crba(tree, kin)
    if implicit_step:
        lhs = lhs + ca.diag(implicit_step * d)
    return _solve_spd(lhs, tau - _rnea(tree, kin, v, ca.DM.zeros(tree.n, 1)) - d * v)


def euler_step(tree: HingeTree, q: Expr, v: Expr, tau: Expr,
               algorithm: str = DEFAULT_ALGORITHM) -> tuple[Expr, Expr]:  # fmt: skip
    """One step of MuJoCo's Euler integrator (mj_Euler), semi-implicit, damping implicit:

        (M + h D) a = tau - b(q, v) - D v,   v' = v + h a,   q' = q + h v'

    (with eulerdamp disabled, M a = tau - b - D v instead).

    Args:
        tree: the hinge tree.
        q, v: (n,) joint angles (rad) and velocities (rad/s) at the start of the step.
        tau: (n,) joint torques held over the step, N m.
        algorithm: one of `ALGORITHMS`, the forward dynamics' form (`forward_dynamics`).

    Returns:
        (q', v'), each (n, 1).
    """
    h = tree.timestep
    a = _accelerate(tree, q, v, tau, implicit_step=h if tree.implicit_damping else 0.0,
                    algorithm=algorithm)  # fmt: skip
    v_next = v + h * a
    return q + h * v_next, v_next


def step_function(tree: HingeTree, substeps: int = 1,
                  algorithm: str = DEFAULT_ALGORITHM) -> ca.Function:  # fmt: skip
    """The casadi Function (q, v, tau) -> (q', v') of `substeps` Euler steps with tau held.

    Args:
        tree: the hinge tree.
        substeps: physics steps per call (a zero-order hold over substeps x timestep).
        algorithm: one of `ALGORITHMS`, the forward dynamics' form (`forward_dynamics`).

    Returns:
        An SX Function with inputs q, v, tau (n each) and outputs q_next, v_next.

    Raises:
        ModelError: if substeps is not an integer >= 1, or for an unknown algorithm.
    """
    checks.integer(substeps, "substeps", minimum=1, error=ModelError)
    _check_algorithm(algorithm)
    q = ca.SX.sym("q", tree.n)
    v = ca.SX.sym("v", tree.n)
    tau = ca.SX.sym("tau", tree.n)
    qk, vk = q, v
    for _ in range(substeps):
        qk, vk = euler_step(tree, qk, vk, tau, algorithm)
    return ca.Function("euler_step", [q, v, tau], [qk, vk], ["q", "v", "tau"], ["q_next", "v_next"])


def require_euler(model: mujoco.MjModel) -> None:
    """Raise ModelError unless MuJoCo steps the model with its Euler integrator, the one
    that `euler_step` transcribes."""
    if model.opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:
        kind = mujoco.mjtIntegrator(model.opt.integrator).name[6:]
        raise ModelError(
            f"the model's integrator is {kind}; euler_step transcribes Euler, "
            'so set <option integrator="Euler"/>'
        )
