"""The figures of arms of several hinges: one series per joint in each panel, named."""

from __future__ import annotations

import matplotlib.pyplot as plt
import mujoco
import numpy as np
import pytest
from arms import random_arm
from n_joint_runs import SEVEN_LINK, TWO_LINK, as_trace, pd_run
from numpy.testing import assert_array_equal
from random_arms import random_arm_xml

from arm_control.outputs import plots


@pytest.fixture(autouse=True)
def no_figure_left_open():
    yield
    assert plt.get_fignums() == [], "a pyplot figure was left open"


def trace_of(path, seed=0, **kw):
    model = mujoco.MjModel.from_xml_path(str(path))
    return as_trace(pd_run(model, 0.5, seed=seed), path, path.stem, **kw)


def joint_lines(ax, joints):
    """The axes' lines whose label names a joint, by label."""
    return {line.get_label(): line for line in ax.lines
            if any(line.get_label().endswith(f" {j}") for j in joints)}  # fmt: skip


@pytest.mark.parametrize("path", [TWO_LINK, SEVEN_LINK], ids=["two_link", "seven_link"])
def test_run_figure_has_a_series_per_joint_in_each_panel(tmp_path, path):
    trace = trace_of(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    joints = [model.joint(j).name for j in range(model.njnt)]
    n = len(joints)
    fig = plots.run_figure(trace)
    ax_pos, ax_v, ax_u, ax_e = fig.axes
    pos = joint_lines(ax_pos, joints)
    assert len(pos) == 2 * n
    for j, name in enumerate(joints):
        assert_array_equal(pos[rf"$\theta$ {name}"].get_ydata(), trace.theta[:, j])
        assert_array_equal(pos[rf"$\theta_d$ {name}"].get_ydata(), trace.theta_d[:, j])
        assert pos[rf"$\theta_d$ {name}"].get_linestyle() == "--"
        assert pos[rf"$\theta$ {name}"].get_color() == f"C{j}"
    for ax, channel, label in ((ax_v, "v", "v"), (ax_u, "u", "u = sat(v)"), (ax_e, "error", "e")):
        lines = joint_lines(ax, joints)
        series = {k: v for k, v in lines.items() if k.startswith(label + " ")}
        assert len(series) == n, (channel, sorted(lines))
        for j, name in enumerate(joints):
            assert_array_equal(series[f"{label} {name}"].get_ydata(), getattr(trace, channel)[:, j])
    # Each joint's own +-umax, in its colour, where the joints' limits differ.
    levels = sorted({abs(float(y)) for line in ax_u.lines if line.get_linestyle() == "--"
                     for y in line.get_ydata()})  # fmt: skip
    assert levels == sorted(set(trace.umax.tolist()))
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == joints
    path_png = plots.plot_run(trace, tmp_path / "run.png")
    assert path_png.stat().st_size > 20_000


def test_error_overlay_has_a_panel_per_joint(tmp_path):
    a = trace_of(SEVEN_LINK, seed=1)
    b = trace_of(SEVEN_LINK, seed=1, controller="smc", error=a.error * 2)
    fig = plots.error_overlay_figure([a, b])
    assert len(fig.axes) == 7
    for j, ax in enumerate(fig.axes):
        assert ax.get_ylabel() == f"|e| joint{j + 1} (rad)"
        runs = [line for line in ax.lines if line.get_label().endswith(f"on {a.scenario.name}")]
        assert len(runs) == 2
        assert_array_equal(runs[0].get_ydata(), np.clip(np.abs(a.error[:, j]), 1e-6, None))
    assert fig.axes[-1].get_xlabel() == "t (s)"
    assert plots.plot_error_overlay([a, b], tmp_path / "e.png").stat().st_size > 10_000


@pytest.mark.parametrize("which", ["random_arms", "tree"])
def test_a_random_arm_is_named_from_its_model(tmp_path, which):
    if which == "tree":
        xml = random_arm(6, n=5, layout="tree").xml
    else:
        xml = next(x for x in map(random_arm_xml, range(20))  # the first of 3 hinges or more
                   if mujoco.MjModel.from_xml_string(x).njnt > 2)  # fmt: skip
    model = mujoco.MjModel.from_xml_string(xml)
    path = tmp_path / "random.xml"
    path.write_text(xml)
    trace = trace_of(path)
    joints = [model.joint(j).name for j in range(model.njnt)]
    fig = plots.run_figure(trace)
    assert len(joint_lines(fig.axes[3], joints)) == model.njnt
    assert [t.get_text() for t in fig.legends[0].get_texts()] == joints


def test_a_single_hinge_of_t_by_1_channels_is_drawn_as_today():
    """Today's (T,) trace and the contract's (T, 1) one: the same figures, pixel for pixel."""
    from test_recording import synthetic
    from test_recording_n import as_columns

    flat = synthetic(400, "pd", seed=2)
    for figure in (plots.run_figure, plots.error_overlay_figure):
        a, b = figure(flat), figure(as_columns(flat))
        a.canvas.draw()
        b.canvas.draw()
        assert np.array_equal(
            np.asarray(a.canvas.buffer_rgba()), np.asarray(b.canvas.buffer_rgba())
        )
