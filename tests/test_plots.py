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
    assert_array_equal(axes[0].lines[0].get_ydata(), oracle_trace.theta[:, 0])
    assert_array_equal(axes[0].lines[1].get_ydata(), oracle_trace.theta_d[:, 0])
    assert_array_equal(axes[1].lines[0].get_ydata(), oracle_trace.v[:, 0])
    assert_array_equal(axes[2].lines[0].get_ydata(), oracle_trace.u[:, 0])
    assert_array_equal(axes[3].lines[0].get_ydata(), oracle_trace.error[:, 0])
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
    assert_array_equal(by_label["oracle on paper"].get_ydata(), np.abs(oracle_trace.error[:, 0]))
    # Zeros are drawn at the floor, where a log axis can show them.
    assert_array_equal(by_label["exact on paper"].get_ydata(), plots.ERROR_FLOOR)
    band = by_label["0.01 rad"]
    assert band.get_linestyle() == "--" and set(band.get_ydata()) == {0.01}
    path = plots.plot_error_overlay(traces, tmp_path / "overlay.png", title="Fig. 9")
    assert png_size(path) == (int(9.5 * plots.DPI), int(4.5 * plots.DPI))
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


def test_coinciding_lines_are_said_and_drawn_dashed(oracle_trace):
    twin = dataclasses.replace(oracle_trace, controller="smc")
    apart = dataclasses.replace(oracle_trace, controller="pd", error=oracle_trace.error + 0.01)
    assert plots.coinciding([oracle_trace, twin, apart]) == {1: 0}
    fig = plots.error_overlay_figure([oracle_trace, twin, apart])
    (ax,) = fig.axes
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[1] == f"smc on paper\n  (within {plots.COINCIDE_ATOL:g} rad of oracle)"
    assert "within" not in labels[2]
    twin_line = ax.lines[1]
    assert twin_line.get_linestyle() == "--"


def test_legends_sit_outside_the_data_and_colours_are_the_palette(oracle_trace):
    from arm_control.outputs import palette

    pd = dataclasses.replace(oracle_trace, controller="pd", error=oracle_trace.error * 2)
    fig = plots.error_overlay_figure([oracle_trace, pd])
    fig.canvas.draw()
    (ax,) = fig.axes
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # right of the axes, not over the data
    assert ax.lines[1].get_color() == palette.mpl("pd")
    # Okabe-Ito: every ladder colour differs, and none is the default cycle's.
    colours = {palette.mpl(c) for c in palette.CONTROLLER}
    assert len(colours) == len(palette.CONTROLLER)


def test_iae_over_bound_has_an_x_label_and_its_legend_outside():
    result = {
        "scenarios": {
            "nominal": {"pd": {"iae_over_bound": 14.0}, "afsmc": {"iae_over_bound": 1.5}}
        },
        "bound": {"nominal": {"status": "ok"}},
    }
    fig = plots.iae_over_bound_figure(result)
    fig.canvas.draw()
    (ax,) = fig.axes
    assert ax.get_xlabel() == "scenario"
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1


@pytest.mark.parametrize("fmt", plots.FORMATS)
def test_compare_figures_in_each_format(tmp_path, oracle_trace, fmt):
    runs = {
        "nominal": {
            "oracle": oracle_trace,
            "afsmc": dataclasses.replace(oracle_trace, controller="afsmc"),
        }
    }
    written = plots.write_compare_figures(runs, tmp_path, None, fmt)
    assert sorted(p.name for p in written) == sorted(
        [f"fig05-08_afsmc_nominal.{fmt}", f"error_nominal.{fmt}"]
    )
    head = written[0].read_bytes()[:8]
    assert head.startswith({"png": PNG_MAGIC[:4], "svg": b"<?xml", "pdf": b"%PDF"}[fmt])


def test_iae_over_bound_names_a_failed_run_where_its_bar_would_be():
    result = {
        "scenarios": {
            "nominal": {"pd": {"iae_over_bound": 4.0, "status": "ok"},
                        "afsmc_plan": {"iae_over_bound": None, "status": "failed"}},
        },
        "bound": {"nominal": {"status": "ok"}},
    }  # fmt: skip
    fig = plots.iae_over_bound_figure(result)
    (ax,) = fig.axes
    texts = [t.get_text() for t in ax.texts]
    assert texts == ["afsmc_plan failed"]
    # At afsmc_plan's slot, right of pd's bar.
    (bar,) = [p for p in ax.patches if p.get_height() == 4.0]
    assert ax.texts[0].get_position()[0] > bar.get_x() + bar.get_width()
