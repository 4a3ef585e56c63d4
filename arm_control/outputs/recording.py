"""Rerun recordings of closed-loop runs: one .rrd file holding one recording per trace."""

from __future__ import annotations

import importlib.util
import os
import re
import struct
import subprocess
import sys
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from arm_control import files
from arm_control.closed_loop.trace import Trace
from arm_control.errors import OptionError

APPLICATION_ID = "arm-control"
TIMELINE = "sim_time"  # duration timeline, s

# The arm's geometry, from models/arm.xml: the hinge sits at the "base" body, the rod lies
# along the link's +x, and the hinge axis is -y, so theta > 0 lifts the rod towards +z.
PIVOT = (0.0, 0.0, 1.0)  # m, world position of the hinge
ROD_LENGTH = 0.8  # m, the rod's length 2 l
ROD_RADIUS = 0.03  # m, the MJCF capsule's radius
HINGE_AXIS = (0.0, -1.0, 0.0)  # unit vector, in the base frame

#: The channels logged as time series under /plots/, each with its label and colour (RGB).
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
UMAX_PATHS = ("umax/upper", "umax/lower")  # under /plots/: the +-umax lines
ARM_RATE = 200.0  # Hz: poses of the arms logged for the 3D view (the plots get every tick)

_RRD_HEADER = 12  # bytes: "RRF2", the format version and the encoding options
_MSG_END = 0  # the message kind that ends an RRD stream (a footer may follow it)


@dataclass(frozen=True)
class RrdRecording:
    """One recording read back from an .rrd file.

    Attributes:
        name: the recording's name, e.g. "afsmc on paper".
        recording_id: its rerun recording id.
        application_id: its rerun application id.
        scalars: per series under /plots/ (e.g. "theta", "umax/upper"), the logged values,
            shape (n,), in tick order.
        times: per series, the sim_time of each value (s), shape (n,).
        ticks: per series, the tick of each value, shape (n,).
        arm_theta: the arm's angle recovered from the logged rotation (rad), shape (m,);
            float32 precision, since rerun stores quaternions as float32.
        arm_ticks: the ticks the arm's pose was logged at, shape (m,): see ARM_RATE.
        info: the markdown text logged at /info.
    """

    name: str
    recording_id: str
    application_id: str
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    times: dict[str, np.ndarray] = field(default_factory=dict)
    ticks: dict[str, np.ndarray] = field(default_factory=dict)
    arm_theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    arm_ticks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    info: str = ""


def recording_name(trace: Trace) -> str:
    """The name a trace's recording gets: "<controller> on <scenario>"."""
    return f"{trace.controller} on {trace.scenario.name}"


def blueprint() -> rrb.Blueprint:
    """The default layout: the swinging arm and the run's text beside four time-series panels.

    Returns:
        The blueprint; the panels are position (theta, theta_d), error (e, s), control
        (v, u, +-umax) and model (v_FA, f_hat, g_hat, the disturbance).
    """
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="arm", origin="/world"),
                rrb.TextDocumentView(name="run", origin="/info"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name="position (rad)",
                    origin="/plots",
                    contents=["/plots/theta", "/plots/theta_d"],
                ),
                rrb.TimeSeriesView(
                    name="error e (rad), surface s (rad/s)",
                    origin="/plots",
                    contents=["/plots/error", "/plots/s"],
                ),
                rrb.TimeSeriesView(
                    name="control (N m)",
                    origin="/plots",
                    contents=["/plots/v", "/plots/u", "/plots/umax/**"],
                ),
                rrb.TimeSeriesView(
                    name="model",
                    origin="/plots",
                    contents=["/plots/v_fa", "/plots/f_hat", "/plots/g_hat", "/plots/tau_dist"],
                ),
            ),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


def _hinge_quaternions(theta: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of the rotation by theta about HINGE_AXIS.

    Args:
        theta: joint angles (rad), shape (n,).

    Returns:
        Quaternions, shape (n, 4).
    """
    half = 0.5 * np.asarray(theta, dtype=np.float64)
    q = np.empty((half.size, 4))
    q[:, :3] = np.sin(half)[:, None] * np.asarray(HINGE_AXIS)
    q[:, 3] = np.cos(half)
    return q


def _info_markdown(trace: Trace, name: str) -> str:
    n = trace.ticks
    lines = [
        f"# {name}",
        "",
        f"- controller: `{trace.controller}`",
        f"- scenario: `{trace.scenario.name}`",
        f"- status: **{trace.status}**",
        f"- ticks: {n} of {trace.scenario.run.duration:g} s at {trace.scenario.run.control_dt:g} s",
        f"- umax: {trace.umax:g} N m",
    ]
    if trace.t_diverged is not None:
        lines.append(f"- diverged at t = {trace.t_diverged:g} s")
    return "\n".join(lines) + "\n"


def _log_static(rec: rr.RecordingStream, trace: Trace, name: str) -> None:
    """Log what does not change over the run: geometry, series styles and the run's text."""
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("/world/base", rr.Transform3D(translation=PIVOT), static=True)
    rec.log(
        "/world/base/pivot",
        rr.Points3D([[0.0, 0.0, 0.0]], radii=0.05, colors=[(77, 77, 90)]),
        static=True,
    )
    rec.log(
        "/world/base/arm/rod",
        rr.LineStrips3D(
            [[[0.0, 0.0, 0.0], [ROD_LENGTH, 0.0, 0.0]]],
            radii=ROD_RADIUS,
            colors=[(217, 115, 25)],
            labels=[trace.controller],
        ),
        static=True,
    )
    rec.log(
        "/world/base/reference/rod",
        rr.LineStrips3D(
            [[[0.0, 0.0, 0.0], [ROD_LENGTH, 0.0, 0.0]]],
            radii=0.3 * ROD_RADIUS,
            colors=[(127, 127, 127, 160)],
            labels=["theta_d"],
        ),
        static=True,
    )
    for channel, (label, color) in SERIES.items():
        rec.log(f"/plots/{channel}", rr.SeriesLines(names=label, colors=[color]), static=True)
    for path, sign in zip(UMAX_PATHS, ("+", "-"), strict=True):
        rec.log(
            f"/plots/{path}",
            rr.SeriesLines(names=f"{sign}umax (N m)", colors=[(0, 0, 0)], widths=0.5),
            static=True,
        )
    rec.log(
        "/info",
        rr.TextDocument(_info_markdown(trace, name), media_type=rr.MediaType.MARKDOWN),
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


def _log_columns(rec: rr.RecordingStream, trace: Trace) -> None:
    """Log every tick of the trace, one `send_columns` per entity (never one log per tick)."""
    t = np.asarray(trace.t, dtype=np.float64)
    n = t.size
    if n == 0:
        # Rerun rejects empty columns; a run that diverged before its first tick logs only
        # its static part, whose text says so.
        return
    indexes = _indexes(t)
    for channel in SERIES:
        values = np.asarray(getattr(trace, channel), dtype=np.float64)
        rec.send_columns(
            f"/plots/{channel}", indexes=indexes, columns=rr.Scalars.columns(scalars=values)
        )
    # The 3D view needs no more than ARM_RATE poses a second, whatever the control rate:
    # logging the two arms at every tick would make them a fifth of the file.
    poses = arm_ticks(t)
    pose_indexes = _indexes(t[poses])
    for path, channel in (("/world/base/arm", "theta"), ("/world/base/reference", "theta_d")):
        rec.send_columns(
            path,
            indexes=pose_indexes,
            columns=rr.Transform3D.columns(
                quaternion=_hinge_quaternions(np.asarray(getattr(trace, channel))[poses])
            ),
        )
    # Two points per limit are enough for the plot to draw a line over the whole run.
    ends = [0, n - 1] if n > 1 else [0]
    end_indexes = _indexes(t[ends])
    for path, sign in zip(UMAX_PATHS, (1.0, -1.0), strict=True):
        rec.send_columns(
            f"/plots/{path}",
            indexes=end_indexes,
            columns=rr.Scalars.columns(scalars=np.full(len(ends), sign * trace.umax)),
        )


def _encode(trace: Trace, name: str, application_id: str, layout: rrb.Blueprint | None) -> bytes:
    """Encode one trace as a complete RRD stream (header, messages, footer) in memory.

    Args:
        trace: the run.
        name: the recording's name.
        application_id: rerun's application id.
        layout: the default blueprint, or None to send none with this recording.

    Returns:
        The encoded stream.
    """
    # A fresh random recording id per write keeps two files of the same controller from
    # being pooled into one recording when the viewer opens both.
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "run"
    rec = rr.RecordingStream(application_id, recording_id=f"{slug}-{uuid.uuid4().hex[:8]}")
    memory = rec.memory_recording()
    rec.send_recording_name(name)
    if layout is not None:
        rec.send_blueprint(layout, make_active=True, make_default=True)
    _log_static(rec, trace, name)
    _log_columns(rec, trace)
    return memory.drain_as_bytes()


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
    traces: Trace | Sequence[Trace],
    *,
    application_id: str = APPLICATION_ID,
    spawn: bool = False,
) -> Path:
    """Write traces to one .rrd file, each trace as its own recording.

    Each recording is named "<controller> on <scenario>" (with " (2)", " (3)", ... where a
    name repeats) and holds: the arm at /world/base/arm as a rotation about the hinge
    (ARM_RATE poses a second), the reference arm at /world/base/reference, the channels of
    SERIES under /plots/ at every tick and the +-umax lines under /plots/umax/, on the
    sim_time timeline (s); the run's
    status and scenario as markdown at /info. The file carries the default blueprint once.

    Args:
        path: the .rrd file to write; its folder is created if needed.
        traces: one trace or several; a trace may hold 0 or 1 ticks.
        application_id: rerun's application id, which the viewer groups recordings by.
        spawn: also open a viewer on the file, where a display exists; elsewhere one line
            says so on stderr and nothing else changes.

    Returns:
        The path written.

    Raises:
        OptionError: `traces` is an empty sequence.
    """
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
    layout = blueprint()
    streams = [
        _encode(trace, name, application_id, layout if i == 0 else None)
        for i, (trace, name) in enumerate(zip(items, names, strict=True))
    ]
    if len(streams) == 1:
        files.write_bytes(path, streams[0])
    else:
        _merge(streams, path)
    if spawn:
        _open_viewer(path)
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
        series: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
        arm: list[tuple[np.ndarray, np.ndarray]] = []
        name, info = "", ""
        for chunk in reader.stream(store=entry):
            batch = chunk.to_record_batch()
            cols = set(batch.schema.names)
            entity = chunk.entity_path
            if "RecordingInfo:name" in cols:
                name = str(_column(batch, "RecordingInfo:name")[0])
            if entity == "/info" and "TextDocument:text" in cols:
                info = str(_column(batch, "TextDocument:text")[0])
            if chunk.is_static or chunk.num_rows == 0:
                continue
            t = _column(batch, TIMELINE)
            if entity.startswith("/plots/") and "Scalars:scalars" in cols:
                values = _column(batch, "Scalars:scalars").astype(np.float64)
                series.setdefault(entity.removeprefix("/plots/"), []).append((t, values))
            elif entity == "/world/base/arm" and "Transform3D:quaternion" in cols:
                q = _column(batch, "Transform3D:quaternion").astype(np.float64).reshape(-1, 4)
                # The rotation is about -y: q = (0, -sin(theta/2), 0, cos(theta/2)).
                arm.append((t, 2.0 * np.arctan2(-q[:, 1], q[:, 3])))
        # Ticks from sim_time: every tick's time is k * control_dt, and theta is logged at
        # every tick, so its smallest spacing is control_dt.
        theta_t = [t for t, _ in series.get("theta", [])]
        t_theta = np.sort(np.concatenate(theta_t)) if theta_t else np.zeros(1)
        dt = float(np.min(np.diff(t_theta))) if len(t_theta) > 1 else 1.0
        scalars, times, ticks = {}, {}, {}
        for key, pieces in series.items():
            ticks[key], times[key], scalars[key] = _in_tick_order(pieces, dt)
        arm_ticks, _, arm_theta = _in_tick_order(arm, dt)
        recording = RrdRecording(
            name=name or entry.recording_id,
            recording_id=entry.recording_id,
            application_id=entry.application_id,
            scalars=scalars,
            times=times,
            ticks=ticks,
            arm_theta=arm_theta,
            arm_ticks=arm_ticks,
            info=info,
        )
        out[recording.name] = recording
    return out


def _in_tick_order(
    pieces: list[tuple[np.ndarray, np.ndarray]], dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ticks, times, values) of an entity's chunks joined and sorted by time; tick = t / dt."""
    if not pieces:
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    t = np.concatenate([p[0] for p in pieces])
    values = np.concatenate([p[1] for p in pieces])
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    return np.rint(t / dt).astype(np.int64), t, values
