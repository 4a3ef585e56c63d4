"""The live viewer: one run in MuJoCo's own viewer, in real time, with the reference ghost.

`mujoco.viewer.launch_passive` opens the viewer on the arm's MjModel and MjData; the one
closed loop steps them as in any run (`closed_loop.core.simulate`) and, every frame's worth
of ticks, waits for the wall clock to catch up with the simulated time, draws the reference
arm at theta_d as a translucent ghost (the same geoms as the video's) and syncs the window.
Closing the window stops the run as Ctrl-C does: what ran is kept and marked interrupted.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

from arm_control import interrupts
from arm_control.closed_loop.core import Interrupted, simulate
from arm_control.closed_loop.trace import Trace
from arm_control.control.law import Law
from arm_control.errors import OptionError
from arm_control.outputs import bodies, video
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario.spec import Scenario
from arm_control.signals import reference

#: Frames per second the window is synced at.
FPS = 60


#: Asks GLFW, in a child process, whether it can open the display; prints why not.
_PROBE = """
import sys, glfw
why = []
glfw.set_error_callback(lambda code, text: why.append(text.decode(errors="replace")))
ok = glfw.init()
print(why[-1] if why else "GLFW could not start")
if ok:
    glfw.terminate()
sys.exit(0 if ok else 1)
"""


def check_display() -> None:
    """Raises OptionError where the viewer could not open a window: no display, or one that
    cannot be opened (DISPLAY=:99 with no server, WAYLAND_DISPLAY alone where GLFW speaks
    X11). MuJoCo would otherwise end the run with "could not initialize GLFW"."""
    from arm_control.outputs import gl

    gl.check("--viewer")
    hint = "use --video FILE.mp4 or --rrd FILE here, or run under xvfb-run"
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise OptionError(f"--viewer needs a display (DISPLAY is not set); {hint}")
    # In a child: the variable names a display, only opening it tells whether it is
    # there, and a GL library that crashes must not take this process with it.
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=20
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise OptionError(f"--viewer: cannot open the display ({exc}); {hint}") from None
    if probe.returncode != 0:
        why = " ".join(probe.stdout.split()) or "GLFW could not start"
        shown = ", ".join(
            f"{k}={os.environ[k]}" for k in ("DISPLAY", "WAYLAND_DISPLAY") if os.environ.get(k)
        )
        raise OptionError(f"--viewer cannot open the display {shown} ({why}); {hint}")


def run_live(scenario: Scenario, law: Law, plant: MujocoArm, *, speed: float = 1.0) -> Trace:
    """Run `law` on `plant` in the viewer, `speed` times real time.

    Raises:
        OptionError: no display, or the plant is not the MuJoCo arm.
        Interrupted: Ctrl-C or the window closed, carrying what ran.
    """
    check_display()
    if not isinstance(plant, MujocoArm):
        raise OptionError("--viewer shows the MuJoCo arm; this scenario's plant is analytic")
    import mujoco.viewer

    model, data = plant.model, plant.data
    ghost = mujoco.MjData(model)
    adrs = model.jnt_qposadr[bodies.hinges(model)]
    xd = scenario.reference
    dt = scenario.run.control_dt
    duration = scenario.run.duration
    every = max(1, round(1.0 / (FPS * dt)))
    before = set(threading.enumerate())
    try:
        handle = mujoco.viewer.launch_passive(model, data)
    except KeyboardInterrupt:
        # Cut while the window opened: a run of no tick, kept and marked as any other.
        raise Interrupted(_cut_at_once(scenario, law, plant)) from None
    with handle.lock():
        aim(handle.cam, camera_for(model))
    # The viewer draws from a daemon thread of its own; left running at exit, its teardown
    # races the interpreter's and crashes the process (seen under Xvfb), so it is joined.
    drawing = set(threading.enumerate()) - before
    trace: Trace | None = None
    cut = False
    try:
        start: list[float | None] = [None]

        def frame(fraction: float) -> None:
            if not handle.is_running():
                raise KeyboardInterrupt  # the window was closed
            t = fraction * duration
            began = start[0]
            if began is None:
                # The clock starts at the loop's first frame, not before the run's set-up
                # (which a loaded machine can make take longer than the first frames).
                began = start[0] = time.perf_counter() - t / speed
            ghost.qpos[adrs] = _theta_d(xd, t, len(adrs))
            mujoco.mj_kinematics(model, ghost)
            with handle.lock():
                handle.user_scn.ngeom = 0
                video.add_ghost(model, ghost, handle.user_scn)
            handle.sync()
            late = began + t / speed - time.perf_counter()
            if late > 0:
                time.sleep(late)

        frame(0.0)
        start[0] = None
        trace = simulate(scenario, law, plant=plant, progress=frame, progress_ticks=every)
    except Interrupted as stop:
        trace, cut = stop.trace, True
    except KeyboardInterrupt:
        cut = True  # before the first tick: the run is made below, cut at once
    finally:
        # A signal while the window closes (its thread is joined) must not lose the run:
        # it is recorded here and counted as the interrupt it is.
        with interrupts.recorded() as late:
            handle.close()
            for thread in drawing:
                thread.join(timeout=5.0)
    if trace is None:
        trace = _cut_at_once(scenario, law, plant)
    if cut or late:
        # A signal as the window closed after the last tick leaves a whole run: it is
        # written as such (status "ok"), and the command ends as it would have.
        raise Interrupted(trace)
    return trace


def _cut_at_once(scenario: Scenario, law: Law, plant: MujocoArm) -> Trace:
    """The run stopped at its first tick: the trace of a run interrupted before it began."""

    def stop(fraction: float) -> None:
        raise KeyboardInterrupt

    try:
        return simulate(scenario, law, plant=plant, progress=stop, progress_ticks=1)
    except Interrupted as got:
        return got.trace


#: (width, height) the viewer's camera is framed for, pixels: a 16:9 window.
WINDOW = (1280, 720)


def camera_for(model: Any) -> Any:
    """The camera the viewer opens on: the one the video renders from (the model's first
    camera where it sees the arm's whole swing, else a free camera framed on the swing),
    never MuJoCo's default free camera, from which an arm can swing out of the frame."""
    return video.pick_camera(model, None, WINDOW, (0.05, 0.95))


def aim(cam: Any, picked: Any) -> None:
    """Point the viewer's MjvCamera `cam` at `picked`: a model camera's id, or a free
    camera (an MjvCamera) whose lookat, distance and angles are copied."""
    import mujoco

    if isinstance(picked, int):
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = picked
        return
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = picked.lookat
    cam.distance = picked.distance
    cam.azimuth = picked.azimuth
    cam.elevation = picked.elevation


def _theta_d(spec: Any, t: float, n: int) -> np.ndarray:
    """The reference angle of each of the n joints at time t (rad), shape (n,)."""
    return np.asarray(reference.evaluate(spec, t, n)[0], dtype=float).reshape(n)
