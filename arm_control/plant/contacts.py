"""Which bodies of a compiled model can touch: MuJoCo's collision filter, read once for every
command, so that contacts are named and treated the same everywhere.

Two geoms can collide, as MuJoCo decides it before any distance is computed, when contacts
are not disabled, their bitmasks match ((contype1 & conaffinity2) or (contype2 &
conaffinity1)), their bodies are not welded together, they are not a parent and its child
(with the parent filter on, neither being the world), and no `<exclude>` names the pair;
an explicit `<pair>` makes two geoms collide whatever their bitmasks. Whether they ever do
touch depends on the motion; what can collide is what a controller, an identification or
the physical limit (whose rigid-body dynamics have no contacts) must be told about.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from arm_control.plant.hinges import plain_name

_BODY = mujoco.mjtObj.mjOBJ_BODY
#: How to switch a geom's contacts off, as every message says it.
HOW_TO_SWITCH_OFF = 'set contype="0" conaffinity="0" on their geoms (or <flag contact="disable"/>)'


@dataclass(frozen=True)
class Contacts:
    """The pairs of bodies whose geoms can collide, by name ("world" for the world body)."""

    pairs: tuple[tuple[str, str], ...]

    def __bool__(self) -> bool:
        return bool(self.pairs)

    def describe(self, most: int = 3) -> str:
        """The pairs in words, the first `most` of them: "'forearm' and 'world', ..."."""
        shown = [f"{a!r} and {b!r}" for a, b in self.pairs[:most]]
        more = len(self.pairs) - most
        return ", ".join(shown) + (f" and {more} more pair(s)" if more > 0 else "")

    def message(self) -> str:
        """One sentence: which bodies can touch, and how to switch contacts off."""
        return f"bodies {self.describe()} can touch (contacts are on); {HOW_TO_SWITCH_OFF}"


def _body_name(model: mujoco.MjModel, b: int) -> str:
    return "world" if b == 0 else plain_name(model, _BODY, b)


def _filtered(model: mujoco.MjModel, b1: int, b2: int) -> bool:
    """Whether MuJoCo's body filter excludes every contact between bodies b1 and b2."""
    w1, w2 = int(model.body_weldid[b1]), int(model.body_weldid[b2])
    if w1 == w2:
        return True
    if not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT:
        p1 = int(model.body_weldid[model.body_parentid[w1]])
        p2 = int(model.body_weldid[model.body_parentid[w2]])
        if w1 and w2 and (w1 == p2 or w2 == p1):
            return True
    return False


def colliding(model: mujoco.MjModel) -> Contacts:
    """The pairs of bodies of `model` whose geoms can collide (none when contacts are off)."""
    if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT:
        return Contacts(())
    excluded = {
        tuple(sorted((int(a), int(b))))
        for a, b in zip(
            (model.exclude_signature >> 16) & 0xFFFF, model.exclude_signature & 0xFFFF, strict=True
        )
    }
    found: set[tuple[int, int]] = set()
    for p in range(model.npair):
        b1 = int(model.geom_bodyid[model.pair_geom1[p]])
        b2 = int(model.geom_bodyid[model.pair_geom2[p]])
        found.add((min(b1, b2), max(b1, b2)))
    contype, conaff, body = model.geom_contype, model.geom_conaffinity, model.geom_bodyid
    live = [g for g in range(model.ngeom) if contype[g] or conaff[g]]
    for i, g1 in enumerate(live):
        for g2 in live[i + 1 :]:
            if not (contype[g1] & conaff[g2] or contype[g2] & conaff[g1]):
                continue
            b1, b2 = sorted((int(body[g1]), int(body[g2])))
            if (b1, b2) in found or (b1, b2) in excluded or _filtered(model, b1, b2):
                continue
            found.add((b1, b2))
    return Contacts(tuple((_body_name(model, a), _body_name(model, b)) for a, b in sorted(found)))
