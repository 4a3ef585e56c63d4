"""MUJOCO_GL checked before MuJoCo reads it: a wrong value refuses rendering, not every command.

MuJoCo reads MUJOCO_GL once, when it is first imported, and raises on a value it does not
know, so that `import mujoco` fails and with it every command, --help included. The command
line calls `sanitise` before anything imports MuJoCo: a wrong value is put aside (MuJoCo is
then imported with rendering disabled) and `check` refuses, in one line, only what renders
(simulate --video, --viewer, compare's video).
"""

from __future__ import annotations

import os
import sys

from arm_control.errors import OptionError

#: The values MuJoCo takes for MUJOCO_GL on this system (lower case, stripped), as its
#: mujoco/rendering/classic/gl_context.py lists them.
_OFF = ("disable", "disabled", "off", "false", "0")
_ON = ("enable", "enabled", "on", "true", "1", "glfw", "")
_PLATFORM = {"linux": ("glx", "egl", "osmesa"), "win32": ("wgl",), "darwin": ("cgl",)}

#: The MUJOCO_GL value put aside by `sanitise`, if it was wrong.
_refused: list[str] = []


def backends() -> tuple[str, ...]:
    """The rendering backends MUJOCO_GL may name here (e.g. egl, osmesa, glx, glfw)."""
    return (*_PLATFORM.get(sys.platform, ()), "glfw")


def sanitise() -> None:
    """Put a MUJOCO_GL that MuJoCo would refuse aside, before MuJoCo is imported."""
    value = os.environ.get("MUJOCO_GL")
    if value is None:
        return
    known = (*_OFF, *_ON, *_PLATFORM.get(sys.platform, ()))
    if value.lower().strip() not in known:
        _refused[:] = [value]
        os.environ["MUJOCO_GL"] = "disable"


def check(what: str) -> None:
    """Refuse `what` (e.g. "--video") when MUJOCO_GL named no backend.

    Raises:
        OptionError: one line naming the value and the backends there are.
    """
    if _refused:
        raise OptionError(
            f"{what}: MUJOCO_GL={_refused[0]!r} is not a rendering backend; set it to one of "
            f"{', '.join(backends())}, or unset it"
        )
