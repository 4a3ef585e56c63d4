"""What the controller measures: the angle, the velocity with its noise, and the acceleration."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_control import checks


@dataclass(frozen=True)
class SensorSpec:
    """What the controller measures.

    Without noise, omega and the acceleration come from the simulator. With velocity
    noise, omega gets white noise at each control tick and the acceleration is no longer
    read from the simulator: it is the difference of the measured velocity, as on an
    encoder-only arm.
    """

    velocity_noise: float = 0.0  # rad/s RMS, white, added to omega at each control tick

    def __post_init__(self) -> None:
        checks.number(self.velocity_noise, "velocity_noise", minimum=0, unit="rad/s")


def noise_table(
    spec: SensorSpec, ticks: int, seeds: Sequence[int], n: int | None = None
) -> np.ndarray | None:
    """The velocity noise of each arm at each tick, rad/s, (ticks, B), or (ticks, B, n) for
    n joints; None without noise.

    Arm b's noise is `np.random.default_rng(seeds[b]).normal(0, sigma, (ticks, n))` (for n
    None, `(ticks,)`: the same draws as n = 1), so an arm gets the same noise whether it
    runs alone or in a batch.
    """
    sigma = spec.velocity_noise
    if sigma <= 0:
        return None
    shape = (ticks,) if n is None else (ticks, n)
    out = np.empty((ticks, len(seeds), *shape[1:]))
    for b, seed in enumerate(seeds):
        out[:, b] = np.random.default_rng(int(seed)).normal(0.0, sigma, shape)
    return out


class Sensor:
    """The measurement at each tick, on (B,) or (B, n) arrays.

    `measure(k, omega, acc)` takes the true velocity at tick k and the simulator's
    acceleration paired with the previous tick (see `closed_loop.core`), and returns
    what the controller sees: both unchanged without noise; with noise, omega + n_k and
    the difference (omega_k - omega_{k-1}) / dt of the measured velocity, 0 at k = 0.
    """

    def __init__(self, noise: np.ndarray | None, dt: float):
        self.noisy = noise is not None
        self.noise: Any = noise
        self.dt = dt
        self.previous: Any = 0.0

    def measure(self, k: int, omega: Any, acc: Any) -> tuple[Any, Any]:
        if not self.noisy:
            return omega, acc
        measured = omega + self.noise[k]
        acc = (measured - self.previous) / self.dt if k > 0 else acc * 0.0
        self.previous = measured
        return measured, acc
