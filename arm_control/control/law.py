"""The interface every control law implements: reset once per run, then one step per tick."""

from __future__ import annotations

import math
from typing import Any

from arm_control import checks
from arm_control.control import ops as ops_mod
from arm_control.control import specialise as specialise_mod
from arm_control.plant.params import ArmParams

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
