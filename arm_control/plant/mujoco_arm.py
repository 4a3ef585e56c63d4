"""Plants behind one small interface: the MuJoCo arm and the analytic arm of eq. (30)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from arm_control.control.estimators import GAIN_KINDS, ModelEstimator, true_f, true_g
from arm_control.errors import ModelError
from arm_control.plant.params import ArmParams


def load_model(path: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file, turning MuJoCo's errors into one-line ModelErrors."""
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"{p}: MJCF file not found")
    try:
        return mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "unknown error"
        raise ModelError(f"{p}: cannot compile MJCF ({first})") from None


def _names(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> str:
    names = [mujoco.mj_id2name(model, obj, i) or f"#{i}" for i in range(count)]
    return ", ".join(names) if names else "none"


class MujocoArm:
    """Any MJCF with exactly one hinge joint and one motor on it, as the arm of eq. (30).

    m, l, I, d and umax are read from the compiled model: m is the mass of the bodies the
    hinge moves, l the distance from the hinge to their centre of mass, I the joint's
    inertia (mass matrix, armature included), d the joint damping and umax the motor's
    force limit (ctrlrange times gear). theta must be measured from the horizontal: at
    qpos = 0 the centre of mass lies level with the hinge, so gravity's torque is
    -m g l cos(theta).

    Raises:
        ModelError: naming what the model lacks.
    """

    def __init__(
        self, path: str | Path, *, umax: float | None = None, timestep: float | None = None
    ):
        self.path = Path(path)
        self.model = load_model(self.path)
        m = self.model
        hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        if m.njnt != 1 or len(hinges) != 1:
            raise ModelError(
                f"{self.path}: the arm needs exactly one joint, a hinge; joints are: "
                f"{_names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)}"
            )
        self.joint_id = hinges[0]
        motors = [
            a
            for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
            and m.actuator_trnid[a, 0] == self.joint_id
            and m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
            and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
            and m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        ]
        if m.nu != 1 or len(motors) != 1:
            raise ModelError(
                f"{self.path}: the arm needs exactly one actuator, a motor on the hinge; "
                f"actuators are: {_names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)}"
            )
        self.actuator_id = motors[0]
        gear = float(m.actuator_gear[self.actuator_id, 0] * m.actuator_gainprm[self.actuator_id, 0])
        if gear <= 0:
            raise ModelError(f"{self.path}: the motor's gear must be > 0, got {gear}")
        if umax is None:
            if not m.actuator_ctrllimited[self.actuator_id]:
                raise ModelError(
                    f"{self.path}: the motor has no ctrlrange, so there is no saturation umax"
                )
            lo, hi = m.actuator_ctrlrange[self.actuator_id]
            if not np.isclose(lo, -hi) or hi <= 0:
                raise ModelError(
                    f"{self.path}: the motor's ctrlrange must be symmetric, got [{lo}, {hi}]"
                )
            umax = float(hi * gear)
        else:
            m.actuator_ctrllimited[self.actuator_id] = 1
            m.actuator_ctrlrange[self.actuator_id] = (-umax / gear, umax / gear)
        # The force limit, if set, must not undercut the saturation: the paper's u = sat(v).
        m.actuator_forcelimited[self.actuator_id] = 0
        if timestep is not None:
            m.opt.timestep = timestep
        self.gear = gear
        self.data = mujoco.MjData(m)
        self.nominal = self._read_params(umax)
        self.params = self.nominal
        self.reset()

    def _read_params(self, umax: float) -> ArmParams:
        m, d = self.model, mujoco.MjData(self.model)
        jid = self.joint_id
        dof = m.jnt_dofadr[jid]
        body = m.jnt_bodyid[jid]
        mujoco.mj_forward(m, d)
        mass = float(m.body_subtreemass[body])
        if mass <= 0:
            raise ModelError(f"{self.path}: the bodies moved by the hinge have no mass")
        axis = d.xaxis[jid]
        anchor = d.xanchor[jid]
        com = d.subtree_com[body] - anchor
        arm = com - np.dot(com, axis) * axis  # lever arm, normal to the axis
        length = float(np.linalg.norm(arm))
        gvec = m.opt.gravity
        gravity = float(np.linalg.norm(gvec))
        if length <= 0:
            raise ModelError(f"{self.path}: the centre of mass lies on the hinge axis (l = 0)")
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
        inertia = float(d.qM[m.dof_Madr[dof]]) if hasattr(d, "qM") else float(m.dof_M0[dof])
        return ArmParams(
            mass=mass,
            length=length,
            inertia=inertia,
            damping=float(m.dof_damping[dof]),
            gravity=gravity,
            umax=umax,
        )

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def set_params(self, params: ArmParams) -> None:
        """Make the simulated arm have `params`' mass, inertia and damping."""
        m = self.model
        body = m.jnt_bodyid[self.joint_id]
        mass_scale = params.mass / self.params.mass
        # Scaling every moving body's mass and inertia scales m, I and m g l together.
        for b in range(m.nbody):
            if self._moves(b, body):
                m.body_mass[b] *= mass_scale
                m.body_inertia[b] *= mass_scale
        m.dof_damping[m.jnt_dofadr[self.joint_id]] = params.damping
        # Derived constants (subtree masses) follow the new masses; a scratch MjData keeps
        # the running state untouched, since mj_setConst works at qpos0.
        mujoco.mj_setConst(m, mujoco.MjData(m))
        self.params = params

    def _moves(self, b: int, root: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = self.model.body_parentid[b]
        return False

    def reset(self, theta: float = 0.0, omega: float = 0.0) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.model.jnt_qposadr[self.joint_id]] = theta
        self.data.qvel[self.model.jnt_dofadr[self.joint_id]] = omega
        mujoco.mj_forward(self.model, self.data)

    def true_estimator(self) -> ModelEstimator:
        return ModelEstimator(self.params, "physical", knows_saturation=True)

    @property
    def gain(self) -> str:
        return "physical"


class AnalyticArm:
    """Eq. (30) integrated with RK4: theta_ddot = f(x) + g(x) u + tau_dist / I.

    gain "physical" uses g = 1/I, which the MJCF reproduces; "paper" uses the paper's
    g = (1 + x1 + x2)/I, which vanishes on the line theta + theta_dot = -1.
    Vectorised: theta and omega are arrays of shape (B,).
    """

    def __init__(self, params: ArmParams, gain: str = "physical", timestep: float = 0.001):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        self.nominal = params
        self.params = params
        self.gain = gain
        self._timestep = timestep

    @property
    def timestep(self) -> float:
        return self._timestep

    def set_params(self, params: ArmParams) -> None:
        self.params = params

    def accel(self, theta: Any, omega: Any, u: Any, tau: Any) -> Any:
        """theta_ddot, rad/s^2, for applied input u and disturbance tau (N m)."""
        p = self.params
        return true_f(p, theta, omega) + true_g(p, theta, omega, self.gain) * u + tau / p.inertia

    def rk4(self, theta: Any, omega: Any, u: Any, tau: Any, h: float) -> tuple[Any, Any]:
        """One RK4 step of length h with u and tau held; returns (theta, omega).

        Floats or (B,) arrays, as for accel().
        """
        k1t, k1w = omega, self.accel(theta, omega, u, tau)
        k2t, k2w = (
            omega + 0.5 * h * k1w,
            self.accel(theta + 0.5 * h * k1t, omega + 0.5 * h * k1w, u, tau),
        )
        k3t, k3w = (
            omega + 0.5 * h * k2w,
            self.accel(theta + 0.5 * h * k2t, omega + 0.5 * h * k2w, u, tau),
        )
        k4t, k4w = omega + h * k3w, self.accel(theta + h * k3t, omega + h * k3w, u, tau)
        theta = theta + h / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
        omega = omega + h / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)
        return theta, omega

    def true_estimator(self) -> ModelEstimator:
        return ModelEstimator(self.params, self.gain, knows_saturation=True)


Plant = MujocoArm | AnalyticArm


def make_plant(scenario) -> Plant:  # type: ignore[no-untyped-def]
    """The plant a scenario names, with its mass and damping scales applied.

    The analytic plants take the arm's constants from the scenario's MJCF, so that both
    plants describe one arm.
    """
    spec = scenario.plant
    arm = MujocoArm(scenario.model_path, umax=spec.umax, timestep=spec.timestep)
    true = arm.nominal.scaled(spec.mass_scale, spec.damping_scale)
    if spec.kind == "mujoco":
        if true != arm.nominal:
            arm.set_params(true)
        return arm
    gain = "paper" if spec.kind == "analytic-paper-gain" else "physical"
    plant = AnalyticArm(arm.nominal, gain=gain, timestep=spec.timestep)
    plant.set_params(true)
    return plant
