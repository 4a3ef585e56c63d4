"""The video of arms of several hinges: the model as it is, posed at every joint's angle."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
from arms import random_arm
from n_joint_runs import MODELS, SEVEN_LINK, TWO_LINK, pd_run
from random_arms import random_arm_xml

from arm_control.errors import OptionError
from arm_control.outputs.video import render_frames, render_gif


def bare(model, theta, theta_d, **kw) -> list[np.ndarray]:
    """Renders without the overlay, one frame per row of angles (T, n)."""
    t = np.arange(len(theta), dtype=float)
    u = np.zeros_like(np.asarray(theta, dtype=float))
    return list(render_frames(model, t, theta, theta_d, u, umax=1.0, fps=1, overlay=False, **kw))


def blue(frame: np.ndarray) -> np.ndarray:
    """The ghost's light blue."""
    f = frame.astype(int)
    return (f[..., 2] > f[..., 0] + 60) & (f[..., 2] > 120)


def test_two_link_frames_follow_both_joints():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    poses = np.array([[0.3, 0.0], [0.3, 1.2], [-0.5, 1.2], [0.3, 0.0]])
    frames = bare(model, poses, poses)
    # The elbow alone moves the picture, so does the shoulder; the same pose draws the same.
    assert np.abs(frames[0].astype(int) - frames[1]).sum() > 0
    assert np.abs(frames[1].astype(int) - frames[2]).sum() > 0
    assert np.array_equal(frames[0], frames[3])
    # The ghost is drawn at theta_d: away from theta it shows, on theta it hides in the arm.
    (apart,) = bare(model, poses[:1], poses[2:3])
    assert blue(apart).sum() > 5 * max(1, blue(frames[0]).sum())


def test_seven_link_whole_reach_stays_in_the_frame():
    """The free camera frames what the arm can reach: at random poses within the joint
    ranges, no part of the arm touches the frame's edge (the bare model: no floor)."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / "seven_link.xml"))
    rng = np.random.default_rng(0)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    poses = rng.uniform(lo, hi, (6, 7))
    poses[0] = [0, np.pi / 2, 0, 0, 0, 0, 0]  # stretched out sideways: as far as it goes
    frames = bare(model, poses, poses)
    for q, f in zip(poses, frames, strict=True):
        arm = f.max(axis=2) > 40
        assert arm.sum() > 300, q
        edges = np.concatenate([arm[0], arm[-1], arm[:, 0], arm[:, -1]])
        assert not edges.any(), q
    assert len({f.tobytes() for f in frames}) == len(frames)


def test_gif_of_a_seven_link_run_reads_back(tmp_path: Path):
    model = mujoco.MjModel.from_xml_path(str(SEVEN_LINK))
    run = pd_run(model, 1.0, seed=4)
    info = render_gif(tmp_path / "seven.gif", model, run.t, run.theta, run.theta_d, run.u,
                      umax=run.umax, title="pd", fps=5)  # fmt: skip
    frames = iio.imread(info.path)
    assert frames.shape == (6, 240, 320, 3) and info.frames == 6
    assert len({f.tobytes() for f in frames}) == 6  # the arm moves, and so does the overlay


@pytest.mark.parametrize(
    "xml",
    [random_arm_xml(0), random_arm_xml(3), random_arm(2, n=7, layout="chain3d").xml,
     random_arm(5, n=4, layout="tree").xml],
    ids=["random0", "random3", "chain3d7", "tree4"],
)  # fmt: skip
def test_a_random_arm_renders_posed(xml):
    seed = len(xml)
    model = mujoco.MjModel.from_xml_string(xml)
    n = model.njnt
    q = np.random.default_rng(seed).uniform(-1, 1, (2, n))
    a, b = bare(model, q, q)
    assert np.abs(a.astype(int) - b).sum() > 0


def test_columns_that_are_not_one_per_hinge_are_refused():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    t = np.arange(3.0)
    with pytest.raises(OptionError, match=r"\(T, 2\), one column per hinge") as err:
        render_frames(model, t, np.zeros((3, 3)), np.zeros((3, 2)), np.zeros((3, 2)), umax=1.0)
    assert "\n" not in str(err.value)
    with pytest.raises(OptionError, match="umax must be one number or 2"):
        render_frames(model, t, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)),
                      umax=[1.0, 2.0, 3.0])  # fmt: skip


def test_a_single_hinge_of_t_by_1_columns_renders_as_today():
    model = mujoco.MjModel.from_xml_path(str(MODELS / "scene.xml"))
    t = np.linspace(0.0, 1.0, 11)
    theta, theta_d, u = np.sin(t), np.cos(t), 20 * np.sin(3 * t)
    flat = list(render_frames(model, t, theta, theta_d, u, umax=11.0, title="x", fps=4))
    cols = list(render_frames(model, t, theta[:, None], theta_d[:, None], u[:, None],
                              umax=np.array([11.0]), title="x", fps=4))  # fmt: skip
    assert len(flat) == len(cols) == 5
    assert all(np.array_equal(a, b) for a, b in zip(flat, cols, strict=True))
