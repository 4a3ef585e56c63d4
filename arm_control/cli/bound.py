"""`arm-control bound`: the physical limit, the least IAE any controller on the grid could reach."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm_control import checks, files
from arm_control.cli import common
from arm_control.errors import OptionError


@dataclass(frozen=True)
class BoundCommand:
    scenario: str | None
    grid_dt: float | None
    duration: float | None
    json: Path | None
    plot: Path | None
    #: The cache folder of each start's solve (None: keep nothing), and whether it is the
    #: default one (a write that fails there warns instead of stopping the solve).
    cache: str | None = None
    cache_optional: bool = True


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: the shipped paper.toml)"
    )
    p.add_argument(
        "--grid-dt",
        type=float,
        metavar="S",
        help="the control grid of the optimisation, s, a whole multiple of control_dt "
        "(default: 10 ms; 2 ms is converged to 1e-5 relative)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON (.json; - for stdout)")
    p.add_argument("--plot", metavar="FILE", help="the optimal run (.png, .pdf, .svg)")
    common.add_cache_options(p, "solved limits")


def _num(x: float | None, spec: str) -> str:
    """A number of the result, or "-" where there is none (a failed solve, no tail after 1 s)."""
    if x is None or not math.isfinite(x):
        return "-"
    return format(x, spec)


def _solve(cmd: BoundCommand, sc: Any, solve: Callable[..., Any], *args: Any) -> Any:
    """`solve(*args)` in a worker process that Ctrl-C or SIGTERM kills at once, in any phase
    (the build, an IPOPT iteration, a start, the replay: IPOPT would see a signal only
    between its iterations, and casadi's build not at all); on an interrupt the JSON of an
    interrupted solve (no bound: no numbers), and the interrupt raised on."""
    from arm_control.optimal import solves

    try:
        return solves.isolated(solve, *args)
    except KeyboardInterrupt:
        if cmd.json:
            common.write_json(
                cmd.json,
                {"scenario": sc.to_dict(), "status": "interrupted", "iae": None,
                 "message": "interrupted before the solve finished"},
            )  # fmt: skip
            print(f"wrote {cmd.json}")
        raise


def _print_starts(d: dict[str, Any], records: Any) -> None:
    """Each start's IAE and status, the best first, how many agreed, and how many were
    read back from the cache rather than solved (`records`: the result's `starts`)."""
    starts = d.get("starts") or []
    if not starts:
        return
    listed = ", ".join(f"{s['name']} {_num(s['iae'], '.6g')} ({s['status']})" for s in starts)
    cached = sum(bool(r.get("cached")) for r in records)
    print(
        f"starts (best first): {listed}; {d['starts_agree']} of {d['starts_n']} agree within "
        f"1e-6; {cached} of {len(records)} read from the cache"
    )


def _cache(cmd: BoundCommand) -> Any:
    """The cache each start's solve is kept in (`bound_n.StartMemo`), as the solve's worker
    writes it; None with --no-cache."""
    from arm_control.optimal import solves

    if cmd.cache is None:
        return None
    files.not_an_output(cmd.cache, "cache folder")
    return solves.Cache(cmd.cache, optional=cmd.cache_optional)


def run(cmd: BoundCommand) -> int:
    files.check([common.json_output("--json", str(cmd.json) if cmd.json else None),
                 common.figure_output("--plot", str(cmd.plot) if cmd.plot else None)])  # fmt: skip
    if cmd.grid_dt is not None:
        checks.number(cmd.grid_dt, "--grid-dt", above=0, unit="s", error=OptionError)
    sc = common.load_scenario(cmd.scenario, cmd.duration)
    if sc.arm.n_joints > 1:
        return _run_n(cmd, sc)
    from arm_control.closed_loop.arms import check_size
    from arm_control.optimal.bound import bound_of

    # The solve is replayed through the closed loop: refuse what that could not allocate.
    check_size(sc, 1, 12)

    print(common.header(sc))
    b = _solve(cmd, sc, bound_of, sc, cmd.grid_dt, None, _cache(cmd))
    d = b.to_dict()
    print(
        f"bound: status {d['status']}, IAE {_num(d['iae'], '.6g')} rad s, "
        f"ISE {_num(d['ise'], '.6g')} rad^2 s, "
        f"RMS e after 1 s {_num(d['rms_error_after_1s'], '.4g')} rad, "
        f"on a {d['grid_dt'] * 1e3:g} ms grid, "
        f"solved in {d['solve_s']:.1f} s ({d['iterations']} iterations)"
    )
    _print_starts(d, b.result.starts)
    if d["replay_iae"] is not None:
        print(
            f"replayed open loop through the closed loop: IAE {_num(d['replay_iae'], '.6g')} rad s"
        )

    def draw(plot: Path) -> None:
        from arm_control.outputs import plots

        plots.plot_bound(b, plot)

    _write(cmd, sc, d, draw if b.replay is not None else None)
    if d["status"] != "ok":
        print(f"arm-control bound: error: the solve failed: {d['message']}", file=sys.stderr)
        return 1
    return 0


def _write(
    cmd: BoundCommand, sc: Any, d: dict[str, Any], draw: Callable[[Path], None] | None
) -> None:
    """The plot (if asked for and there is a replay to draw), then the JSON, with the
    signals held (milliseconds), so that it says how the writing ended: a Ctrl-C while the
    plot is drawn (seconds) stops it there, and the JSON says "interrupted", with the plot
    under `not_written`.

    Raises:
        KeyboardInterrupt: a signal arrived while the plot was drawn (after the JSON).
    """
    cut: KeyboardInterrupt | None = None
    not_written: list[str] = []
    if cmd.plot and draw is not None:
        try:
            draw(cmd.plot)
        except KeyboardInterrupt as exc:
            cut = exc
            not_written.append(f"--plot {cmd.plot}")
    with files.signals_held():
        if cmd.json:
            data = {"scenario": sc.to_dict(), **d, "not_written": not_written}
            if cut is not None:
                data["status"] = "interrupted"
                data["message"] = "the bound was solved; interrupted while the plot was drawn"
            common.write_json(cmd.json, data)
    if cmd.json:
        print(f"wrote {cmd.json}")
    if cmd.plot and draw is not None and cut is None:
        print(f"wrote {cmd.plot}")
    if cut is not None:
        print(
            f"arm-control bound: not written after the interrupt: {', '.join(not_written)}",
            file=sys.stderr,
        )
        raise cut


def _run_n(cmd: BoundCommand, sc: Any) -> int:
    """The limit on an n-hinge arm (`optimal.bound_n`): per joint and in total."""
    print(common.header(sc))
    b = _solve(cmd, sc, _limit_n, sc, cmd.grid_dt, _cache(cmd))
    d = b.to_dict()
    print(
        f"bound on {d['n_joints']} hinges: status {d['status']}, IAE {_num(d['iae'], '.6g')} "
        f"rad s, ISE {_num(d['ise'], '.6g')} rad^2 s, on a {d['grid_dt'] * 1e3:g} ms grid, "
        f"solved in {d['solve_s']:.1f} s ({d['iterations']} iterations, warm start: "
        f"{d['warm_start']})"
    )
    _print_starts(d, b.result.starts)
    if d["status"] == "ok":
        # The terminal's one style: aligned text with units (Markdown is for report files).
        cols = ("iae", "ise", "replay_iae")
        rows = {
            name: [d["iae_per_joint"][j], d["ise_per_joint"][j], d["replay_iae_per_joint"][j]]
            for j, name in enumerate(d["joints"])
        }
        print(common.table("joint", cols, rows))

    def draw(plot: Path) -> None:
        from arm_control.outputs import plots

        plots.plot_bound_n(b, plot)

    _write(cmd, sc, d, draw if d["status"] == "ok" else None)
    if d["status"] != "ok":
        print(f"arm-control bound: error: the solve failed: {d['message']}", file=sys.stderr)
        return 1
    return 0


def _limit_n(sc: Any, grid_dt: float | None, cache: Any) -> Any:
    """`bound_n.of_scenario` with the cache of its starts (a worker's task)."""
    from arm_control.optimal import bound_n

    return bound_n.of_scenario(sc, grid_dt, cache=cache)


def main(args: argparse.Namespace) -> int:
    json_path, plot_path = common.path_or_none(args.json), common.path_or_none(args.plot)
    return run(BoundCommand(args.scenario, args.grid_dt, args.duration, json_path, plot_path,
                            common.cache_of(args), not args.cache))  # fmt: skip
