"""Offscreen video of the arm: a run's per-tick arrays rendered by MuJoCo to MP4 or GIF.

MP4 is encoded in-process by PyAV rather than by imageio-ffmpeg's bundled ffmpeg
executable. Neither is the smaller download: the av 18.1 wheel is 35.8 MB (106 MB
unpacked) against 29.5 MB (80 MB) for imageio-ffmpeg 0.6. PyAV was chosen because
frames go to the encoder as arrays without a pipe to a subprocess, encoder errors
come back as exceptions, and imageio reads the MP4 back through the same package.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import tempfile
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
import numpy.typing as npt

from arm_control import checks
from arm_control.errors import ModelError, OptionError
from arm_control.outputs import bodies
from arm_control.plant.hinges import listing

if TYPE_CHECKING:
    from PIL import ImageFont

GHOST_RGBA = (0.3, 0.75, 1.0, 0.35)  # the reference arm: light blue, translucent
TEXT_RGB = (255, 255, 255)
SATURATED_RGB = (255, 80, 60)  # the u text and bar while |u| = umax
BAR_RGB = (120, 200, 120)  # the u bar while |u| < umax
BAND_SHADE = 0.35  # the overlay bands keep this fraction of the scene's brightness
SATURATION_RTOL = 1e-6  # |u| >= (1 - this) umax counts as saturated
FREE_CAMERA_FILL = 0.92  # the swing circle's share of the rows the overlay leaves clear
CAMERA_TILT = -8.0  # deg, the free camera looks this far down, so that a floor shows depth
CAMERA_TILT_3D = -20.0  # deg, an arm in 3D is looked down on this steeply
SPHERE_MARGIN = 1.06  # 1 / cos(asin(1 / 3)), a sphere's outline at three radii away
MAX_ELEVATION = 85.0  # deg, keeps the free camera off its degenerate straight-down pose
CRF = 23  # H.264 constant rate factor: x264's default, visually clean for this scene
PALETTE_FRAMES = 8  # frames sampled to build the GIF's single global palette


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What a render wrote.

    Attributes:
        path: the file written.
        frames: number of frames.
        fps: frames per second of simulated time.
        width: frame width (pixels).
        height: frame height (pixels).
        bytes: file size (bytes).
        render_s: wall time spent rendering and encoding (s).
    """

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    bytes: int
    render_s: float


def frame_samples(
    t: npt.ArrayLike, fps: float, t0: float | None = None, t1: float | None = None
) -> np.ndarray:
    """The index of the sample nearest each frame time t0, t0 + 1/fps, ... up to t1.

    Args:
        t: sample times (s), shape (n,), non-decreasing.
        fps: frames per second of simulated time.
        t0: time of the first frame (s); the first sample's time by default.
        t1: latest time of a frame (s); the last sample's time by default.

    Returns:
        Sample indices, shape (floor((t1 - t0) fps) + 1,).
    """
    times = np.asarray(t, dtype=float)
    start = float(times[0]) if t0 is None else float(t0)
    stop = float(times[-1]) if t1 is None else float(t1)
    if not times[0] <= start <= stop <= times[-1]:
        raise OptionError(
            f"time window {start:g} .. {stop:g} s is not within the run's "
            f"{times[0]:g} .. {times[-1]:g} s"
        )
    # The small slack keeps a window of exactly k / fps seconds at k + 1 frames despite
    # rounding in t1 - t0.
    count = int(math.floor((stop - start) * fps + 1e-9)) + 1
    wanted = start + np.arange(count) / fps
    if times.size == 1:
        return np.zeros(count, dtype=int)
    right = np.clip(np.searchsorted(times, wanted), 1, times.size - 1)
    left_nearer = wanted - times[right - 1] <= times[right] - wanted
    return np.where(left_nearer, right - 1, right)


def render_frames(
    model: mujoco.MjModel,
    t: npt.ArrayLike,
    theta: npt.ArrayLike,
    theta_d: npt.ArrayLike,
    u: npt.ArrayLike,
    *,
    umax: float,
    title: str = "",
    fps: float = 30,
    size: tuple[int, int] = (640, 480),
    camera: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
    ghost_rgba: Sequence[float] = GHOST_RGBA,
    overlay: bool = True,
) -> Iterator[np.ndarray]:
    """Frames of the arm at theta with a translucent ghost at theta_d, one per 1/fps s.

    Args:
        model: the arm's model; it must have exactly one hinge joint.
        t: sample times (s), shape (n,), one per control tick, non-decreasing.
        theta: joint angle (rad), shape (n,).
        theta_d: reference angle (rad), shape (n,).
        u: applied joint torque (N m), shape (n,).
        umax: saturation level of u (N m), for the "(saturated)" note and the u bar.
        title: first overlay line, e.g. the controller and the scenario.
        fps: frames per second of simulated time.
        size: (width, height) of a frame (pixels).
        camera: name of a camera of the model. By default its first camera if that sees
            the arm's whole swing, else a free camera framed on the swing that looks
            along minus the hinge axis (a positive angle turns counter-clockwise).
        t0: time of the first frame (s); the first sample's time by default.
        t1: latest time of a frame (s); the last sample's time by default.
        ghost_rgba: colour and opacity of the reference arm, each in [0, 1].
        overlay: draw the text and the u bar.

    Returns:
        An iterator of RGB frames, shape (height, width, 3), dtype uint8, each at the
        sample nearest its time. The options are checked before it is returned; it holds
        an offscreen GL context from its first frame until it is exhausted or closed.
    """
    clip = _Clip.make(
        model,
        t,
        theta,
        theta_d,
        u,
        umax=umax,
        title=title,
        fps=fps,
        size=size,
        camera=camera,
        t0=t0,
        t1=t1,
        ghost_rgba=ghost_rgba,
        overlay=overlay,
    )
    return clip.frames(clip.samples)


def render_video(
    path: str | os.PathLike[str],
    model: mujoco.MjModel,
    t: npt.ArrayLike,
    theta: npt.ArrayLike,
    theta_d: npt.ArrayLike,
    u: npt.ArrayLike,
    *,
    umax: float,
    title: str = "",
    fps: float = 30,
    size: tuple[int, int] = (640, 480),
    camera: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
    ghost_rgba: Sequence[float] = GHOST_RGBA,
    crf: int = CRF,
) -> VideoInfo:
    """Render a run to an H.264 MP4 (yuv420p), written atomically.

    Args:
        path: the .mp4 file to write; its folder must exist.
        model, t, theta, theta_d, u, umax, title, fps, size, camera, t0, t1, ghost_rgba:
            as for `render_frames`; width and height must be even for yuv420p.
        crf: H.264 constant rate factor, 0 (lossless) to 51; lower is larger and sharper.

    Returns:
        What was written.
    """
    out = _check_path(path, ".mp4")
    if size[0] % 2 or size[1] % 2:
        raise OptionError(f"an MP4 frame needs an even width and height, got {size[0]}x{size[1]}")
    checks.number(crf, "crf", minimum=0, maximum=51, error=OptionError)
    clip = _Clip.make(
        model,
        t,
        theta,
        theta_d,
        u,
        umax=umax,
        title=title,
        fps=fps,
        size=size,
        camera=camera,
        t0=t0,
        t1=t1,
        ghost_rgba=ghost_rgba,
    )
    frames = clip.frames(clip.samples)
    return _write_atomically(out, lambda tmp: _encode_mp4(tmp, frames, fps, clip.size, crf), clip)


def render_gif(
    path: str | os.PathLike[str],
    model: mujoco.MjModel,
    t: npt.ArrayLike,
    theta: npt.ArrayLike,
    theta_d: npt.ArrayLike,
    u: npt.ArrayLike,
    *,
    umax: float,
    title: str = "",
    fps: float = 15,
    size: tuple[int, int] = (320, 240),
    camera: str | None = None,
    t0: float | None = None,
    t1: float | None = None,
    ghost_rgba: Sequence[float] = GHOST_RGBA,
) -> VideoInfo:
    """Render a run to a looping animated GIF, written atomically, e.g. for a README.

    GIF delays are whole centiseconds, so the frames get delays whose running sum tracks
    k / fps: the clip lasts as long as the window at any fps.

    Args:
        path: the .gif file to write; its folder must exist.
        model, t, theta, theta_d, u, umax, title, fps, size, camera, t0, t1, ghost_rgba:
            as for `render_frames`.

    Returns:
        What was written.
    """
    out = _check_path(path, ".gif")
    clip = _Clip.make(
        model,
        t,
        theta,
        theta_d,
        u,
        umax=umax,
        title=title,
        fps=fps,
        size=size,
        camera=camera,
        t0=t0,
        t1=t1,
        ghost_rgba=ghost_rgba,
    )
    # One palette for every frame keeps colours from flickering. It is built from frames
    # spread over the window and the one of largest |u|, so that the saturated red is in it.
    spread = np.linspace(0, clip.samples.size - 1, PALETTE_FRAMES).astype(int)
    load = np.max(np.abs(clip.u[clip.samples]) / clip.umax, axis=1)
    picks = clip.samples[np.union1d(spread, np.argmax(load))]
    frames = clip.frames(np.concatenate([picks, clip.samples]))
    return _write_atomically(out, lambda tmp: _encode_gif(tmp, frames, picks.size, fps), clip)


# --- checks ----------------------------------------------------------------------------


def _check_path(path: str | os.PathLike[str], suffix: str) -> Path:
    out = Path(path)
    if out.suffix.lower() != suffix:
        raise OptionError(f"{out} must end in {suffix}, not {out.suffix or 'no extension'!r}")
    if not out.parent.is_dir():
        raise OptionError(f"cannot write {out}: folder {out.parent} does not exist")
    return out


def _check_arrays(model: mujoco.MjModel, *arrays: npt.ArrayLike) -> tuple[np.ndarray, ...]:
    """t as (T,) and theta, theta_d, u as (T, n), one column per hinge of the model."""
    names = ("t", "theta", "theta_d", "u")
    n = len(bodies.hinges(model))
    raw = [np.asarray(a, dtype=float) for a in arrays]
    shapes = ", ".join(f"{k} {v.shape}" for k, v in zip(names, raw, strict=True))
    columns = [v.reshape(len(v), -1) if v.ndim and v.size else v for v in raw[1:]]
    if (
        raw[0].ndim != 1 or any(v.ndim != 2 or v.shape != (raw[0].size, n) for v in columns)
    ) and raw[0].size:
        raise OptionError(
            f"t must be (T,) and theta, theta_d and u (T,) or (T, {n}), one column per hinge "
            f"of the model; got {shapes}"
        )
    if raw[0].size == 0:
        raise OptionError("t, theta, theta_d and u are empty")
    values = (raw[0], *columns)
    if not all(np.all(np.isfinite(v)) for v in values):
        raise OptionError("t, theta, theta_d or u holds NaN or inf")
    if np.any(np.diff(values[0]) < 0):
        raise OptionError("t must be non-decreasing")
    return values


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    if len(size) != 2 or any(int(s) != s or s < 16 for s in size):
        raise OptionError(f"size must be (width, height) in whole pixels >= 16, got {size}")
    return int(size[0]), int(size[1])


# --- the model -------------------------------------------------------------------------


def _swing_points(arm: bodies.Arm, count: int = 36) -> np.ndarray:
    """Points (m) on what the arm can reach, shape (count or 3 count, 3): for a planar arm
    its circle about the pivot, normal to the hinge axis; in 3D three great circles of its
    sphere."""

    def circle(normal: np.ndarray) -> np.ndarray:
        helper = np.eye(3)[np.argmin(np.abs(normal))]
        e1 = np.cross(normal, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(normal, e1)
        phi = np.linspace(0, 2 * np.pi, count, endpoint=False)[:, None]
        return arm.pivot + arm.reach * (np.cos(phi) * e1 + np.sin(phi) * e2)

    if arm.planar:
        return circle(arm.axis)
    return np.concatenate([circle(a) for a in np.eye(3)])


def pick_camera(
    model: mujoco.MjModel, camera: str | None, size: tuple[int, int], clear: tuple[float, float]
) -> int | mujoco.MjvCamera:
    """The camera to render from.

    Args:
        model: the arm's model.
        camera: a camera name, used as it is; None picks the model's first camera if it
            sees the arm's whole swing, else a free camera framed on it.
        size: (width, height) of a frame (pixels).
        clear: the top and bottom of the frame left clear of the overlay, as fractions
            of its height from the top.
    """
    if camera is not None:
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam < 0:
            cameras = listing(model, mujoco.mjtObj.mjOBJ_CAMERA, model.ncam)
            raise OptionError(f"no camera {camera!r}; cameras are: {cameras}")
        return cam
    arm = bodies.arm_of_model(model)
    if not arm.moving:
        raise ModelError("the hinges move no geom that the video draws, so there is no arm")
    if model.ncam > 0 and _sees(model, 0, _swing_points(arm), size, clear):
        return 0
    return _free_camera(model, arm, size, clear)


def _sees(
    model: mujoco.MjModel,
    cam: int,
    points: np.ndarray,
    size: tuple[int, int],
    clear: tuple[float, float],
) -> bool:
    """Whether the model's camera cam projects all points (m) into the clear rows."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    # In the camera's frame x is right, y up, and the camera looks along -z.
    local = (points - data.cam_xpos[cam]) @ data.cam_xmat[cam].reshape(3, 3)
    if np.any(local[:, 2] >= 0):
        return False
    if model.cam_projection[cam] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC:
        depth, half_height = 1.0, model.cam_fovy[cam] / 2  # fovy is a height (m) here
    else:
        depth, half_height = -local[:, 2], math.tan(math.radians(model.cam_fovy[cam]) / 2)
    x = local[:, 0] / depth / (half_height * size[0] / size[1])
    row = 0.5 - local[:, 1] / depth / half_height / 2  # fraction of the height from the top
    return bool(np.all(np.abs(x) <= 1) and np.all((row >= clear[0]) & (row <= clear[1])))


def _free_camera(
    model: mujoco.MjModel, arm: bodies.Arm, size: tuple[int, int], clear: tuple[float, float]
) -> mujoco.MjvCamera:
    """A free camera that keeps the pivot and all the arm can reach in view.

    A planar arm's camera looks along minus the hinge axis, tilted down by CAMERA_TILT, so
    that a positive angle turns the arm counter-clockwise on screen; an arm in 3D is seen
    from world -y (where the shipped scenes' cameras stand), CAMERA_TILT_3D down. Its
    distance makes the reach's circle (or sphere) fill FREE_CAMERA_FILL of the clear rows,
    and its lookat is shifted so that the pivot sits at their middle.
    """
    if arm.planar:
        forward = -arm.axis
    else:
        # Down by CAMERA_TILT_3D in all, with the CAMERA_TILT added below.
        a = math.radians(CAMERA_TILT_3D - CAMERA_TILT)
        forward = np.array([0.0, math.cos(a), math.sin(a)])
    azimuth = math.atan2(forward[1], forward[0])
    elevation = math.asin(float(np.clip(forward[2], -1.0, 1.0))) + math.radians(CAMERA_TILT)
    elevation = float(np.clip(elevation, -math.radians(MAX_ELEVATION), math.radians(MAX_ELEVATION)))
    tan_half = math.tan(math.radians(model.vis.global_.fovy) / 2)
    aspect = size[0] / size[1]
    # Half the clear rows' height and the offset of their middle, in units of the
    # frame's half height (+1 is the top).
    clear_half = clear[1] - clear[0]
    clear_mid = 1 - (clear[0] + clear[1])
    fit = min(clear_half, aspect) * FREE_CAMERA_FILL
    # A sphere's outline seen from its own distance is a little wider than its radius.
    distance = arm.reach / (tan_half * fit) * (1.0 if arm.planar else SPHERE_MARGIN)
    # The camera's up vector, as mujoco's free camera computes it from the two angles.
    up = np.array(
        [
            -math.sin(elevation) * math.cos(azimuth),
            -math.sin(elevation) * math.sin(azimuth),
            math.cos(elevation),
        ]
    )
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = arm.pivot - up * clear_mid * tan_half * distance
    cam.distance = distance
    cam.azimuth = math.degrees(azimuth)
    cam.elevation = math.degrees(elevation)
    return cam


# --- rendering -------------------------------------------------------------------------


@contextlib.contextmanager
def _egl_if_asked() -> Iterator[None]:
    """Give mujoco.Renderer the EGL context when MUJOCO_GL=egl was set after `import mujoco`.

    mujoco picks its GL backend from MUJOCO_GL once, at its first import, and falls back
    to GLFW, which needs a display. A process that sets the variable later (a conftest,
    a command's main) would otherwise fail headless, so the choice is honoured here for
    the construction only.
    """
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # another mujoco layout: leave its choice alone
        gl_context = None
    chosen = getattr(gl_context, "GLContext", None)
    if wanted != "egl" or chosen is None or chosen.__module__.startswith("mujoco.egl"):
        yield
        return
    from mujoco.egl import GLContext as EGLContext

    gl_context.GLContext = EGLContext
    try:
        yield
    finally:
        gl_context.GLContext = chosen


def _open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A renderer of width x height pixels, without shadows and reflections.

    A software renderer (Mesa's llvmpipe under EGL on a machine without a GPU) spends
    about three quarters of a frame on those two, which add only a thin line on the floor.
    """
    # The offscreen buffer grows on a copy, leaving the caller's model as it was.
    from arm_control.outputs import gl

    gl.check("cannot render offscreen")
    model = copy.copy(model)
    buffer = model.vis.global_
    buffer.offwidth, buffer.offheight = max(width, buffer.offwidth), max(height, buffer.offheight)
    try:
        with _egl_if_asked():
            renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # GLFW without a display, EGL without a driver, ...
        reason = " ".join(str(err).split()) or type(err).__name__
        raise OptionError(f"cannot render offscreen: {reason} (set MUJOCO_GL=egl)") from err
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    return renderer


@dataclasses.dataclass(frozen=True)
class _Clip:
    """A checked request: the run's arrays, the frames' samples and how to draw them."""

    model: mujoco.MjModel
    adrs: np.ndarray  # qpos addresses of the hinges, shape (n,)
    camera: int | mujoco.MjvCamera
    size: tuple[int, int]  # (width, height), pixels
    ghost_rgba: tuple[float, ...]
    overlay: _Overlay | None
    t: np.ndarray  # s, shape (T,)
    theta: np.ndarray  # rad, shape (T, n)
    theta_d: np.ndarray  # rad, shape (T, n)
    u: np.ndarray  # N m, shape (T, n)
    umax: np.ndarray  # N m, shape (n,)
    samples: np.ndarray  # index into the arrays of each frame, shape (frames,)
    fps: float

    @classmethod
    def make(
        cls,
        model: mujoco.MjModel,
        t: npt.ArrayLike,
        theta: npt.ArrayLike,
        theta_d: npt.ArrayLike,
        u: npt.ArrayLike,
        *,
        umax: npt.ArrayLike,
        title: str,
        fps: float,
        size: tuple[int, int],
        camera: str | None,
        t0: float | None,
        t1: float | None,
        ghost_rgba: Sequence[float],
        overlay: bool = True,
    ) -> _Clip:
        """Check the options of render_frames and look up what the model provides."""
        if not isinstance(model, mujoco.MjModel):
            raise OptionError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        arrays = _check_arrays(model, t, theta, theta_d, u)
        n = arrays[1].shape[1]
        width, height = _check_size(size)
        checks.number(fps, "fps", above=0, error=OptionError)
        try:
            limits = bodies.per_joint(umax, n)
        except ValueError:
            raise OptionError(f"umax must be one number or {n}, got {umax!r}") from None
        checks.numbers(limits, "umax", above=0, unit="N m", error=OptionError)
        if len(ghost_rgba) != 4:
            raise OptionError(f"ghost_rgba must be four numbers in [0, 1], got {ghost_rgba}")
        rgba = tuple(checks.numbers(ghost_rgba, "ghost_rgba", minimum=0, maximum=1).tolist())
        names = tuple(bodies.arm_of_model(model).joints)
        drawer = _Overlay(width, height, title, limits, rgba, names) if overlay else None
        clear = (drawer.top / height, drawer.bottom / height) if drawer else (0.0, 1.0)
        return cls(
            model=model,
            adrs=model.jnt_qposadr[bodies.hinges(model)].astype(np.int64),
            camera=pick_camera(model, camera, (width, height), clear),
            size=(width, height),
            ghost_rgba=rgba,
            overlay=drawer,
            t=arrays[0],
            theta=arrays[1],
            theta_d=arrays[2],
            u=arrays[3],
            umax=limits.copy(),
            samples=frame_samples(arrays[0], fps, t0, t1),
            fps=float(fps),
        )

    def frames(self, samples: np.ndarray) -> Generator[np.ndarray, None, None]:
        """Render the arm at theta and the ghost at theta_d for each sample index."""
        model, (width, height) = self.model, self.size
        data, ghost = mujoco.MjData(model), mujoco.MjData(model)
        option, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
        pixels = np.empty((height, width, 3), dtype=np.uint8)
        with _open_renderer(model, width, height) as renderer:
            scene = renderer.scene
            for k in samples:
                data.qpos[self.adrs], ghost.qpos[self.adrs] = self.theta[k], self.theta_d[k]
                for d in (data, ghost):
                    # Kinematics place the geoms; camlight places cameras that track a body.
                    mujoco.mj_kinematics(model, d)
                    mujoco.mj_camlight(model, d)
                renderer.update_scene(data, camera=self.camera, scene_option=option)
                add_ghost(model, ghost, scene, self.ghost_rgba, option, perturb)
                renderer.render(out=pixels)
                frame = pixels.copy()
                if self.overlay is not None:
                    state = (self.t[k], self.theta[k], self.theta_d[k], self.u[k])
                    frame = self.overlay.draw(frame, *state)
                yield frame


# --- the overlay -----------------------------------------------------------------------


def add_ghost(
    model: mujoco.MjModel,
    ghost: mujoco.MjData,
    scene: mujoco.MjvScene,
    rgba: Sequence[float] = GHOST_RGBA,
    option: mujoco.MjvOption | None = None,
    perturb: mujoco.MjvPerturb | None = None,
) -> None:
    """The reference arm: the moving bodies' geoms of `ghost` (posed at theta_d, its
    kinematics done) added to `scene` a second time, recoloured `rgba`."""
    option = option or mujoco.MjvOption()
    perturb = perturb or mujoco.MjvPerturb()
    first = scene.ngeom
    dynamic = mujoco.mjtCatBit.mjCAT_DYNAMIC
    mujoco.mjv_addGeoms(model, ghost, option, perturb, dynamic, scene)
    for geom in scene.geoms[first : scene.ngeom]:
        geom.rgba[:] = rgba
        # mjv_addGeoms judged opacity from the model's rgba; transparent geoms are drawn
        # last, so that the arm shows through the ghost.
        geom.transparent = rgba[3] < 1


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """DejaVu Sans Mono, so the digits do not jitter, else Pillow's bundled font."""
    from PIL import ImageFont

    try:
        return ImageFont.truetype("DejaVuSansMono.ttf", size)
    except OSError:
        return ImageFont.load_default(size=size)


class _Overlay:
    """Text bands over a frame: the title and the state on top, u against +-umax below."""

    def __init__(
        self,
        width: int,
        height: int,
        title: str,
        umax: np.ndarray,
        ghost_rgba: Sequence[float],
        joints: Sequence[str],
    ) -> None:
        self.width, self.title = width, title
        self.umax, self.joints = np.asarray(umax, dtype=float), tuple(joints)
        # Sizes in pixels, floored so that a 320x240 GIF stays readable.
        big_px, small_px = max(11, round(height / 24)), max(10, round(height / 30))
        self.big, self.small = _font(big_px), _font(small_px)
        self.pad = max(3, height // 80)
        self.title_line, self.line = round(big_px * 1.3), round(small_px * 1.3)
        self.ghost_rgb = tuple(round(255 * c) for c in ghost_rgba[:3])
        self.top = self.pad + (self.title_line if title else 0) + 2 * self.line
        self.bottom = height - (self.line + 2 * self.pad)

    def _rows(
        self, parts: list[str], font: ImageFont.FreeTypeFont | ImageFont.ImageFont
    ) -> list[str]:
        """The parts joined by triple spaces into as few rows as fit the frame's width."""
        rows = [parts[0]]
        for part in parts[1:]:
            joined = f"{rows[-1]}   {part}"
            if font.getlength(joined) <= self.width - 2 * self.pad:
                rows[-1] = joined
            else:
                rows.append(part)
        return rows

    def draw(
        self, frame: np.ndarray, t: float, theta: np.ndarray, theta_d: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """Draw on frame (height, width, 3) at time t (s), angles (rad) and torques u (N m),
        each of shape (n,)."""
        from PIL import Image, ImageDraw

        # Darkened bands rather than opaque ones keep the scene visible under the text.
        frame[: self.top] = (frame[: self.top] * BAND_SHADE).astype(np.uint8)
        frame[self.bottom :] = (frame[self.bottom :] * BAND_SHADE).astype(np.uint8)
        image = Image.fromarray(frame)
        pen = ImageDraw.Draw(image)
        x, y = self.pad, self.pad
        if self.title:
            pen.text((x, y), self.title, font=self.big, fill=TEXT_RGB)
            y += self.title_line
        if len(theta) == 1:
            state = [
                f"t = {t:5.2f} s",
                f"theta = {theta[0]:+.2f} rad",
                f"theta_d = {theta_d[0]:+.2f} rad",
            ]
        else:
            worst = int(np.argmax(np.abs(theta - theta_d)))
            error = abs(theta[worst] - theta_d[worst])
            state = [f"t = {t:5.2f} s", f"max |e| = {error:.3f} rad ({self.joints[worst]})"]
        for text in self._rows(state, self.small)[:2]:
            pen.text((x, y), text, font=self.small, fill=TEXT_RGB)
            y += self.line
        legend = "ghost: theta_d"
        pen.text(
            (self.width - self.pad - self.small.getlength(legend), self.top - self.line),
            legend,
            font=self.small,
            fill=self.ghost_rgb,
        )
        if len(u) == 1:
            self._torque(pen, float(u[0]))
        else:
            self._torques(pen, u)
        return np.asarray(image)

    def _bar(self, pen: Any, box: tuple[float, float, float, float], ratio: float) -> None:
        """A bar from the box's middle towards one end by ratio = u / umax in [-1, 1], red
        while saturated."""
        left, top, right, low = box
        saturated = abs(ratio) >= 1 - SATURATION_RTOL
        mid = (left + right) / 2
        pen.rectangle(box, outline=(150, 150, 150))
        tip = mid + (right - mid) * float(np.clip(ratio, -1, 1))
        pen.rectangle(
            (min(mid, tip), top + 2, max(mid, tip), low - 2),
            fill=SATURATED_RGB if saturated else BAR_RGB,
        )
        pen.line((mid, top - 2, mid, low + 2), fill=TEXT_RGB)

    def _torque(self, pen: Any, u: float) -> None:
        """u as text and as a bar from 0 towards +-umax, red while saturated."""
        umax = float(self.umax[0])
        saturated = abs(u) >= (1 - SATURATION_RTOL) * umax
        colour = SATURATED_RGB if saturated else TEXT_RGB
        y = self.bottom + self.pad
        text = f"u = {u:+5.1f} N m" + (" (saturated)" if saturated else "")
        pen.text((self.pad, y), text, font=self.small, fill=colour)
        limit = f"\u00b1{umax:g}"
        left = round(2 * self.pad + self.small.getlength("u = +00.0 N m (saturated)"))
        right = self.width - 2 * self.pad - round(self.small.getlength(limit))
        self._bar(pen, (left, y + 2, right, y + self.line - 4), u / umax)
        pen.text((right + self.pad, y), limit, font=self.small, fill=(150, 150, 150))

    def _torques(self, pen: Any, u: np.ndarray) -> None:
        """Each joint's u / umax as a bar of its own, in joint order, red while saturated."""
        ratio = u / self.umax
        saturated = int(np.sum(np.abs(ratio) >= 1 - SATURATION_RTOL))
        y = self.bottom + self.pad
        text = f"u/umax, {saturated} saturated" if saturated else "u/umax"
        pen.text(
            (self.pad, y), text, font=self.small, fill=SATURATED_RGB if saturated else TEXT_RGB
        )
        left = round(2 * self.pad + self.small.getlength("u/umax, 7 saturated"))
        right = self.width - self.pad
        step = (right - left) / len(u)
        gap = min(4.0, step / 5)
        for j, r in enumerate(ratio):
            x0 = left + j * step
            self._bar(pen, (x0, y + 2, x0 + step - gap, y + self.line - 4), float(r))


# --- encoding --------------------------------------------------------------------------


def _write_atomically(out: Path, write: Callable[[str], int], clip: _Clip) -> VideoInfo:
    """Run write(temporary path) -> frame count, then move the file onto out."""
    start = time.perf_counter()
    # A hidden name, like every other writer's temporary file (a SIGKILL leaves it unseen);
    # the extension last, since it tells the encoder the container.
    try:
        from arm_control.files import NAME_MAX, short_name

        suffix = f".tmp{out.suffix}"
        # mkstemp adds 8 characters between prefix and suffix.
        prefix = f".{short_name(out.name, NAME_MAX - 10 - len(suffix))}."
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=prefix, suffix=suffix)
    except OSError as exc:
        raise OptionError(f"{out}: cannot write ({exc.strerror})") from None
    os.close(fd)
    try:
        frames = write(tmp)
        # mkstemp makes the file private (0600); a video is meant to be shared.
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except BaseException as exc:  # also KeyboardInterrupt: never leave a half-written temp file
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OptionError):
            # A full disk while encoding: name the output, not the temporary file.
            raise OptionError(f"{out}: cannot write ({exc.strerror or exc})") from None
        raise
    return VideoInfo(
        path=out,
        frames=frames,
        fps=clip.fps,
        width=clip.size[0],
        height=clip.size[1],
        bytes=out.stat().st_size,
        render_s=time.perf_counter() - start,
    )


def _encode_mp4(
    tmp: str, frames: Generator[np.ndarray, None, None], fps: float, size: tuple[int, int], crf: int
) -> int:
    # Imported here so that runs that write no video never pay for loading libav.
    try:
        import av
    except ImportError as err:
        raise OptionError("writing an MP4 needs PyAV: pip install av") from err

    count = 0
    # faststart puts the index first, so that a browser starts playing before the end.
    options = {"movflags": "+faststart"}
    # Closing the frames on an error releases their GL context at once, not at collection.
    with (
        contextlib.closing(frames),
        av.open(tmp, mode="w", format="mp4", container_options=options) as out,
    ):
        rate = Fraction(fps).limit_denominator(1001)
        stream = out.add_stream("libx264", rate=rate, options={"crf": str(crf)})
        stream.width, stream.height = size
        stream.pix_fmt = "yuv420p"
        for rgb in frames:
            out.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
            count += 1
        out.mux(stream.encode(None))  # flush the frames the encoder still holds
    return count


def _encode_gif(
    tmp: str, frames: Generator[np.ndarray, None, None], palette_frames: int, fps: float
) -> int:
    """Write frames as a GIF; the first palette_frames of them only build its palette."""
    from PIL import Image

    with contextlib.closing(frames):
        sampled = np.concatenate([next(frames) for _ in range(palette_frames)], axis=0)
        palette = Image.fromarray(sampled).quantize(256)
        images = [
            Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames
        ]
    ticks = np.round(np.arange(len(images) + 1) * 100 / fps)  # centiseconds since the start
    delays = (np.diff(ticks) * 10).astype(int).tolist()  # ms, each a whole centisecond
    images[0].save(
        tmp,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=delays,
        loop=0,
        optimize=False,
    )
    return len(images)


def check_renderer(model_path: str | os.PathLike[str]) -> None:
    """Start an offscreen renderer on the model and close it: a run that asks for a video
    finds out before it runs, not after, that no renderer can start here.

    Raises:
        OptionError: the renderer cannot start (no EGL, GLFW without a display, ...).
        ModelError: the MJCF cannot be compiled.
    """
    from arm_control.plant.mujoco_arm import load_model

    renderer = _open_renderer(load_model(Path(model_path)), 16, 16)
    renderer.close()


def render_trace(path: str | os.PathLike[str], trace: Any, **options: Any) -> VideoInfo:
    """`render_video` of a closed-loop Trace, on its scenario's MJCF (also for the analytic
    plants, which describe the same arm), titled "<controller> on <scenario>"."""
    from arm_control.plant.mujoco_arm import load_model

    model = load_model(trace.scenario.model_path)
    title = options.pop("title", f"{trace.controller} on {trace.scenario.name}")
    return render_video(
        path, model, trace.t, trace.theta, trace.theta_d, trace.u,
        umax=trace.umax, title=title, **options,
    )  # fmt: skip


def render_trace_gif(path: str | os.PathLike[str], trace: Any, **options: Any) -> VideoInfo:
    """`render_gif` of a closed-loop Trace (see `render_trace`)."""
    from arm_control.plant.mujoco_arm import load_model

    model = load_model(trace.scenario.model_path)
    title = options.pop("title", f"{trace.controller} on {trace.scenario.name}")
    return render_gif(
        path, model, trace.t, trace.theta, trace.theta_d, trace.u,
        umax=trace.umax, title=title, **options,
    )  # fmt: skip
