"""Sweeps: every controller on N randomised episodes, in chunks stepped together, resumable.

Results
    A JSON-lines file: a header line naming the scenario (and a hash of it), seed, n,
    duration, controllers and chunk size, then one line per finished (episode, controller)
    pair with its parameters and the metrics of `metrics.compute`. The lines of a chunk are
    appended and flushed as it finishes, so an interrupted sweep keeps what finished, and a
    resume reruns only the chunks with episodes missing (whole chunks, so the results are bit
    for bit those of an uninterrupted run). A chunk is a pure function of the sweep's spec,
    its index and the controller (`run_chunk`), which is what lets Ray run chunks anywhere.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm_control import checks, interrupts, sizes
from arm_control.closed_loop import metrics as metrics_mod
from arm_control.closed_loop.core import BatchTrace, run_batch
from arm_control.errors import OptionError
from arm_control.experiments import episodes as episodes_mod
from arm_control.experiments import factory
from arm_control.experiments import records as records_mod
from arm_control.experiments import statistics as stats_mod
from arm_control.experiments.factory import Models
from arm_control.files import AppendLog
from arm_control.scenario.spec import Scenario

#: Episodes per batch. Each tick costs the law a fixed Python overhead that the batch
#: shares: measured on 2 cores, afsmc, 3.9 us an arm-step at 1024 arms against 5.6 at 256
#: and 3.1 at 4096 (`arm-control bench`); 1024 arms of a 10 s run at 1 ms ticks hold
#: about 330 MB of records.
DEFAULT_CHUNK = 1024
FORMAT = 3  # of the JSON-lines file (3: each record carries its scenario hash and seed)
#: The most episodes a sweep may ask for: its records must fit in memory.
MAX_EPISODES = 10_000_000


@dataclass(frozen=True)
class SweepSpec:
    """What decides a sweep's results: everything a chunk needs, and nothing else.

    Frozen and small, so that a chunk can be computed anywhere from (spec, chunk, law).
    """

    scenario: Scenario
    controllers: tuple[str, ...]
    n: int
    seed: int
    chunk: int = DEFAULT_CHUNK
    weights: str | None = None
    force_weights: bool = False

    def __post_init__(self) -> None:
        for name, lo in (("n", 1), ("chunk", 1), ("seed", 0)):
            checks.integer(getattr(self, name), f"--{name}", minimum=lo, error=OptionError)
        if self.n > MAX_EPISODES:
            raise OptionError(
                f"--n {self.n} is more than the {MAX_EPISODES} episodes a sweep holds"
            )
        sizes.refuse_past(
            f"--n {self.n} episodes x {len(self.controllers)} controllers",
            records_mod.RECORD_BYTES * self.n * len(self.controllers),
            "use a smaller --n, or fewer controllers per sweep",
        )
        if "mpc" in self.controllers:
            raise OptionError(
                "mpc solves an optimal control problem per arm and is not batched; a sweep "
                f"runs {', '.join(factory.BATCHED + factory.COUPLED)} (compare --episodes runs "
                "mpc's episodes)"
            )
        factory.check_names(self.controllers, factory.BATCHED + factory.COUPLED, "controller")
        factory.check_joints(self.controllers, self.scenario)
        if self.scenario.plant.kind != "mujoco":
            raise OptionError(
                f"a sweep steps the MuJoCo arm with mujoco.batch; the scenario's plant is "
                f'{self.scenario.plant.kind!r} (set [plant] kind = "mujoco")'
            )

    @property
    def chunks(self) -> int:
        return math.ceil(self.n / self.chunk)

    def rows(self, j: int) -> slice:
        """The episodes of chunk j."""
        return slice(j * self.chunk, min(self.n, (j + 1) * self.chunk))

    def episodes(self) -> episodes_mod.Episodes:
        return episodes_mod.draw(self.scenario, self.n, self.seed)


#: The hash of what decides a sweep's results (see `records.scenario_hash`).
scenario_hash = records_mod.scenario_hash


def load_models(spec: SweepSpec) -> Models:
    """The models the sweep's laws need, loaded once per process."""
    return Models.load(
        spec.scenario, list(spec.controllers), weights=spec.weights, force=spec.force_weights
    )


@dataclass(frozen=True)
class ChunkResult:
    """The records of one chunk of one controller, and what it cost."""

    chunk: int
    controller: str
    records: list[dict[str, Any]]
    wall_s: float  # s, the stepping loop
    arm_steps: int  # arms x physics steps


def run_chunk(
    spec: SweepSpec,
    j: int,
    name: str,
    *,
    models: Models | None = None,
    threads: int = 0,
    progress: Callable[[float], None] | None = None,
) -> ChunkResult:
    """Chunk j of the sweep for the law `name`: its episodes stepped together.

    A pure function of (spec, j, name): the same records wherever and whenever it runs.
    """
    models = load_models(spec) if models is None else models
    eps = spec.episodes().subset(spec.rows(j))
    arms = eps.arms(spec.scenario)
    truth = None if models.nominal is None else arms.params(models.nominal, single=False)
    # The arms too: the oracle's switching gain meets each arm's own disturbance bound.
    law = factory.build(name, spec.scenario, models, truth=truth, arms=arms)
    trace = run_batch(spec.scenario, law, arms, threads=threads, progress=progress)
    return ChunkResult(
        j, name, records(spec, eps, trace), trace.wall_s, len(eps) * trace.physics_steps
    )


def records(spec: SweepSpec, eps: episodes_mod.Episodes, trace: BatchTrace) -> list[dict[str, Any]]:
    """One JSON record per episode of a chunk's trace."""
    dt = spec.scenario.run.control_dt
    duration = spec.scenario.run.duration
    out = []
    err = trace.error
    key = scenario_hash(spec.scenario)
    for b in range(len(eps)):
        d = int(trace.done[b])
        m = metrics_mod.aggregate(
            metrics_mod.per_joint(
                trace.t[:d], err[:d, b], trace.v[:d, b], trace.u[:d, b], trace.umax, duration
            )
        )
        diverged = trace.reason[b] is not None
        out.append(
            {
                "type": "episode",
                "scenario_hash": key,
                "seed": spec.seed,
                "episode": int(eps.index[b]),
                "controller": trace.controller,
                "params": eps.params(b),
                "status": trace.status[b],
                "t_diverged": d * dt if diverged else None,
                "reason": trace.reason[b],
                "metrics": m,
            }
        )
    return out


@dataclass
class Sweep:
    """A sweep whose results go to `out`: `start`, then `run` (or feed `add` from elsewhere).

    Ctrl-C or an error leave every finished chunk in the file.
    """

    spec: SweepSpec
    out: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    wall_s: dict[str, float] = field(default_factory=dict)
    arm_steps: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.log = AppendLog(self.out)
        self.header: dict[str, Any] = {
            "type": "header",
            "format": FORMAT,
            "scenario": self.spec.scenario.name,
            "scenario_hash": scenario_hash(self.spec.scenario),
            "seed": self.spec.seed,
            "n": self.spec.n,
            "duration": self.spec.scenario.run.duration,
            "controllers": list(self.spec.controllers),
            "chunk": self.spec.chunk,
            "models": None,
        }

    def start(self, *, resume: bool, force: bool, models_note: str | None) -> None:
        """Write a fresh file with the header, or with `resume` read and check the old one.

        Raises:
            OptionError: a fresh start would replace results (pass --resume or --force), or
                the resume file is missing, unreadable, or for another sweep.
        """
        self.header["models"] = models_note
        if not resume:
            if force:
                self.out.unlink(missing_ok=True)
            self.log.open(fresh=True)
            self.log.write_lines([json.dumps(self.header)])
            self.records = []
            return
        header, recs, good = read_results(self.out, self.spec.n * len(self.spec.controllers))
        self._check_header(header)
        check_records(recs, self.spec, self.out)
        # A line cut short by the interruption is dropped, so the appended lines follow
        # whole ones and the file ends up as an uninterrupted run's.
        self.log.truncate_to(good)
        self.log.open(fresh=False)
        self.records = recs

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
        for key, label in (("seed", "--seed"), ("n", "--n"), ("duration", "duration")):
            if old.get(key) != new[key]:
                raise OptionError(f"{where} {label} {old.get(key)}, not {new[key]}")
        if old.get("controllers") != new["controllers"]:
            raise OptionError(
                f"{where} controllers {_names(old.get('controllers'))}, "
                f"not {_names(new['controllers'])}"
            )
        if old.get("models") != new["models"]:
            raise OptionError(
                f"{where} the network laws on {old.get('models')!r}, now {new['models']!r}"
            )
        if old.get("chunk") != new["chunk"]:
            raise OptionError(
                f"{where} --chunk {old.get('chunk')}, not {new['chunk']}; resume with "
                f"--chunk {old.get('chunk')} so that each chunk reruns as it ran"
            )

    def units(self) -> list[tuple[int, str]]:
        """(chunk, controller) pairs with episodes still missing, in run order."""
        done = {(r["episode"], r["controller"]) for r in self.records}
        todo = []
        for j in range(self.spec.chunks):
            rows = self.spec.rows(j)
            for c in self.spec.controllers:
                if any((i, c) not in done for i in range(rows.start, rows.stop)):
                    todo.append((j, c))
        return todo

    def add(self, result: ChunkResult) -> list[dict[str, Any]]:
        """Append a finished chunk's missing records to the file and the sweep."""
        have = {r["episode"] for r in self.records if r["controller"] == result.controller}
        new = [r for r in result.records if r["episode"] not in have]
        # The file and the records in memory together: a Ctrl-C between the two would leave
        # a summary that misses lines the file has.
        with interrupts.held():
            self.log.write_lines(json.dumps(r) for r in new)
            self.records.extend(new)
        c = result.controller
        self.wall_s[c] = self.wall_s.get(c, 0.0) + result.wall_s
        self.arm_steps[c] = self.arm_steps.get(c, 0) + result.arm_steps
        return new

    def run(
        self,
        models: Models,
        *,
        threads: int = 0,
        on_chunk: Callable[[ChunkResult], None] | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        """Run every unit still missing, here, one chunk after the other."""
        try:
            for j, name in self.units():
                result = run_chunk(
                    self.spec, j, name, models=models, threads=threads, progress=progress
                )
                self.add(result)
                if on_chunk is not None:
                    on_chunk(result)
        finally:
            self.log.close()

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
        for c in self.spec.controllers:
            rows = sorted(
                (r for r in self.records if r["controller"] == c), key=lambda r: r["episode"]
            )
            # The one summary of episodes, without intervals (a bootstrap over up to
            # MAX_EPISODES episodes would cost more than the sweep), its n named
            # `episodes`, the name the sweep's table and JSON have always given it.
            s = stats_mod.summary(rows)
            per[c] = {"episodes": s.pop("n"), **s, "us_per_arm_step": self.us_per_arm_step(c)}
        return {
            "controllers": per,
            "n": self.spec.n,
            "seed": self.spec.seed,
            "scenario": self.spec.scenario.to_dict(),
            "scenario_hash": self.header["scenario_hash"],
            "duration": self.spec.scenario.run.duration,
            "complete": all(p["episodes"] == self.spec.n for p in per.values()),
            "models": self.header["models"],
            "draws": episodes_mod.DRAWS,
            "results": str(self.out),
            "us_per_arm_step": self.us_per_arm_step(),
        }


def _names(value: Any) -> str:
    """A header's list of names as the command line spells it; any other value (a header
    edited by hand: a number, null, a dict) as JSON, so that the refusal can say it."""
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return ",".join(value)
    return json.dumps(value)[:80]


def read_results(path: Path, records: int) -> tuple[dict[str, Any], list[dict[str, Any]], int]:
    """The header, the episode records and the byte length of the whole lines of a file.

    A last line without its newline (torn by an interruption) is left out. The file is
    refused unread past the size `records` records can have (`records.read_lines`).

    Raises:
        OptionError: the file is missing, not a regular file, too large, or is not a
            sweep's results.
    """
    what = "sweep results file"
    parsed, good = records_mod.read_lines(path, what, records)
    if not parsed or not isinstance(parsed[0], dict) or parsed[0].get("type") != "header":
        raise OptionError(f"--resume: {path} is not a {what} (no header line)")
    return parsed[0], parsed[1:], good


def record_schema(spec: SweepSpec) -> records_mod.Schema:
    """The schema of one episode record of this sweep (see `records`)."""
    duration = spec.scenario.run.duration
    return records_mod.Schema(
        "the episode record",
        {
            "type": records_mod.one_of(["episode"]),
            "scenario_hash": records_mod.text(),
            "seed": records_mod.integer(0, 2**63),
            "episode": records_mod.integer(0, spec.n),
            "controller": records_mod.one_of(spec.controllers),
            "params": records_mod.params_schema().as_check(),
            "status": records_mod.one_of(["ok", "diverged"]),
            "t_diverged": records_mod.number(0.0, duration * (1 + 1e-9), null=True),
            "reason": records_mod.text(null=True),
            "metrics": records_mod.metrics_schema(duration).as_check(),
        },
    )


def check_records(recs: list[Any], spec: SweepSpec, path: Path) -> None:
    """Every record of a resume file is an episode of this sweep, and none is there twice.

    Each record is checked against the schema (every number finite and in range),
    against what this sweep draws (its scenario hash, seed and episode parameters), and
    against what physics allows (`records.check_physics`).

    Raises:
        OptionError: naming the first line that is not.
    """
    schema = record_schema(spec)
    key = scenario_hash(spec.scenario)
    eps = spec.episodes() if recs else None
    limits = records_mod.Limits.of(spec.scenario)
    seen: set[tuple[int, str]] = set()
    for line, r in enumerate(recs, start=2):
        where = f"--resume: {path} line {line}"
        records_mod.check(r, schema, where)
        assert eps is not None
        i, c = r["episode"], r["controller"]
        if (i, c) in seen:
            raise OptionError(f"{where}: episode {i} of {c} is there twice")
        expected = {"scenario_hash": key, "seed": spec.seed, "params": eps.params(i)}
        records_mod.check_identity(r, expected, where)
        records_mod.check_physics(r, limits, where)
        seen.add((i, c))
