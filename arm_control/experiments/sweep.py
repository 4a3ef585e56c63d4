"""`arm-control sweep`: every controller on N randomised arms, stepped together by mujoco.batch.

The episodes, their laws and the stepping of a chunk are in `batched`.

Results
    Each finished (episode, controller) pair is one JSON line with its parameters and the
    metrics of `metrics.compute`, after a header line naming the scenario (and a hash of it),
    seed, n, duration, controllers and chunk size. Lines are flushed after each chunk, so an
    interrupted sweep keeps what finished, and `--resume` reruns only the chunks with
    episodes missing (whole chunks, so the results are bit for bit those of an uninterrupted
    run).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.batched import (
    DAMPING_SCALE,
    DEFAULT_CHUNK,
    DIST_AMPLITUDE,
    DIST_OMEGA,
    MASS_SCALE,
    MODEL_LAWS,
    THETA_OFFSET,
    ChunkTrace,
    Episodes,
    chunk_metrics,
    draw_episodes,
    make_law,
    network_estimator,
    nominal_plant,
    run_chunk,
)
from arm_control.control.estimators import Estimator
from arm_control.control.laws import Law
from arm_control.errors import OptionError
from arm_control.experiments import factory as controllers_mod
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.scenario import spec as scenario_mod
from arm_control.scenario.spec import Scenario

DEFAULT_N = 1000
DEFAULT_OUT = Path("runs") / "sweep.jsonl"
FORMAT = 1  # of the JSON-lines file

# ---------------------------------------------------------------------------------------
# The sweep: chunks x controllers, written as JSON lines


def scenario_hash(scenario: Scenario, plant: MujocoArm) -> str:
    """A hash of what decides the sweep's results, bar the duration (checked on its own).

    The scenario's tables without its file path and run duration and seed (the sweep draws
    its own seeds), and the arm's constants read from the MJCF.
    """
    d = scenario.to_dict()
    d.pop("path", None)
    d["plant"].pop("model_path", None)
    d["run"].pop("duration", None)
    d["run"].pop("seed", None)
    d["nominal_arm"] = vars(plant.nominal)
    text = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_controllers(text: str) -> list[str]:
    """`all`, one name or a comma-separated list, checked against `controllers.CONTROLLERS`."""
    known = list(controllers_mod.CONTROLLERS)
    if text.strip() == "all":
        return known
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise OptionError(f"--controller is empty; known: {', '.join(known)}, all")
    for name in names:
        if name not in known:
            raise OptionError(f"unknown controller {name!r}; known: {', '.join(known)}, all")
    if len(set(names)) != len(names):
        raise OptionError(f"--controller names a controller twice: {text}")
    return names


@dataclass
class Sweep:
    """A sweep of `n` episodes for each controller, its results going to `out`.

    `start(resume)` writes the header (or checks the existing file's), `run()` steps every
    chunk that is not done yet, appending its lines, and `summary()` condenses the results.
    KeyboardInterrupt or an error leave every finished chunk in the file.
    """

    scenario: Scenario
    controllers: list[str]
    n: int
    seed: int
    out: Path
    chunk: int = DEFAULT_CHUNK
    threads: int = 0
    weights: str | Path | None = None
    records: list[dict[str, Any]] = field(default_factory=list)
    wall_s: dict[str, float] = field(default_factory=dict)
    arm_steps: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.n < 1:
            raise OptionError(f"--n must be >= 1, got {self.n}")
        if self.chunk < 1:
            raise OptionError(f"--chunk must be >= 1, got {self.chunk}")
        if self.seed < 0:
            raise OptionError(f"--seed must be >= 0, got {self.seed}")
        if self.threads < 0:
            raise OptionError(f"--threads must be >= 0 (0 = all cores), got {self.threads}")
        self.plant = nominal_plant(self.scenario)
        self.episodes = draw_episodes(self.scenario, self.n, self.seed)
        needs_net = [c for c in self.controllers if c not in MODEL_LAWS]
        self.estimator: Estimator | None = None
        self.estimator_note: str | None = None
        if needs_net:
            self.estimator, self.estimator_note = network_estimator(
                self.scenario, self.plant, self.weights
            )
        self.header: dict[str, Any] = {
            "type": "header",
            "format": FORMAT,
            "scenario": self.scenario.name,
            "scenario_hash": scenario_hash(self.scenario, self.plant),
            "seed": self.seed,
            "n": self.n,
            "duration": self.scenario.run.duration,
            "controllers": list(self.controllers),
            "chunk": self.chunk,
            "estimator": self.estimator_note,
        }
        self._laws: dict[str, Law] = {}
        # Built now, so a bad weights file is an error before anything runs.
        for name in self.controllers:
            if name != "oracle":
                self.law(name, self.episodes.subset(slice(0, 1)))

    # --- the file

    def start(self, resume: bool = False) -> None:
        """Write a fresh file with the header, or with `resume` read and check the old one.

        Raises:
            OptionError: the resume file is missing, unreadable, or for another sweep.
        """
        if not resume:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            with open(self.out, "w") as f:
                f.write(json.dumps(self.header) + "\n")
            self.records = []
            return
        header, records, good = read_results(self.out)
        self._check_header(header)
        # A line cut short by the interruption is dropped, so the appended lines follow
        # whole ones and the file ends up as an uninterrupted run's.
        with open(self.out, "r+b") as f:
            f.truncate(good)
        self.records = records

    def _check_header(self, old: dict[str, Any]) -> None:
        where = f"--resume: {self.out} was written for"
        new = self.header
        if old.get("format") != FORMAT:
            raise OptionError(f"{where} results format {old.get('format')}, not {FORMAT}")
        if (old.get("scenario"), old.get("scenario_hash")) != (
            new["scenario"],
            new["scenario_hash"],
        ):
            raise OptionError(
                f"{where} another scenario ({old.get('scenario')} {old.get('scenario_hash')}, "
                f"not {new['scenario']} {new['scenario_hash']})"
            )
        for key, label in (("seed", "seed"), ("n", "--n"), ("duration", "duration")):
            if old.get(key) != new[key]:
                raise OptionError(f"{where} {label} {old.get(key)}, not {new[key]}")
        if old.get("controllers") != new["controllers"]:
            raise OptionError(
                f"{where} controllers {','.join(map(str, old.get('controllers') or []))}, "
                f"not {','.join(new['controllers'])}"
            )
        if old.get("estimator") != new["estimator"]:
            raise OptionError(
                f"{where} the network laws on {old.get('estimator')!r}, now {new['estimator']!r}"
            )
        # The chunking decides nothing but which arms share a batch; keep the file's, so a
        # rerun chunk is the same batch as before.
        self.chunk = int(old.get("chunk") or self.chunk)
        self.header["chunk"] = self.chunk

    # --- running

    def units(self) -> list[tuple[int, str]]:
        """(chunk index, controller) pairs with episodes still missing, in run order."""
        done = {(r["episode"], r["controller"]) for r in self.records}
        todo = []
        for j in range(math.ceil(self.n / self.chunk)):
            lo, hi = j * self.chunk, min(self.n, (j + 1) * self.chunk)
            for c in self.controllers:
                if any((i, c) not in done for i in range(lo, hi)):
                    todo.append((j, c))
        return todo

    def law(self, name: str, episodes: Episodes) -> Law:
        if name == "oracle":
            return make_law(name, self.scenario, self.plant, episodes)
        if name not in self._laws:
            # Built once: a network is read from disk once; run_chunk resets the law.
            self._laws[name] = make_law(
                name, self.scenario, self.plant, episodes,
                weights=self.weights, estimator=self.estimator,
            )  # fmt: skip
        return self._laws[name]

    def run_unit(
        self, j: int, name: str, progress: Callable[[int], None] | None = None
    ) -> list[dict[str, Any]]:
        """Run chunk j for controller `name`; append and return its missing records."""
        lo, hi = j * self.chunk, min(self.n, (j + 1) * self.chunk)
        eps = self.episodes.subset(slice(lo, hi))
        trace = run_chunk(
            self.scenario, self.law(name, eps), eps, plant=self.plant,
            threads=self.threads, progress=progress,
        )  # fmt: skip
        self.wall_s[name] = self.wall_s.get(name, 0.0) + trace.wall_s
        self.arm_steps[name] = self.arm_steps.get(name, 0) + len(eps) * trace.physics_steps
        have = {r["episode"] for r in self.records if r["controller"] == name}
        ms = chunk_metrics(self.scenario, trace, self.plant.nominal.umax)
        new = []
        dt = self.scenario.run.control_dt
        for b in range(len(eps)):
            i = int(eps.index[b])
            if i in have:
                continue
            diverged = trace.reason[b] is not None
            new.append({
                "type": "episode",
                "episode": i,
                "controller": name,
                "params": eps.params(b),
                "status": "diverged" if diverged else "ok",
                "t_diverged": int(trace.done[b]) * dt if diverged else None,
                "reason": trace.reason[b],
                "metrics": ms[b],
            })  # fmt: skip
        with open(self.out, "a") as f:
            f.write("".join(json.dumps(r) + "\n" for r in new))
            f.flush()
        self.records.extend(new)
        return new

    def run(self, *, quiet: bool = False) -> None:
        """Run every unit still missing, with a progress bar on stderr when it is a TTY."""
        from tqdm import tqdm

        todo = self.units()
        ticks = int(round(self.scenario.run.duration / self.scenario.run.control_dt))
        bar = tqdm(
            total=len(todo) * ticks, unit="tick", file=sys.stderr, leave=False,
            disable=quiet or not sys.stderr.isatty(), desc="sweep",
        )  # fmt: skip
        try:
            for j, name in todo:
                bar.set_description(f"{name} chunk {j + 1}/{math.ceil(self.n / self.chunk)}")
                self.run_unit(j, name, progress=bar.update)
        finally:
            bar.close()

    # --- results

    @property
    def n_done(self) -> int:
        return len(self.records)

    def us_per_arm_step(self, name: str | None = None) -> float | None:
        """Stepping wall time / (arms x physics steps) of this session's chunks, us."""
        names = [name] if name is not None else list(self.wall_s)
        steps = sum(self.arm_steps.get(c, 0) for c in names)
        wall = sum(self.wall_s.get(c, 0.0) for c in names)
        return wall / steps * 1e6 if steps else None

    def summary(self) -> dict[str, Any]:
        """The JSON summary: per controller the IAE statistics, reach and divergence shares."""
        per = {}
        for c in self.controllers:
            rows = sorted(
                (r for r in self.records if r["controller"] == c), key=lambda r: r["episode"]
            )
            per[c] = summarise(rows)
            per[c]["us_per_arm_step"] = self.us_per_arm_step(c)
        return {
            "controllers": per,
            "n": self.n,
            "seed": self.seed,
            "scenario": self.scenario.to_dict(),
            "scenario_hash": self.header["scenario_hash"],
            "duration": self.scenario.run.duration,
            "complete": all(p["episodes"] == self.n for p in per.values()),
            "estimator": self.estimator_note,
            "draws": {
                "mass_scale": MASS_SCALE,
                "damping_scale": DAMPING_SCALE,
                "theta0_offset": (-THETA_OFFSET, THETA_OFFSET),
                "dist_amplitude": DIST_AMPLITUDE,
                "dist_omega": DIST_OMEGA,
            },  # fmt: skip
            "results": str(self.out),
            "us_per_arm_step": self.us_per_arm_step(),
        }


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One controller's episodes condensed.

    The IAE statistics are over the episodes that did not diverge (a diverged episode's IAE
    covers a cut-short run); `diverged_fraction` counts the others.
    """
    n = len(rows)
    ok = [r for r in rows if r["status"] == "ok"]
    iae = np.array([r["metrics"]["iae"] for r in ok], dtype=float)
    us = [r["metrics"]["max_abs_u"] for r in rows if r["metrics"]["max_abs_u"] is not None]
    have = len(iae) > 0
    worst = ok[int(np.argmax(iae))]["episode"] if have else None
    reached = sum(r["metrics"]["t_reach"] is not None for r in rows)
    diverged = sum(r["status"] != "ok" for r in rows)
    return {
        "episodes": n,
        "iae_mean": float(np.mean(iae)) if have else None,
        "iae_median": float(np.median(iae)) if have else None,
        "iae_p95": float(np.percentile(iae, 95)) if have else None,
        "iae_worst": float(np.max(iae)) if have else None,
        "worst_episode": worst,
        "reach_fraction": reached / n if n else None,
        "diverged_fraction": diverged / n if n else None,
        "max_abs_u": max(us) if us else None,
    }


def read_results(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """The header, the episode records and the byte length of the whole lines of a file.

    A last line without its newline (cut short by an interruption) is left out.

    Raises:
        OptionError: the file is missing or is not a sweep's results.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise OptionError(
            f"--resume: {path} does not exist; run without --resume to start"
        ) from None
    except OSError as exc:
        raise OptionError(f"--resume: cannot read {path} ({exc.strerror})") from None
    good = data.rfind(b"\n") + 1
    lines = data[:good].decode("utf-8", errors="replace").splitlines()
    try:
        parsed = [json.loads(line) for line in lines]
    except json.JSONDecodeError:
        raise OptionError(
            f"--resume: {path} is not a sweep results file (a line is not JSON)"
        ) from None
    if not parsed or not isinstance(parsed[0], dict) or parsed[0].get("type") != "header":
        raise OptionError(f"--resume: {path} is not a sweep results file (no header line)")
    records = parsed[1:]
    if not all(isinstance(r, dict) and r.get("type") == "episode" for r in records):
        raise OptionError(
            f"--resume: {path} is not a sweep results file (a line is not an episode)"
        )
    return parsed[0], records, good


# ---------------------------------------------------------------------------------------
# Outputs


def format_table(summary: dict[str, Any]) -> str:
    """A plain-text table, one row per controller."""
    cols = ("episodes", "iae_mean", "iae_median", "iae_p95", "iae_worst", "reach_fraction",
            "diverged_fraction", "max_abs_u", "us_per_arm_step")  # fmt: skip
    lines = [["controller", *cols]]
    for name, s in summary["controllers"].items():
        cells = [name]
        for c in cols:
            v = s.get(c)
            cells.append("-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)))
        lines.append(cells)
    widths = [max(len(row[i]) for row in lines) for i in range(len(lines[0]))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in lines
    )


def worst_traces(sw: Sweep) -> dict[str, tuple[int, ChunkTrace]]:
    """Each controller's worst non-diverged episode (by IAE), rerun alone for its trace."""
    out = {}
    for name, s in sw.summary()["controllers"].items():
        i = s["worst_episode"]
        if i is None:
            continue
        eps = sw.episodes.subset([i])
        law = make_law(name, sw.scenario, sw.plant, eps, weights=sw.weights, estimator=sw.estimator)
        out[name] = (i, run_chunk(sw.scenario, law, eps, plant=sw.plant, threads=1))
    return out


def plot_sweep(sw: Sweep, path: str | Path) -> None:
    """IAE histograms per controller (top) and each one's worst episode's error (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(sw.controllers)
    traces = worst_traces(sw)
    fig, axes = plt.subplots(2, len(names), figsize=(3.6 * len(names), 6.0), squeeze=False)
    try:
        for col, name in enumerate(names):
            rows = [r for r in sw.records if r["controller"] == name and r["status"] == "ok"]
            iae = [r["metrics"]["iae"] for r in rows]
            ax = axes[0, col]
            if iae:
                ax.hist(iae, bins=min(40, max(5, len(iae) // 5)), color="C0")
            n_div = sum(r["controller"] == name and r["status"] != "ok" for r in sw.records)
            ax.set_title(f"{name}: IAE ({len(iae)} ok, {n_div} diverged)", fontsize=9)
            ax.set_xlabel("IAE, rad s")
            ax.set_ylabel("episodes")
            ax = axes[1, col]
            if name in traces:
                i, tr = traces[name]
                d = int(tr.done[0])
                ax.plot(tr.t[:d], tr.error[:d, 0], lw=0.8, color="C3")
                ax.set_title(f"worst: episode {i}", fontsize=9)
            ax.axhline(metrics_mod.BAND, color="k", lw=0.5, ls=":")
            ax.axhline(-metrics_mod.BAND, color="k", lw=0.5, ls=":")
            ax.set_xlabel("t, s")
            ax.set_ylabel("e, rad")
        fig.suptitle(
            f"sweep of {sw.n} episodes, scenario {sw.scenario.name}, seed {sw.seed}", fontsize=10
        )
        fig.tight_layout()
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------------------------
# The command


def configure(p: argparse.ArgumentParser) -> None:
    names = ", ".join(controllers_mod.CONTROLLERS)
    p.add_argument(
        "--n",
        type=int,
        default=DEFAULT_N,
        metavar="N",
        help=f"episodes per controller (default: {DEFAULT_N})",
    )
    p.add_argument(
        "--scenario", metavar="FILE", help="scenario TOML (default: scripts/scenarios/paper.toml)"
    )
    p.add_argument(
        "--controller",
        default="all",
        metavar="NAME",
        help=f"one of {names}, a comma-separated list, or all (default: all)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the episode draws (default: 0)"
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    p.add_argument(
        "--plot", metavar="FILE", help="write IAE histograms and worst-case traces as PNG"
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="the JSON-lines results (default: beside --json, else runs/sweep.jsonl)",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out where it stopped"
    )
    p.add_argument(
        "--threads", type=int, default=0, metavar="T", help="batch threads (default: 0 = all cores)"
    )
    p.add_argument(
        "--chunk",
        type=int,
        default=DEFAULT_CHUNK,
        metavar="B",
        help=f"episodes stepped together in one batch (default: {DEFAULT_CHUNK})",
    )
    p.add_argument(
        "--weights",
        metavar="FILE",
        help="network weights for the network laws (default: the shipped ones)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _out_path(args: argparse.Namespace) -> Path:
    if args.out:
        return Path(args.out)
    if args.json:
        return Path(args.json).with_suffix(".jsonl")
    return DEFAULT_OUT


def _resume_command(args: argparse.Namespace, out: Path) -> str:
    parts = ["arm-control", "sweep", "--n", str(args.n), "--seed", str(args.seed),
             "--controller", args.controller, "--out", str(out), "--resume"]  # fmt: skip
    for opt in ("scenario", "duration", "json", "plot", "weights"):
        value = getattr(args, opt, None)
        if value is not None:
            parts += [f"--{opt}", str(value)]
    return shlex.join(parts)


def main(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise OptionError(f"--n must be >= 1, got {args.n}")
    sc = scenario_mod.load(args.scenario)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise OptionError(f"--duration must be > 0, got {args.duration}")
        sc = sc.replace(run={"duration": args.duration})
    names = parse_controllers(args.controller)
    out = _out_path(args)
    sw = Sweep(sc, names, args.n, args.seed, out, chunk=args.chunk, threads=args.threads,
               weights=args.weights)  # fmt: skip
    if sw.estimator_note is not None and sw.estimator is not None:
        print(
            f"note: {', '.join(c for c in names if c not in MODEL_LAWS)} runs on the "
            f"{sw.estimator_note}"
        )
    sw.start(resume=args.resume)
    if sw.chunk != args.chunk:
        print(f"note: resuming with the file's --chunk {sw.chunk}, so each chunk reruns as it ran")
    before = sw.n_done
    total = args.n * len(names)
    try:
        sw.run(quiet=args.quiet)
    except KeyboardInterrupt:
        if args.json:
            _write_json(sw, args.json)
        print(
            f"interrupted: {sw.n_done} of {total} episodes are in {out}; resume with:\n"
            f"  {_resume_command(args, out)}",
            file=sys.stderr,
        )
        return 130
    except Exception:
        print(
            f"sweep stopped by an error: {sw.n_done} of {total} episodes are in {out}; after "
            f"fixing it, resume with: {_resume_command(args, out)}",
            file=sys.stderr,
        )
        raise
    summary = sw.summary()
    print(format_table(summary))
    us = summary["us_per_arm_step"]
    ran = sw.n_done - before
    if us is not None:
        print(f"{ran} episodes run, {us:.3f} us per arm-step (chunks of {sw.chunk})")
    else:
        print(f"nothing to run: all {total} episodes were already in {out}")
    written = [str(out)]
    if args.json:
        _write_json(sw, args.json, summary)
        written.append(args.json)
    if args.plot:
        plot_sweep(sw, args.plot)
        written.append(args.plot)
    for w in written:
        print(f"wrote {w}")
    return 0


def _write_json(sw: Sweep, path: str, summary: dict[str, Any] | None = None) -> None:
    s = summary if summary is not None else sw.summary()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(s, indent=2) + "\n")
