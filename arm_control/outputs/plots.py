"""Figures of closed-loop runs, drawn on matplotlib's Agg canvas without pyplot's global state."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from arm_control import files
from arm_control.closed_loop.trace import Trace
from arm_control.errors import ModelError
from arm_control.outputs import bodies, palette

DPI = 120  # dots per inch of the saved PNGs
ERROR_BAND = 0.01  # rad, the tracking band drawn on the error overlay
ERROR_FLOOR = 1e-6  # rad, |e| is clipped up to this so exact zeros stay on a log axis
#: Two runs whose |e| differ by less than this everywhere (rad) are drawn as coinciding.
COINCIDE_ATOL = 1e-4
#: The figure formats compare and demo can write.
FORMATS = ("png", "svg", "pdf")


def _num(x: float, spec: str = ".4g") -> str:
    """A number for a label, an en dash for one that is not finite (no "nan" or "inf")."""
    return format(x, spec) if math.isfinite(x) else "\u2013"


def coinciding(traces: Sequence[Trace], atol: float = COINCIDE_ATOL) -> dict[int, int]:
    """Which runs would hide an earlier one: index -> the index of the first run whose error
    it follows to within `atol` rad at every tick (same length only)."""
    out: dict[int, int] = {}
    for i, a in enumerate(traces):
        for j in range(i):
            b = traces[j]
            if j in out or len(a.t) != len(b.t) or len(a.t) == 0:
                continue
            if np.shape(a.error) == np.shape(b.error) and np.allclose(
                a.error, b.error, rtol=0.0, atol=atol, equal_nan=True
            ):
                out[i] = j
                break
    return out


def _legend_outside(ax: Axes) -> None:
    """The legend right of the axes, never over the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)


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


def _save(fig: Figure, path: str | os.PathLike[str], dpi: int = DPI) -> Path:
    """Save a figure atomically, in the format its extension names (PNG, PDF or SVG)."""
    out = Path(path)
    fmt = out.suffix.lstrip(".").lower() or "png"
    return files.atomic_write(out, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))


def _joints(trace: Trace) -> tuple[str, ...]:
    """The trace's hinges, named from its model where it has one per angle column."""
    n = bodies.joint_columns(trace.theta, 1).shape[1]
    try:
        names = bodies.arm(trace.scenario.model_path).joints
    except ModelError:
        names = ()
    return names if len(names) == n else tuple(f"joint {j + 1}" for j in range(n))


def _limits(ax: Axes, umax: Any, joints: Sequence[str] = ("",)) -> None:
    """Draw the saturation levels +-umax (N m) as dashed lines: black where every joint has
    the same, else one pair per joint in its colour."""
    levels = bodies.per_joint(umax, len(joints))
    if len(set(levels.tolist())) == 1:
        pairs = [(float(levels[0]), "k", r"$\pm u_{max}$")]
    else:
        pairs = [(float(u), f"C{j}", rf"$\pm u_{{max}}$ {name}")
                 for j, (u, name) in enumerate(zip(levels, joints, strict=True))]  # fmt: skip
    for level, color, label in pairs:
        ax.axhline(level, color=color, linestyle="--", linewidth=0.8, label=label)
        ax.axhline(-level, color=color, linestyle="--", linewidth=0.8)


def run_figure(trace: Trace, *, title: str | None = None) -> Figure:
    """The paper's Fig. 5 to 8 for one run, as four panels over a shared time axis.

    (a) position tracking theta and theta_d (rad); (b) controller output v (N m) and
    (c) applied torque u = sat(v) (N m), both with the levels +-umax; (d) tracking error
    e = theta - theta_d (rad). An arm of several hinges has one series per joint in each
    panel, in the joint's colour and labelled with its name (theta_d dashed).

    Args:
        trace: the run, its channels (T,) for one hinge or (T, n); it may hold no ticks.
        title: the figure's title; None gives "<controller> on <scenario>" and the status.

    Returns:
        The figure, with 4 axes.
    """
    fig = _new_figure(8.0, 9.0)
    axes = fig.subplots(4, 1, sharex=True)
    t = trace.t
    joints = _joints(trace)
    n = len(joints)
    theta, theta_d, v, u, e = (
        bodies.joint_columns(getattr(trace, c), n) for c in ("theta", "theta_d", "v", "u", "error")
    )
    ax_pos, ax_v, ax_u, ax_e = axes
    for j, name in enumerate(joints):
        # One hinge keeps the paper's look: the default colours and no joint names.
        color, dashed = (None, None) if n == 1 else (f"C{j}", f"C{j}")
        suffix = "" if n == 1 else f" {name}"
        ax_pos.plot(t, theta[:, j], color=color, label=rf"$\theta${suffix}")
        ax_pos.plot(t, theta_d[:, j], linestyle="--", color=dashed, label=rf"$\theta_d${suffix}")
        ax_v.plot(t, v[:, j], color="C1" if n == 1 else color, label=f"v{suffix}")
        ax_u.plot(t, u[:, j], color="C2" if n == 1 else color, label=f"u = sat(v){suffix}")
        ax_e.plot(t, e[:, j], color="C3" if n == 1 else color, label=f"e{suffix}")
    ax_pos.set(title="(a) position tracking", ylabel="angle (rad)")
    _limits(ax_v, trace.umax, joints)
    ax_v.set(title="(b) controller output v", ylabel="v (N m)")
    _limits(ax_u, trace.umax, joints)
    ax_u.set(title="(c) applied torque u", ylabel="u (N m)")
    ax_e.axhline(0.0, color="0.5", linewidth=0.6)
    ax_e.set(title="(d) tracking error", ylabel="e (rad)", xlabel="t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if n == 1:
            ax.legend(loc="upper right", fontsize="small")
    if n > 1:
        # Several joints: one legend of the joints' colours beside the panels, and in the
        # panels only what the line styles mean.
        def key(style: Any, label: str) -> Line2D:
            return Line2D([], [], color="k", linestyle=style, linewidth=1.0, label=label)

        ax_pos.legend(handles=[key("-", r"$\theta$"), key("--", r"$\theta_d$")],
                      loc="upper right", fontsize="small")  # fmt: skip
        for ax in (ax_v, ax_u):
            ax.legend(handles=[key("--", r"$\pm u_{max}$, per joint")], loc="upper right",
                      fontsize="small")  # fmt: skip
        fig.legend(
            handles=[Line2D([], [], color=f"C{j}", label=name) for j, name in enumerate(joints)],
            loc="outside right upper", title="joint", fontsize="small",
        )  # fmt: skip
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
    """|e| of every run on a log scale against time, one line per run, and the 0.01 rad band;
    for an arm of several hinges, one panel per joint (named), over a shared time axis.

    Args:
        traces: the runs, all of one arm; a run may be short, diverged or empty.
        title: the figure's title; None gives "tracking error".
        floor: |e| below this (rad) is drawn at it, so that zeros stay on the log axis.

    Returns:
        The figure, with 1 axes per joint.
    """
    items = [traces] if isinstance(traces, Trace) else list(traces)
    joints = _joints(items[0]) if items else ("",)
    n = len(joints)
    fig = _new_figure(9.5, 4.5 if n == 1 else 1.2 + 2.2 * n)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    duration = 0.0
    same = coinciding(items)
    for i, trace in enumerate(items):
        t = trace.t
        errors = np.clip(np.abs(bodies.joint_columns(trace.error, n)), floor, None)
        label = _label(trace) + _status_note(trace)
        if i in same:
            # Drawn dashed over the run it follows, and said, so that no line seems lost.
            label += f"\n  (within {COINCIDE_ATOL:g} rad of {items[same[i]].controller})"
        for ax, err in zip(axes, errors.T, strict=True):
            (line,) = ax.plot(
                t, err, linewidth=1.0, label=label, color=palette.mpl(trace.controller, i),
                linestyle=(0, (4, 3)) if i in same else palette.DASHES.get(trace.controller, "-"),
            )  # fmt: skip
            if trace.status != "ok" and len(t) > 0:
                # Mark where a run stopped, so a short line is not read as a complete one.
                ax.plot(t[-1:], err[-1:], marker="x", color=line.get_color(), linestyle="none")
        duration = max(duration, trace.scenario.run.duration)
    for ax, name in zip(axes, joints, strict=True):
        ax.axhline(
            ERROR_BAND, color="k", linestyle="--", linewidth=0.8, label=f"{ERROR_BAND:g} rad"
        )
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
        ax.set(ylabel="|e| (rad)" if n == 1 else f"|e| {name} (rad)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_xlim(0.0, duration if duration > 0 else 1.0)
    axes[-1].set(xlabel="t (s)")
    axes[0].set(title=title if title is not None else "tracking error")
    _legend_outside(axes[0])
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


def plot_identification(path: str | Path, runs: list[Any]) -> Path:
    """f_hat against f, g_hat against g (the diagonal of M^-1), phi_hat and phi over v
    (held-out, the first run; one series per joint), and the DE convergence of every run."""
    ident = runs[0]
    data, net = ident.data, ident.network
    ho = data.heldout
    p = net.predict(ho.theta, ho.omega, ho.v)
    f, G = data.truth(ho)
    g = np.diagonal(G, axis1=1, axis2=2)
    names = data.joint_names
    n = len(names)
    fig = _new_figure(10.0, 8.0)
    ax = fig.subplots(2, 2)
    for a, true, hat, what, unit in (
        (ax[0, 0], f, p["f_hat"], "f", "rad/s$^2$"),
        (ax[0, 1], g, p["g_hat"], "g", "rad/s$^2$ per N m"),
    ):
        for i in range(n):
            label = "held-out states" if n == 1 else names[i]
            a.plot(true[:, i], hat[:, i], ".", ms=2, alpha=0.5, label=label)
        lim = [float(min(true.min(), hat.min())), float(max(true.max(), hat.max()))]
        a.plot(lim, lim, "k-", lw=0.8, label=f"{what}_hat = {what}")
        title = f"{what}_hat against {what}" + (" (diagonal of M$^{-1}$)" if what == "g" else "")
        a.set(xlabel=f"{what} ({unit})", ylabel=f"{what}_hat ({unit})", title=title)
        a.legend(loc="upper left", fontsize="small")
    a = ax[1, 0]
    levels, umax = net.levels, data.umax_per_joint
    one = n == 1
    for i in range(n):
        order = np.argsort(ho.v[:, i])
        label = f"phi, {names[i]} (a = {_num(levels[i])}, umax = {umax[i]:g})"
        a.plot(
            ho.v[order, i],
            ho.phi[order, i],
            "-",
            lw=2.0,
            color="k" if one else f"C{i}",
            label="phi = sat(v) - v" if one else label,
        )
        a.plot(
            ho.v[order, i],
            p["phi_hat"][order, i],
            "--",
            lw=1.2,
            color=f"C{i}",
            label="phi_hat" if one else None,
        )
    title = "phi_hat (dashed) against phi"
    if one:
        title = f"phi_hat against phi (a = {_num(levels[0])}, umax = {umax[0]:g})"
    a.set(xlabel="v (N m)", ylabel="phi (N m)", title=title)
    a.legend(loc="best", fontsize="small")
    a = ax[1, 1]
    for run in runs:
        tr = run.result.trace
        a.semilogy(
            [t.generation for t in tr],
            [t.best for t in tr],
            label=f"{run.options.mode}: J = {_num(run.result.fun, '.3g')}",
        )
    a.set(xlabel="generation", ylabel="best J (fraction of var x_ddot)", title="DE convergence")
    a.legend(loc="best")

    return _save(fig, path, dpi=110)


def write_compare_figures(
    runs: dict[str, dict[str, Trace]],
    folder: Path,
    result: dict[str, Any] | None = None,
    fmt: str = "png",
) -> list[Path]:
    """Figs. 5-8 for afsmc and 9-12 for nnsmc_no_de on nominal; one error overlay per
    scenario; and, given the result with its bounds, IAE / bound per controller; each in
    `fmt` (one of FORMATS)."""
    from arm_control.experiments.ladder import scenario_note

    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    ext = f".{fmt}"
    written = []
    if result is not None and result.get("bound"):
        written.append(plot_iae_over_bound(result, folder / f"iae_over_bound{ext}"))
    nominal = runs.get("nominal", {})
    if "afsmc" in nominal:
        written.append(
            plot_run(
                nominal["afsmc"],
                folder / f"fig05-08_afsmc_nominal{ext}",
                title="AFSMC (DE + v_FA), nominal: paper Figs. 5-8",
            )
        )
    if "nnsmc_no_de" in nominal:
        written.append(
            plot_run(
                nominal["nnsmc_no_de"],
                folder / f"fig09-12_nnsmc_no_de_nominal{ext}",
                title="NNSMC without DE, nominal: paper Figs. 9-12",
            )
        )
    for sname, row in runs.items():
        if row:
            note = scenario_note(sname, next(iter(row.values())).n_joints)
            written.append(
                plot_error_overlay(
                    list(row.values()),
                    folder / f"error_{sname}{ext}",
                    title=f"Tracking error, {sname}\n{note}",
                )
            )
    return written


def plot_sweep(sweep: Any, models: Any, path: str | os.PathLike[str]) -> Path:
    """IAE histograms per controller (top) and each one's worst episode's error (bottom).

    The worst finished episode of each controller is rerun alone for its trace.
    """
    from arm_control.closed_loop.core import run_batch
    from arm_control.closed_loop.metrics import BAND
    from arm_control.experiments import factory

    spec = sweep.spec
    names = list(spec.controllers)
    summary = sweep.summary()["controllers"]
    eps = spec.episodes()
    fig = _new_figure(3.6 * len(names), 6.0)
    axes = fig.subplots(2, len(names), squeeze=False)
    for col, name in enumerate(names):
        rows = [r for r in sweep.records if r["controller"] == name]
        iae = [r["metrics"]["iae"] for r in rows if r["status"] == "ok"]
        n_div = sum(r["status"] != "ok" for r in rows)
        ax = axes[0, col]
        if iae:
            ax.hist(iae, bins=min(40, max(5, len(iae) // 5)), color="C0")
        ax.set_title(f"{name}: IAE ({len(iae)} ok, {n_div} diverged)", fontsize=9)
        ax.set(xlabel="IAE, rad s", ylabel="episodes")
        ax = axes[1, col]
        i = summary[name]["worst_episode"]
        if i is not None:
            one = eps.subset([i])
            arms = one.arms(spec.scenario)
            truth = None if models.nominal is None else arms.params(models.nominal, single=False)
            law = factory.build(name, spec.scenario, models, truth=truth, arms=arms)
            tr = run_batch(spec.scenario, law, arms, threads=1).arm(0)
            ax.plot(tr.t, tr.error, lw=0.8, color="C3")
            ax.set_title(f"worst: episode {i}", fontsize=9)
        ax.axhline(BAND, color="k", lw=0.5, ls=":")
        ax.axhline(-BAND, color="k", lw=0.5, ls=":")
        ax.set(xlabel="t, s", ylabel="e, rad")
    fig.suptitle(
        f"sweep of {spec.n} episodes, scenario {spec.scenario.name}, seed {spec.seed}",
        fontsize=10,
    )
    return _save(fig, path, dpi=110)


def plot_bound(bound: Any, path: str | os.PathLike[str]) -> Path:
    """The physical limit's optimal run: theta against theta_d, the torque u, and the error."""
    res, rp = bound.result, bound.replay
    umax = float(bound.problem.params.umax)
    fig = _new_figure(8.0, 7.0)
    ax_pos, ax_u, ax_e = fig.subplots(3, 1, sharex=True)
    t = res.t
    ax_pos.plot(t, res.theta, label=r"$\theta$ (optimum)")
    ax_pos.plot(t, res.theta - res.error, "--", label=r"$\theta_d$")
    ax_pos.set(ylabel="angle (rad)", title=f"(a) the optimal run, IAE {_num(res.iae)} rad s")
    grid_t = np.arange(len(res.u)) * res.grid_dt
    ax_u.step(grid_t, res.u, where="post", color="C2", label="u (held over each interval)")
    _limits(ax_u, umax)
    ax_u.set(ylabel="u (N m)", title=f"(b) torque on a {res.grid_dt * 1e3:g} ms grid")
    ax_e.plot(t, res.error, color="C3", label="e, optimum")
    if rp is not None:
        ax_e.plot(
            rp["t"], rp["error"], ":", color="k", label=f"e, replayed (IAE {_num(rp['iae'])})"
        )
    ax_e.set(ylabel="e (rad)", xlabel="t (s)", title="(c) tracking error")
    for ax in (ax_pos, ax_u, ax_e):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    fig.suptitle(f"The physical limit on {bound.scenario_name}")
    return _save(fig, path)


def iae_over_bound_figure(result: dict[str, Any]) -> Figure:
    """IAE / the scenario's physical limit per controller and scenario, on a log axis.

    With statistics, the bar is sum IAE / sum of the episodes' own bounds and the whisker
    its 95% CI; without, the single-seed run against its bound. 1 is the limit no
    controller can pass. A run with no ratio (failed, diverged) is named, with its status,
    where its bar would be.
    """
    stats = result.get("statistics") or {}
    table = result["scenarios"]
    scenarios = [s for s in table if result["bound"].get(s, {}).get("status") == "ok"]
    names = list(dict.fromkeys(c for s in scenarios for c in table[s]))
    fig = _new_figure(max(7.5, 1.6 * len(scenarios) + 3.5), 4.5)
    ax = fig.subplots()
    width = 0.8 / max(1, len(names))
    missing: list[tuple[float, str, str]] = []  # (x, name, status)
    used: set[tuple[float, float, float]] = set()  # more laws than colours: hatch a repeat
    for i, c in enumerate(names):
        xs, ys, lo, hi = [], [], [], []
        for j, s in enumerate(scenarios):
            own = (stats.get(s, {}).get(c) or {}).get("own_bound") or {}
            if own.get("sum_ratio") is not None:
                y = own["sum_ratio"]
                ci = own.get("sum_ratio_ci95") or [y, y]
            else:
                y = table[s].get(c, {}).get("iae_over_bound")
                ci = [y, y]
            x = j + (i - (len(names) - 1) / 2) * width
            if y is None:  # a run that failed or lost the arm: said where its bar would be
                status = table[s].get(c, {}).get("status")
                missing.append((x, c, "no ratio" if status in (None, "ok") else status))
                continue
            xs.append(x)
            ys.append(y)
            lo.append(y - ci[0])
            hi.append(ci[1] - y)
        color = palette.mpl(c, i)
        ax.bar(
            xs, ys, width=width * 0.9, label=c, yerr=[lo, hi] if stats else None, capsize=2,
            color=color, edgecolor="0.2", linewidth=0.4, hatch="///" if color in used else None,
        )  # fmt: skip
        used.add(color)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="the physical limit")
    ax.set_yscale("log")
    for x, c, status in missing:  # dark, as a light bar colour would not read on white
        ax.text(x, 0.03, f"{c} {status}", transform=ax.get_xaxis_transform(), rotation=90,
                ha="center", va="bottom", fontsize="small", color="0.15")  # fmt: skip
    ax.set_xticks(range(len(scenarios)), scenarios)
    what = "each episode against its own bound, 95% CI" if stats else "one seed"
    ax.set(xlabel="scenario", ylabel="sum IAE / sum bound",
           title=f"IAE over the physical limit ({what})")  # fmt: skip
    ax.grid(True, axis="y", which="both", alpha=0.3)
    _legend_outside(ax)
    return fig


def plot_iae_over_bound(result: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Save `iae_over_bound_figure(result)`."""
    return _save(iae_over_bound_figure(result), path)


def plot_plan(runs: Sequence[tuple[Any, Any, Trace]], path: str | os.PathLike[str]) -> Path:
    """Plan, then track, one column per scenario: the plan, the optimum and the tracked run.

    Args:
        runs: (bound, plan, trace) per scenario: the scenario's physical limit
            (`optimal.bound.Bound`), the plan the inner loop tracked at every tick
            (`optimal.plan.Plan`) and the run of afsmc_plan (its trace).
        path: the image (.png, .pdf or .svg).
    """
    fig = _new_figure(6.0 * len(runs), 8.0)
    axes = fig.subplots(3, len(runs), sharex=True, squeeze=False)
    for col, (bound, plan, tr) in enumerate(runs):
        res = bound.result
        ax_pos, ax_e, ax_u = axes[:, col]
        n = len(tr.t)
        ax_pos.plot(tr.t, tr.theta_d, "k--", lw=0.8, label=r"$\theta_d$")
        ax_pos.plot(res.t, res.theta, color="C2", lw=1.2, label=r"$\theta$, optimum")
        ax_pos.plot(tr.t, plan.theta[:n], color="C1", lw=1.0, label=r"$\theta$, plan")
        ax_pos.plot(tr.t, tr.theta, ":", color="C0", lw=1.4, label=r"$\theta$, tracked run")
        ax_pos.set(ylabel="angle (rad)", title=f"({'ab'[col]}) {tr.scenario.name}")
        ax_e.plot(res.t, res.error, color="C2", label=f"optimum, IAE {_num(res.iae)}")
        ax_e.plot(tr.t, plan.theta[:n] - tr.theta_d[:, 0], color="C1", label="plan")
        iae = float(np.sum(np.abs(tr.error)) * (tr.t[1] - tr.t[0]))
        ax_e.plot(tr.t, tr.error, ":", color="C0", lw=1.4, label=f"tracked, IAE {_num(iae)}")
        ax_e.set(ylabel=r"$\theta - \theta_d$ (rad)")
        grid_t = np.arange(len(res.u)) * res.grid_dt
        ax_u.step(grid_t, res.u, where="post", color="C2", lw=1.0, label="u, optimum")
        ax_u.plot(tr.t, plan.u[:n], color="C1", lw=1.0, label="u, plan")
        ax_u.plot(tr.t, tr.u, ":", color="C0", lw=1.2, label="u, tracked run")
        _limits(ax_u, tr.umax)
        ax_u.set(ylabel="u (N m)", xlabel="t (s)")
        for ax in (ax_pos, ax_e, ax_u):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="lower left", fontsize="x-small")
    fig.suptitle(
        "afsmc_plan: the plan on the network, the physical limit, and the AFSMC on the plan"
    )
    return _save(fig, path)


def plot_bound_n(bound: Any, path: str | os.PathLike[str]) -> Path:
    """The physical limit on an n-hinge arm, replayed through MuJoCo: each joint's angle
    against its reference, its held torque within its limits, and its error."""
    res, tr = bound.result, bound.trajectory
    joints = bound.joints
    fig = _new_figure(8.0, 7.5)
    ax_pos, ax_u, ax_e = fig.subplots(3, 1, sharex=True)
    t, q, r = tr["t"], tr["q"], tr["r"]
    grid_t = np.arange(len(res.u)) * bound.grid_dt
    for i, name in enumerate(joints):
        color = f"C{i % 10}"
        ax_pos.plot(t, q[:, i], color=color, label=name)
        ax_pos.plot(t, r[:, i], "--", color=color, lw=0.8)
        ax_u.step(grid_t, res.u[:, i], where="post", color=color, label=name)
        ax_e.plot(t, q[:, i] - r[:, i], color=color, label=name)
    ax_pos.set(ylabel="angle (rad)", title=f"(a) the optimal run (dashed: the reference), "
               f"IAE {_num(res.iae)} rad s")  # fmt: skip
    ax_u.set(
        ylabel="u (N m)", title=f"(b) each motor's torque on a {bound.grid_dt * 1e3:g} ms grid"
    )
    ax_e.set(ylabel="e (rad)", xlabel="t (s)", title="(c) tracking error, replayed through MuJoCo")
    for ax in (ax_pos, ax_u, ax_e):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small", ncol=min(len(joints), 4))
    fig.suptitle(f"The physical limit on {bound.scenario} ({len(joints)} hinges)")
    return _save(fig, path)
