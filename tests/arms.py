"""Arms that nobody tuned, for every part's tests: random n-link MJCFs that the plant accepts.

`random_arm(seed)` writes an arm of 1 to 7 hinges, each driven by one torque motor, with
random names (joints, bodies and motors, the motors listed in an order unrelated to the
joints'), masses, lengths, inertias, gears, ctrlranges, damping, armature, friction loss,
joint ranges, timestep and a tool welded to some links; the layout is a planar chain in a
vertical plane (the shape of models/two_link.xml), a chain in 3D with random hinge axes,
or a branched tree. Alongside the XML it gives what the arm must read back (the hinges in
dof order, their saturation ctrlrange x gear, each link's bodies), so a test checks the
plant against what was written, not against the plant's own reading.

A single hinge is always an arm of eq. (30) (a horizontal axis, its centre of mass level
with the hinge at qpos = 0, positive angles lifting it), since the single-hinge plant checks
that.

    from arms import random_arm, random_scenario
    arm = random_arm(3)                 # or random_arm(3, n=7, layout="tree")
    path = arm.write(tmp_path)          # tmp_path / "arm.xml"
    toml = random_scenario(arm, tmp_path)   # a scenario on it: scenario.load(toml)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

LAYOUTS = ("planar", "chain3d", "tree")
_LETTERS = np.array(list("abcdefghijklmnopqrstuvwxyz"))


@dataclass(frozen=True)
class RandomArm:
    """A random arm's MJCF and what the plant must read from it.

    Attributes:
        xml: the MJCF text.
        seed, layout: what made it.
        joints: the hinges' names in dof order (n).
        motors: joints[i]'s motor's name.
        gears, ctrl: joints[i]'s motor's gear and ctrlrange half-width (ctrl units).
        umax: the saturation at each joint, ctrl x gear, N m.
        masses: each link's body masses, as written, by body name.
        link_bodies: for joint i, the names of the bodies it moves and the next joint does
            not (its link and any tool welded to it).
        ranges: each joint's range, rad, or None where unlimited.
    """

    xml: str
    seed: int
    layout: str
    joints: tuple[str, ...]
    motors: tuple[str, ...]
    gears: np.ndarray
    ctrl: np.ndarray
    masses: dict[str, float]
    link_bodies: tuple[tuple[str, ...], ...]
    ranges: tuple[tuple[float, float] | None, ...]

    @property
    def n(self) -> int:
        return len(self.joints)

    @property
    def umax(self) -> np.ndarray:
        return self.ctrl * self.gears

    def motor_line(self, i: int) -> str:
        """The XML line of joints[i]'s motor, for tests that edit it."""
        return next(line for line in self.xml.splitlines() if f'name="{self.motors[i]}"' in line)

    @property
    def timestep(self) -> float:
        return float(self.xml.split('timestep="', 1)[1].split('"', 1)[0])

    def write(self, folder: Path, name: str = "arm.xml", xml: str | None = None) -> Path:
        """Write the MJCF (or an edited `xml`) into `folder`; the path."""
        p = Path(folder) / name
        p.write_text(self.xml if xml is None else xml)
        return p


def _word(rng: np.random.Generator, k: int = 5) -> str:
    return "".join(rng.choice(_LETTERS, k))


def _fmt(x: np.ndarray | float) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(x))


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def random_arm(seed: int, n: int | None = None, layout: str | None = None) -> RandomArm:
    """A random arm of n hinges (1 to 7 when None; any n >= 1 for tests of the refusals)
    in `layout` (one of LAYOUTS; random when None; a tree needs n >= 3, else a chain)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 8)) if n is None else n
    layout = str(rng.choice(LAYOUTS)) if layout is None else layout
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if n == 1:
        layout = "planar"  # the single hinge of eq. (30)
    elif layout == "tree" and n < 3:
        layout = "chain3d"
    # Link k hangs from link parent[k] (-1: the base); a chain hangs each from the last.
    parent = [-1] + [k - 1 for k in range(1, n)]
    if layout == "tree":
        for k in range(2, n):
            if rng.random() < 0.5:
                parent[k] = int(rng.integers(0, k))
        if all(parent[k] == k - 1 for k in range(1, n)):
            parent[n - 1] = int(rng.integers(0, n - 2))  # at least one branch
    names = [f"{_word(rng)}_{k}" for k in range(n)]  # joint names, unique by the suffix
    bodies = [f"link_{_word(rng, 4)}_{k}" for k in range(n)]
    tools = {k: f"tool_{_word(rng, 3)}_{k}" for k in range(n) if rng.random() < 0.3}
    masses: dict[str, float] = {}
    children: dict[int, list[int]] = {}
    for k in range(1, n):
        children.setdefault(parent[k], []).append(k)
    order: list[int] = []  # the links in the order MuJoCo numbers them: depth first
    ranges: dict[int, tuple[float, float] | None] = {}

    def body(k: int, indent: str) -> list[str]:
        order.append(k)
        length = float(rng.uniform(0.1, 0.6))
        mass = float(rng.uniform(0.2, 5.0))
        masses[bodies[k]] = mass
        if layout == "planar":
            axis = np.array([0.0, -1.0, 0.0])
            com = np.array([length / 2, 0.0, 0.0])
            quat = np.array([1.0, 0.0, 0.0, 0.0])
        else:
            axis = _unit(rng)
            com = rng.uniform(-0.3, 0.3, 3)
            quat = rng.normal(size=4)
            quat /= np.linalg.norm(quat)
        pos = np.zeros(3) if k == 0 else np.array([float(rng.uniform(0.1, 0.6)), 0.0, 0.0])
        if layout != "planar" and k > 0:
            pos = rng.uniform(-0.4, 0.4, 3)
        moments = np.sort(rng.uniform(0.002, 0.1, 3))
        moments[2] = min(moments[2], 0.95 * (moments[0] + moments[1]))  # physical
        damping = 0.0 if rng.random() < 0.2 else float(rng.uniform(0.05, 3.0))
        armature = 0.0 if rng.random() < 0.3 else float(rng.uniform(0.001, 0.2))
        friction = 0.0 if rng.random() < 0.6 else float(rng.uniform(0.01, 0.3))
        limited = n > 1 and rng.random() < 0.5
        lo, hi = -float(rng.uniform(1.0, 3.0)), float(rng.uniform(1.0, 3.0))
        ranges[k] = (lo, hi) if limited else None
        rng_attr = f' range="{lo:.17g} {hi:.17g}"' if limited else ""
        lines = [
            f'{indent}<body name="{bodies[k]}" pos="{_fmt(pos)}" quat="{_fmt(quat)}">',
            f'{indent}  <joint name="{names[k]}" type="hinge" axis="{_fmt(axis)}" '
            f'damping="{damping:.17g}" armature="{armature:.17g}" '
            f'frictionloss="{friction:.17g}"{rng_attr}/>',
            f'{indent}  <inertial pos="{_fmt(com)}" mass="{mass:.17g}" '
            f'diaginertia="{_fmt(rng.permutation(moments))}"/>',
            f'{indent}  <geom type="capsule" size="0.02" fromto="0 0 0 {_fmt(2 * com)}" '
            'contype="0" conaffinity="0" mass="0"/>',
        ]
        if k in tools:  # welded to the link: it belongs to the link's mass
            tool_mass = float(rng.uniform(0.05, 1.0))
            masses[tools[k]] = tool_mass
            tip = np.array([length, 0.0, 0.0])
            lines += [
                f'{indent}  <body name="{tools[k]}" pos="{_fmt(tip)}">',
                f'{indent}    <inertial pos="0 0 0" mass="{tool_mass:.17g}" '
                'diaginertia="0.001 0.001 0.001"/>',
                f"{indent}  </body>",
            ]
        for c in children.get(k, []):
            lines += body(c, indent + "  ")
        lines.append(f"{indent}</body>")
        return lines

    base = f"base_{_word(rng, 3)}"
    tree = body(0, "      ")
    joints = tuple(names[k] for k in order)
    motors = tuple(f"m{_word(rng, 3)}_{k}" for k in order)
    gears = rng.uniform(0.5, 5.0, n)
    ctrl = rng.uniform(1.0, 30.0, n)
    motor_lines = [
        f'    <motor name="{motors[i]}" joint="{joints[i]}" gear="{gears[i]:.17g}" '
        f'ctrlrange="{-ctrl[i]:.17g} {ctrl[i]:.17g}"/>'
        for i in rng.permutation(n)
    ]
    xml = "\n".join(
        [
            f'<mujoco model="random_{seed}">',
            '  <compiler angle="radian" autolimits="true"/>',
            f'  <option timestep="{rng.choice([0.0005, 0.001, 0.002])}" gravity="0 0 -9.81"/>',
            "  <worldbody>",
            f'    <body name="{base}" pos="0 0 1">',
            '      <geom type="sphere" size="0.05" contype="0" conaffinity="0"/>',
            *tree,
            "    </body>",
            "  </worldbody>",
            "  <actuator>",
            *motor_lines,
            "  </actuator>",
            "</mujoco>",
        ]
    )
    link_bodies = tuple((bodies[k], tools[k]) if k in tools else (bodies[k],) for k in order)
    return RandomArm(
        xml=xml,
        seed=seed,
        layout=layout,
        joints=joints,
        motors=motors,
        gears=gears,
        ctrl=ctrl,
        masses=masses,
        link_bodies=link_bodies,
        ranges=tuple(ranges[k] for k in order),
    )


def random_scenario(
    arm: RandomArm, folder: Path, *, duration: float = 0.5, name: str = "s.toml"
) -> Path:
    """A scenario file on `arm` (written beside it as arm.xml), with every per-joint number a
    list of n: a sine per joint inside the joint's range, [plant] umax = 0.8 x the MJCF's,
    an initial state off the reference, a sine disturbance, and a control_dt of 1 to 4
    timesteps. The path of the TOML."""
    rng = np.random.default_rng(arm.seed + 7919)
    arm.write(folder, "arm.xml")
    n = arm.n
    lo = np.array([r[0] if r else -2.0 for r in arm.ranges])
    hi = np.array([r[1] if r else 2.0 for r in arm.ranges])
    offset = (lo + hi) / 2 + rng.uniform(-0.1, 0.1, n) * (hi - lo)
    amplitude = rng.uniform(0.1, 0.4, n) * np.minimum(offset - lo, hi - offset)
    theta0 = offset + rng.uniform(-0.5, 0.5, n) * amplitude

    def vec(a: np.ndarray) -> str:
        return "[" + ", ".join(f"{float(v):.17g}" for v in a) + "]"

    lines = [
        f'name = "random_{arm.seed}"',
        "[plant]",
        'model = "arm.xml"',
        f"umax = {vec(0.8 * arm.umax)}",
        "[initial]",
        f"theta = {vec(theta0)}",
        f"omega = {vec(rng.uniform(-0.2, 0.2, n))}",
        "[reference]",
        'kind = "sine"',
        f"amplitude = {vec(amplitude)}",
        f"omega = {vec(rng.uniform(0.5, 3.0, n))}",
        f"phase = {vec(rng.uniform(-np.pi, np.pi, n))}",
        f"offset = {vec(offset)}",
        "[disturbance]",
        'kind = "sine"',
        f"amplitude = {vec(0.05 * arm.umax)}",
        f"omega = {vec(rng.uniform(0.5, 3.0, n))}",
        "[run]",
        f"duration = {duration}",
        f"control_dt = {arm.timestep * int(rng.integers(1, 5)):.17g}",
        f"seed = {int(rng.integers(0, 1000))}",
    ]
    p = Path(folder) / name
    p.write_text("\n".join(lines) + "\n")
    return p
