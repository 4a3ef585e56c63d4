"""The interface every control law implements: reset once per run, then one step per tick."""

from __future__ import annotations

import copy
import math
from typing import Any, TypeVar

from arm_control import checks
from arm_control.control import ops as ops_mod
from arm_control.control import specialise as specialise_mod
from arm_control.plant.joints import per_joint
from arm_control.plant.params import ArmParams

G = TypeVar("G")

#: What `Law.reset` takes for the run's numbers: B arms, or the shape (B, joints).
Shape = int | tuple[int, int]


class Law:
    """A controller: `reset(n, dt, ops)` once per run, then `step(...)` once per control tick.

    A law never touches MjData: state in, command out. Its numbers are arrays of shape
    (B, n), B arms of n hinges (the joint axis last; `n` given to `reset` as the shape
    (B, n)), on `ops.ARRAY` (libm's transcendentals) or `ops.NUMPY` (numpy's): one arm is
    a batch of one and one hinge is n = 1. The step is written once against `ops`,
    elementwise over arms and joints, and serves every shape. A law given an int B runs on
    (B,) arrays, the same arithmetic. One arm's loop (`closed_loop.core.simulate`) runs a
    law with `specialise = True` through a step generated from its own (`control.specialise`),
    which replaces itself as it grows: call `law.step` afresh at each tick rather than
    keeping it.

    A law with `gains` reads them in its step as `joint_gains`, set at reset: the gains
    resolved against the arm's hinges (`joint_gains`).

    After each step the telemetry `s` (rad/s), `v_fa` (rad/s^2), `f_hat` (rad/s^2) and
    `g_hat` (rad/s^2 per N m) describe that tick, NaN where a law has no such quantity.

    Attributes:
        name: the law's name in tables and recordings.
        n: the number of arms of the run.
        joints: the number of hinges of each arm.
        shape: the shape of the run's numbers: (B, n), or B.
        dt: the control interval, s.
        ops: the number flavour of the run.
    """

    name = "law"
    ops: ops_mod.Ops = ops_mod.ARRAY
    #: Whether one arm runs a step generated from this class's `step` (`specialise`).
    specialise = False

    def reset(self, n: Any, dt: float, ops: ops_mod.Ops = ops_mod.ARRAY) -> None:
        """Start a run at control interval `dt` (s), on `ops`' arrays: the shape (B, joints),
        B arms of `joints` hinges, or an int B (B arms of one hinge, on (B,) arrays)."""
        arms, joints = (n, 1) if isinstance(n, int) else (int(n[0]), int(n[1]))
        checks.number(dt, "dt", above=0)
        self.n, self.joints, self.shape, self.dt, self.ops = arms, joints, n, dt, ops
        gains = getattr(self, "gains", None)
        if gains is not None:
            self.joint_gains = joint_gains(gains, joints)
        nan = ops.full(n, math.nan)
        self.s = self.v_fa = self.f_hat = self.g_hat = nan
        # A generated step of an earlier run goes; one arm's loop installs its own.
        specialise_mod.remove(self)

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        """The command v, N m at the joint, from the measurements and the reference.

        Args:
            theta: measured angle, rad.
            omega: measured angular velocity, rad/s.
            acc: measured angular acceleration paired with the previous tick's command,
                rad/s^2 (see `closed_loop.core`); 0 at the first tick.
            xd, xd_dot, xd_ddot: the reference and its derivatives at this tick.

        Returns:
            v, N m, in the inputs' shape.
        """
        raise NotImplementedError

    def on_plant_change(self, params: ArmParams) -> None:
        """Told when the true plant changes mid-run (a payload); only the oracle listens."""


def joint_gains(gains: G, n: int) -> G:
    """`gains` as a law on n hinges reads them: each per-joint field (the class's
    PER_JOINT) that holds a tuple of n becomes an (n,) array in dof order, which
    broadcasts over the (B, n) numbers of a step, or a float on one hinge (a constant of
    a generated step, as a field of one number is); a field of one number stays that number.
    The gains themselves when nothing changes.

    Raises:
        ValueError: a tuple that is not n long, naming the field and n.
    """
    changes = {}
    for name in getattr(gains, "PER_JOINT", ()):
        value = getattr(gains, name)
        if isinstance(value, tuple):
            a = per_joint(value, n, f"{type(gains).__name__}.{name}")
            changes[name] = float(a[0]) if n == 1 else a
    if not changes:
        return gains
    out = copy.copy(gains)  # a frozen dataclass, its fields checked when it was made
    for name, value in changes.items():
        object.__setattr__(out, name, value)
    return out
