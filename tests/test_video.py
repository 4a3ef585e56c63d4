"""Tests of arm_control.outputs.video: offscreen MP4 and GIF of the arm."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control.errors import ModelError, OptionError
from arm_control.outputs import video
from arm_control.outputs.video import frame_samples, render_frames, render_gif, render_video

SCENE = Path(__file__).resolve().parents[1] / "models" / "scene.xml"
UMAX = 11.0  # N m

# An arm nobody tuned the video for: other names, a 1.2 m box instead of a 0.8 m
# capsule, the hinge axis the other way round, red, and no camera, light or floor.
OTHER_ARM = """
<mujoco model="other arm">
  <worldbody>
    <light name="lamp" pos="0 -2 3" dir="0 0.5 -1" directional="true"/>
    <body name="mount" pos="0.3 0 2">
      <body name="boom">
        <joint name="elbow" type="hinge" axis="0 1 0"/>
        <geom name="bar" type="box" size="0.6 0.03 0.03" pos="0.6 0 0" rgba="0.9 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(SCENE))


def run(duration: float = 1.0, dt: float = 0.01) -> tuple[np.ndarray, ...]:
    """Synthetic per-tick arrays: t (s), theta and theta_d (rad), u (N m)."""
    t = np.arange(round(duration / dt) + 1) * dt
    theta_d = np.sin(t)
    theta = np.sin(t - 0.3) + 0.05
    u = np.clip(40 * (theta_d - theta), -UMAX, UMAX)
    return t, theta, theta_d, u


def poses(model: mujoco.MjModel, theta, theta_d, **kwargs) -> list[np.ndarray]:
    """Bare renders (no overlay) of poses theta and theta_d (rad), one frame each."""
    t = np.arange(len(theta), dtype=float)
    u = np.zeros(len(theta))
    return list(
        render_frames(model, t, theta, theta_d, u, umax=UMAX, fps=1, overlay=False, **kwargs)
    )


def project(model: mujoco.MjModel, camera: str, point: np.ndarray, size=(640, 480)):
    """(column, row) in pixels of a world point (m) seen by a fixed camera of the model."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    # Camera frame: x right, y up, looking along -z.
    local = data.cam_xmat[cam].reshape(3, 3).T @ (point - data.cam_xpos[cam])
    tan_half = np.tan(np.radians(model.cam_fovy[cam]) / 2)
    x = local[0] / -local[2] / (tan_half * size[0] / size[1])
    y = local[1] / -local[2] / tan_half
    return round((1 + x) * size[0] / 2), round((1 - y) * size[1] / 2)


def test_frame_samples_are_the_nearest() -> None:
    t = np.cumsum(np.random.default_rng(0).uniform(0.001, 0.02, 400))
    samples = frame_samples(t, 15, t0=t[3], t1=t[-5])
    times = t[3] + np.arange(samples.size) / 15
    assert times[-1] <= t[-5] < times[-1] + 1 / 15
    assert_array_equal(samples, np.argmin(np.abs(t[None, :] - times[:, None]), axis=1))


def test_mp4_reads_back(scene: mujoco.MjModel, tmp_path: Path) -> None:
    t, theta, theta_d, u = run(1.0)
    path = tmp_path / "arm.mp4"
    info = render_video(path, scene, t, theta, theta_d, u, umax=UMAX, title="test", fps=15)
    frames = iio.imread(path)
    assert frames.shape == (16, 480, 640, 3)
    assert (info.path, info.frames, info.fps, info.width, info.height) == (path, 16, 15, 640, 480)
    assert info.bytes == path.stat().st_size > 0
    assert info.render_s > 0
    assert iio.immeta(path)["codec"] == "h264"
    assert sorted(os.listdir(tmp_path)) == ["arm.mp4"], "the temporary file was left behind"


def test_arm_and_ghost_are_where_the_angles_say(scene: mujoco.MjModel) -> None:
    # The scene's camera "side" frames the horizontal arm against the black sky. The
    # rod's middle is at 0.4 m from the pivot (0, 0, 1) along (cos q, 0, sin q) for the
    # hinge axis (0, -1, 0).
    def middle(q: float) -> tuple[int, int]:
        return project(scene, "side", np.array([0.4 * np.cos(q), 0.0, 1 + 0.4 * np.sin(q)]))

    frame, same = poses(scene, [0.3, 0.3], [0.0, 0.3], camera="side")
    arm = frame[middle(0.3)[1], middle(0.3)[0]].astype(int)
    ghost = frame[middle(0.0)[1], middle(0.0)[0]].astype(int)
    assert arm[0] > 150 and arm[0] > 1.5 * arm[1] > 2 * arm[2], f"not the orange rod: {arm}"
    assert ghost[2] > ghost[0] + 30, f"not the blue ghost: {ghost}"
    # Where the arm was a moment ago there is only the sky.
    assert frame[middle(-0.3)[1], middle(-0.3)[0]].max() < 30

    # When theta == theta_d the ghost lies on the arm: nothing of it shows elsewhere.
    assert same[middle(0.0)[1], middle(0.0)[0]].max() < 30
    blue = lambda f: (f[..., 2].astype(int) > f[..., 0] + 30) & (f[..., 2] > 60)  # noqa: E731
    # The rows above the floor's horizon: where a floor point far behind the arm projects.
    horizon = project(scene, "side", np.array([0.0, 1e4, 0.0]))[1]
    sky = slice(0, horizon - 1)
    assert blue(frame[sky]).sum() > 300
    assert blue(same[sky]).sum() < 20


def test_gif_is_small_and_reads_back(scene: mujoco.MjModel, tmp_path: Path) -> None:
    t, theta, theta_d, u = run(3.0)
    path = tmp_path / "arm.gif"
    info = render_gif(path, scene, t, theta, theta_d, u, umax=UMAX, title="test", t0=1.0, t1=3.0)
    frames = iio.imread(path)
    assert frames.shape == (31, 240, 320, 3) and info.frames == 31
    assert info.bytes == path.stat().st_size < 2_000_000
    assert sorted(os.listdir(tmp_path)) == ["arm.gif"]


def test_other_arm_renders_in_full(tmp_path: Path) -> None:
    model = mujoco.MjModel.from_xml_string(OTHER_ARM)
    red = lambda f: (f[..., 0] > 100) & (f[..., 1] < 60) & (f[..., 2] < 60)  # noqa: E731
    angles = np.linspace(-np.pi, np.pi, 8, endpoint=False)
    for q, frame in zip(angles, poses(model, angles, angles + 1.0), strict=True):
        mask = red(frame)
        assert mask.sum() > 500, f"the bar is not in view at {q:.2f} rad"
        edges = np.concatenate([mask[0], mask[-1], mask[:, 0], mask[:, -1]])
        assert not edges.any(), f"the bar leaves the frame at {q:.2f} rad"
    # Positive angles about +y turn the bar from +x towards -z: the free camera looks
    # along -y, so that is down on screen.
    down, up = (np.nonzero(red(f))[0].mean() for f in poses(model, [0.5, -0.5], [3.0, 3.0]))
    assert down > up + 50
    t, theta, theta_d, u = run(0.4)
    info = render_video(tmp_path / "other.mp4", model, t, theta, theta_d, u, umax=UMAX, fps=15)
    assert iio.imread(info.path).shape == (7, 480, 640, 3)


def test_bad_options_raise_one_line(scene: mujoco.MjModel, tmp_path: Path) -> None:
    t, theta, theta_d, u = run(0.2)
    cases = [
        lambda: render_video(tmp_path / "arm.avi", scene, t, theta, theta_d, u, umax=UMAX),
        lambda: render_gif(tmp_path / "arm.mp4", scene, t, theta, theta_d, u, umax=UMAX),
        lambda: render_video(tmp_path / "arm.mp4", scene, t, theta[:-1], theta_d, u, umax=UMAX),
        # One hinge: (T,) and (T, 1) are its columns, two columns are not.
        lambda: render_gif(tmp_path / "arm.gif", scene, t, theta, theta_d, np.c_[u, u], umax=UMAX),
        lambda: render_video(tmp_path / "no" / "arm.mp4", scene, t, theta, theta_d, u, umax=UMAX),
        lambda: render_video(tmp_path / "arm.mp4", scene, t, theta, theta_d, u, umax=UMAX, t1=5),
        lambda: render_video(
            tmp_path / "a.mp4", scene, t, theta, theta_d, u, umax=UMAX, camera="x"
        ),
        lambda: render_video(
            tmp_path / "arm.mp4", scene, t, theta, theta_d, u, umax=UMAX, size=(641, 480)
        ),
    ]
    for case in cases:
        with pytest.raises(OptionError) as err:
            case()
        assert "\n" not in str(err.value)
    with pytest.raises(OptionError, match=r"cameras are: side"):
        cases[6]()
    # Any number of hinges is drawn; another kind of joint is refused by name.
    slide = '<joint name="wrist" type="slide"/></body>\n    </body>'
    two = OTHER_ARM.replace("</body>\n    </body>", slide)
    refused = (
        r"joint 'wrist' is a slide joint; the drawing poses hinges only; "
        r"joints are: elbow \(hinge\), wrist \(slide\)"
    )
    with pytest.raises(ModelError, match=refused):
        render_frames(mujoco.MjModel.from_xml_string(two), t, theta, theta_d, u, umax=UMAX)
    assert os.listdir(tmp_path) == []


def test_interrupted_write_leaves_nothing(
    scene: mujoco.MjModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(tmp: str, *args: object) -> int:
        Path(tmp).write_bytes(b"half a video")
        raise KeyboardInterrupt

    monkeypatch.setattr(video, "_encode_mp4", interrupted)
    (tmp_path / "arm.mp4").write_bytes(b"the previous video")
    with pytest.raises(KeyboardInterrupt):
        render_video(tmp_path / "arm.mp4", scene, *run(0.2), umax=UMAX)
    assert os.listdir(tmp_path) == ["arm.mp4"]
    assert (tmp_path / "arm.mp4").read_bytes() == b"the previous video"


def test_import_is_light_and_glfw_without_display_is_an_option_error() -> None:
    # A fresh interpreter with MUJOCO_GL=glfw and no display: importing the module must
    # not load PyAV, and rendering must fail with the one-line hint.
    script = (
        "import sys, numpy as np, mujoco\n"
        "import arm_control.outputs.video as v\n"
        "assert 'av' not in sys.modules, 'importing the video module loaded PyAV'\n"
        "m = mujoco.MjModel.from_xml_path(sys.argv[1])\n"
        "try:\n"
        "    next(v.render_frames(m, [0.0], [0.0], [0.0], [0.0], umax=1.0))\n"
        "except v.OptionError as e:\n"
        "    print(e)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} | {"MUJOCO_GL": "glfw"}
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", script, str(SCENE)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert out.stdout.startswith("cannot render offscreen: ")
    assert out.stdout.rstrip().endswith("(set MUJOCO_GL=egl)")
    assert out.stdout.count("\n") == 1
