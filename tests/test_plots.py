"""Tests of the figures: valid PNGs, the expected panels and labels, and no figure left open."""

from __future__ import annotations

import dataclasses
import struct

import matplotlib.pyplot as plt  # the Agg backend is chosen in conftest.py
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from arm_control.closed_loop import core as loop
from arm_control.closed_loop.trace import Trace
from arm_control.control.smc import Oracle
from arm_control.outputs import plots
from arm_control.scenario import spec as scenario
from arm_control.scenario.arm import make_plant

SCENARIO = scenario.load().replace(run={"duration": 0.5})
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def oracle_trace() -> Trace:
    plant = make_plant(SCENARIO)
    return loop.simulate(SCENARIO, Oracle(SCENARIO.controller.oracle, plant.params), plant=plant)


@pytest.fixture(autouse=True)
def no_figure_left_open():
    yield
    assert plt.get_fignums() == [], "a pyplot figure was left open"


def truncated(trace: Trace, ticks: int, controller: str) -> Trace:
    """A copy cut to `ticks` ticks and marked diverged there, as a run that blew up."""
    data = {k: v[:ticks].copy() for k, v in trace.channels().items()}
    return dataclasses.replace(
        trace, controller=controller, status="diverged", t_diverged=ticks * 1e-3, **data
    )


def png_size(path) -> tuple[int, int]:
    """Width and height (pixels) from a PNG's IHDR chunk, after checking the signature."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_plot_run_writes_a_png(tmp_path, oracle_trace):
    path = plots.plot_run(oracle_trace, tmp_path / "figs" / "run.png")
    assert path == tmp_path / "figs" / "run.png"
    assert png_size(path) == (8 * plots.DPI, 9 * plots.DPI)
    assert path.stat().st_size > 20_000


def test_run_figure_panels(oracle_trace):
    fig = plots.run_figure(oracle_trace)
    axes = fig.axes
    assert len(axes) == 4
    assert [ax.get_ylabel() for ax in axes] == ["angle (rad)", "v (N m)", "u (N m)", "e (rad)"]
    assert [ax.get_title()[:3] for ax in axes] == ["(a)", "(b)", "(c)", "(d)"]
    assert axes[-1].get_xlabel() == "t (s)"
    assert all(axes[0].get_shared_x_axes().joined(axes[0], ax) for ax in axes[1:])
    assert fig.get_suptitle() == "oracle on paper"
    # The panels draw the trace's own arrays.
    assert_array_equal(axes[0].lines[0].get_ydata(), oracle_trace.theta)
    assert_array_equal(axes[0].lines[1].get_ydata(), oracle_trace.theta_d)
    assert_array_equal(axes[1].lines[0].get_ydata(), oracle_trace.v)
    assert_array_equal(axes[2].lines[0].get_ydata(), oracle_trace.u)
    assert_array_equal(axes[3].lines[0].get_ydata(), oracle_trace.error)
    # +-umax on the v and u panels.
    for ax in axes[1:3]:
        levels = sorted({float(y) for line in ax.lines[1:] for y in line.get_ydata()})
        assert levels == [-oracle_trace.umax, oracle_trace.umax]


def test_run_figure_title_and_status(oracle_trace):
    assert plots.run_figure(oracle_trace, title="Fig. 5").get_suptitle() == "Fig. 5"
    short = truncated(oracle_trace, 100, "afsmc")
    assert plots.run_figure(short).get_suptitle() == "afsmc on paper (diverged at t = 0.1 s)"


@pytest.mark.parametrize("ticks", [0, 1])
def test_run_of_no_or_one_tick(tmp_path, oracle_trace, ticks):
    path = plots.plot_run(truncated(oracle_trace, ticks, "pd"), tmp_path / "short.png")
    assert png_size(path) == (8 * plots.DPI, 9 * plots.DPI)


def test_error_overlay(tmp_path, oracle_trace):
    exact = dataclasses.replace(
        oracle_trace, controller="exact", error=np.zeros(len(oracle_trace.t))
    )
    traces = [
        oracle_trace,
        exact,
        truncated(oracle_trace, 50, "pd"),
        truncated(oracle_trace, 0, "smc"),
    ]
    fig = plots.error_overlay_figure(traces)
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t (s)", "|e| (rad)")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [
        "oracle on paper",
        "exact on paper",
        "pd on paper (diverged at t = 0.05 s)",
        "smc on paper (diverged at t = 0 s)",
        "0.01 rad",
    ]
    by_label = {line.get_label(): line for line in ax.lines}
    assert_array_equal(by_label["oracle on paper"].get_ydata(), np.abs(oracle_trace.error))
    # Zeros are drawn at the floor, where a log axis can show them.
    assert_array_equal(by_label["exact on paper"].get_ydata(), plots.ERROR_FLOOR)
    band = by_label["0.01 rad"]
    assert band.get_linestyle() == "--" and set(band.get_ydata()) == {0.01}
    path = plots.plot_error_overlay(traces, tmp_path / "overlay.png", title="Fig. 9")
    assert png_size(path) == (8 * plots.DPI, int(4.5 * plots.DPI))
    assert path.stat().st_size > 10_000


def test_error_overlay_of_one_trace(tmp_path, oracle_trace):
    fig = plots.error_overlay_figure(oracle_trace, title="one")
    assert fig.axes[0].get_title() == "one"
    assert png_size(plots.plot_error_overlay(oracle_trace, tmp_path / "one.png"))[0] > 0


def test_no_pyplot_figure_is_created(tmp_path, oracle_trace):
    before = plt.get_fignums()
    plots.plot_run(oracle_trace, tmp_path / "run.png")
    plots.plot_error_overlay([oracle_trace], tmp_path / "overlay.png")
    assert plt.get_fignums() == before == []
