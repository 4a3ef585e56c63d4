"""The live viewer: one run in MuJoCo's own viewer, in real time, with the reference ghost.

`mujoco.viewer.launch_passive` opens the viewer on the arm's MjModel and MjData; the one
closed loop steps them as in any run (`closed_loop.core.simulate`) and, every frame's worth
of ticks, waits for the wall clock to catch up with the simulated time, draws the reference
arm at theta_d as a translucent ghost (the same geoms as the video's) and syncs the window.
Closing the window stops the run as Ctrl-C does: what ran is kept and marked interrupted.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np

from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.trace import Trace
from arm_control.control.law import Law
from arm_control.errors import OptionError
from arm_control.outputs import bodies, video
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario.spec import Scenario
from arm_control.signals import reference

#: Frames per second the window is synced at.
FPS = 60


def check_display() -> None:
    """Raises OptionError without a display: the viewer would end the process outright."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise OptionError(
            "--viewer needs a display (DISPLAY is not set); use --video FILE.mp4 or --rrd "
            "FILE here, or run under xvfb-run"
        )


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
    handle = mujoco.viewer.launch_passive(model, data)
    with handle.lock():
        aim(handle.cam, camera_for(model))
    # The viewer draws from a daemon thread of its own; left running at exit, its teardown
    # races the interpreter's and crashes the process (seen under Xvfb), so it is joined.
    drawing = set(threading.enumerate()) - before
    try:
        start = [time.perf_counter()]

        def frame(fraction: float) -> None:
            if not handle.is_running():
                raise KeyboardInterrupt  # the window was closed
            t = fraction * duration
            ghost.qpos[adrs] = _theta_d(xd, t, len(adrs))
            mujoco.mj_kinematics(model, ghost)
            with handle.lock():
                handle.user_scn.ngeom = 0
                video.add_ghost(model, ghost, handle.user_scn)
            handle.sync()
            late = start[0] + t / speed - time.perf_counter()
            if late > 0:
                time.sleep(late)

        frame(0.0)
        start[0] = time.perf_counter()
        return simulate(scenario, law, plant=plant, progress=frame, progress_ticks=every)
    finally:
        handle.close()
        for thread in drawing:
            thread.join(timeout=5.0)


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
