"""Where `arm-control demo`'s time goes: its phases timed by wrapping the functions it calls.

Run it as the demo (`python scripts/demo_phases.py --out-dir DIR`), with an empty cache for
the figures docs/results.md quotes. It prints one line per phase, in wall seconds, after the
demo's own lines. The phases are the comparison's steps (`experiments.compare.compare`):
the single-seed ladder, the three scenario limits, each controller's episodes, the episodes'
own limits, and the writing (figures, recording, video).
"""

from __future__ import annotations

import functools
import os
import resource
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from arm_control.cli import main as cli_main
from arm_control.experiments import factory, ladder
from arm_control.experiments import statistics as stats_mod
from arm_control.optimal import solves
from arm_control.outputs import plots, recording, video

#: phase -> wall seconds, summed over its calls.
SPENT: dict[str, float] = defaultdict(float)
#: phase -> CPU seconds of this process and its children (the pool's workers), summed.
CPU: dict[str, float] = defaultdict(float)
_TICK = os.sysconf("SC_CLK_TCK")


def cpu_s() -> float:
    """CPU seconds so far of this process and all its children, live or reaped (Linux)."""
    total = time.process_time()
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    total += usage.ru_utime + usage.ru_stime
    me = os.getpid()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # ended meanwhile: counted in RUSAGE_CHILDREN once reaped
        if int(fields[1]) == me:  # ppid; utime and stime are fields 14 and 15 of stat
            total += (int(fields[11]) + int(fields[12])) / _TICK
    return total


def timed(owner: Any, attr: str, phase: Callable[..., str] | str) -> None:
    """Replace owner.attr by a wrapper that adds its wall time to SPENT[phase]."""
    fn = getattr(owner, attr)

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start, cpu = time.perf_counter(), cpu_s()
        try:
            return fn(*args, **kwargs)
        finally:
            name = phase(*args, **kwargs) if callable(phase) else phase
            SPENT[name] += time.perf_counter() - start
            CPU[name] += cpu_s() - cpu

    setattr(owner, attr, wrapper)


def main() -> int:
    """The demo, with each phase timed; its lines, then the split."""
    timed(factory.Models, "load", "load the models")
    timed(ladder, "run_grid", "single-seed ladder (3 scenarios x 7 laws)")
    timed(solves, "isolated", "the 3 scenarios' limits")
    timed(stats_mod, "episode_records", lambda sc, name, *a, **k: f"episodes: {name}")
    timed(stats_mod, "own_bounds", "the episodes' own limits")
    timed(plots, "write_compare_figures", "figures")
    timed(recording, "write_rrd", "recording (compare.rrd)")
    timed(video, "render_trace", "video (arm.mp4)")
    start, cpu = time.perf_counter(), cpu_s()
    code = cli_main.main(["demo", *sys.argv[1:]])
    total, total_cpu = time.perf_counter() - start, cpu_s() - cpu
    print(f"\nphases: wall s, CPU s (this process and its workers); load {os.getloadavg()}")
    for name, s in SPENT.items():
        print(f"  {name:<45} {s:7.1f} {CPU[name]:7.1f}")
    rest, rest_cpu = total - sum(SPENT.values()), total_cpu - sum(CPU.values())
    print(f"  {'the rest (imports, report, JSON)':<45} {rest:7.1f} {rest_cpu:7.1f}")
    print(f"  {'all':<45} {total:7.1f} {total_cpu:7.1f}")
    return code


if __name__ == "__main__":
    sys.exit(main())
