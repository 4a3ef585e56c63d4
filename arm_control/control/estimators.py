"""Estimators of f(x), g(x) and phi(v): the model a sliding mode law inverts (eq. 9)."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from typing import Any, Protocol

import mujoco
import numpy as np

from arm_control.control.ops import ARRAY, Ops
from arm_control.plant.mujoco_arm import MujocoArm, scale_links
from arm_control.plant.params import GAIN_KINDS, ArmParams, drift, input_gain, saturate


class Estimator(Protocol):
    """What a model-based law needs: q_ddot_hat = f_hat + G (v + phi_hat)  (eq. 9).

    The states q, qd are (B, n) arrays (the joint axis last; (B,) for a single hinge
    works too), or one joint's casadi symbols on `ops.symbolic()` (the MPC's problem).
    The decentralised law reads g_hat, the diagonal of the input matrix G; the coupled
    one G itself (`CoupledEstimator`). Every method takes the number flavour `o` of the
    run.
    """

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        """f_hat (rad/s^2) and g_hat (rad/s^2 per N m, G's diagonal) at the states."""
        ...

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        """phi_hat = u_hat - v, N m: the estimated saturation error of the command v."""
        ...


class CoupledEstimator(Estimator, Protocol):
    """An estimator that also gives the full input matrix G = M^-1 (the coupled law)."""

    def input_matrix(self, theta: Any, omega: Any, o: Ops = ARRAY) -> np.ndarray:
        """G at the states (B, n): (B, n, n), rad/s^2 per N m, on the law's flavour `o`."""
        ...


def per_arm(x: Any, like: Any) -> Any:
    """A per-arm (B,) array as a (B, 1) column when the states `like` are (B, n), so that
    it broadcasts over the joints; anything else unchanged (a float, a (B,) run)."""
    if isinstance(x, np.ndarray) and x.ndim == 1 and np.ndim(like) == 2:
        return x[:, None]
    return x


def _params_like(params: ArmParams, like: Any) -> ArmParams:
    """`params` with its (B,) fields as (B, 1) columns for (B, n) states (see `per_arm`)."""
    if np.ndim(like) != 2:
        return params
    cols = {
        f.name: per_arm(getattr(params, f.name), like)
        for f in dataclasses.fields(params)
        if isinstance(getattr(params, f.name), np.ndarray)
    }
    return dataclasses.replace(params, **cols) if cols else params


class ModelEstimator:
    """An analytic model of the arm (eq. 30) as an estimator, for one arm or B arms.

    With `knows_saturation` it also knows umax, so phi_hat = sat(v) - v exactly (the
    oracle of eq. 8); without it phi_hat = 0 (the nominal SMC, blind to the saturation).

    Args:
        params: the arm's constants; (B,) arrays give each arm of a batch its own model.
        gain: "physical" (g = 1/I, the MJCF) or "paper" (g = (1 + x1 + x2)/I).
        knows_saturation: whether phi_hat models the saturation.
    """

    def __init__(self, params: ArmParams, gain: str = "physical", knows_saturation: bool = False):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        self.params = params
        self.gain = gain
        self.knows_saturation = knows_saturation
        self._columns: ArmParams | None = None

    def _params(self, like: Any, o: Ops) -> ArmParams:
        # On (B, 1) states a batch's (B,) constants act as (B, 1) columns.
        if o.scalar or np.ndim(like) != 2:
            return self.params
        if self._columns is None:
            self._columns = _params_like(self.params, like)
        return self._columns

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        p = self._params(theta, o)
        return drift(p, theta, omega, o.cos), input_gain(p, theta, omega, self.gain)

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        if not self.knows_saturation:
            return v * 0.0
        return saturate(v, self._params(v, o).umax, o.clip) - v


class WithoutPhi:
    """An estimator with its phi_hat removed: the law is told the actuator never saturates."""

    def __init__(self, inner: Estimator):
        self.inner = inner

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        return self.inner.fg(theta, omega, o)

    def input_matrix(self, theta: Any, omega: Any, o: Ops = ARRAY) -> np.ndarray:
        return self.inner.input_matrix(theta, omega, o)  # type: ignore[attr-defined, no-any-return]

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        return v * 0.0


class RigidBodyEstimator:
    """The rigid-body model of an MJCF as an estimator, for B arms of n hinges.

    f_hat = M(q)^-1 (qfrc_passive - qfrc_bias) and G = M(q)^-1 are MuJoCo's own, computed
    on a scratch MjData per arm (`mj_fwdPosition`, `mj_fwdVelocity`, `mj_solveM`): the
    free acceleration at zero command (gravity, Coriolis, centrifugal, damping, springs;
    no joint limit or contact) and the input matrix. g_hat is G's diagonal. Each arm may
    have its own model (its links' masses, `link_models`); the answers at the last states
    are kept, so that fg and input_matrix at one tick compute them once.

    With `umax` (N m, (n,)) phi_hat = sat(v) - v, the true saturation of each motor (the
    oracle); without it phi_hat = 0 (the nominal SMC, blind to the saturation).

    Why MuJoCo's functions and not the casadi CRBA/RNEA of `plant.rigid_body` (measured
    once, this machine shared by five sessions, f and G per arm): MuJoCo 10-25 us an arm
    on the two- and seven-link arms, at B = 1 and 64; casadi's function mapped over B arms
    44-65 us at B = 1, 1.6 us (two-link) and 19 us (seven-link) an arm at B = 64. One arm
    (`simulate`) is the case that must be cheap, and MuJoCo's model is the plant itself
    (armature, every joint option), with each arm's own model at no extra cost.

    Args:
        models: one compiled model per arm, or one shared by all (same hinges, same order).
        dofs: (n,) the hinges' dof addresses; qpos_adrs: (n,) their qpos addresses.
        umax: (n,) each motor's saturation at its joint, or None.
    """

    def __init__(
        self,
        models: Sequence[mujoco.MjModel],
        dofs: Any,
        qpos_adrs: Any,
        umax: Any = None,
    ):
        if not models:
            raise ValueError("a rigid-body estimator needs at least one model")
        self.models = list(models)
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.dofs = np.asarray(dofs, dtype=np.intp)
        self.qpos_adrs = np.asarray(qpos_adrs, dtype=np.intp)
        n = self.n = len(self.dofs)
        for m in self.models:
            if m.nv != n:
                raise ValueError(
                    f"a rigid-body estimator needs a model whose every dof is one of its "
                    f"{n} hinges; the model has nv = {m.nv}"
                )
        self.umax = None if umax is None else np.asarray(umax, dtype=np.float64)
        self._key: tuple[bytes, bytes] | None = None
        self._f: np.ndarray = np.zeros((0, n))
        self._G: np.ndarray = np.zeros((0, n, n))
        self._eye = np.eye(n)
        # The hinges' dofs in the model's order, which the contract makes them (then no
        # reordering is needed), or any order.
        self._ordered = bool(np.array_equal(self.dofs, np.arange(n)))
        self._ix = np.ix_(self.dofs, self.dofs)
        # Each scratch MjData's arrays, bound once (MjData makes a new numpy view at every
        # attribute read), and the right-hand sides of one solve: the free acceleration's
        # row, then the identity's rows (G = M^-1), solved in one mj_solveM call (each row
        # is solved on its own, so the bits are those of one call per right-hand side).
        self._views = [(d.qpos, d.qvel, d.qfrc_passive, d.qfrc_bias) for d in self.datas]
        self._rhs = np.vstack([np.zeros((1, n)), self._eye])
        self._out = np.empty((n + 1, n))
        self._dofs_list = self.dofs.tolist()

    @classmethod
    def of_arm(
        cls,
        arm: MujocoArm,
        mass_scales: Any = None,
        damping_scales: Any = None,
        knows_saturation: bool = False,
    ) -> RigidBodyEstimator:
        """The estimator of a MuJoCo arm: its model file's (one model for every arm), or B
        arms' own with link mass scales and joint damping scales (B, n), each applied as
        the plant applies them (`MujocoArm.set_link_mass_scales`, and the model file's
        damping times the scale); with `knows_saturation` the motors' umax too."""
        umax = np.asarray(arm.umax, dtype=np.float64) if knows_saturation else None
        if mass_scales is None and damping_scales is None:
            return cls([arm.model], arm.dofs, arm.qpos_adrs, umax)
        n = arm.n_joints
        ms = np.ones((1, n)) if mass_scales is None else np.atleast_2d(mass_scales)
        ds = np.ones_like(ms) if damping_scales is None else np.atleast_2d(damping_scales)
        models = []
        for mrow, drow in zip(ms, np.broadcast_to(ds, ms.shape), strict=True):
            m = copy.copy(arm.model)
            m.body_mass[:] = arm.file_body_mass
            m.body_inertia[:] = arm.file_body_inertia
            scale_links(m.body_mass, m.body_inertia, arm.link_bodies, mrow)
            m.dof_damping[arm.dofs] = arm.model.dof_damping[arm.dofs] * drow
            mujoco.mj_setConst(m, mujoco.MjData(m))
            models.append(m)
        return cls(models, arm.dofs, arm.qpos_adrs, umax)

    def _mujoco(self, b: int, q: Any, qd: Any) -> np.ndarray:
        """M^-1 [passive - bias, I] of arm b at one state q, qd (n numbers each), by
        MuJoCo on its scratch MjData: (n + 1, n) in the model's dof order, row 0 the free
        acceleration f, the others G = M^-1 (a view of a buffer the next call reuses)."""
        shared = len(self.models) == 1
        m = self.models[0 if shared else b]
        d = self.datas[0 if shared else b]
        qpos, qvel, passive, bias = self._views[0 if shared else b]
        qpos[self.qpos_adrs] = q
        qvel[self.dofs] = qd
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        rhs, out = self._rhs, self._out
        np.subtract(passive, bias, out=rhs[0])
        mujoco.mj_solveM(m, d, out, rhs)
        return out

    def _solve(self, theta: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(theta, dtype=np.float64).reshape(-1, self.n)
        qd = np.asarray(omega, dtype=np.float64).reshape(-1, self.n)
        key = (q.tobytes(), qd.tobytes())
        if key == self._key:
            return self._f, self._G
        B, n = len(q), self.n
        if len(self.models) not in (1, B):
            raise ValueError(f"the estimator holds {len(self.models)} arms' models, got {B} arms")
        f = np.empty((B, n))
        G = np.empty((B, n, n))
        dofs = self.dofs
        for b in range(B):
            out = self._mujoco(b, q[b], qd[b])
            # In the model's dof order, then read at the hinges' dofs.
            if self._ordered:
                f[b] = out[0]
                G[b] = out[1:]
            else:
                f[b] = out[0, dofs]
                G[b] = out[1:][self._ix]
        self._key, self._f, self._G = key, f, G
        return f, G

    def fg(self, theta: Any, omega: Any, o: Ops) -> tuple[Any, Any]:
        # MuJoCo's functions, outside the ops (a traced step calls them as one function,
        # on one arm's floats).
        return o.external(self._fg, theta, omega, floats=self._fg_floats)  # type: ignore[no-any-return]

    def _fg_floats(self, *x: float) -> tuple[float, ...]:
        """`_fg` of one arm on its flat floats, q then qd, as flat floats, f_hat then g_hat:
        the same MuJoCo calls (`_mujoco`) on the same numbers."""
        if len(self.models) != 1:
            raise ValueError(f"the estimator holds {len(self.models)} arms' models, got 1 arm")
        n = self.n
        rows = self._mujoco(0, x[:n], x[n:]).tolist()
        dofs = self._dofs_list
        return tuple(rows[0][j] for j in dofs) + tuple(rows[1 + j][j] for j in dofs)

    def _fg(self, theta: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        f, G = self._solve(theta, omega)
        shape = np.shape(theta)
        g = np.diagonal(G, axis1=1, axis2=2)
        return f.reshape(shape), g.reshape(shape)

    def input_matrix(self, theta: Any, omega: Any, o: Ops = ARRAY) -> np.ndarray:
        # MuJoCo's own M^-1: the same numbers on every flavour.
        return self._solve(theta, omega)[1]

    def phi(self, theta: Any, omega: Any, v: Any, o: Ops) -> Any:
        if self.umax is None:
            return v * 0.0
        return saturate(v, self.umax, o.clip) - v
