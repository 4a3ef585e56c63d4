"""Episodes around a scenario: drawn up front from a seed, one row per episode.

`draw(scenario, n, seed, family)` draws every episode before anything runs, as one (N, 6)
block of `np.random.default_rng(seed).random` read row by row, so episode i's parameters
depend on the seed and i alone: chunking, resuming or a larger N never change them.

A family names what its episodes vary (`FAMILIES`); every quantity it does not name keeps
the scenario's own value (scale 1, no extra disturbance). The comparison's scenarios each
draw the family of their name: `nominal` only theta0, `disturbance` theta0 and a sine
disturbance, `mismatch` theta0 and the mass and damping, `noise` theta0 and the noise
seed, `payload` theta0 and the payload's mass (landing at the scenario's time).
`randomised` draws everything but the payload at once, and is what a sweep draws. Each
quantity, when drawn, is:

- `mass_scale` x U[0.8, 1.2]: every body the hinge moves has its mass and inertia
  scaled, so m, I and m g l scale together (on top of the scenario's own mass_scale);
- `damping_scale` x U[0.7, 1.3] (on top of the scenario's);
- `theta0` = [initial] theta + U[-0.3, 0.3] rad, stored as the absolute angle;
- a sine torque `dist_amplitude` sin(`dist_omega` t), amplitude ~ U[0, 2] N m, frequency
  ~ U[0.5, 5] rad/s, added to the scenario's own disturbance;
- `noise_seed` = floor(u 2^53), an exact integer: the seed of the episode's velocity noise,
  used only when [sensor] velocity_noise > 0;
- `payload_scale` x U[0.8, 1.2]: the factor on the scenario's [payload] mass_scale, so the
  paper's +30% step (x1.3) becomes a step of x1.04 to x1.56, still at [payload] time.

The payload's time, the sensor, reference and gains are the scenario's. The uniforms of a
row are the same whatever the family, so episode i of `nominal` and of `noise` start from
the same theta0. The payload's uniforms are a stream of their own (the generator seeded
with [seed, 1]), read one per episode, so that adding them left every other draw as it was.

An arm of n > 1 hinges draws the mass of each link, the damping of each joint and the
initial angle of each joint on their own: three (n,) rows per episode from a stream of
their own (the generator seeded with [seed, 2]), in place of the row's first three
uniforms, so that the single hinge's draws are as they were; those fields are then
(N, n).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_control.closed_loop.arms import Arms
from arm_control.scenario.spec import Scenario
from arm_control.signals.disturbance import DisturbanceSpec

# The ranges the episodes are drawn from.
MASS_SCALE = (0.8, 1.2)  # x the scenario's mass (and inertia)
DAMPING_SCALE = (0.7, 1.3)  # x the scenario's joint damping
THETA_OFFSET = 0.3  # rad: theta0 = [initial] theta + U[-THETA_OFFSET, THETA_OFFSET]
DIST_AMPLITUDE = (0.0, 2.0)  # N m, of the sine disturbance
DIST_OMEGA = (0.5, 5.0)  # rad/s, of the sine disturbance
PAYLOAD_SCALE = (0.8, 1.2)  # x the scenario's [payload] mass_scale

#: The draws, for reports.
DRAWS = {
    "mass_scale": MASS_SCALE,
    "damping_scale": DAMPING_SCALE,
    "theta0_offset": (-THETA_OFFSET, THETA_OFFSET),
    "dist_amplitude": DIST_AMPLITUDE,
    "dist_omega": DIST_OMEGA,
    "payload_scale": PAYLOAD_SCALE,
}

#: Each family: the quantities of DRAWS its episodes vary (theta0 is offset in every one).
FAMILIES: dict[str, tuple[str, ...]] = {
    "nominal": ("theta0_offset",),
    "disturbance": ("theta0_offset", "dist_amplitude", "dist_omega"),
    "mismatch": ("theta0_offset", "mass_scale", "damping_scale"),
    "noise": ("theta0_offset", "noise_seed"),
    "payload": ("theta0_offset", "payload_scale"),
    "randomised": ("mass_scale", "damping_scale", "theta0_offset", "dist_amplitude",
                   "dist_omega", "noise_seed"),
}  # fmt: skip
#: The family of a scenario whose name is not one of FAMILIES.
DEFAULT_FAMILY = "randomised"


def family_of(name: str) -> str:
    """The family a scenario of this name draws: its own, or DEFAULT_FAMILY."""
    return name if name in FAMILIES else DEFAULT_FAMILY


def distribution(family: str) -> dict[str, list[float] | str]:
    """What a family draws, each quantity with its range, for the JSON and table headers.

    The noise seed is an integer drawn uniformly, shown as "integer"."""
    return {
        k: ("integer" if k == "noise_seed" else [float(v) for v in DRAWS[k]])
        for k in FAMILIES[family]
    }


def describe(family: str) -> str:
    """A family's distribution in words, e.g. "theta0 offset U[-0.3, 0.3] rad"."""
    units = {"mass_scale": "x", "damping_scale": "x", "theta0_offset": "rad",
             "dist_amplitude": "N m", "dist_omega": "rad/s",
             "payload_scale": "x the scenario's payload mass"}  # fmt: skip
    parts = []
    for k, v in distribution(family).items():
        if isinstance(v, str):
            parts.append(f"{k.replace('_', ' ')} drawn")
        else:
            parts.append(f"{k.replace('_', ' ')} U[{v[0]:g}, {v[1]:g}] {units[k]}")
    return ", ".join(parts)


_FIELDS = (
    "index", "mass_scale", "damping_scale", "theta0", "dist_amplitude", "dist_omega", "noise_seed",
    "payload_scale",
)  # fmt: skip


@dataclass(frozen=True)
class Episodes:
    """The drawn parameters of B episodes, each field (B,); mass_scale, damping_scale and
    theta0 are (B, n) for an arm of n > 1 hinges (per link and joint)."""

    index: np.ndarray  # episode numbers, int
    mass_scale: np.ndarray  # the episode's factor on the scenario's mass and inertia
    damping_scale: np.ndarray  # its factor on the scenario's damping
    theta0: np.ndarray  # rad, the absolute initial angle
    dist_amplitude: np.ndarray  # N m
    dist_omega: np.ndarray  # rad/s
    noise_seed: np.ndarray  # int, seed of the episode's velocity noise
    payload_scale: np.ndarray  # its factor on the scenario's payload mass_scale

    def __len__(self) -> int:
        return len(self.index)

    def subset(self, rows: Any) -> Episodes:
        """The episodes at positions `rows` (an index array, a slice or a mask)."""
        return Episodes(**{k: np.atleast_1d(np.asarray(getattr(self, k)[rows])) for k in _FIELDS})

    def params(self, b: int) -> dict[str, Any]:
        """Episode b's parameters as JSON-ready Python numbers (lists of n per joint for
        an arm of n > 1 hinges)."""

        def joint(a: np.ndarray) -> Any:
            return a[b].tolist() if a.ndim == 2 else float(a[b])

        return {
            "mass_scale": joint(self.mass_scale),
            "damping_scale": joint(self.damping_scale),
            "theta0": joint(self.theta0),
            "dist_amplitude": float(self.dist_amplitude[b]),
            "dist_omega": float(self.dist_omega[b]),
            "noise_seed": int(self.noise_seed[b]),
            "payload_scale": float(self.payload_scale[b]),
        }

    def disturbances(self, scenario: Scenario, b: int) -> tuple[DisturbanceSpec, ...]:
        """Episode b's disturbance torques, summed: the scenario's, and its own sine if any."""
        a, w = float(self.dist_amplitude[b]), float(self.dist_omega[b])
        if a == 0.0:
            return (scenario.disturbance,)
        return (scenario.disturbance, DisturbanceSpec(kind="sine", amplitude=a, omega=w))

    def arms(self, scenario: Scenario) -> Arms:
        """These episodes as the arms of one batched run of `scenario`."""
        p = scenario.plant
        return Arms(
            mass_scale=p.mass_scale * self.mass_scale,
            damping_scale=p.damping_scale * self.damping_scale,
            theta0=self.theta0.astype(float),
            omega0=np.broadcast_to(
                np.asarray(scenario.initial.omega, dtype=float), self.theta0.shape
            ).copy(),
            disturbances=tuple(self.disturbances(scenario, b) for b in range(len(self))),
            noise_seeds=self.noise_seed.astype(np.int64),
            payload_scale=scenario.payload.mass_scale * self.payload_scale.astype(float),
        )


def _between(u: np.ndarray, lo_hi: tuple[float, float]) -> np.ndarray:
    lo, hi = lo_hi
    return lo + (hi - lo) * u


def draw(scenario: Scenario, n: int, seed: int, family: str = DEFAULT_FAMILY) -> Episodes:
    """Draw the parameters of episodes 0 .. n-1 (see the module docstring).

    Args:
        scenario: gives the initial angle the offsets are drawn around.
        n: the number of episodes, >= 1.
        seed: the seed of `np.random.default_rng`, >= 0.
        family: one of FAMILIES: which quantities vary; the others keep their neutral
            value (scale 1, amplitude 0, and the noise seed drawn but unused without noise).

    Returns:
        The episodes; episode i's parameters depend on `seed`, `family` and i only.
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
    drawn = FAMILIES[family]
    # One row of six uniforms per episode, read in order: a prefix of a longer sweep.
    u = np.random.default_rng(seed).random((n, 6))
    ones = np.ones(n)

    def pick(key: str, col: int, neutral: np.ndarray) -> np.ndarray:
        return _between(u[:, col], DRAWS[key]) if key in drawn else neutral

    mass = pick("mass_scale", 0, ones)
    damping = pick("damping_scale", 1, ones)
    offset = pick("theta0_offset", 2, np.zeros(n))
    joints = scenario.arm.n_joints
    if joints > 1:
        # Per link and joint, from a stream of their own (see the module docstring).
        v = np.random.default_rng([seed, 2]).random((n, 3, joints))
        full = np.ones((n, joints))

        def pick_joints(key: str, row: int, neutral: np.ndarray) -> np.ndarray:
            return _between(v[:, row], DRAWS[key]) if key in drawn else neutral

        mass = pick_joints("mass_scale", 0, full)
        damping = pick_joints("damping_scale", 1, full)
        offset = pick_joints("theta0_offset", 2, np.zeros((n, joints)))
    return Episodes(
        index=np.arange(n),
        mass_scale=mass,
        damping_scale=damping,
        theta0=np.asarray(scenario.initial.theta, dtype=float) + offset,
        dist_amplitude=pick("dist_amplitude", 3, np.zeros(n)),
        dist_omega=pick("dist_omega", 4, ones),
        # random() gives k / 2^53, so this is the integer k exactly.
        noise_seed=(u[:, 5] * 2.0**53).astype(np.int64),
        payload_scale=_payload_scales(seed, n) if "payload_scale" in drawn else ones,
    )


def _payload_scales(seed: int, n: int) -> np.ndarray:
    """The payload factors of episodes 0 .. n-1: a stream of its own, one uniform each."""
    return _between(np.random.default_rng([seed, 1]).random(n), PAYLOAD_SCALE)
