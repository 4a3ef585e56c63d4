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

    A law never touches MjData: state in, command out. `ops` says what the numbers are:
    `ops.FLOAT` for one single-hinge arm on Python floats (MuJoCo's control callback),
    `ops.NUMPY` or `ops.ARRAY` for B arms of n hinges on (B, n) arrays (the joint axis
    last; `n` given to `reset` as the shape (B, n)); the step is written once against
    `ops`, elementwise over arms and joints, and serves all. A law given an int B on
    arrays runs on (B,) arrays, the same arithmetic. On floats a law with
    `specialise = True` runs a step generated from its own at reset
    (`control.specialise`), which replaces itself as it grows: call `law.step` afresh at
    each tick rather than keeping it.

    A law with `gains` reads them in its step as `joint_gains`, set at reset: the gains
    resolved against the arm's hinges (`joint_gains`).

    After each step the telemetry `s` (rad/s), `v_fa` (rad/s^2), `f_hat` (rad/s^2) and
    `g_hat` (rad/s^2 per N m) describe that tick, NaN where a law has no such quantity.

    Attributes:
        name: the law's name in tables and recordings.
        n: the number of arms of the run (1 on floats).
        joints: the number of hinges of each arm (1 on floats).
        shape: the shape of the run's numbers: 1 on floats, (B, n) or B on arrays.
        dt: the control interval, s.
        ops: the number flavour of the run.
    """

    name = "law"
    ops: ops_mod.Ops = ops_mod.ARRAY
    #: Whether the float path runs a step generated from this class's `step` (`specialise`).
    specialise = False

    def reset(self, n: Any, dt: float, ops: ops_mod.Ops = ops_mod.ARRAY) -> None:
        """Start a run at control interval `dt` (s), on `ops`' numbers: `n` arms (an int),
        or on arrays a shape (B, joints), B arms of `joints` hinges."""
        arms, joints = (n, 1) if isinstance(n, int) else (int(n[0]), int(n[1]))
        if ops.scalar and (arms, joints) != (1, 1):
            raise ValueError(
                f"the float path runs one arm of one hinge, got {arms} arms of {joints} hinges"
            )
        checks.number(dt, "dt", above=0)
        self.n, self.joints, self.shape, self.dt, self.ops = arms, joints, n, dt, ops
        gains = getattr(self, "gains", None)
        if gains is not None:
            self.joint_gains = joint_gains(gains, joints)
        nan = ops.full(n, math.nan)
        self.s = self.v_fa = self.f_hat = self.g_hat = nan
        # On floats a law that opts in runs a step generated from its own (see
        # `specialise`); on arrays, and for the others, its own step serves.
        if ops.scalar:
            specialise_mod.install(self)
        else:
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
            v, N m: a float on `ops.FLOAT`, (B, n) on `ops.ARRAY` (the inputs' shape).
        """
        raise NotImplementedError

    def on_plant_change(self, params: ArmParams) -> None:
        """Told when the true plant changes mid-run (a payload); only the oracle listens."""


def joint_gains(gains: G, n: int) -> G:
    """`gains` as a law on n hinges reads them: each per-joint field (the class's
    PER_JOINT) that holds a tuple of n becomes an (n,) array in dof order, which
    broadcasts over the (B, n) numbers of a step, or a float on one hinge (so that the
    single hinge's float path reads plain floats); a field of one number stays that number.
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
