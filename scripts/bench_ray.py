"""Benchmark sweeps on Ray against the local path: overhead per chunk, scaling, a study's cost.

On the default scenario with --duration, one controller (afsmc) on --n episodes:

- the local path (`Sweep.run`, batch threads 1) and Ray on one CPU (`distributed.run`,
  one thread per task) on the same chunks, for each chunk size: the overhead per chunk,
  (Ray wall - local wall) / chunks, and as a fraction of the local wall;
- Ray on one CPU against Ray on two, for each --scaling-chunks size: speed-up and
  efficiency (speed-up / 2), each task on one thread so that only the workers differ;
- the cost of a study of --study-episodes episodes of --study-duration s at 1 kHz on N
  cores, from the per-arm-step cost and the overhead per chunk.

Ray instances are started once per CPU count and warmed (every worker has imported the
package) before anything is timed; the start itself is reported apart. Each Ray run is
checked against the local run's records, bit for bit. Other work on the machine inflates
every wall time: the 1-minute load average is reported beside the core count.
Prints markdown tables; `--json FILE` writes every figure.

    .venv/bin/python scripts/bench_ray.py [--n 512] [--duration 2] [--json FILE]
    .venv/bin/python scripts/bench_ray.py --quick        # 64 episodes of 0.5 s
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from arm_control.cli import common
from arm_control.errors import ArmControlError, OptionError
from arm_control.experiments import distributed, factory
from arm_control.experiments.factory import Models
from arm_control.experiments.sweep import Sweep, SweepSpec, load_models

OVERHEAD_TARGET = 0.05  # the overhead fraction a chunk size must stay under


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _sizes(text: str, option: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise OptionError(f"{option}: a comma-separated list of integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise OptionError(f"{option}: chunk sizes must be >= 1, got {text!r}")
    return sizes


def parse(argv: list[str] | None) -> argparse.Namespace:
    """The options.

    Raises:
        OptionError: an option out of range, named in one line.
    """
    ap = _Parser(prog="bench_ray", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, help="episodes (default 512; --quick 64)")
    ap.add_argument("--duration", type=float, help="s per episode (default 2; --quick 0.5)")
    ap.add_argument("--controller", default="afsmc", help="one batched law (default afsmc)")
    ap.add_argument("--chunks", help="chunk sizes (default 16,32,64,128,256; --quick 16,64)")
    ap.add_argument("--scaling-chunks", help="chunk sizes of the 1 vs 2 CPUs runs (64,128)")
    ap.add_argument("--study-episodes", type=int, default=1_000_000, help="(default 1e6)")
    ap.add_argument("--study-duration", type=float, default=10.0, help="s (default 10)")
    ap.add_argument("--quick", action="store_true", help="a smoke test")
    ap.add_argument("--json", metavar="FILE", help="write every figure")
    args = ap.parse_args(argv)
    quick = args.quick
    args.n = args.n if args.n is not None else (64 if quick else 512)
    args.duration = args.duration if args.duration is not None else (0.5 if quick else 2.0)
    args.chunks = _sizes(args.chunks or ("16,64" if quick else "16,32,64,128,256"), "--chunks")
    args.scaling_chunks = _sizes(
        args.scaling_chunks or ("16" if quick else "64,128"), "--scaling-chunks"
    )
    if args.n < 1 or args.study_episodes < 1:
        raise OptionError("--n and --study-episodes must be >= 1")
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
    # A task per CPU, of one short episode each, so that every worker process has imported
    # the package (and torch) before anything is timed.
    tiny = SweepSpec(spec.scenario.replace(run={"duration": 0.01}), spec.controllers,
                     n=2 * num_cpus, seed=0, chunk=1)  # fmt: skip
    warm = _timed(lambda: distributed.run(_sweep(tiny, folder, "warm", models), "local"))
    return {"start_s": start, "warm_s": warm}


def bench(args: argparse.Namespace, log: Callable[[str], None]) -> dict[str, Any]:
    """Every run: the local and the Ray runs, their figures and the study's cost."""
    import ray

    sc = common.load_scenario(None, args.duration)
    specs = {
        b: SweepSpec(scenario=sc, controllers=(args.controller,), n=args.n, seed=0, chunk=b)
        for b in sorted(set(args.chunks) | set(args.scaling_chunks))
    }
    models = load_models(next(iter(specs.values())))
    load_before = os.getloadavg()[0]
    folder = Path(tempfile.mkdtemp(prefix="bench_ray-"))
    local: dict[int, dict[str, Any]] = {}
    for b, spec in specs.items():
        sw = _sweep(spec, folder, "local", models)
        wall = _timed(lambda sw=sw: sw.run(models, threads=1))
        local[b] = {"wall_s": wall, "us_per_arm_step": sw.us_per_arm_step(), "chunks": spec.chunks}
        log(f"local chunk {b}: {wall:.2f} s, {sw.us_per_arm_step():.2f} us/arm-step")
    ray_runs: dict[int, dict[int, float]] = {1: {}, 2: {}}
    starts: dict[int, dict[str, float]] = {}
    identical = True
    for cpus, sizes in ((1, sorted(specs)), (2, sorted(set(args.scaling_chunks)))):
        starts[cpus] = _start_ray(cpus, specs[sizes[0]], folder, models)
        log(f"Ray on {cpus} CPU(s): started in {starts[cpus]['start_s']:.1f} s, warm in "
            f"{starts[cpus]['warm_s']:.1f} s")  # fmt: skip
        try:
            for b in sizes:
                sw = _sweep(specs[b], folder, f"ray{cpus}", models)
                wall = _timed(lambda sw=sw: distributed.run(sw, "local", models=models))
                ray_runs[cpus][b] = wall
                same = _records(sw.out) == _records(folder / f"local-{b}.jsonl")
                identical &= same
                log(f"Ray {cpus} CPU(s) chunk {b}: {wall:.2f} s, records identical: {same}")
        finally:
            ray.shutdown()
    load_after = os.getloadavg()[0]

    rows = []
    for b in sorted(args.chunks):
        lw, rw, n_chunks = local[b]["wall_s"], ray_runs[1][b], local[b]["chunks"]
        rows.append({
            "chunk": b, "chunks": n_chunks, "local_s": lw, "ray_1cpu_s": rw,
            "overhead_per_chunk_s": (rw - lw) / n_chunks, "overhead_fraction": (rw - lw) / lw,
            "us_per_arm_step": local[b]["us_per_arm_step"],
        })  # fmt: skip
    scaling = []
    for b in sorted(set(args.scaling_chunks)):
        one, two = ray_runs[1][b], ray_runs[2][b]
        scaling.append({
            "chunk": b, "chunks": specs[b].chunks, "ray_1cpu_s": one, "ray_2cpu_s": two,
            "local_s": local[b]["wall_s"], "speedup": one / two, "efficiency": one / two / 2,
        })  # fmt: skip
    under = [r["chunk"] for r in rows if r["overhead_fraction"] < OVERHEAD_TARGET]
    return {
        "settings": {
            "scenario": sc.name, "controller": args.controller, "n": args.n,
            "duration_s": args.duration, "control_dt_s": sc.run.control_dt,
            "timestep_s": sc.timestep, "threads_per_task": 1,
            "cpu_count": os.cpu_count(), "load_average": [load_before, load_after],
            "ray": ray.__version__, "quick": args.quick,
        },  # fmt: skip
        "start": starts,
        "overhead": rows,
        "scaling": scaling,
        "identical": identical,
        "smallest_chunk_under_target": min(under) if under else None,
        "study": study(args, rows, scaling, starts),
    }


def study(
    args: argparse.Namespace,
    rows: list[dict[str, Any]],
    scaling: list[dict[str, Any]],
    starts: dict[int, dict[str, float]],
) -> dict[str, Any]:
    """The cost of a study of E episodes of S arm-steps each, on N cores, in chunks of B.

        T(N) = T0 + (E S c + (E / B) o) / (N eta)

    with c the per-arm-step cost (us) and o the overhead per chunk (s) measured at B (the
    largest chunk measured), eta the parallel efficiency (measured on 2 cores, 1 ideally)
    and T0 the start of a local instance and its workers.
    """
    best = max(rows, key=lambda r: r["chunk"])
    b, c, o = best["chunk"], best["us_per_arm_step"], max(best["overhead_per_chunk_s"], 0.0)
    eta = next((s["efficiency"] for s in scaling if s["chunk"] == b), None)
    if eta is None and scaling:
        eta = max(scaling, key=lambda s: s["chunk"])["efficiency"]
    t0 = starts[2]["start_s"] + starts[2]["warm_s"]
    E = args.study_episodes
    S = round(args.study_duration / 1e-3)  # arm-steps of an episode at 1 kHz
    work_s = E * S * c * 1e-6 + E / b * o

    def T(N: int, efficiency: float) -> float:
        return t0 + work_s / (N * efficiency)

    return {
        "formula": "T(N) = T0 + (E*S*c + (E/B)*o) / (N*eta)",
        "E": E, "S": S, "B": b, "c_us": c, "o_s": o, "eta_2": eta, "T0_s": t0,
        "core_hours": work_s / 3600,
        "T_2_cores_h": T(2, eta or 1.0) / 3600,
        "T_N_ideal_h": {N: T(N, 1.0) / 3600 for N in (1, 2, 16, 64, 256)},
    }  # fmt: skip


def tables(report: dict[str, Any]) -> str:
    """The markdown tables and the study's cost."""
    st = report["settings"]
    out = [
        f"{st['n']} episodes of {st['controller']}, {st['duration_s']:g} s each at "
        f"{1 / st['control_dt_s']:g} Hz (timestep {st['timestep_s']:g} s), one batch thread "
        f"per task, Ray {st['ray']}, {st['cpu_count']} cores, load average "
        f"{st['load_average'][0]:.1f} before and {st['load_average'][1]:.1f} after. Records "
        f"identical to the local run's in every Ray run: {'yes' if report['identical'] else 'NO'}.",
        "",
        "| chunk | chunks | local (s) | Ray, 1 CPU (s) | overhead per chunk (ms) | overhead "
        "| us per arm-step |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["overhead"]:
        out.append(
            f"| {r['chunk']} | {r['chunks']} | {r['local_s']:.2f} | {r['ray_1cpu_s']:.2f} "
            f"| {r['overhead_per_chunk_s'] * 1e3:.0f} | {r['overhead_fraction']:.1%} "
            f"| {r['us_per_arm_step']:.2f} |"
        )
    out += [
        "",
        "| chunk | chunks | Ray, 1 CPU (s) | Ray, 2 CPUs (s) | speed-up | efficiency "
        "| local, 1 thread (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in report["scaling"]:
        out.append(
            f"| {s['chunk']} | {s['chunks']} | {s['ray_1cpu_s']:.2f} | {s['ray_2cpu_s']:.2f} "
            f"| {s['speedup']:.2f} | {s['efficiency']:.0%} | {s['local_s']:.2f} |"
        )
    starts = report["start"]
    under = report["smallest_chunk_under_target"]
    y = report["study"]
    ideal = ", ".join(f"{n}: {h:.3g} h" for n, h in y["T_N_ideal_h"].items())
    out += [
        "",
        "Start of a local instance (s), then warming its workers: "
        + ", ".join(f"{k} CPU {v['start_s']:.1f} + {v['warm_s']:.1f}" for k, v in starts.items())
        + ".",
        f"Smallest chunk with the overhead under {OVERHEAD_TARGET:.0%}: "
        f"{under if under is not None else 'none measured'}.",
        f"Study: {y['formula']}; E = {y['E']:g} episodes, S = {y['S']} arm-steps, B = {y['B']}, "
        f"c = {y['c_us']:.2f} us, o = {y['o_s'] * 1e3:.0f} ms, T0 = {y['T0_s']:.0f} s: "
        f"{y['core_hours']:.0f} core-hours per controller; on this machine (2 cores, eta "
        f"{(y['eta_2'] or 1.0):.2f}) {y['T_2_cores_h']:.0f} h; ideal on N cores: {ideal}.",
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
            Path(args.json).write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
        except OSError as exc:
            print(f"bench_ray: error: {args.json}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        print(f"\nwrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
