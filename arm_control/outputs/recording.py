"""Rerun recordings of closed-loop runs: one .rrd file holding one recording per trace."""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import re
import struct
import subprocess
import sys
import uuid
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from arm_control import files
from arm_control.closed_loop.trace import Trace
from arm_control.errors import OptionError
from arm_control.outputs import bodies

APPLICATION_ID = "arm-control"
TIMELINE = "sim_time"  # duration timeline, s

#: The channels logged as time series (under /plots/, see PLOTS), each with its label and
#: colour (RGB).
SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "theta": ("theta (rad)", (31, 119, 180)),
    "theta_d": ("theta_d (rad)", (127, 127, 127)),
    "omega": ("omega (rad/s)", (23, 190, 207)),
    "error": ("e = theta - theta_d (rad)", (214, 39, 40)),
    "s": ("s = c e + e_dot (rad/s)", (148, 103, 189)),
    "v": ("v, controller output (N m)", (255, 127, 14)),
    "u": ("u, applied torque (N m)", (44, 160, 44)),
    "v_fa": ("v_FA (rad/s^2)", (140, 86, 75)),
    "f_hat": ("f_hat (rad/s^2)", (227, 119, 194)),
    "g_hat": ("g_hat (rad/s^2 per N m)", (188, 189, 34)),
    "tau_dist": ("disturbance torque (N m)", (127, 127, 127)),
}
#: The entities under /plots/, one per panel, each carrying its channels of SERIES as the
#: instances of one Scalars column, in this order. One chunk per panel instead of one per
#: channel halves what rerun encodes, since every chunk carries its own row ids and times.
#: A panel holds one unit: the model's accelerations apart from its gain, and the
#: disturbance with the other torques.
PLOTS: dict[str, tuple[str, ...]] = {
    "position": ("theta", "theta_d"),
    "velocity": ("omega",),
    "sliding": ("error", "s"),
    "control": ("v", "u", "tau_dist"),
    "model": ("v_fa", "f_hat"),
    "gain": ("g_hat",),
}
#: Entities of files written before the model panel was split by unit.
_LEGACY_PLOTS: dict[str, tuple[str, ...]] = {
    "control": ("v", "u"),
    "model": ("v_fa", "f_hat", "g_hat", "tau_dist"),
}
UMAX_PATHS = ("umax/upper", "umax/lower")  # the +-umax lines: the instances of /plots/umax
UMAX_COLOR = (150, 150, 150)  # RGB of the +-umax lines
ARM_RATE = 200.0  # Hz: poses of the arms logged for the 3D view (the plots get every tick)

# The 3D view: the arm in its MJCF colours, the reference arm as a translucent sleeve around
# it (visible even where the two coincide), and the swing's circle faint.
GHOST_COLOR = (90, 170, 235, 90)  # RGBA
GHOST_SCALE = 1.6  # the reference arm's radii / the arm's (capsules, cylinders, spheres)
SWING_COLOR = (120, 120, 130, 110)  # RGBA of the reach circle
# Eye to pivot, in reaches: the swing's circle spans +-17 degrees, inside the 3D view's
# field of view across its narrower side (checked with the viewer, docs/figures/viewer.png).
EYE_DISTANCE = 3.2
_LEGACY_AXIS = (0.0, -1.0, 0.0)  # hinge axis of files written before the axis was logged

_RRD_HEADER = 12  # bytes: "RRF2", the format version and the encoding options
_MSG_END = 0  # the message kind that ends an RRD stream (a footer may follow it)

#: The joints' colours in the plots of an arm of several hinges (tab10), one per joint; a
#: panel's second and third channels take lighter shades of them.
JOINT_COLORS = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194),
)  # fmt: skip
JOINTS_PATH = "/joints"  # static: the hinges' names and the moving bodies', in order
EYE_ELEVATION = 20.0  # deg: a 3D arm's eye looks down on the pivot from this high


def arm_geometry(path: str | os.PathLike[str]) -> bodies.Arm:
    """The 3D view's arm, read from an MJCF file (compiled once per file content).

    Args:
        path: an MJCF file whose joints are hinges (one or several).

    Returns:
        The hinges, the shapes and the reach, at qpos = 0 (`bodies.Arm`).

    Raises:
        ModelError: the file is missing or broken, or a joint is not a hinge.
    """
    return bodies.arm(path)


@dataclass(frozen=True, eq=False)
class Eye:
    """Where the 3D view's camera starts, outside the reach, looking at the pivot.

    Attributes:
        position: the eye in the world (m), shape (3,).
        look_target: the point it looks at and orbits around, the pivot (m), shape (3,).
        eye_up: the direction that is up on screen, shape (3,).
    """

    position: np.ndarray
    look_target: np.ndarray
    eye_up: np.ndarray


def eye(geometry: bodies.Arm) -> Eye:
    """The camera that frames the pivot, the arm and its whole reach.

    It sits at EYE_DISTANCE reaches from the pivot, with `geometry.up` up: for a planar arm
    along the hinge axis, so that a positive angle turns the arm anticlockwise on screen;
    for an arm in 3D, EYE_ELEVATION above the horizontal, on the side of world -y (where
    the shipped scenes' cameras stand), so that the reach's sphere fits the view.
    """
    if geometry.planar:
        direction = geometry.axis
    else:
        up = geometry.up
        side = np.array([0.0, -1.0, 0.0]) + up[1] * up
        if np.linalg.norm(side) < 1e-9:
            side = np.array([1.0, 0.0, 0.0]) - up[0] * up
        side /= np.linalg.norm(side)
        el = math.radians(EYE_ELEVATION)
        direction = math.cos(el) * side + math.sin(el) * up
    return Eye(
        position=geometry.pivot + EYE_DISTANCE * geometry.reach * direction,
        look_target=geometry.pivot.copy(),
        eye_up=geometry.up.copy(),
    )


@dataclass(frozen=True)
class Poses:
    """The logged motions of one body entity (see `bodies.Arm.motions`).

    Attributes:
        ticks: the ticks they were logged at, shape (m,): see ARM_RATE.
        translation: t (m), shape (m, 3), float32 precision (rerun stores it so).
        quaternion: (x, y, z, w), shape (m, 4), float32 precision.
    """

    ticks: np.ndarray
    translation: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class RrdRecording:
    """One recording read back from an .rrd file.

    Attributes:
        name: the recording's name, e.g. "afsmc on paper".
        recording_id: its rerun recording id.
        application_id: its rerun application id.
        joints: the hinges' names, in the order of the series' columns (() in files
            written before they were logged, which have one hinge).
        scalars: per series under /plots/ (e.g. "theta", "umax/upper"), the logged values,
            shape (k, n), one column per joint, in tick order.
        times: per series, the sim_time of each value (s), shape (k,).
        ticks: per series, the tick of each value, shape (k,).
        poses: per body entity under /world/base ("arm/<body>", "reference/<body>",
            "arms/<controller>/<body>"), its logged motions.
        arm_theta: the angle of the first moving body's rotation about the first hinge's
            axis (rad), shape (m,): the arm's angle for one hinge; float32 precision.
        arm_ticks: the ticks the arm's pose was logged at, shape (m,): see ARM_RATE.
        info: the markdown text logged at /info.
    """

    name: str
    recording_id: str
    application_id: str
    joints: tuple[str, ...] = ()
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    times: dict[str, np.ndarray] = field(default_factory=dict)
    ticks: dict[str, np.ndarray] = field(default_factory=dict)
    poses: dict[str, Poses] = field(default_factory=dict)
    arm_theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    arm_ticks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    info: str = ""


def recording_name(trace: Trace) -> str:
    """The name a trace's recording gets: "<controller> on <scenario>"."""
    return f"{trace.controller} on {trace.scenario.name}"


def eye_controls(geometry: bodies.Arm | None) -> rrb.EyeControls3D | None:
    """The 3D view's camera, orbiting the arm's swing from `eye`; None for the viewer's."""
    if geometry is None:
        return None
    e = eye(geometry)
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=e.position,
        look_target=e.look_target,
        eye_up=e.eye_up,
    )


def blueprint(geometry: bodies.Arm | None = None) -> rrb.Blueprint:
    """The default layout: the moving arm and the run's text beside six time-series panels.

    Args:
        geometry: the arm, whose swing the 3D view's camera frames (see `eye`); None
            leaves the camera to the viewer.

    Returns:
        The blueprint; the panels are position (theta, theta_d), velocity (omega), error
        (e, s), control (v, u, the disturbance, +-umax), the model's accelerations (v_FA,
        f_hat) and its gain (g_hat), one unit to a panel.
    """
    controls = eye_controls(geometry)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="arm", origin="/world", eye_controls=controls),
                rrb.TextDocumentView(name="run", origin="/info"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name="position (rad)",
                    origin="/plots",
                    contents=["/plots/position"],
                ),
                rrb.TimeSeriesView(
                    name="velocity (rad/s)", origin="/plots", contents=["/plots/velocity"]
                ),
                rrb.TimeSeriesView(
                    name="error e (rad), surface s (rad/s)",
                    origin="/plots",
                    contents=["/plots/sliding"],
                ),
                rrb.TimeSeriesView(
                    name="torques (N m)",
                    origin="/plots",
                    contents=["/plots/control", "/plots/umax"],
                ),
                rrb.TimeSeriesView(
                    name="model: v_FA, f_hat (rad/s^2)",
                    origin="/plots",
                    contents=["/plots/model"],
                ),
                rrb.TimeSeriesView(
                    name="model: g_hat (rad/s^2 per N m)",
                    origin="/plots",
                    contents=["/plots/gain"],
                ),
            ),
            column_shares=[2, 3],
        ),
        # The side panels start folded, so that the five views get the window; the time
        # panel keeps its slider and playback controls.
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )


def _joint_count(trace: Trace, geo: bodies.Arm) -> int:
    """The hinges of the trace's model, checked against the trace's angle columns."""
    geo.angles(trace.theta, f"{trace.controller}'s theta")
    return geo.n_joints


def _channel(trace: Trace, name: str, n: int) -> np.ndarray:
    """A trace's channel as (ticks, n): (T,) for one hinge and (T, n) read alike."""
    a = bodies.joint_columns(getattr(trace, name), n)
    if a.shape[1] != n:
        raise OptionError(f"{trace.controller}'s {name} has {a.shape[1]} columns, not {n} joints")
    return a


def _umax(trace: Trace, n: int) -> np.ndarray:
    """The saturation of each joint (N m), shape (n,): a number for every joint, or n."""
    return bodies.per_joint(trace.umax, n)


def _joint_label(label: str, joint: str, n: int) -> str:
    """A series' label with its joint named, e.g. "theta shoulder (rad)"; unchanged for one."""
    if n == 1:
        return label
    head, paren, unit = label.partition(" (")
    return f"{head} {joint}{paren}{unit}"


def _shade(rgb: Sequence[int], k: int, count: int) -> tuple[int, int, int]:
    """The k-th of `count` shades of a colour, from itself towards white (0.6 of the way)."""
    base = np.asarray(rgb, dtype=np.float64)
    mix = 0.6 * k / max(count - 1, 1)
    r, g, b = (int(round(c)) for c in base + mix * (255.0 - base))
    return r, g, b


def _info_markdown(trace: Trace, name: str, joints: Sequence[str]) -> str:
    n = trace.ticks
    umax = _umax(trace, len(joints))
    limits = (
        f"{umax[0]:g} N m" if len(set(umax.tolist())) == 1 else
        ", ".join(f"{u:g}" for u in umax) + " N m"
    )  # fmt: skip
    lines = [
        f"# {name}",
        "",
        f"- controller: `{trace.controller}`",
        f"- scenario: `{trace.scenario.name}`",
        f"- status: **{trace.status}**",
        f"- ticks: {n} of {trace.scenario.run.duration:g} s at {trace.scenario.run.control_dt:g} s",
        f"- joints: {', '.join(joints)}",
        f"- umax: {limits}",
    ]
    if trace.t_diverged is not None:
        lines.append(f"- diverged at t = {trace.t_diverged:g} s")
    return "\n".join(lines) + "\n"


def _shape_archetype(
    shapes: Sequence[bodies.Shape],
    color: tuple[int, ...] | None = None,
    scale: float = 1.0,
    label: str | None = None,
) -> list[rr.AsComponents]:
    """Rerun archetypes of shapes, solid, in their colours or in `color`, radii times `scale`."""
    out: list[rr.AsComponents] = []
    for s in shapes:
        rgba = [color or s.rgba]
        labels = [label] if label else None
        if s.kind == "capsule":
            # Rerun's capsule runs from its origin along +z; MuJoCo's is centred on pos.
            start = s.pos - s.size[1] * s.frame[:, 2]
            out.append(rr.Capsules3D(
                lengths=[2.0 * s.size[1]], radii=[scale * s.size[0]], translations=[start],
                quaternions=[s.quat], colors=rgba, labels=labels, fill_mode="solid",
            ))  # fmt: skip
        elif s.kind == "cylinder":
            out.append(rr.Cylinders3D(
                lengths=[2.0 * s.size[1]], radii=[scale * s.size[0]], centers=[s.pos],
                quaternions=[s.quat], colors=rgba, labels=labels, fill_mode="solid",
            ))  # fmt: skip
        elif s.kind == "box":
            # The sleeve is thicker by a share of the box's thinnest side, on every side.
            half = s.size + (scale - 1.0) * float(np.min(s.size))
            out.append(rr.Boxes3D(
                half_sizes=[half], centers=[s.pos], quaternions=[s.quat], colors=rgba,
                labels=labels, fill_mode="solid",
            ))  # fmt: skip
        elif s.kind == "mesh":
            # In the world at qpos = 0; the ghost's mesh is the arm's, only translucent.
            vertices = s.pos + s.vertices @ s.frame.T
            out.append(rr.Mesh3D(
                vertex_positions=vertices, triangle_indices=s.faces,
                albedo_factor=rgba[0],
            ))  # fmt: skip
        else:
            half = np.full(3, s.size[0]) if s.kind == "sphere" else s.size
            out.append(rr.Ellipsoids3D(
                half_sizes=[scale * half], centers=[s.pos], quaternions=[s.quat], colors=rgba,
                labels=labels, fill_mode="solid",
            ))  # fmt: skip
        label = None  # one label per arm, on its first shape
    return out


def _circle(center: np.ndarray, axis: np.ndarray, up: np.ndarray, radius: float) -> np.ndarray:
    """Points of the circle of `radius` about `center` in the plane normal to `axis`, (73, 3)."""
    phi = np.linspace(0.0, 2.0 * math.pi, 73)
    side = np.cross(up, axis)
    return center + radius * (np.outer(np.cos(phi), side) + np.outer(np.sin(phi), up))


def _log_frame(rec: rr.RecordingStream, geo: bodies.Arm) -> None:
    """Log the world frame at the pivot, the reach (a planar arm's circle, else the sphere's
    three great circles), the fixed geoms, and the joints' and bodies' names."""
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("/world/base", rr.Transform3D(translation=geo.pivot), static=True)
    origin = np.zeros(3)
    strips = [_circle(origin, geo.axis, geo.up, geo.reach)]
    if not geo.planar:
        side = np.cross(geo.up, np.eye(3)[int(np.argmin(np.abs(geo.up)))])
        side /= np.linalg.norm(side)
        front = np.cross(side, geo.up)
        strips = [_circle(origin, a, b, geo.reach) for a, b in
                  ((geo.up, side), (side, geo.up), (front, geo.up))]  # fmt: skip
    rec.log(
        "/world/base/swing",
        rr.LineStrips3D(strips, radii=0.003, colors=[SWING_COLOR] * len(strips)),
        static=True,
    )
    for shape, arch in zip(geo.fixed, _shape_archetype(geo.fixed), strict=True):
        rec.log(f"/world/base/fixed/{shape.name}", arch, static=True)
    rec.log(
        JOINTS_PATH,
        rr.AnyValues(joints=list(geo.joints), bodies=list(geo.body_names)),
        static=True,
    )


def _log_bodies(
    rec: rr.RecordingStream,
    geo: bodies.Arm,
    entity: str,
    shapes: Sequence[bodies.Shape],
    archetypes: Sequence[rr.AsComponents],
) -> None:
    """Log the shapes static under their bodies: <entity>/<body>/<geom>."""
    names = dict(zip(geo.bodies, geo.body_names, strict=True))
    for shape, arch in zip(shapes, archetypes, strict=True):
        rec.log(f"{entity}/{names[shape.body]}/{shape.name}", arch, static=True)


def _log_motions(
    rec: rr.RecordingStream, geo: bodies.Arm, entity: str, t: np.ndarray, q: np.ndarray
) -> None:
    """Log every moving body's motion at the angles q (m, n), times t (m,): one column each."""
    trans, quat = geo.motions(q)
    index = _indexes(t)
    for b, name in enumerate(geo.body_names):
        rec.send_columns(
            f"{entity}/{name}",
            indexes=index,
            columns=rr.Transform3D.columns(translation=trans[:, b], quaternion=quat[:, b]),
        )


def _log_static(rec: rr.RecordingStream, trace: Trace, name: str, geo: bodies.Arm) -> None:
    """Log what does not change over the run: geometry, series styles and the run's text."""
    _log_frame(rec, geo)
    # The first hinge's axis, which the reader needs to turn rotations back into an angle.
    rec.log(
        "/world/base/hinge",
        rr.Points3D([[0.0, 0.0, 0.0]], radii=0.03 * geo.reach, colors=[(40, 40, 50)]),
        rr.Arrows3D(vectors=[0.25 * geo.reach * geo.axis], radii=0.004, colors=[(40, 40, 50)]),
        static=True,
    )
    # Only the reference is labelled: two labels at one place would cover each other.
    _log_bodies(rec, geo, "/world/base/arm", geo.moving, _shape_archetype(geo.moving))
    ghost = _shape_archetype(geo.moving, GHOST_COLOR, GHOST_SCALE, label="theta_d")
    _log_bodies(rec, geo, "/world/base/reference", geo.moving, ghost)
    n, joints = geo.n_joints, geo.joints
    for entity, channels in PLOTS.items():
        if n == 1:
            names, colors = [SERIES[c][0] for c in channels], [SERIES[c][1] for c in channels]
        else:
            names = [_joint_label(SERIES[c][0], j, n) for c in channels for j in joints]
            colors = [
                _shade(JOINT_COLORS[j % len(JOINT_COLORS)], k, 3)
                for k in range(len(channels))
                for j in range(n)
            ]
        rec.log(f"/plots/{entity}", rr.SeriesLines(names=names, colors=colors), static=True)
    # Grey, not black: the viewer's dark theme hid black limit lines.
    limits = [_joint_label(f"{sign}umax (N m)", j, n) for sign in "+-" for j in joints]
    rec.log(
        "/plots/umax",
        rr.SeriesLines(names=limits, colors=[UMAX_COLOR] * len(limits), widths=0.5),
        static=True,
    )
    rec.log(
        "/info",
        rr.TextDocument(_info_markdown(trace, name, joints), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )


def _indexes(t: np.ndarray) -> list[rr.TimeColumn]:
    """The timeline of the rows: sim_time from `t` (s), shape (n,).

    There is no second, tick-count timeline: every entity would carry it, and it made a
    quarter of each file. The reader recovers ticks from sim_time.
    """
    # Rerun truncates float seconds to whole nanoseconds, which puts 0.003 s at 2999999 ns;
    # rounding here keeps the stored time within half a nanosecond of the trace's.
    nanos = np.rint(t * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn(TIMELINE, duration=nanos)]


def arm_ticks(t: np.ndarray) -> np.ndarray:
    """The ticks at which the arms' poses are logged: ARM_RATE a second, and the last tick."""
    n = t.size
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    stride = max(1, int(round(1.0 / (ARM_RATE * dt))))
    ticks = np.arange(0, n, stride)
    return ticks if ticks[-1] == n - 1 else np.append(ticks, n - 1)


def _log_columns(rec: rr.RecordingStream, trace: Trace, geo: bodies.Arm) -> None:
    """Log every tick of the trace, one `send_columns` per entity (never one log per tick)."""
    t = np.asarray(trace.t, dtype=np.float64)
    m, n = t.size, geo.n_joints
    if m == 0:
        # Rerun rejects empty columns; a run that diverged before its first tick logs only
        # its static part, whose text says so.
        return
    indexes = _indexes(t)
    for entity, channels in PLOTS.items():
        # Channel-major: every joint's theta, then every joint's theta_d, ...
        values = np.concatenate([_channel(trace, c, n) for c in channels], axis=1)
        rec.send_columns(
            f"/plots/{entity}", indexes=indexes, columns=rr.Scalars.columns(scalars=values)
        )
    # The 3D view needs no more than ARM_RATE poses a second, whatever the control rate:
    # logging the two arms at every tick would make them a fifth of the file.
    poses = arm_ticks(t)
    for entity, channel in (("/world/base/arm", "theta"), ("/world/base/reference", "theta_d")):
        _log_motions(rec, geo, entity, t[poses], _channel(trace, channel, n)[poses])
    # Two points per limit are enough for the plot to draw a line over the whole run.
    ends = [0, m - 1] if m > 1 else [0]
    umax = _umax(trace, n)
    limits = np.tile(np.concatenate([umax, -umax]), (len(ends), 1))
    rec.send_columns(
        "/plots/umax", indexes=_indexes(t[ends]), columns=rr.Scalars.columns(scalars=limits)
    )


def _encode(
    trace: Trace,
    name: str,
    application_id: str,
    layout: rrb.Blueprint | None,
    geometry: bodies.Arm,
) -> bytes:
    """Encode one trace as a complete RRD stream (header, messages, footer) in memory.

    Args:
        trace: the run.
        name: the recording's name.
        application_id: rerun's application id.
        layout: the default blueprint, or None to send none with this recording.
        geometry: the arm of the trace's scenario.

    Returns:
        The encoded stream.
    """
    _joint_count(trace, geometry)
    # A fresh random recording id per write keeps two files of the same controller from
    # being pooled into one recording when the viewer opens both.
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "run"
    rec = rr.RecordingStream(application_id, recording_id=f"{slug}-{uuid.uuid4().hex[:8]}")
    memory = rec.memory_recording()
    try:
        rec.send_recording_name(name)
        if layout is not None:
            rec.send_blueprint(layout, make_active=True, make_default=True)
        _log_static(rec, trace, name, geometry)
        _log_columns(rec, trace, geometry)
        return memory.drain_as_bytes()
    except BaseException:
        # Cut short (an interrupt, a deadline): drained before it is dropped, or rerun
        # warns on stderr ("Dropping data in MemorySink") after the command's last line.
        with contextlib.suppress(Exception):
            memory.drain_as_bytes()
        raise


def _rerun_cli() -> Path | None:
    """The rerun command-line binary that ships with rerun-sdk, or None if it is missing."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override) if Path(override).is_file() else None
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        return None
    folder = Path(spec.origin).parent
    suffix = ".exe" if sys.platform.startswith("win") else ""
    candidates = [folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun", folder / f"rerun{suffix}"]
    return next((c for c in candidates if c.is_file()), None)


def _splice(streams: Sequence[bytes]) -> bytes:
    """Join several RRD streams into one stream that holds all their stores.

    `rerun.chunk.RrdReader` fails on a plain concatenation of streams: after the first
    stream's end it reads the next stream's header as a message. Each message names its own
    store, so one header followed by every stream's messages is one valid stream; it has no
    footer, so readers scan it whole instead of using the footer's index of chunks.

    Args:
        streams: complete RRD streams, all written by this rerun version.

    Returns:
        One RRD stream without footer.
    """
    header = streams[0][:_RRD_HEADER]
    out = [header]
    for stream in streams:
        if stream[:_RRD_HEADER] != header:
            raise ValueError("RRD streams with different headers cannot be spliced")
        offset = _RRD_HEADER
        while offset + 16 <= len(stream):
            kind, length = struct.unpack_from("<QQ", stream, offset)
            if kind == _MSG_END:
                break
            out.append(stream[offset : offset + 16 + length])
            offset += 16 + length
    return b"".join(out)


def _merge(streams: Sequence[bytes], path: Path) -> None:
    """Write several RRD streams to one file that keeps each stream's recordings apart.

    `rerun rrd merge` writes a proper file with a footer (an index of the chunks); where the
    CLI is missing or fails, the streams are spliced into one stream without footer. Either
    way the file is written to a temporary name and renamed into place, so an interrupt
    leaves the old file as it was.
    """

    def write(tmp: str) -> None:
        cli = _rerun_cli()
        if cli is not None:
            # rerun writes a file of its own name, which must not exist yet.
            merged = Path(tmp + ".merged.rrd")
            try:
                done = subprocess.run(
                    [str(cli), "rrd", "merge", "-o", str(merged)],
                    input=b"".join(streams),
                    capture_output=True,
                    timeout=120,
                    check=False,
                )
                if done.returncode == 0 and merged.is_file() and merged.stat().st_size > 0:
                    os.replace(merged, tmp)
                    return
            except (OSError, subprocess.SubprocessError):
                pass
            finally:
                merged.unlink(missing_ok=True)
        Path(tmp).write_bytes(_splice(streams))

    files.atomic_write(path, write)


def has_display() -> bool:
    """Whether a viewer window could open here: a macOS or Windows desktop, or X11/Wayland."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _open_viewer(path: Path) -> bool:
    """Open the rerun viewer on `path`, detached; False, with one line printed, if it cannot."""
    cli = _rerun_cli()
    if not has_display() or cli is None:
        why = "no display (DISPLAY/WAYLAND_DISPLAY unset)" if cli else "no rerun binary found"
        print(f"rerun: no viewer could be opened ({why}); wrote {path}", file=sys.stderr)
        return False
    try:
        subprocess.Popen(
            [str(cli), str(path)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    except OSError as exc:
        print(f"rerun: no viewer could be opened ({exc}); wrote {path}", file=sys.stderr)
        return False
    return True


def write_rrd(
    path: str | os.PathLike[str],
    traces: Trace | Sequence[Trace] | Mapping[str, Mapping[str, Trace]],
    *,
    application_id: str = APPLICATION_ID,
    spawn: bool = False,
) -> Path:
    """Write traces to one .rrd file, each trace as its own recording.

    Each recording is named "<controller> on <scenario>" (with " (2)", " (3)", ... where a
    name repeats) and holds, on the sim_time timeline (s):
    - the 3D view's arm, drawn from the trace's MJCF (`arm_geometry`), with any number of
      hinges: each moving body's geoms, to scale, under /world/base/arm/<body>/<geom>, each
      body moved by the rigid motion MuJoCo's kinematics give it at theta (`Arm.motions`,
      ARM_RATE poses a second); the same geoms at theta_d as the reference arm's
      translucent sleeve under /world/base/reference/<body>; the other bodies' geoms under
      /world/base/fixed, the first hinge at /world/base/hinge, the reach (a planar arm's
      circle, else its sphere) at /world/base/swing, and the hinges' and bodies' names at
      JOINTS_PATH;
    - the channels of SERIES at every tick, one entity per panel under /plots/ (PLOTS),
      one instance per channel and joint (channel-major), and the +-umax lines of every
      joint at /plots/umax;
    - the run's status and scenario as markdown at /info.
    The file carries the default blueprint once, its camera framing the first trace's arm.
    A comparison (per scenario, per controller, the traces) is written by
    `write_comparison` instead: one recording per scenario, every controller in it.

    Args:
        path: the .rrd file to write; its folder is created if needed.
        traces: one trace or several; a trace may hold 0 or 1 ticks; or a comparison.
        application_id: rerun's application id, which the viewer groups recordings by.
        spawn: also open a viewer on the file, where a display exists; elsewhere one line
            says so on stderr and nothing else changes.

    Returns:
        The path written.

    Raises:
        OptionError: `traces` is an empty sequence, or a channel is not one column per
            joint.
        ModelError: a trace's MJCF is missing or broken, a joint is not a hinge, or the
            trace's angles are not one column per hinge.
    """
    if isinstance(traces, Mapping):
        written = write_comparison(path, traces)
        if spawn:
            _open_viewer(written)
        return written
    items = [traces] if isinstance(traces, Trace) else list(traces)
    if not items:
        raise OptionError("traces is empty: give at least one Trace")
    path = Path(path)
    names: list[str] = []
    for trace in items:
        base = recording_name(trace)
        name, k = base, 1
        while name in names:
            k += 1
            name = f"{base} ({k})"
        names.append(name)
    geometries = [arm_geometry(trace.scenario.model_path) for trace in items]
    # The file's one blueprint frames the first trace's arm.
    layout = blueprint(geometries[0])
    streams = [
        _encode(trace, name, application_id, layout if i == 0 else None, geo)
        for i, (trace, name, geo) in enumerate(zip(items, names, geometries, strict=True))
    ]
    if len(streams) == 1:
        files.write_bytes(path, streams[0])
    else:
        _merge(streams, path)
    if spawn:
        _open_viewer(path)
    return path


# --- comparison recordings: every controller of a scenario in one recording ----------------

#: The application id of comparison files: their blueprint is not a single run's.
COMPARE_APPLICATION_ID = "arm-control compare"
#: Per controller, the channel under each panel of a comparison: /plots/<panel>/<controller>.
COMPARE_PANELS: dict[str, tuple[str, str]] = {
    "position": ("theta", "position theta (rad)"),
    "error": ("error", "tracking error e (rad)"),
    "velocity": ("omega", "velocity omega (rad/s)"),
    "torque": ("u", "applied torque u (N m)"),
    "f_hat": ("f_hat", "model: f_hat (rad/s^2)"),
    "v_fa": ("v_fa", "model: v_FA (rad/s^2)"),
    "g_hat": ("g_hat", "model: g_hat (rad/s^2 per N m)"),
}


def comparison_name(scenario: str) -> str:
    """The name of a scenario's comparison recording."""
    return f"compare on {scenario}"


def comparison_blueprint(geometry: bodies.Arm | None = None) -> rrb.Blueprint:
    """The layout of a comparison: the arms overlaid in 3D, and one panel per quantity in
    which every controller is a line of its own colour (`palette`), with the recordings
    panel open, since a file holds one recording per scenario."""
    controls = eye_controls(geometry)

    def panel(name: str, *entities: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name, origin="/plots", contents=[f"/plots/{e}/**" for e in entities]
        )

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="arms", origin="/world", eye_controls=controls),
                rrb.TextDocumentView(name="runs", origin="/info"),
                row_shares=[3, 2],
            ),
            rrb.Grid(
                panel("position theta, theta_d (rad)", "position"),
                panel("tracking error e (rad)", "error"),
                panel("velocity omega (rad/s)", "velocity"),
                panel("applied torque u, disturbance (N m)", "torque", "disturbance"),
                panel("model: f_hat, v_FA (rad/s^2)", "f_hat", "v_fa"),
                panel("model: g_hat (rad/s^2 per N m)", "g_hat"),
                grid_columns=2,
            ),
            column_shares=[2, 4],
        ),
        rrb.BlueprintPanel(state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )


#: What a comparison's text says about rerun 0.41's Viewer catalog, the default way the
#: viewer opens a local .rrd: it makes a file one segment of a dataset and lists one of the
#: file's recordings, however many the file holds (checked with the viewer under Xvfb).
CATALOG_HINT = (
    "The rerun viewer 0.41 lists only one recording of a file that it loads "
    "via its Viewer catalog, the default: to list them all, turn off Menu > Settings > "
    'Viewer catalog > "Load files via Viewer catalog" and open the file again.'
)


def _comparison_markdown(scenario: str, traces: Sequence[Trace], scenarios: Sequence[str]) -> str:
    from arm_control.closed_loop import metrics

    lines = [
        f"# {comparison_name(scenario)}",
        "",
        "Every controller on the same run, one colour each.",
        "",
        f"This file holds {len(scenarios)} recording{'s' if len(scenarios) != 1 else ''}, "
        "one per scenario: " + ", ".join(f'"{comparison_name(s)}"' for s in scenarios) + ".",
        "",
        CATALOG_HINT,
        "",
        "| controller | status | IAE (rad s) |",
        "|---|---|---|",
    ]
    for tr in traces:
        iae = _iae(tr, metrics.compute)
        lines.append(f"| {tr.controller} | {tr.status} | {'-' if iae is None else f'{iae:.4g}'} |")
    return "\n".join(lines) + "\n"


def _iae(trace: Trace, compute: Any) -> float | None:
    """The trace's IAE summed over its joints (rad s), from `metrics.compute` per joint."""
    e, v, u = (bodies.joint_columns(getattr(trace, c), 1) for c in ("error", "v", "u"))
    n = e.shape[1]
    umax = _umax(trace, n)
    total = 0.0
    for j in range(n):
        got = compute(trace.t, e[:, j], v[:, j], u[:, j], float(umax[j]),
                      trace.scenario.run.duration)["iae"]  # fmt: skip
        if got is None:
            return None
        total += got
    return total


def _encode_comparison(
    scenario: str,
    traces: Sequence[Trace],
    layout: rrb.Blueprint | None,
    geo: bodies.Arm,
    scenarios: Sequence[str] = (),
) -> bytes:
    """One scenario's controllers as one recording: /plots/<panel>/<controller> for each
    panel of COMPARE_PANELS (one instance per joint), the reference and the disturbance
    once, an arm per controller; its text names every recording of the file (`scenarios`,
    default: this one)."""
    from arm_control.outputs import palette

    n, joints = geo.n_joints, geo.joints
    for tr in traces:
        _joint_count(tr, geo)
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", scenario).strip("-") or "run"
    rec = rr.RecordingStream(
        COMPARE_APPLICATION_ID, recording_id=f"compare-{slug}-{uuid.uuid4().hex[:8]}"
    )
    memory = rec.memory_recording()
    try:
        rec.send_recording_name(comparison_name(scenario))
        if layout is not None:
            rec.send_blueprint(layout, make_active=True, make_default=True)
        _log_frame(rec, geo)
        ghost = _shape_archetype(geo.moving, GHOST_COLOR, GHOST_SCALE, label="theta_d")
        _log_bodies(rec, geo, "/world/base/reference", geo.moving, ghost)
        rec.log(
            "/info",
            rr.TextDocument(
                _comparison_markdown(scenario, traces, scenarios or (scenario,)),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )

        def series(path: str, label: str, color: tuple[int, int, int], values: np.ndarray,
                   idx: list[rr.TimeColumn], width: float | None = None) -> None:  # fmt: skip
            names = [label] if n == 1 else [f"{label} {j}" for j in joints]
            colors = [color] if n == 1 else [_shade(color, j, n) for j in range(n)]
            rec.log(path, rr.SeriesLines(names=names, colors=colors, widths=width), static=True)
            rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=values))

        first = traces[0]
        if first.ticks:
            t = np.asarray(first.t, dtype=np.float64)
            idx = _indexes(t)
            grey = (150, 150, 150)
            series("/plots/position/theta_d", "theta_d", grey, _channel(first, "theta_d", n), idx,
                   width=2.0)  # fmt: skip
            disturbance = _channel(first, "tau_dist", n)
            if np.any(disturbance != 0):
                series("/plots/disturbance", "disturbance", grey, disturbance, idx)
            poses = arm_ticks(t)
            q = _channel(first, "theta_d", n)[poses]
            _log_motions(rec, geo, "/world/base/reference", t[poses], q)
        for i, tr in enumerate(traces):
            name = tr.controller
            color = palette.rgb(name, i, dark=True)
            arms = _shape_archetype(geo.moving, (*color, 255), label=name)
            _log_bodies(rec, geo, f"/world/base/arms/{name}", geo.moving, arms)
            if not tr.ticks:
                continue
            t = np.asarray(tr.t, dtype=np.float64)
            idx = _indexes(t)
            for panel, (channel, _) in COMPARE_PANELS.items():
                values = _channel(tr, channel, n)
                if np.all(np.isnan(values)) or (channel == "v_fa" and not np.any(values)):
                    continue  # a law without this quantity (pd has no model, nnsmc no v_FA)
                # f_hat and v_FA share a panel and a colour: the legend names which is which.
                label = f"{name} v_FA" if channel == "v_fa" else name
                series(f"/plots/{panel}/{name}", label, color, values, idx)
            poses = arm_ticks(t)
            _log_motions(rec, geo, f"/world/base/arms/{name}", t[poses],
                         _channel(tr, "theta", n)[poses])  # fmt: skip
        return memory.drain_as_bytes()
    except BaseException:
        # Cut short (an interrupt, a deadline): drained before it is dropped, or rerun
        # warns on stderr ("Dropping data in MemorySink") after the command's last line.
        with contextlib.suppress(Exception):
            memory.drain_as_bytes()
        raise


def write_comparison(path: str | os.PathLike[str], runs: Mapping[str, Mapping[str, Trace]]) -> Path:
    """Write a comparison: per scenario one recording in which every controller is its own
    entity path (/plots/<panel>/<controller>, /world/base/arms/<controller>) on the shared
    sim_time timeline, so that each panel overlays the controllers.

    Args:
        path: the .rrd file.
        runs: per scenario, per controller, the trace.

    Returns:
        The path written.

    Raises:
        OptionError: no trace at all.
    """
    items = [(sc, list(row.values())) for sc, row in runs.items() if row]
    if not items:
        raise OptionError("runs is empty: give at least one Trace")
    path = Path(path)
    geometries = [arm_geometry(traces[0].scenario.model_path) for _, traces in items]
    layout = comparison_blueprint(geometries[0])
    streams = [
        _encode_comparison(sc, traces, layout if i == 0 else None, geo, [s for s, _ in items])
        for i, ((sc, traces), geo) in enumerate(zip(items, geometries, strict=True))
    ]
    if len(streams) == 1:
        files.write_bytes(path, streams[0])
    else:
        _merge(streams, path)
    return path


def _column(batch: object, name: str) -> np.ndarray:
    """A column of an Arrow record batch as numpy, lists of one value flattened."""
    import pyarrow as pa

    assert isinstance(batch, pa.RecordBatch)
    col = batch.column(name)
    while pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
        col = col.flatten()
    if pa.types.is_duration(col.type):
        return col.cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9
    return col.to_numpy(zero_copy_only=False)


def read_rrd(path: str | os.PathLike[str]) -> dict[str, RrdRecording]:
    """Read the recordings of an .rrd file back, with `rerun.chunk.RrdReader`.

    Args:
        path: an .rrd file, e.g. one `write_rrd` wrote.

    Returns:
        Per recording name (its recording id where it has no name), what it holds.
    """
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        # A spliced file has no footer; the reader then scans it whole, which is fine here.
        warnings.simplefilter("ignore")
        reader = RrdReader(Path(path))
        entries = reader.recordings()
    out: dict[str, RrdRecording] = {}
    for entry in entries:
        plots: list[tuple[str, np.ndarray, np.ndarray]] = []
        motions: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        name, info = "", ""
        joints: tuple[str, ...] = ()
        body_order: tuple[str, ...] = ()
        axis = np.asarray(_LEGACY_AXIS)
        for chunk in reader.stream(store=entry):
            batch = chunk.to_record_batch()
            cols = set(batch.schema.names)
            entity = chunk.entity_path
            if "RecordingInfo:name" in cols:
                name = str(_column(batch, "RecordingInfo:name")[0])
            if entity == "/info" and "TextDocument:text" in cols:
                info = str(_column(batch, "TextDocument:text")[0])
            if entity == JOINTS_PATH and "joints" in cols:
                joints = tuple(str(j) for j in _column(batch, "joints"))
                body_order = tuple(str(b) for b in _column(batch, "bodies"))
            if entity == "/world/base/hinge" and "Arrows3D:vectors" in cols:
                vector = _column(batch, "Arrows3D:vectors").astype(np.float64)[:3]
                axis = vector / np.linalg.norm(vector)
            if chunk.is_static or chunk.num_rows == 0:
                continue
            t = _column(batch, TIMELINE)
            if entity.startswith("/plots/") and "Scalars:scalars" in cols:
                values = _column(batch, "Scalars:scalars").astype(np.float64)
                plots.append((entity.removeprefix("/plots/"), t, values))
            elif entity.startswith("/world/base/") and "Transform3D:quaternion" in cols:
                q = _column(batch, "Transform3D:quaternion").astype(np.float64).reshape(-1, 4)
                if "Transform3D:translation" in cols:
                    x = _column(batch, "Transform3D:translation").astype(np.float64)
                    x = x.reshape(-1, 3)
                else:  # files of one hinge that logged its rotation alone
                    x = np.zeros((len(q), 3))
                key = entity.removeprefix("/world/base/")
                motions.setdefault(key, []).append((t, x, q))
        n = max(len(joints), 1)  # files from before the joints were logged have one hinge
        series: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        for key, t, values in plots:
            # Files from before PLOTS held one channel per entity.
            channels = UMAX_PATHS if key == "umax" else PLOTS.get(key, (key,))
            if values.size != t.size * len(channels) * n:
                channels = _LEGACY_PLOTS.get(key, channels)
            values = values.reshape(t.size, len(channels), n)
            for k, channel in enumerate(channels):
                series.setdefault(channel, []).append((t, values[:, k]))
        # Ticks from sim_time: every tick's time is k * control_dt, and theta is logged at
        # every tick, so its smallest spacing is control_dt.
        # A comparison has no "theta" entity: any series logged at every tick serves.
        every_tick = series.get("theta") or next(
            (v for k, v in series.items() if k.startswith("position/")), []
        )
        theta_t = [t for t, _ in every_tick]
        t_theta = np.sort(np.concatenate(theta_t)) if theta_t else np.zeros(1)
        dt = float(np.min(np.diff(t_theta))) if len(t_theta) > 1 else 1.0
        scalars, times, ticks = {}, {}, {}
        for key, pieces in series.items():
            ticks[key], times[key], scalars[key] = _in_tick_order(pieces, dt)
        poses: dict[str, Poses] = {}
        for key, parts in motions.items():
            joined = [(t, np.concatenate([x, q], axis=1)) for t, x, q in parts]
            pose_ticks, _, both = _in_tick_order(joined, dt)
            poses[key] = Poses(ticks=pose_ticks, translation=both[:, :3], quaternion=both[:, 3:])
        # The first moving body turns about the first hinge: q = (sin(a/2) axis, cos(a/2)).
        first = f"arm/{body_order[0]}" if body_order else "arm"
        arm = poses.get(
            first, Poses(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 4)))
        )
        quat = arm.quaternion
        recording = RrdRecording(
            name=name or entry.recording_id,
            recording_id=entry.recording_id,
            application_id=entry.application_id,
            joints=joints,
            scalars=scalars,
            times=times,
            ticks=ticks,
            poses=poses,
            arm_theta=2.0 * np.arctan2(quat[:, :3] @ axis, quat[:, 3]),
            arm_ticks=arm.ticks,
            info=info,
        )
        out[recording.name] = recording
    return out


def _in_tick_order(
    pieces: list[tuple[np.ndarray, np.ndarray]], dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ticks, times, values) of an entity's chunks joined and sorted by time; tick = t / dt.

    Values are (rows, ...) per piece; with none, (0, 0)."""
    if not pieces:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 0))
    t = np.concatenate([p[0] for p in pieces])
    values = np.concatenate([p[1] for p in pieces])
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    return np.rint(t / dt).astype(np.int64), t, values
