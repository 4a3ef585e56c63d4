"""Figures of closed-loop runs, drawn on matplotlib's Agg canvas without pyplot's global state."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from arm_control.closed_loop.core import Trace

DPI = 120  # dots per inch of the saved PNGs
ERROR_BAND = 0.01  # rad, the tracking band drawn on the error overlay
ERROR_FLOOR = 1e-6  # rad, |e| is clipped up to this so exact zeros stay on a log axis


def _label(trace: Trace) -> str:
    return f"{trace.controller} on {trace.scenario.name}"


def _status_note(trace: Trace) -> str:
    """ "" for a complete run, else what stopped it, e.g. " (diverged at t = 0.2 s)"."""
    if trace.status == "ok":
        return ""
    if trace.t_diverged is not None:
        return f" ({trace.status} at t = {trace.t_diverged:g} s)"
    return f" ({trace.status})"


def _new_figure(width: float, height: float) -> Figure:
    # A bare Figure on an Agg canvas is never registered with pyplot, so nothing is left
    # open once it is dropped, and no backend switch leaks into the caller's process.
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out


def _limits(ax: Axes, umax: float) -> None:
    """Draw the saturation levels +-umax (N m) as dashed lines."""
    ax.axhline(umax, color="k", linestyle="--", linewidth=0.8, label=r"$\pm u_{max}$")
    ax.axhline(-umax, color="k", linestyle="--", linewidth=0.8)


def run_figure(trace: Trace, *, title: str | None = None) -> Figure:
    """The paper's Fig. 5 to 8 for one run, as four panels over a shared time axis.

    (a) position tracking theta and theta_d (rad); (b) controller output v (N m) and
    (c) applied torque u = sat(v) (N m), both with the levels +-umax; (d) tracking error
    e = theta - theta_d (rad).

    Args:
        trace: the run; it may hold no ticks at all.
        title: the figure's title; None gives "<controller> on <scenario>" and the status.

    Returns:
        The figure, with 4 axes.
    """
    fig = _new_figure(8.0, 9.0)
    axes = fig.subplots(4, 1, sharex=True)
    t = trace.data["t"]
    ax_pos, ax_v, ax_u, ax_e = axes
    ax_pos.plot(t, trace.data["theta"], label=r"$\theta$")
    ax_pos.plot(t, trace.data["theta_d"], linestyle="--", label=r"$\theta_d$")
    ax_pos.set(title="(a) position tracking", ylabel="angle (rad)")
    ax_v.plot(t, trace.data["v"], color="C1", label="v")
    _limits(ax_v, trace.umax)
    ax_v.set(title="(b) controller output v", ylabel="v (N m)")
    ax_u.plot(t, trace.data["u"], color="C2", label="u = sat(v)")
    _limits(ax_u, trace.umax)
    ax_u.set(title="(c) applied torque u", ylabel="u (N m)")
    ax_e.plot(t, trace.data["error"], color="C3", label="e")
    ax_e.axhline(0.0, color="0.5", linewidth=0.6)
    ax_e.set(title="(d) tracking error", ylabel="e (rad)", xlabel="t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    ax_e.set_xlim(0.0, trace.scenario.run.duration)
    if len(t) == 0:
        ax_pos.text(0.5, 0.5, "no ticks recorded", transform=ax_pos.transAxes, ha="center")
    fig.suptitle(title if title is not None else _label(trace) + _status_note(trace))
    return fig


def plot_run(trace: Trace, path: str | os.PathLike[str], *, title: str | None = None) -> Path:
    """Save `run_figure(trace)` as a PNG.

    Args:
        trace: the run.
        path: the PNG to write; its folder is created if needed.
        title: the figure's title; None gives "<controller> on <scenario>" and the status.

    Returns:
        The path written.
    """
    return _save(run_figure(trace, title=title), path)


def error_overlay_figure(
    traces: Trace | Sequence[Trace], *, title: str | None = None, floor: float = ERROR_FLOOR
) -> Figure:
    """|e| of every run on a log scale against time, one line per run, and the 0.01 rad band.

    Args:
        traces: the runs; a run may be short, diverged or empty.
        title: the figure's title; None gives "tracking error".
        floor: |e| below this (rad) is drawn at it, so that zeros stay on the log axis.

    Returns:
        The figure, with 1 axes.
    """
    items = [traces] if isinstance(traces, Trace) else list(traces)
    fig = _new_figure(8.0, 4.5)
    ax = fig.subplots()
    duration = 0.0
    for trace in items:
        t = trace.data["t"]
        err = np.clip(np.abs(trace.data["error"]), floor, None)
        (line,) = ax.plot(t, err, linewidth=1.0, label=_label(trace) + _status_note(trace))
        if trace.status != "ok" and len(t) > 0:
            # Mark where a run stopped, so a short line is not read as a complete one.
            ax.plot(t[-1:], err[-1:], marker="x", color=line.get_color(), linestyle="none")
        duration = max(duration, trace.scenario.run.duration)
    ax.axhline(ERROR_BAND, color="k", linestyle="--", linewidth=0.8, label=f"{ERROR_BAND:g} rad")
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor)
    ax.set_xlim(0.0, duration if duration > 0 else 1.0)
    ax.set(
        xlabel="t (s)", ylabel="|e| (rad)", title=title if title is not None else "tracking error"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return fig


def plot_error_overlay(
    traces: Trace | Sequence[Trace], path: str | os.PathLike[str], *, title: str | None = None
) -> Path:
    """Save `error_overlay_figure(traces)` as a PNG.

    Args:
        traces: the runs.
        path: the PNG to write; its folder is created if needed.
        title: the figure's title; None gives "tracking error".

    Returns:
        The path written.
    """
    return _save(error_overlay_figure(traces, title=title), path)
