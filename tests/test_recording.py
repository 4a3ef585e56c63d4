"""Tests of the rerun recording: what write_rrd logs reads back with rerun.chunk.RrdReader."""

from __future__ import annotations

import dataclasses
import subprocess

import mujoco
import numpy as np
import pytest
import rerun as rr
from numpy.testing import assert_allclose, assert_array_equal
from rerun.chunk import RrdReader

from arm_control.closed_loop import core as loop
from arm_control.closed_loop.trace import Trace
from arm_control.control.smc import Oracle
from arm_control.errors import OptionError
from arm_control.outputs import recording
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant

SCENARIO = scenario.load().replace(run={"duration": 0.5})


@pytest.fixture(scope="module")
def oracle_trace() -> Trace:
    plant = make_plant(SCENARIO)
    return loop.simulate(SCENARIO, Oracle(SCENARIO.controller.oracle, plant.params), plant=plant)


def synthetic(n: int, controller: str = "synthetic", offset: float = 0.0, seed: int = 0) -> Trace:
    """A trace of n ticks with random channel values, so that mixed-up recordings show."""
    rng = np.random.default_rng(seed)
    data = {name: rng.normal(offset, 1.0, n) for name in Trace.CHANNELS}
    data["t"] = np.arange(n) * 1e-3
    data["v_fa"][:] = np.nan  # a law without v_FA
    sc = SCENARIO.replace(run={"duration": max(n, 1) * 1e-3})
    return Trace(
        controller=controller, scenario=sc, umax=11.0, status="ok", t_diverged=None,
        reason=None, steps=n, wall_s=0.0, **data,
    )  # fmt: skip


def columns(a) -> np.ndarray:
    """A channel as (ticks, joints): today's (T,) and the n-joint (T, n) alike."""
    a = np.asarray(a)
    return a.reshape(len(a), -1)


def assert_holds(rec: recording.RrdRecording, trace: Trace) -> None:
    n = len(trace.t)
    for channel in recording.SERIES:
        # Copied values: exact, NaN included, one column per joint.
        assert_array_equal(rec.scalars[channel], columns(getattr(trace, channel)), channel)
        assert_array_equal(rec.ticks[channel], np.arange(n))
        # sim_time is stored in whole nanoseconds, rounded to the nearest.
        assert_allclose(rec.times[channel], trace.t, rtol=0, atol=0.5e-9 + 1e-15)
    # Quaternions are stored as float32; poses at ARM_RATE a second and at the last tick.
    poses = recording.arm_ticks(np.asarray(trace.t))
    assert_array_equal(rec.arm_ticks, poses)
    assert_allclose(rec.arm_theta, columns(trace.theta)[poses, 0], rtol=0, atol=1e-6)
    if n > 1:
        assert poses[0] == 0 and poses[-1] == n - 1
        assert np.max(np.diff(rec.times["theta"][poses])) <= 1.0 / recording.ARM_RATE + 1e-9


def test_values_read_back(tmp_path, oracle_trace):
    path = recording.write_rrd(tmp_path / "run.rrd", oracle_trace)
    assert path == tmp_path / "run.rrd" and path.stat().st_size > 0
    recs = recording.read_rrd(path)
    assert list(recs) == ["oracle on paper"]
    rec = recs["oracle on paper"]
    assert rec.application_id == recording.APPLICATION_ID
    assert_holds(rec, oracle_trace)
    assert_array_equal(rec.scalars["umax/upper"], [[11.0], [11.0]])
    assert_array_equal(rec.scalars["umax/lower"], [[-11.0], [-11.0]])
    assert rec.joints == ("shoulder",)
    assert_allclose(rec.times["umax/upper"], oracle_trace.t[[0, -1]], atol=0.5e-9 + 1e-15)
    assert "status: **ok**" in rec.info and "scenario: `paper`" in rec.info


def test_file_holds_one_recording_and_its_blueprint(tmp_path, oracle_trace):
    path = recording.write_rrd(tmp_path / "run.rrd", oracle_trace)
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    (layout,) = reader.blueprints()
    views = {}
    for chunk in reader.stream(store=layout):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            name = batch.column("ViewBlueprint:display_name").to_pylist()[0][0]
            views[name] = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
    assert views == {
        "arm": "3D",
        "run": "TextDocument",
        "position (rad)": "TimeSeries",
        "velocity (rad/s)": "TimeSeries",
        "error e (rad), surface s (rad/s)": "TimeSeries",
        "torques (N m)": "TimeSeries",
        "model: v_FA, f_hat (rad/s^2)": "TimeSeries",
        "model: g_hat (rad/s^2 per N m)": "TimeSeries",
    }


def test_the_model_and_torque_panels_hold_one_unit_each():
    def unit(channel):
        return recording.SERIES[channel][0].rsplit("(", 1)[1].rstrip(")")

    for panel in ("velocity", "control", "model", "gain"):
        assert len({unit(c) for c in recording.PLOTS[panel]}) == 1, panel


def test_reads_files_whose_model_panel_held_four_channels(tmp_path):
    rec = rr.RecordingStream("old", recording_id="old-2")
    rec.save(tmp_path / "old.rrd")
    rec.send_recording_name("afsmc on paper")
    t = np.arange(4) * 1e-3
    index = [rr.TimeColumn(recording.TIMELINE, duration=np.rint(t * 1e9).astype("timedelta64[ns]"))]
    model = np.arange(16.0).reshape(4, 4)  # v_fa, f_hat, g_hat, tau_dist
    rec.send_columns("/plots/model", indexes=index, columns=rr.Scalars.columns(scalars=model))
    rec.send_columns(
        "/plots/control", indexes=index, columns=rr.Scalars.columns(scalars=model[:, :2])
    )
    rec.flush()
    del rec
    old = recording.read_rrd(tmp_path / "old.rrd")["afsmc on paper"]
    assert_array_equal(old.scalars["g_hat"], model[:, 2:3])
    assert_array_equal(old.scalars["tau_dist"], model[:, 3:4])
    assert_array_equal(old.scalars["u"], model[:, 1:2])


def test_several_traces_become_several_recordings(tmp_path, oracle_trace):
    traces = [oracle_trace, synthetic(300, "pd", 1.0, seed=1), synthetic(200, "pd", 2.0, seed=2)]
    path = recording.write_rrd(tmp_path / "all.rrd", traces, application_id="compare")
    reader = RrdReader(path)
    entries = reader.recordings()
    assert len(entries) == 3
    if recording._rerun_cli() is not None:
        # `rerun rrd merge` wrote a footer, which random access (`store`) needs.
        assert len(reader.store(store=entries[0])) > 0
    assert len({e.recording_id for e in entries}) == 3
    assert {e.application_id for e in entries} == {"compare"}
    recs = recording.read_rrd(path)
    # The repeated name gets a suffix instead of two recordings sharing one name.
    assert sorted(recs) == ["oracle on paper", "pd on paper", "pd on paper (2)"]
    assert_holds(recs["oracle on paper"], traces[0])
    assert_holds(recs["pd on paper"], traces[1])
    assert_holds(recs["pd on paper (2)"], traces[2])


def test_spliced_file_without_rerun_cli(tmp_path, monkeypatch, oracle_trace):
    monkeypatch.setattr(recording, "_rerun_cli", lambda: None)
    traces = [oracle_trace, synthetic(100, "pd", seed=3)]
    path = recording.write_rrd(tmp_path / "spliced.rrd", traces)
    recs = recording.read_rrd(path)
    assert sorted(recs) == ["oracle on paper", "pd on paper"]
    assert_holds(recs["oracle on paper"], traces[0])
    assert_holds(recs["pd on paper"], traces[1])


def test_splice_rejects_streams_of_other_formats():
    with pytest.raises(ValueError, match="different headers"):
        recording._splice([b"RRF2" + bytes(8), b"RRF3" + bytes(8)])


@pytest.mark.parametrize("n", [0, 1])
def test_empty_and_one_tick_traces(tmp_path, n):
    trace = dataclasses.replace(synthetic(n), status="diverged", t_diverged=n * 1e-3)
    path = recording.write_rrd(tmp_path / "short.rrd", [trace, synthetic(5, "pd")])
    recs = recording.read_rrd(path)
    rec = recs["synthetic on paper"]
    assert "diverged" in rec.info
    if n == 0:
        assert rec.scalars == {} and rec.arm_theta.size == 0
    else:
        assert_holds(rec, trace)
        assert_array_equal(rec.scalars["umax/upper"], [[11.0]])
    assert_holds(recs["pd on paper"], synthetic(5, "pd"))


def test_empty_list_is_an_error(tmp_path):
    with pytest.raises(OptionError, match="traces is empty"):
        recording.write_rrd(tmp_path / "none.rrd", [])


# An arm nobody tuned the recording for: other names, a 1.2 m rod with a box at its end, the
# pivot off the origin, and the link turned half a turn about z, so that its local hinge axis
# -y is +y in the world and its rod, along its local +x, points along -x.
UNTUNED_XML = """
<mujoco model="untuned">
  <compiler angle="radian"/>
  <option timestep="0.001"/>
  <worldbody>
    <body name="mount" pos="0.3 -0.2 1.5">
      <geom name="bracket" type="box" size="0.04 0.04 0.04" mass="0"/>
      <body name="forearm" euler="0 0 3.141592653589793">
        <joint name="elbow" type="hinge" axis="0 -1 0" damping="1"/>
        <geom name="bar" type="capsule" fromto="0 0 0 1.2 0 0" size="0.02"/>
        <body name="hand" pos="1.2 0 0">
          <geom name="palm" type="box" size="0.05 0.04 0.03"/>
          <site name="fingertip" pos="0.05 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="elbow_drive" joint="elbow" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
"""
UNTUNED_PIVOT = (0.3, -0.2, 1.5)
UNTUNED_AXIS = (0.0, 1.0, 0.0)
UNTUNED_LENGTH = 1.2  # m, the bar's fromto
UNTUNED_RADIUS = 0.02  # m


@pytest.fixture
def untuned(tmp_path) -> scenario.Scenario:
    path = tmp_path / "untuned.xml"
    path.write_text(UNTUNED_XML)
    return dataclasses.replace(SCENARIO.replace(plant={"model": str(path)}), name="untuned")


def static_components(path, entity: str) -> dict[str, list]:
    """The components logged static at `entity` of a file's only recording, as Python lists."""
    reader = RrdReader(path)
    (store,) = reader.recordings()
    out: dict[str, list] = {}
    for chunk in reader.stream(store=store):
        if chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            out.update({n: batch.column(n).to_pylist()[0] for n in batch.schema.names if ":" in n})
    return out


def quat_matrix(xyzw) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array([xyzw[3], *xyzw[:3]], dtype=np.float64))
    return rot.reshape(3, 3)


@pytest.mark.parametrize("which", ["paper", "untuned"])
def test_arm_rotation_matches_mujoco(request, which):
    """The logged rotation about the hinge puts the rod where MuJoCo puts it."""
    sc = SCENARIO if which == "paper" else request.getfixturevalue("untuned")
    geo = recording.arm_geometry(sc.model_path)
    model = mujoco.MjModel.from_xml_path(str(sc.model_path))
    data = mujoco.MjData(model)
    rod = model.geom("rod" if which == "paper" else "bar").id
    tip = model.site("tip" if which == "paper" else "fingertip").id
    (shape,) = [s for s in geo.moving if s.name == model.geom(rod).name]
    rest = mujoco.MjData(model)
    mujoco.mj_kinematics(model, rest)  # qpos = 0
    angles = np.array([-2.0, -0.3, 0.0, np.pi / 20, 1.0, 3.0])
    trans, quats = geo.motions(angles)
    # One hinge: every moving body turns about it, with no translation, and the quaternion
    # is the hinge's rotation by theta itself (its sign too).
    assert_allclose(trans, 0.0, atol=1e-12)
    assert_allclose(quats[:, 0], hinge_quaternions(angles, geo.axis), atol=1e-12)
    for theta, q in zip(angles, quats[:, 0], strict=True):
        data.qpos[0] = theta
        mujoco.mj_kinematics(model, data)
        rot = quat_matrix(q)
        # The rod's centre and axes, and the tip carried along by the same rotation.
        assert_allclose(geo.pivot + rot @ shape.pos, data.geom_xpos[rod], atol=1e-12)
        assert_allclose(rot @ shape.frame, data.geom_xmat[rod].reshape(3, 3), atol=1e-12)
        tip_world = geo.pivot + rot @ (rest.site_xpos[tip] - geo.pivot)
        assert_allclose(tip_world, data.site_xpos[tip], atol=1e-12)
    # theta = 3 rad > 0 lifts the tip.
    assert data.site_xpos[tip][2] > geo.pivot[2]


def test_paper_arm_geometry_is_the_mjcf():
    geo = recording.arm_geometry(SCENARIO.model_path)
    assert_allclose(geo.pivot, [0.0, 0.0, 1.0], atol=1e-12)
    assert_allclose(geo.axis, [0.0, -1.0, 0.0], atol=1e-12)
    assert_allclose(geo.up, [0.0, 0.0, 1.0], atol=1e-12)
    (rod,) = geo.moving
    assert (rod.name, rod.kind) == ("rod", "capsule")
    assert_allclose(rod.size[:2], [0.03, 0.4], atol=1e-12)  # radius, half of 2 l = 0.8 m
    assert_allclose(rod.pos, [0.4, 0.0, 0.0], atol=1e-12)
    assert [s.name for s in geo.fixed] == ["pivot"]  # the floor (world body) is left out
    assert_allclose(geo.reach, 0.8 + 0.03, atol=1e-12)


def test_untuned_arm_is_drawn_from_its_model(tmp_path, untuned):
    trace = dataclasses.replace(synthetic(400, "pd", seed=5), scenario=untuned)
    path = recording.write_rrd(tmp_path / "untuned.rrd", trace)
    base = static_components(path, "/world/base")
    assert_allclose(base["Transform3D:translation"], [UNTUNED_PIVOT], atol=1e-6)
    hinge = static_components(path, "/world/base/hinge")
    (vector,) = hinge["Arrows3D:vectors"]
    assert_allclose(np.asarray(vector) / np.linalg.norm(vector), UNTUNED_AXIS, atol=1e-6)
    # The bar at its true length and radius, from the pivot to 1.2 m along -x.
    # Each geom under its body: the entity of the bar is its body's, forearm.
    for entity in ("/world/base/arm/forearm/bar", "/world/base/reference/forearm/bar"):
        bar = static_components(path, entity)
        (length,), (start,), (q,) = (
            bar[f"Capsules3D:{k}"] for k in ("lengths", "translations", "quaternions")
        )
        assert_allclose(length, UNTUNED_LENGTH, rtol=1e-6)
        end = np.asarray(start) + quat_matrix(q) @ [0.0, 0.0, length]
        ends = sorted([tuple(np.round(start, 6)), tuple(np.round(end, 6))])
        assert_allclose(ends, [(-UNTUNED_LENGTH, 0.0, 0.0), (0.0, 0.0, 0.0)], atol=1e-6)
    arm_radius = static_components(path, "/world/base/arm/forearm/bar")["Capsules3D:radii"]
    ghost = static_components(path, "/world/base/reference/forearm/bar")
    assert_allclose(arm_radius, [UNTUNED_RADIUS], rtol=1e-6)
    # The reference arm: the same bar, in a translucent sleeve around the arm's.
    assert ghost["Capsules3D:radii"][0] > arm_radius[0]
    assert ghost["Capsules3D:colors"][0] % 256 < 255  # RGBA packed in one integer: alpha
    palm = static_components(path, "/world/base/arm/hand/palm")
    assert_allclose(palm["Boxes3D:half_sizes"], [[0.05, 0.04, 0.03]], atol=1e-6)
    assert_allclose(palm["Boxes3D:centers"], [[-UNTUNED_LENGTH, 0.0, 0.0]], atol=1e-6)
    assert "Boxes3D:half_sizes" in static_components(path, "/world/base/fixed/bracket")
    assert static_components(path, "/world/base/arm/link/rod") == {}  # nothing of the paper's
    # theta comes back through the rotation about +y.
    assert_holds(recording.read_rrd(path)["pd on untuned"], trace)


def test_blueprint_frames_the_swing(tmp_path, untuned):
    """The 3D view's camera looks at the pivot along the hinge axis, from beyond the reach."""
    # The corner of the palm is the farthest point from the hinge axis.
    reach = float(np.hypot(UNTUNED_LENGTH + 0.05, 0.03))
    geo = recording.arm_geometry(untuned.model_path)
    assert_allclose(geo.reach, reach, atol=1e-12)
    trace = dataclasses.replace(synthetic(50, "pd"), scenario=untuned)
    path = recording.write_rrd(tmp_path / "framed.rrd", trace)
    reader = RrdReader(path)
    (layout,) = reader.blueprints()
    eye = {}
    for chunk in reader.stream(store=layout):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.startswith("EyeControls3D:"):
                eye[name.removeprefix("EyeControls3D:")] = batch.column(name).to_pylist()[0][0]
    target, position, up = (np.asarray(eye[k]) for k in ("look_target", "position", "eye_up"))
    assert_allclose(target, UNTUNED_PIVOT, atol=1e-6)
    offset = position - target
    distance = float(np.linalg.norm(offset))
    assert_allclose(offset / distance, UNTUNED_AXIS, atol=1e-6)  # along the hinge axis
    # The swing's circle fits a 45 degree cone around the line of sight (rerun's field of view
    # is wider), and the eye stays outside the arm's reach.
    assert reach / distance <= np.tan(np.radians(22.5)) and distance > reach
    assert_allclose(up, [0.0, 0.0, 1.0], atol=1e-6)
    e = recording.eye(geo)
    assert_allclose(e.position, position, atol=1e-5)
    assert_allclose(e.look_target, geo.pivot, atol=0)


def test_each_series_is_in_one_plot_entity():
    channels = [c for group in recording.PLOTS.values() for c in group]
    assert sorted(channels) == sorted(recording.SERIES)


def hinge_quaternions(theta, axis) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by theta about one axis, as older files held."""
    half = 0.5 * np.asarray(theta, dtype=np.float64)
    return np.column_stack([np.outer(np.sin(half), axis), np.cos(half)])


def test_reads_files_of_the_earlier_layout(tmp_path):
    """A file with one entity per series and the arm about -y, with no hinge logged."""
    rec = rr.RecordingStream("old", recording_id="old-1")
    rec.save(tmp_path / "old.rrd")
    rec.send_recording_name("oracle on paper")
    t = np.arange(5) * 1e-3
    theta = np.linspace(-0.5, 0.5, 5)
    index = [rr.TimeColumn(recording.TIMELINE, duration=np.rint(t * 1e9).astype("timedelta64[ns]"))]
    rec.send_columns("/plots/theta", indexes=index, columns=rr.Scalars.columns(scalars=theta))
    rec.send_columns("/plots/umax/upper", indexes=index, columns=rr.Scalars.columns(scalars=t + 11))
    q = hinge_quaternions(theta, (0.0, -1.0, 0.0))
    rec.send_columns("/world/base/arm", indexes=index, columns=rr.Transform3D.columns(quaternion=q))
    rec.flush()
    del rec
    old = recording.read_rrd(tmp_path / "old.rrd")["oracle on paper"]
    assert_array_equal(old.scalars["theta"], columns(theta))
    assert_array_equal(old.scalars["umax/upper"], columns(t + 11))
    assert_allclose(old.arm_theta, theta, atol=1e-6)


def test_spawn_false_never_opens_a_viewer(tmp_path, monkeypatch, capsys, oracle_trace):
    def no_viewer(*args, **kwargs):
        raise AssertionError("a process was started")

    monkeypatch.setattr(subprocess, "Popen", no_viewer)
    monkeypatch.setenv("DISPLAY", ":99")
    recording.write_rrd(tmp_path / "run.rrd", oracle_trace, spawn=False)
    assert capsys.readouterr().err == ""


def test_spawn_without_display_says_so_and_writes(tmp_path, monkeypatch, capsys, oracle_trace):
    def no_viewer(*args, **kwargs):
        raise AssertionError("a process was started")

    monkeypatch.setattr(subprocess, "Popen", no_viewer)
    monkeypatch.setattr(recording.sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = recording.write_rrd(tmp_path / "run.rrd", oracle_trace, spawn=True)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no viewer could be opened" in err
    assert list(recording.read_rrd(path)) == ["oracle on paper"]


def test_spawn_with_display_opens_the_file(tmp_path, monkeypatch, oracle_trace):
    calls = []
    monkeypatch.setattr(subprocess, "Popen", lambda args, **kw: calls.append(args))
    monkeypatch.setattr(recording.sys, "platform", "linux")
    monkeypatch.setenv("DISPLAY", ":99")
    path = recording.write_rrd(tmp_path / "run.rrd", oracle_trace, spawn=True)
    assert len(calls) == 1 and calls[0][-1] == str(path)


def test_ten_thousand_ticks_read_back(tmp_path):
    """A full 10 s run at 1 kHz round-trips (its write time is measured by `bench`)."""
    trace = synthetic(10_000)
    recording.write_rrd(tmp_path / "long.rrd", trace)
    assert_holds(recording.read_rrd(tmp_path / "long.rrd")["synthetic on paper"], trace)


def test_a_comparison_is_one_recording_per_scenario_with_a_path_per_controller(tmp_path):
    a, b = synthetic(300, "pd", 1.0, seed=1), synthetic(300, "oracle", 2.0, seed=2)
    c = synthetic(200, "pd", 1.5, seed=3)
    runs = {"nominal": {"pd": a, "oracle": b}, "mismatch": {"pd": c}}
    path = recording.write_comparison(tmp_path / "cmp.rrd", runs)
    recs = recording.read_rrd(path)
    assert sorted(recs) == ["compare on mismatch", "compare on nominal"]
    nominal = recs["compare on nominal"]
    assert nominal.application_id == recording.COMPARE_APPLICATION_ID
    # Every controller is its own entity, on the shared timeline.
    assert_array_equal(nominal.scalars["position/pd"], columns(a.theta))
    assert_array_equal(nominal.scalars["position/oracle"], columns(b.theta))
    assert_array_equal(nominal.scalars["error/oracle"], columns(b.error))
    assert_array_equal(nominal.scalars["velocity/pd"], columns(a.omega))
    assert_array_equal(nominal.scalars["torque/oracle"], columns(b.u))
    assert_array_equal(nominal.scalars["position/theta_d"], columns(a.theta_d))
    assert_array_equal(nominal.times["position/pd"], nominal.times["position/oracle"])
    assert_array_equal(recs["compare on mismatch"].scalars["position/pd"], columns(c.theta))
    assert "| oracle | ok |" in nominal.info
    # The blueprint overlays: each panel takes every controller under its entity.
    reader = RrdReader(path)
    (layout,) = reader.blueprints()
    contents = []
    for chunk in reader.stream(store=layout):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith("QueryExpression:filter") or name.endswith(":query"):
                contents += [str(x) for x in batch.column(name).to_pylist()]
    text = " ".join(contents)
    for panel in ("position", "error", "velocity", "torque", "f_hat", "g_hat"):
        assert f"/plots/{panel}/**" in text, (panel, text[:500])


def test_each_comparison_recording_names_every_recording_of_its_file(tmp_path):
    """rerun 0.41's Viewer catalog lists one recording of a file, so each recording's text
    names them all and says how to list them; each keeps its own store info."""
    runs = {
        "nominal": {"pd": synthetic(50, "pd", seed=1)},
        "mismatch": {"pd": synthetic(50, "pd", seed=2)},
        "noise": {"pd": synthetic(50, "pd", seed=3)},
    }
    path = recording.write_comparison(tmp_path / "cmp.rrd", runs)
    recs = recording.read_rrd(path)
    names = [recording.comparison_name(sc) for sc in runs]
    assert sorted(recs) == sorted(names)
    assert len({r.recording_id for r in recs.values()}) == len(runs)
    for rec in recs.values():
        assert rec.application_id == recording.COMPARE_APPLICATION_ID
        assert "This file holds 3 recordings, one per scenario" in rec.info, rec.info
        for name in names:
            assert f'"{name}"' in rec.info
        assert recording.CATALOG_HINT in rec.info
    one = recording.write_comparison(tmp_path / "one.rrd", {"nominal": runs["nominal"]})
    (only,) = recording.read_rrd(one).values()
    assert 'This file holds 1 recording, one per scenario: "compare on nominal".' in only.info
