"""Open loop: a precomputed torque sequence played back, each value held for some ticks."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.control.law import Law, Shape
from arm_control.control.ops import ARRAY, Ops


class OpenLoop(Law):
    """v_k = u[k // hold]: a plan replayed without feedback (the physical limit's check).

    Args:
        u: the torques, N m at the joint, one per interval of `hold` ticks: (N,) for one
            joint, (N, n) for n; past the end the last one is held.
        hold: control ticks per value, >= 1.
    """

    name = "open_loop"

    def __init__(self, u: npt.ArrayLike, hold: int = 1):
        a = np.asarray(u, dtype=float)
        # One joint: Python floats (the float path); n joints: one (n,) row per interval.
        self.u: list[Any] = (
            [float(x) for x in a.reshape(-1)] if a.ndim <= 1 or a.shape[1] == 1
            else [row.copy() for row in a.reshape(len(a), -1)]
        )  # fmt: skip
        if not self.u:
            raise ValueError("OpenLoop needs at least one torque")
        self.hold = checks.integer(hold, "hold", minimum=1)

    def reset(self, n: Shape, dt: float, ops: Ops = ARRAY) -> None:
        super().reset(n, dt, ops)
        self.k = 0

    def step(self, theta: Any, omega: Any, acc: Any, xd: Any, xd_dot: Any, xd_ddot: Any) -> Any:
        v = self.u[min(self.k // self.hold, len(self.u) - 1)]
        self.k += 1
        return v + theta * 0.0
