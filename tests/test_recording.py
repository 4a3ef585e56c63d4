"""Tests of the rerun recording: what write_rrd logs reads back with rerun.chunk.RrdReader."""

from __future__ import annotations

import dataclasses
import subprocess

import mujoco
import numpy as np
import pytest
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


def assert_holds(rec: recording.RrdRecording, trace: Trace) -> None:
    n = len(trace.t)
    for channel in recording.SERIES:
        # Copied values: exact, NaN included.
        assert_array_equal(rec.scalars[channel], getattr(trace, channel), err_msg=channel)
        assert_array_equal(rec.ticks[channel], np.arange(n))
        # sim_time is stored in whole nanoseconds, rounded to the nearest.
        assert_allclose(rec.times[channel], trace.t, rtol=0, atol=0.5e-9 + 1e-15)
    # Quaternions are stored as float32; poses at ARM_RATE a second and at the last tick.
    poses = recording.arm_ticks(np.asarray(trace.t))
    assert_array_equal(rec.arm_ticks, poses)
    assert_allclose(rec.arm_theta, trace.theta[poses], rtol=0, atol=1e-6)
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
    assert_array_equal(rec.scalars["umax/upper"], [11.0, 11.0])
    assert_array_equal(rec.scalars["umax/lower"], [-11.0, -11.0])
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
        "error e (rad), surface s (rad/s)": "TimeSeries",
        "control (N m)": "TimeSeries",
        "model": "TimeSeries",
    }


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
        assert_array_equal(rec.scalars["umax/upper"], [11.0])
    assert_holds(recs["pd on paper"], synthetic(5, "pd"))


def test_empty_list_is_an_error(tmp_path):
    with pytest.raises(OptionError, match="traces is empty"):
        recording.write_rrd(tmp_path / "none.rrd", [])


def test_arm_rotation_matches_mujoco():
    """The logged rotation about the hinge puts the rod where MuJoCo puts it."""
    model = mujoco.MjModel.from_xml_path(str(scenario.MODELS_DIR / "arm.xml"))
    data = mujoco.MjData(model)
    link = model.body("link").id
    tip = model.site("tip").id
    angles = np.array([-2.0, -0.3, 0.0, np.pi / 20, 1.0, 3.0])
    quats = recording._hinge_quaternions(angles)
    for theta, (x, y, z, w) in zip(angles, quats, strict=True):
        data.qpos[0] = theta
        mujoco.mj_kinematics(model, data)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
        tip_world = np.asarray(recording.PIVOT) + rot.reshape(3, 3) @ [recording.ROD_LENGTH, 0, 0]
        assert_allclose(data.xpos[link], recording.PIVOT, atol=1e-12)
        assert_allclose(tip_world, data.site_xpos[tip], atol=1e-12)
    # theta > 0 lifts the rod.
    assert data.site_xpos[tip][2] > recording.PIVOT[2]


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
