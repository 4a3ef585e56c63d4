"""Benchmark sweeps on Ray against the local path: overhead per chunk, scaling, a study's cost.

On the default scenario with --duration, one controller (afsmc) on --n episodes, each Ray
task and each local batch stepping on one thread:

- overhead: the local path (`Sweep.run`) and Ray on one CPU (`distributed.run`) on the same
  chunks, for each chunk size. A run's wall time is its chunks' stepping (the batch loop,
  `ChunkResult.wall_s`) plus a gap: the rest of each chunk (drawing its episodes, building
  the law, the records, the file) and, on Ray, the tasks' scheduling, transfers and
  results. Ray's overhead per chunk is the gap per chunk of the Ray run less that of the
  local run, and its fraction is that over a chunk's stepping. The gaps are measured
  within each run, so that the stepping, which other work on the machine slows by tens of
  per cent from one run to the next, cancels; the walls are reported too, and
  (Ray wall - local wall) / chunks beside.
- scaling: Ray on one CPU against Ray on two (speed-up = wall 1 / wall 2, efficiency =
  speed-up / 2), with the concurrency reached (stepping / wall, 2 at best) and the slowdown
  of the stepping itself when two run at once (others' work, memory bandwidth); and the
  local path on two batch threads for comparison.
- a study: the cost of --study-episodes episodes of --study-duration s at 1 kHz on N
  cores, from the per-arm-step cost and Ray's overhead per chunk.

Ray instances are started once per CPU count and warmed (every worker has imported the
package) before anything is timed; the start is reported apart. Each figure is the least
of --repeat runs, the local and the Ray runs interleaved so that both meet the same load
(the 1-minute load average is reported beside the core count). Each Ray run's records are
checked against the local run's, bit for bit. Prints markdown tables; `--json FILE` writes
every run and figure.

    .venv/bin/python scripts/bench_ray.py [--n 512] [--duration 2] [--repeat 3] [--json FILE]
    .venv/bin/python scripts/bench_ray.py --quick        # 64 episodes of 0.5 s
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from arm_control import files
from arm_control.cli import common
from arm_control.errors import ArmControlError, OptionError
from arm_control.experiments import distributed, factory
from arm_control.experiments.factory import Models
from arm_control.experiments.sweep import Sweep, SweepSpec, load_models

OVERHEAD_TARGET = 0.05  # the overhead fraction a chunk size must stay under
STUDY_RATE_HZ = 1000.0  # the study's control and physics rate


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _sizes(text: str, option: str) -> list[int]:
    try:
        sizes = sorted({int(s) for s in text.split(",") if s.strip()})
    except ValueError:
        raise OptionError(f"{option}: a comma-separated list of integers, got {text!r}") from None
    if not sizes or sizes[0] < 1:
        raise OptionError(f"{option}: chunk sizes must be >= 1, got {text!r}")
    return sizes


def parse(argv: list[str] | None) -> argparse.Namespace:
    """The options, with --quick's defaults where none was given.

    Raises:
        OptionError: an option out of range, named in one line.
    """
    ap = _Parser(prog="bench_ray", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, help="episodes (default 512; --quick 64)")
    ap.add_argument("--duration", type=float, help="s per episode (default 2; --quick 0.5)")
    ap.add_argument("--controller", default="afsmc", help="one batched law (default afsmc)")
    ap.add_argument("--chunks", help="chunk sizes (default 16,32,64,128,256; --quick 16,64)")
    ap.add_argument("--scaling-chunks", help="chunk sizes of the 1 vs 2 CPUs runs (64,128)")
    ap.add_argument("--repeat", type=int, help="runs of each, the least kept (3; --quick 1)")
    ap.add_argument("--study-episodes", type=int, default=1_000_000, help="(default 1e6)")
    ap.add_argument("--study-duration", type=float, default=10.0, help="s (default 10)")
    ap.add_argument("--quick", action="store_true", help="a smoke test")
    ap.add_argument("--json", metavar="FILE", help="write every run and figure")
    args = ap.parse_args(argv)
    quick = args.quick
    args.n = args.n if args.n is not None else (64 if quick else 512)
    args.duration = args.duration if args.duration is not None else (0.5 if quick else 2.0)
    args.repeat = args.repeat if args.repeat is not None else (1 if quick else 3)
    args.chunks = _sizes(args.chunks or ("16,64" if quick else "16,32,64,128,256"), "--chunks")
    args.scaling_chunks = _sizes(
        args.scaling_chunks or ("16" if quick else "64,128"), "--scaling-chunks"
    )
    for name in ("n", "repeat", "study_episodes"):
        if getattr(args, name) < 1:
            raise OptionError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    for name in ("duration", "study_duration"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v > 0):
            raise OptionError(f"--{name.replace('_', '-')} must be a finite number > 0, got {v}")
    factory.check_names([args.controller], factory.BATCHED, "controller")
    if args.json and Path(args.json).suffix != ".json":
        raise OptionError(f"--json {args.json}: use a .json file")
    return args


def _records(path: Path) -> list[str]:
    """A results file's record lines sorted by (controller, episode)."""
    rows = path.read_text().splitlines()[1:]
    return sorted(rows, key=lambda r: (json.loads(r)["controller"], json.loads(r)["episode"]))


def _sweep(spec: SweepSpec, folder: Path, label: str, models: Models) -> Sweep:
    sw = Sweep(spec, folder / f"{label}-{spec.chunk}.jsonl")
    sw.start(resume=False, force=True, models_note=models.note)
    return sw


def _timed(run: Callable[[], None]) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def _start_ray(num_cpus: int, spec: SweepSpec, folder: Path, models: Models) -> dict[str, float]:
    """Start a local instance of `num_cpus` and warm every worker; the seconds of each."""
    start = _timed(lambda: distributed.connect("local", num_cpus=num_cpus))
    # Two tasks per CPU, of one short episode each, so that every worker process has
    # imported the package (and torch) before anything is timed.
    tiny = SweepSpec(spec.scenario.replace(run={"duration": 0.01}), spec.controllers,
                     n=2 * num_cpus, seed=0, chunk=1)  # fmt: skip
    warm = _timed(lambda: distributed.run(_sweep(tiny, folder, "warm", models), "local"))
    return {"start_s": start, "warm_s": warm}


def _runs(
    args: argparse.Namespace,
    specs: dict[int, SweepSpec],
    models: Models,
    folder: Path,
    log: Callable[[str], None],
) -> dict[str, Any]:
    """Every timed run, --repeat times each: {kind: {chunk: [run, ...]}}, and the starts.

    With Ray on one CPU up: the local path and Ray, interleaved. Then with Ray on two CPUs
    up: Ray, and the local path on two batch threads. Each run is its wall and stepping
    seconds, its us per arm-step and the load average; each Ray run's records are checked
    against the local run's.
    """
    import ray

    kinds = ("local", "ray_1cpu", "ray_2cpu", "local_2threads")
    runs: dict[str, dict[int, list[dict[str, float]]]] = {k: {} for k in kinds}
    starts: dict[int, dict[str, float]] = {}
    identical = True

    def timed(kind: str, spec: SweepSpec, run: Callable[[Sweep], None]) -> None:
        nonlocal identical
        sw = _sweep(spec, folder, kind, models)
        load = os.getloadavg()[0]
        wall = _timed(functools.partial(run, sw))
        r = {"wall_s": wall, "stepping_s": sum(sw.wall_s.values()),
             "us_per_arm_step": sw.us_per_arm_step() or math.nan, "load": load}  # fmt: skip
        runs[kind].setdefault(spec.chunk, []).append(r)
        if kind != "local":
            identical &= _records(sw.out) == _records(folder / f"local-{spec.chunk}.jsonl")
        log(f"{kind} chunk {spec.chunk}: wall {wall:.2f} s, stepping {r['stepping_s']:.2f} s, "
            f"load {load:.1f}")  # fmt: skip

    def on_ray(sw: Sweep) -> None:
        distributed.run(sw, "local", models=models)

    phases = (
        (1, sorted(specs), (("local", lambda sw: sw.run(models, threads=1)),
                            ("ray_1cpu", on_ray))),
        (2, args.scaling_chunks, (("ray_2cpu", on_ray),
                                  ("local_2threads", lambda sw: sw.run(models, threads=2)))),
    )  # fmt: skip
    for cpus, sizes, todo in phases:
        starts[cpus] = _start_ray(cpus, specs[sizes[0]], folder, models)
        log(f"Ray on {cpus} CPU(s): started in {starts[cpus]['start_s']:.1f} s, warm in "
            f"{starts[cpus]['warm_s']:.1f} s")  # fmt: skip
        try:
            for _ in range(args.repeat):
                for b in sizes:
                    for kind, run in todo:
                        timed(kind, specs[b], run)
        finally:
            ray.shutdown()
    return {"runs": runs, "start": starts, "identical": identical}


def _least(runs: list[dict[str, float]], chunks: int) -> dict[str, float]:
    """The least of the repeats of each figure: other work only ever adds to a time."""
    return {
        "wall_s": min(r["wall_s"] for r in runs),
        "stepping_s": min(r["stepping_s"] for r in runs),
        "gap_per_chunk_s": min(r["wall_s"] - r["stepping_s"] for r in runs) / chunks,
        "us_per_arm_step": min(r["us_per_arm_step"] for r in runs),
    }


def bench(args: argparse.Namespace, log: Callable[[str], None]) -> dict[str, Any]:
    """Every run, the figures drawn from them and the study's cost."""
    import ray

    sc = common.load_scenario(None, args.duration)
    specs = {
        b: SweepSpec(scenario=sc, controllers=(args.controller,), n=args.n, seed=0, chunk=b)
        for b in sorted(set(args.chunks) | set(args.scaling_chunks))
    }
    models = load_models(next(iter(specs.values())))
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_ray-") as tmp:
        measured = _runs(args, specs, models, Path(tmp), log)
    load_after = os.getloadavg()[0]
    runs = measured["runs"]
    least = {k: {b: _least(r, specs[b].chunks) for b, r in per.items()} for k, per in runs.items()}
    rows = []
    for b in args.chunks:
        lo, ra, n = least["local"][b], least["ray_1cpu"][b], specs[b].chunks
        o = ra["gap_per_chunk_s"] - lo["gap_per_chunk_s"]
        rows.append({
            "chunk": b, "chunks": n, "local_s": lo["wall_s"], "ray_1cpu_s": ra["wall_s"],
            "local_gap_per_chunk_s": lo["gap_per_chunk_s"],
            "ray_gap_per_chunk_s": ra["gap_per_chunk_s"],
            "overhead_per_chunk_s": o, "overhead_fraction": o / (lo["stepping_s"] / n),
            "wall_difference_per_chunk_s": (ra["wall_s"] - lo["wall_s"]) / n,
            "us_per_arm_step": lo["us_per_arm_step"],
        })  # fmt: skip
    scaling = []
    for b in args.scaling_chunks:
        one, two = least["ray_1cpu"][b], least["ray_2cpu"][b]
        speedup = one["wall_s"] / two["wall_s"]
        scaling.append({
            "chunk": b, "chunks": specs[b].chunks, "ray_1cpu_s": one["wall_s"],
            "ray_2cpu_s": two["wall_s"], "speedup": speedup, "efficiency": speedup / 2,
            "concurrency": two["stepping_s"] / two["wall_s"],
            "stepping_slowdown": two["stepping_s"] / one["stepping_s"],
            "local_s": least["local"][b]["wall_s"],
            "local_2threads_s": least["local_2threads"][b]["wall_s"],
        })  # fmt: skip
    # The smallest chunk measured whose overhead is under the target, as is every larger's.
    under = None
    for r in reversed(rows):
        if r["overhead_fraction"] >= OVERHEAD_TARGET:
            break
        under = r["chunk"]
    return {
        "settings": {
            "scenario": sc.name, "controller": args.controller, "n": args.n,
            "duration_s": args.duration, "control_dt_s": sc.run.control_dt,
            "timestep_s": sc.timestep, "threads_per_task": 1, "repeat": args.repeat,
            "cpu_count": os.cpu_count(), "load_average": [load_before, load_after],
            "ray": ray.__version__, "quick": args.quick,
        },
        "start": measured["start"],
        "runs": runs,
        "overhead": rows,
        "scaling": scaling,
        "identical": measured["identical"],
        "smallest_chunk_under_target": under,
        "study": study(args, rows, scaling, measured["start"]),
    }  # fmt: skip


def study(
    args: argparse.Namespace,
    rows: list[dict[str, Any]],
    scaling: list[dict[str, Any]],
    starts: dict[int, dict[str, float]],
) -> dict[str, Any]:
    """The cost of a study of E episodes of S arm-steps each, on N cores, in chunks of B.

        T(N) = T0 + (E S c + (E / B) o) / (N eta)

    with c the per-arm-step cost (us) and o Ray's overhead per chunk (s), both measured at
    B (the largest chunk measured), eta the parallel efficiency (measured on 2 cores, 1
    ideally) and T0 the start of a local instance and its workers. A chunk's overhead does
    not grow with its episodes' duration (only records come back), so its fraction of a
    10 s episode's chunk is a fifth of a 2 s one's.
    """
    best = rows[-1]
    b, c, o = best["chunk"], best["us_per_arm_step"], max(best["overhead_per_chunk_s"], 0.0)
    eta = next((s["efficiency"] for s in scaling if s["chunk"] == b), None)
    if eta is None and scaling:
        eta = scaling[-1]["efficiency"]
    t0 = starts[2]["start_s"] + starts[2]["warm_s"]
    E = args.study_episodes
    S = round(args.study_duration * STUDY_RATE_HZ)
    work_s = E * S * c * 1e-6 + E / b * o

    def T(N: int, efficiency: float) -> float:
        return t0 + work_s / (N * efficiency)

    return {
        "formula": "T(N) = T0 + (E*S*c + (E/B)*o) / (N*eta)",
        "E": E, "S": S, "B": b, "c_us": c, "o_s": o, "eta_2": eta, "T0_s": t0,
        "core_hours": work_s / 3600, "overhead_fraction": E / b * o / work_s,
        "T_2_cores_h": T(2, eta or 1.0) / 3600,
        "T_N_ideal_h": {N: T(N, 1.0) / 3600 for N in (1, 2, 16, 64, 256)},
    }  # fmt: skip


def tables(report: dict[str, Any]) -> str:
    """The markdown tables and the study's cost."""
    st = report["settings"]
    out = [
        f"{st['n']} episodes of {st['controller']}, {st['duration_s']:g} s each at "
        f"{1 / st['control_dt_s']:g} Hz (timestep {st['timestep_s']:g} s), one batch thread "
        f"per task, least of {st['repeat']} runs, Ray {st['ray']}, {st['cpu_count']} cores, "
        f"load average {st['load_average'][0]:.1f} before and {st['load_average'][1]:.1f} "
        "after. Records identical to the local run's in every Ray run: "
        f"{'yes' if report['identical'] else 'NO'}.",
        "",
        "| chunk | chunks | local (s) | Ray, 1 CPU (s) | gap per chunk, local / Ray (ms) "
        "| Ray's overhead per chunk (ms) | of a chunk's stepping | (Ray - local wall) / chunks "
        "(ms) | us per arm-step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["overhead"]:
        out.append(
            f"| {r['chunk']} | {r['chunks']} | {r['local_s']:.2f} | {r['ray_1cpu_s']:.2f} "
            f"| {r['local_gap_per_chunk_s'] * 1e3:.0f} / {r['ray_gap_per_chunk_s'] * 1e3:.0f} "
            f"| {r['overhead_per_chunk_s'] * 1e3:.0f} | {r['overhead_fraction']:.1%} "
            f"| {r['wall_difference_per_chunk_s'] * 1e3:.0f} | {r['us_per_arm_step']:.2f} |"
        )
    out += [
        "",
        "| chunk | chunks | Ray, 1 CPU (s) | Ray, 2 CPUs (s) | speed-up | efficiency "
        "| concurrency | stepping slowdown | local, 1 thread (s) | local, 2 batch threads (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in report["scaling"]:
        out.append(
            f"| {s['chunk']} | {s['chunks']} | {s['ray_1cpu_s']:.2f} | {s['ray_2cpu_s']:.2f} "
            f"| {s['speedup']:.2f} | {s['efficiency']:.0%} | {s['concurrency']:.2f} "
            f"| {s['stepping_slowdown']:.2f} | {s['local_s']:.2f} "
            f"| {s['local_2threads_s']:.2f} |"
        )
    under = report["smallest_chunk_under_target"]
    y = report["study"]
    ideal = ", ".join(f"{n}: {h:.3g} h" for n, h in y["T_N_ideal_h"].items())
    out += [
        "",
        "Start of a local instance, then warming its workers (s): "
        + ", ".join(
            f"{k} CPU {v['start_s']:.1f} + {v['warm_s']:.1f}" for k, v in report["start"].items()
        )
        + ".",
        f"Smallest chunk with Ray's overhead under {OVERHEAD_TARGET:.0%} (and every larger "
        f"one's): {under if under is not None else 'none measured'}.",
        f"Study: {y['formula']}; E = {y['E']:g} episodes, S = {y['S']} arm-steps, "
        f"B = {y['B']}, c = {y['c_us']:.2f} us, o = {y['o_s'] * 1e3:.0f} ms "
        f"({y['overhead_fraction']:.2%} of the work), T0 = {y['T0_s']:.0f} s: "
        f"{y['core_hours']:.1f} core-hours per controller; on this machine (2 cores, eta "
        f"{(y['eta_2'] or 1.0):.2f}) {y['T_2_cores_h']:.1f} h; ideal on N cores: {ideal}.",
    ]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Parse, run, print the tables and write the JSON; 2 and one line on a bad option."""
    try:
        args = parse(argv)
        distributed.check("local")  # Ray is there, before any run
        report = bench(args, lambda s: print(s, file=sys.stderr))
    except ArmControlError as exc:
        print(f"bench_ray: error: {exc}", file=sys.stderr)
        return 2
    print()
    print(tables(report))
    if args.json:
        try:
            # Atomically: minutes of measurements are not lost to a half-written file.
            files.write_text(args.json, json.dumps(report, indent=2, allow_nan=False) + "\n")
        except ValueError as exc:  # a figure that is not a number
            print(f"bench_ray: error: {args.json}: {exc}", file=sys.stderr)
            return 2
        except ArmControlError as exc:  # the file cannot be written, named in the message
            print(f"bench_ray: error: {exc}", file=sys.stderr)
            return 2
        print(f"\nwrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
