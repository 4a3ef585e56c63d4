"""The true model of B different arms as one estimator: the batched oracle's f, g and phi."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from arm_control.control import ops
from arm_control.control.estimators import GAIN_KINDS
from arm_control.plant.params import ArmParams


class BatchModelEstimator:
    """Each arm's own analytic model, for laws run over a batch of different arms.

    The same equations as `estimators.true_f` and `true_g`, with the constants as (B,)
    arrays, one entry per arm:

        f(x) = -(d x2 + m g l cos x1) / I,   g(x) = 1 / I  (or (1 + x1 + x2) / I)  (eq. 30),
        phi(v) = clip(v, -umax, umax) - v,

    so `laws.SMC(gains, BatchModelEstimator(...), "oracle")` is, arm by arm, the single-arm
    `laws.Oracle` of eq. (8): it knows f, g and the saturation, never the disturbance.

    Args:
        mass: m, kg, (B,).
        inertia: I about the hinge, kg m^2, (B,).
        damping: d, N m s/rad, (B,).
        gravity_torque: m g l, N m, (B,).
        umax: the saturation, N m, a float or (B,).
        gain: "physical" (g = 1/I, the MJCF) or "paper" (g = (1 + x1 + x2)/I).
        gravity: g, m/s^2, and length: l, m, if known; `scaled_mass` then recomputes m g l
            as `ArmParams.gravity_torque` does, bit for bit.
    """

    def __init__(
        self,
        mass: npt.ArrayLike,
        inertia: npt.ArrayLike,
        damping: npt.ArrayLike,
        gravity_torque: npt.ArrayLike,
        umax: npt.ArrayLike,
        gain: str = "physical",
        *,
        gravity: float | None = None,
        length: float | None = None,
    ):
        if gain not in GAIN_KINDS:
            raise ValueError(f"gain must be one of {', '.join(GAIN_KINDS)}, got {gain!r}")
        self.mass = np.array(mass, dtype=float)
        self.inertia = np.array(inertia, dtype=float)
        self.damping = np.array(damping, dtype=float)
        self.gravity_torque = np.array(gravity_torque, dtype=float)
        shapes = {a.shape for a in (self.mass, self.inertia, self.damping, self.gravity_torque)}
        if len(shapes) != 1 or self.mass.ndim != 1:
            raise ValueError(
                f"mass, inertia, damping and gravity_torque must be (B,), got {shapes}"
            )
        if not (np.all(self.inertia > 0) and np.all(self.mass > 0)):
            raise ValueError("every arm's mass and inertia must be > 0")
        self.umax = np.array(umax, dtype=float) if np.ndim(umax) else float(umax)  # type: ignore[arg-type]
        self.gain = gain
        self._gravity, self._length = gravity, length
        # 1/I once: g does not depend on the state for the physical arm.
        self._inv_inertia = 1.0 / self.inertia

    @classmethod
    def from_scales(
        cls,
        nominal: ArmParams,
        mass_scale: npt.ArrayLike,
        damping_scale: npt.ArrayLike,
        gain: str = "physical",
    ) -> BatchModelEstimator:
        """Arms whose constants are `nominal.scaled(mass_scale[b], damping_scale[b])`.

        The arithmetic is that of `ArmParams.scaled` and `ArmParams.gravity_torque`, so arm b
        has exactly the constants of the single-arm plant built with those scales.

        Args:
            nominal: the model-file arm.
            mass_scale: true mass / nominal mass, (B,); the inertia scales with it.
            damping_scale: true damping / nominal damping, (B,).
            gain: as for the constructor.
        """
        ms = np.asarray(mass_scale, dtype=float)
        ds = np.asarray(damping_scale, dtype=float)
        mass = nominal.mass * ms
        return cls(
            mass=mass,
            inertia=nominal.inertia * ms,
            damping=nominal.damping * ds,
            gravity_torque=mass * nominal.gravity * nominal.length,
            umax=nominal.umax,
            gain=gain,
            gravity=nominal.gravity,
            length=nominal.length,
        )

    def scaled_mass(self, ratio: npt.ArrayLike) -> BatchModelEstimator:
        """The same arms with mass and inertia times `ratio` (a payload), as `ArmParams.scaled`.

        m g l is recomputed from the new mass, as `ArmParams.gravity_torque` is: (m g) l.
        """
        r = np.asarray(ratio, dtype=float)
        mass = self.mass * r
        if self._gravity is not None and self._length is not None:
            gravity_torque = mass * self._gravity * self._length
        else:
            gravity_torque = self.gravity_torque * r
        return BatchModelEstimator(
            mass,
            self.inertia * r,
            self.damping,
            gravity_torque,
            self.umax,
            self.gain,
            gravity=self._gravity,
            length=self._length,
        )

    def fg(self, theta: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        """f (rad/s^2) and g (rad/s^2 per N m) of each arm at its state, each (B,)."""
        f = -(self.damping * omega + self.gravity_torque * ops.cos(theta)) / self.inertia
        if self.gain == "paper":
            return f, (1.0 + theta + omega) / self.inertia
        return f, self._inv_inertia

    def phi(self, theta: Any, omega: Any, v: Any) -> np.ndarray:
        """phi = clip(v, -umax, umax) - v, N m, (B,): the saturation, known exactly."""
        return np.clip(v, -self.umax, self.umax) - v
