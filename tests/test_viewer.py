"""simulate --viewer: refused in one line without a display; under Xvfb, the run in real time
with the reference ghost, the same run as without the viewer."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import mujoco
import pytest
from random_arms import random_arm_xml

from arm_control import resources
from arm_control.cli import main as cli
from arm_control.outputs import video
from arm_control.resources import MODELS_DIR

XVFB = shutil.which("xvfb-run")


def test_refused_in_one_line_without_a_display(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "r.json"
    code = cli.main(["simulate", "--viewer", "--duration", "0.1", "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--viewer needs a display" in err and not out.exists()


def test_the_ghost_is_the_moving_geoms_recoloured():
    model = mujoco.MjModel.from_xml_path(str(resources.MODELS_DIR / "scene.xml"))
    ghost = mujoco.MjData(model)
    ghost.qpos[0] = 0.7
    mujoco.mj_kinematics(model, ghost)
    scene = mujoco.MjvScene(model, maxgeom=50)
    video.add_ghost(model, ghost, scene, (0.1, 0.2, 0.3, 0.4))
    # The rod and the tip site move; the pivot, floor and light do not.
    assert scene.ngeom >= 1
    for g in scene.geoms[: scene.ngeom]:
        assert tuple(round(float(c), 6) for c in g.rgba) == (0.1, 0.2, 0.3, 0.4)
        assert g.transparent


@pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (apt-get install xvfb)")
def test_under_xvfb_it_runs_in_real_time_and_gives_the_same_run(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "glfw"}
    env.pop("DISPLAY", None)
    argv = ["simulate", "--controller", "pd", "--duration", "0.5", "--json"]
    live = subprocess.run(
        [XVFB, "-a", sys.executable, "-m", "arm_control", *argv, "live.json", "--viewer"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert live.returncode == 0, live.stderr
    plain = subprocess.run(
        [sys.executable, "-m", "arm_control", *argv, "plain.json"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert plain.returncode == 0, plain.stderr
    a = json.loads((tmp_path / "live.json").read_text())
    b = json.loads((tmp_path / "plain.json").read_text())
    assert a["metrics"] == b["metrics"]  # the viewer watches; it changes nothing
    assert a["wall_s"] >= 0.45  # real time: 0.5 s simulated take 0.5 s


GHOST_SCRIPT = """
import sys, types
import numpy as np
from arm_control.outputs import video, viewer
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.signals.reference import ReferenceSpec, evaluate

plant = MujocoArm(sys.argv[1])
spec = ReferenceSpec(kind="sine", amplitude=(0.5, -0.3), omega=(1.0, 2.0), phase=(0.0, 0.4))
run = types.SimpleNamespace(control_dt=0.01, duration=1.0)
scenario = types.SimpleNamespace(reference=spec, run=run)
posed, add_ghost = [], video.add_ghost

def spy(model, ghost, scene, *args, **kwargs):
    posed.append(ghost.qpos.copy())
    add_ghost(model, ghost, scene, *args, **kwargs)

def loop(sc, law, plant, progress, progress_ticks):
    for fraction in (0.25, 0.5):
        progress(fraction)
    return "ran"

video.add_ghost, viewer.simulate = spy, loop
assert viewer.run_live(scenario, None, plant, speed=100.0) == "ran"
want = np.array([evaluate(spec, t, 2)[0] for t in (0.0, 0.25, 0.5)])
print(plant.n_joints, float(np.max(np.abs(np.array(posed) - want))))
"""


@pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (apt-get install xvfb)")
def test_under_xvfb_the_ghost_of_a_two_link_arm_is_at_every_joints_reference(tmp_path):
    """The viewer's loop stood in for (the n-joint loop is not here yet): each frame poses
    the ghost at theta_d of both joints."""
    env = {**os.environ, "MUJOCO_GL": "glfw"}
    env.pop("DISPLAY", None)
    model = resources.MODELS_DIR / "two_link_scene.xml"
    out = subprocess.run(
        [XVFB, "-a", sys.executable, "-c", GHOST_SCRIPT, str(model)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    n, worst = out.stdout.split()
    assert n == "2" and float(worst) == 0.0


@pytest.mark.parametrize("name", ["scene.xml", "two_link_scene.xml", "seven_link_scene.xml"])
def test_the_viewer_opens_on_the_camera_the_video_uses(name):
    import mujoco

    from arm_control.outputs import video, viewer

    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / name))
    picked = viewer.camera_for(model)
    cam = mujoco.MjvCamera()
    viewer.aim(cam, picked)
    if isinstance(picked, int):
        assert cam.type == mujoco.mjtCamera.mjCAMERA_FIXED and cam.fixedcamid == picked
        # The camera sees the arm's whole swing, as the video checks it.
        swing = video._swing_points(video.bodies.arm_of_model(model))
        assert video._sees(model, picked, swing, viewer.WINDOW, (0.05, 0.95))
    else:
        assert cam.type == mujoco.mjtCamera.mjCAMERA_FREE and cam.distance == picked.distance
    # Never MuJoCo's default free camera.
    default = mujoco.MjvCamera()
    assert not (cam.type == default.type and cam.distance == default.distance)


def test_an_arm_without_a_camera_gets_a_free_camera_framed_on_its_reach():
    import mujoco

    from arm_control.outputs import viewer

    model = mujoco.MjModel.from_xml_string(random_arm_xml(3))
    assert model.ncam == 0
    picked = viewer.camera_for(model)
    assert isinstance(picked, mujoco.MjvCamera) and picked.distance > 0
