"""The comparison: the ladder on every scenario, its physical limit, statistics, and claims.

One comparison runs, on every scenario variant of the base scenario:

1. the single-seed ladder (every controller once, with the base seed): the paper's
   figures, and `iae_over_bound` per controller;
2. the physical limit (`optimal.bound`), unless switched off;
3. with `episodes` > 0, the statistics: every controller, the MPC included, on the same N
   episodes of the scenario's family (`experiments.episodes.FAMILIES`), each episode's own
   physical limit (unless the bound is switched off), with bootstrap CIs, the ratio of
   every controller's IAE to the episodes' own bounds, and paired ratios for the claims.
   The MPC's episodes and the bounds are solved on `workers` processes and cached by
   content (`optimal.solves`);
4. with `no_de_seeds` > 0, the three readings of "DE deactivated" on the base scenario;
5. the claims, judged on all of the above (`experiments.claims`);
6. optionally the ablation of the AFSMC (single seed).

A Ctrl-C stops everything at once: what finished is returned, marked interrupted, and no
claim is judged on a run that did not finish.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm_control import checks, jsontext, sizes
from arm_control.errors import ArmControlError, ModelError, OptionError
from arm_control.experiments import claims as claims_mod
from arm_control.experiments import episodes as episodes_mod
from arm_control.experiments import factory, ladder
from arm_control.experiments import records as records_mod
from arm_control.experiments import statistics as stats_mod
from arm_control.experiments.factory import ABLATIONS, COMPARED, Models
from arm_control.experiments.ladder import SCENARIOS, Runs
from arm_control.files import AppendLog
from arm_control.scenario.spec import Scenario

#: The claims' paired comparisons: (scenario, a, b) means mean IAE a / mean IAE b; the MPC
#: against the AFSMC is paired on every scenario (MPC_PAIRS).
PAIRS = (
    ("nominal", "afsmc", "oracle"),
    ("nominal", "afsmc", "nnsmc_no_de"),
    ("nominal", "afsmc", "pd"),
    ("disturbance", "afsmc", "nnsmc"),
    ("mismatch", "afsmc", "nnsmc"),
    ("payload", "afsmc", "nnsmc"),
    ("noise", "afsmc", "nnsmc"),
    ("disturbance", "afsmc", "oracle"),
    ("noise", "afsmc", "oracle"),
)
MPC_PAIR = ("mpc", "afsmc")
#: The AFSMC against the model-free baseline it must beat, paired on every scenario.
PD_PAIR = ("afsmc", "pd")
#: The plan-then-track law against the two it combines, paired on every scenario.
PLAN_PAIRS = (("afsmc_plan", "afsmc"), ("afsmc_plan", "mpc"))
#: The most episodes per controller and scenario: their records must fit in memory.
MAX_EPISODES = 10_000_000


#: Bytes of one pool worker before it solves: measured 82 MiB of a process with the
#: solvers (casadi, mujoco, the bounds and the MPC) imported.
WORKER_BYTES = 96 << 20


@dataclass(frozen=True)
class CompareOptions:
    """What to compare.

    Attributes:
        scenarios: scenario variants (names of `ladder.SCENARIOS`).
        controllers: ladder laws.
        ablation: also run the ablation of the AFSMC (single seed).
        bound: solve each scenario's physical limit.
        grid_dt: the bound's control grid, s (None: its default).
        episodes: N episodes per controller (the MPC included) and scenario; 0 for none.
        no_de_seeds: seeds of each reading of "DE deactivated"; 0 to skip.
        adam_steps: Adam's steps in the `adam` reading.
        threads: the batches' threads, 0 for all cores.
        workers: processes for the MPC's episodes and the episodes' bounds, 0 for one per
            core.
        cache: the folder of the content-keyed cache of solves (None: no cache).
        cache_optional: the cache is the default one, not named by the user: a write that
            fails drops it with one warning instead of stopping the run.
        ray: solve the MPC's episodes and the bounds as Ray tasks at this address ("local",
            "auto", "ray://host:port" or "host:port"; `experiments.distributed`), or None.
    """

    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    controllers: tuple[str, ...] = COMPARED
    ablation: bool = False
    bound: bool = True
    grid_dt: float | None = None
    episodes: int = 0
    no_de_seeds: int = 0
    adam_steps: int = 2000
    threads: int = 0
    workers: int = 0
    cache: str | None = None
    cache_optional: bool = False
    ray: str | None = None

    def __post_init__(self) -> None:
        factory.check_names(self.scenarios, tuple(SCENARIOS), "scenario")
        factory.check_names(self.controllers, factory.CONTROLLERS, "controller")
        for name, most in (("episodes", MAX_EPISODES), ("no_de_seeds", 100_000), ("threads", 4096),
                           ("workers", 256)):  # fmt: skip
            v = getattr(self, name)
            flag = f"--{name.replace('_', '-')}"
            checks.integer(v, flag, minimum=0, error=OptionError)
            if v > most:
                raise OptionError(f"{flag} {v} is more than the {most} this command can hold")
        if self.episodes:
            runs = self.episodes * len(self.controllers)
            sizes.refuse_past(
                f"{runs} episode runs (summed over the controllers) on each of "
                f"{len(self.scenarios)} scenarios",
                records_mod.RECORD_BYTES * runs * len(self.scenarios),
                "use fewer --episodes",
            )
        if self.workers:
            # Each worker is a process of its own, its solvers imported before it solves.
            sizes.refuse_past(
                f"--workers {self.workers} processes",
                WORKER_BYTES * self.workers,
                "use fewer --workers (0: one per core)",
            )
        checks.integer(self.adam_steps, "--adam-steps", minimum=1, error=OptionError)

    @property
    def n_workers(self) -> int:
        """The processes of the pool: `workers`, or one per core."""
        from arm_control.closed_loop.engines import local_cpus

        return self.workers or local_cpus()

    def work(self) -> int:
        """Units of work, for a progress bar: runs, bounds and episodes."""
        per = len(self.controllers) + (len(ABLATIONS) if self.ablation else 0)
        units = len(self.scenarios) * per + (len(self.scenarios) if self.bound else 0)
        if self.episodes:
            per_scenario = len(self.controllers) + (1 if self.bound else 0)
            units += len(self.scenarios) * per_scenario * self.episodes
        return units + 3 * self.no_de_seeds


@dataclass
class Comparison:
    """What a comparison produced: the JSON result and the traces behind it."""

    result: dict[str, Any]
    runs: Runs
    ablation: Runs = field(default_factory=dict)
    records: dict[str, dict[str, list[dict[str, Any]]]] = field(default_factory=dict)
    bounds: dict[str, Any] = field(default_factory=dict)
    own_bounds: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    interrupted: bool = False


class Checkpoint:
    """The episode records of a comparison, appended as each chunk finishes: a resume reads
    them back, so an interrupted statistics run continues where it stopped and gives the
    records an uninterrupted one gives (a chunk is a pure function of its draws).

    The file is JSON lines (format 3): a header with what decides the records (the base
    scenario's hash, the seed, the episodes, the scenarios and controllers, the models,
    whether own bounds are solved and their grid), then one line per record. Each kind of
    record (its "type") declares a schema in `schema` and what identifies a record of that
    kind in `identity`; on resume every line is checked against both, so a record of
    another run, a number out of range or a NaN is refused naming its line:

    - {"type": "episode", "scenario", "controller", "episode", "status", "metrics",
      "scenario_hash", "seed", "params"}: one controller's record of one episode;
    - {"type": "bound", "scenario", "episode", "key", "status", "message", "iae", "t_reach",
      "t_settle", "t_leave", "iterations", "solve_s", "cpu_s"}: one episode's own bound
      (`bound.bound_summary`; iae and the times null where they do not exist).
    """

    FORMAT = 3  # 2: records carry their scenario's hash, seed and draws; 3: own bounds
    BOUND_FIELDS = ("key", "status", "message", "iae", "t_reach", "t_settle", "t_leave",
                    "iterations", "solve_s", "cpu_s")  # fmt: skip

    def __init__(self, path: str | Path, base: Scenario, options: CompareOptions, note: str | None):
        self.path = Path(path)
        self.base, self.options = base, options
        d = base.to_dict()
        d.pop("path", None)
        d["plant"].pop("model_path", None)
        key = json.dumps(d, sort_keys=True, default=str)
        self.header = {
            "type": "header",
            "format": self.FORMAT,
            "scenario_hash": hashlib.sha256(key.encode()).hexdigest()[:16],
            "seed": base.run.seed,
            "episodes": options.episodes,
            "scenarios": list(options.scenarios),
            "controllers": list(options.controllers),
            "models": note,
            "bound": options.bound,
            "grid_dt": options.grid_dt,
        }
        self.log = AppendLog(self.path)
        self.have: dict[tuple[str, str], dict[int, dict[str, Any]]] = {}
        self.bounds: dict[str, dict[int, dict[str, Any]]] = {}
        self._variants: dict[str, tuple[str, episodes_mod.Episodes]] = {}
        self._limits: dict[str, records_mod.Limits] = {}

    # What each kind of record holds: its schema, and how a record of it is kept.
    KINDS = ("episode", "bound")

    def most(self) -> int:
        """The most records this comparison writes: every controller's episodes and each
        episode's own bound, on every scenario."""
        per = sum(self.episodes_of(c) for c in self.options.controllers)
        bounds = self.options.episodes if self.options.bound else 0
        return (per + bounds) * len(self.options.scenarios)

    def episodes_of(self, controller: str) -> int:
        """How many episodes `controller` runs per scenario."""
        return self.options.episodes

    def schema(self, kind: str) -> records_mod.Schema:
        """The schema of a record of `kind`."""
        duration = self.base.run.duration
        if kind == "episode":
            most = max(self.episodes_of(c) for c in self.options.controllers)
            return records_mod.Schema(
                "the episode record",
                {
                    "type": records_mod.one_of(["episode"]),
                    "scenario": records_mod.one_of(self.options.scenarios),
                    "controller": records_mod.one_of(self.options.controllers),
                    "episode": records_mod.integer(0, most),
                    "scenario_hash": records_mod.text(),
                    "seed": records_mod.integer(0, 2**63),
                    "params": records_mod.params_schema().as_check(),
                    # "failed": the MPC's or afsmc_plan's episode with solves that failed.
                    "status": records_mod.one_of(["ok", "diverged", "failed"]),
                    "metrics": records_mod.metrics_schema(duration).as_check(),
                },
            )
        if kind == "bound":
            return records_mod.Schema(
                "the bound record",
                {
                    "type": records_mod.one_of(["bound"]),
                    "scenario": records_mod.one_of(self.options.scenarios),
                    # integer(lo, hi) is [lo, hi): every one of the N episodes has a bound.
                    "episode": records_mod.integer(0, self.options.episodes),
                    **records_mod.bound_schema(duration).fields,
                },
            )
        raise KeyError(kind)

    def _variant(self, s: str) -> tuple[str, episodes_mod.Episodes]:
        """Scenario s's content hash and the episodes this comparison draws on it."""
        if s not in self._variants:
            sc = ladder.variant(self.base, s)
            n = max(self.options.episodes, 1)
            self._variants[s] = (
                records_mod.scenario_hash(sc),
                stats_mod.draw(sc, n, self.base.run.seed),
            )
        return self._variants[s]

    def limits(self, s: str) -> records_mod.Limits:
        """What physics allows in the records of scenario s (its own umax and reference)."""
        if s not in self._limits:
            self._limits[s] = records_mod.Limits.of(ladder.variant(self.base, s))
        return self._limits[s]

    def identity(self, s: str, i: int) -> dict[str, Any]:
        """What identifies episode i of scenario s in this comparison."""
        key, eps = self._variant(s)
        return {"scenario_hash": key, "seed": self.base.run.seed, "params": eps.params(i)}

    def start(self, *, resume: bool) -> None:
        """A fresh checkpoint, or with `resume` the old one read back and checked.

        Raises:
            OptionError: the file is missing, unreadable, of another comparison, or a
                record in it is not one this comparison would write (naming its line).
        """
        if not resume:
            self.path.unlink(missing_ok=True)
            self.log.open(fresh=True)
            self.log.write_lines([jsontext.dumps(self.header)])
            return
        good = self.read("--resume")
        self.log.truncate_to(good)
        self.log.open(fresh=False)

    def read(self, what: str) -> int:
        """Read the file's records into `have` and `bounds`, every line checked (`start`);
        `what` starts each message ("--resume"). Returns the byte length of its whole lines.

        Raises:
            OptionError: as `start`.
        """
        lines, good = records_mod.read_lines(
            self.path, "comparison checkpoint", self.most(), prefix=what
        )
        if not lines or lines[0] != self.header:
            raise OptionError(
                f"{what}: {self.path} was written for another comparison (scenario, seed, "
                "episodes, scenarios, controllers or network differ)"
            )
        for number, line in enumerate(lines[1:], start=2):
            where = f"{what}: {self.path} line {number}"
            kind = line.get("type") if isinstance(line, dict) else None
            if kind not in self.KINDS:
                raise OptionError(f"{where}: a record of unknown type {kind!r}")
            records_mod.check(line, self.schema(kind), where)
            limits = self.limits(line["scenario"])
            if kind == "bound":
                records_mod.check_bound(line, limits, where)
                b = {k: line[k] for k in self.BOUND_FIELDS}
                b["episode"] = line["episode"]
                by_s = self.bounds.setdefault(line["scenario"], {})
                if b["episode"] in by_s:
                    raise OptionError(
                        f"{where}: the bound of episode {b['episode']} is there twice"
                    )
                by_s[b["episode"]] = b
                continue
            s, c, i = line["scenario"], line["controller"], line["episode"]
            if i >= self.episodes_of(c):
                raise OptionError(
                    f"{where}: episode {i} of {c}, which runs {self.episodes_of(c)} episodes"
                )
            records_mod.check_identity(line, self.identity(s, i), where)
            records_mod.check_physics(line, limits, where)
            if i in self.have.get((s, c), {}):
                raise OptionError(f"{where}: episode {i} of {c} on {s} is there twice")
            rec = {"episode": i, "status": line["status"], "metrics": line["metrics"]}
            self.have.setdefault((s, c), {})[i] = rec
        return good

    def complete(self) -> tuple[dict[str, dict[str, list[Any]]], dict[str, list[Any]]]:
        """The records read, as a finished comparison holds them: {scenario: {controller:
        records in episode order}} and {scenario: own bounds in episode order}.

        Raises:
            OptionError: a record is missing.
        """
        n = self.options.episodes
        records: dict[str, dict[str, list[Any]]] = {}
        bounds: dict[str, list[Any]] = {}
        for s in self.options.scenarios:
            for c in self.options.controllers:
                have = self.have.get((s, c), {})
                missing = [i for i in range(n) if i not in have]
                if missing:
                    raise OptionError(f"{self.path}: {c} on {s} lacks episode(s) {missing}")
                records.setdefault(s, {})[c] = [have[i] for i in range(n)]
            if self.options.bound:
                have = self.bounds.get(s, {})
                missing = [i for i in range(n) if i not in have]
                if missing:
                    raise OptionError(f"{self.path}: {s} lacks the own bound of {missing}")
                bounds[s] = [have[i] for i in range(n)]
        return records, bounds

    def save(self, s: str, c: str, records: list[dict[str, Any]]) -> None:
        self.log.write_lines(
            jsontext.dumps(
                {
                    "type": "episode",
                    "scenario": s,
                    "controller": c,
                    **r,
                    **self.identity(s, r["episode"]),
                }  # fmt: skip
            )
            for r in records
        )

    def save_bound(self, s: str, episode: int, summary: dict[str, Any]) -> None:
        line = {"type": "bound", "scenario": s, "episode": episode}
        line.update({k: summary.get(k) for k in self.BOUND_FIELDS})
        self.log.write_lines([jsontext.dumps(line)])

    def close(self) -> None:
        self.log.close()


def _run_torques(sc: Scenario, runs: dict[str, Any], grid_dt: float | None) -> dict[str, Any]:
    """Each finished run's applied torques on the limit's grid (`bound_n.grid_torques`)."""
    from arm_control.optimal import bound_n

    grid = bound_n.grid_of(sc, grid_dt)
    hold, intervals = round(grid / sc.run.control_dt), round(sc.run.duration / grid)
    out = {}
    for name, trace in runs.items():
        u = None if trace.status != "ok" else bound_n.grid_torques(trace.u, hold, intervals)
        if u is not None:
            out[name] = u
    return out


def check_limit_models(base: Scenario, hint: str = "set bound=False") -> None:
    """Refuse now, before any controller runs, an arm of n hinges whose limit cannot be
    transcribed (friction loss, springs, tendons, contacts...): the limit would refuse it
    only after every run of the comparison, minutes later.

    Args:
        hint: how to go on without the limit, in the caller's words (`pass --no-bound`).

    Raises:
        ModelError: naming what the limit does not model, and `hint`.
    """
    if base.arm.n_joints == 1:
        return
    from arm_control.plant import rigid_body
    from arm_control.plant.mujoco_arm import MujocoArm
    from arm_control.scenario.arm import make_plant

    plant = make_plant(base)
    assert isinstance(plant, MujocoArm)  # n > 1 hinges: MuJoCo only
    try:
        rigid_body.hinge_tree(plant.model)
    except ModelError as exc:
        raise ModelError(f"{exc}; the limit needs it gone, or {hint}") from None


def compare(
    base: Scenario,
    models: Models,
    options: CompareOptions,
    *,
    progress: Callable[[int], None] | None = None,
    checkpoint: Checkpoint | None = None,
) -> Comparison:
    """Everything of the module docstring, in that order; see `CompareOptions`.

    With a `checkpoint`, the episode records are saved as chunks finish, and those it
    already holds (a resume) are not run again.
    """
    if options.bound:
        check_limit_models(base)
    tick = progress or (lambda k: None)
    cmp = Comparison(result={}, runs={})
    seed = base.run.seed
    no_de = None
    stop_ray: Callable[[], None] | None = None
    try:
        ladder.run_grid(
            base, options.scenarios, options.controllers, models,
            on_run=lambda s, c: tick(1), sink=cmp.runs,
        )  # fmt: skip
        from arm_control.optimal import solves

        cache = solves.Cache(options.cache, optional=options.cache_optional)
        if options.bound:
            from arm_control.optimal.bound import bound_of

            tasks = []
            for s in options.scenarios:
                sc = ladder.variant(base, s)
                # Each controller's run is a start of the limit (the limit is then at most
                # the best one's IAE on the limit's grid); the starts `bound` solved (the
                # reference, bang-bang) are read back from the cache, not solved again.
                starts = _run_torques(sc, cmp.runs.get(s, {}), options.grid_dt)
                tasks.append((sc, options.grid_dt, starts, solves.worker_cache(cache)))
            solved: dict[int, Any] = {}

            def bound_done(j: int, b: Any) -> None:
                solved[j] = b
                tick(1)

            # The scenarios' limits side by side, each in a worker that a signal kills at
            # once, in any phase of the solve; kept in the scenarios' order.
            try:
                solves.run_tasks(bound_of, tasks, workers=options.n_workers,
                                 on_result=bound_done, isolate=True)  # fmt: skip
            finally:
                for j, s in enumerate(options.scenarios):
                    if j in solved:
                        cmp.bounds[s] = solved[j]
        if options.episodes:
            n, workers = options.episodes, options.n_workers
            on_ray = options.ray is not None
            if on_ray:
                from arm_control.experiments import distributed

                ray_mod = distributed.check(str(options.ray))
                if not ray_mod.is_initialized():
                    distributed.connect(str(options.ray))
                    stop_ray = ray_mod.shutdown
            for s in options.scenarios:
                sc = ladder.variant(base, s)
                cmp.records[s] = {}
                # episode -> controller -> its torques on the limit's grid: starts of
                # each episode's own limit.
                torques: dict[int, dict[str, Any]] = {}
                for c in options.controllers:
                    got: dict[int, Any] = {}
                    have = None if checkpoint is None else checkpoint.have.get((s, c))
                    save = None
                    if checkpoint is not None:
                        save = lambda recs, s=s, c=c: checkpoint.save(s, c, recs)  # noqa: E731
                    cmp.records[s][c] = stats_mod.episode_records(
                        sc, c, models, n, seed, threads=options.threads, progress=tick,
                        have=have, on_records=save, workers=workers, cache=cache, ray=on_ray,
                        torques=got, grid_dt=options.grid_dt,
                    )  # fmt: skip
                    for i, u in got.items():
                        torques.setdefault(i, {})[c] = u
                if options.bound:
                    on_bound = None
                    if checkpoint is not None:
                        on_bound = lambda i, b, s=s: checkpoint.save_bound(s, i, b)  # noqa: E731
                    cmp.own_bounds[s] = stats_mod.own_bounds(
                        sc, n, seed, grid_dt=options.grid_dt, workers=workers, cache=cache,
                        have=None if checkpoint is None else checkpoint.bounds.get(s),
                        on_bound=on_bound, progress=tick, ray=on_ray, torques=torques,
                    )  # fmt: skip
        if options.no_de_seeds:
            from arm_control.experiments import no_de as no_de_mod

            # "Tracks until the saturation phase": until the limit itself leaves the band.
            nominal_bound = cmp.bounds.get("nominal")
            until = None
            if nominal_bound is not None and nominal_bound.result.status == "ok":
                until = nominal_bound.to_dict()["t_leave"]
            no_de = no_de_mod.run(
                base, options.no_de_seeds, adam_steps=options.adam_steps, progress=tick,
                until=until,
            )  # fmt: skip
        if options.ablation:
            ladder.run_grid(
                base, options.scenarios, tuple(ABLATIONS), models,
                on_run=lambda s, c: tick(1), sink=cmp.ablation,
            )  # fmt: skip
    except KeyboardInterrupt:
        # A run cut short is kept as "interrupted"; an interrupt between runs leaves the
        # finished ones. Either way nothing more starts and nothing unfinished is judged.
        cmp.interrupted = True
    finally:
        from arm_control.optimal import solves

        solves.shutdown()
        if stop_ray is not None:
            stop_ray()
    cmp.result = result_of(base, models, options, cmp, no_de)
    return cmp


def _umax(sc: Scenario) -> Any:
    """The saturation at the joint, N m: a number for one hinge, a list of n for n."""
    return sc.umax if sc.arm.n_joints == 1 else sc.arm.umax_per_joint.tolist()


#: The keys of a comparison's JSON that `statistics_of` computes from its records alone.
FROM_RECORDS = ("episode_distributions", "statistics", "own_bounds", "paired")


def statistics_of(
    records: dict[str, dict[str, list[Any]]],
    own_bounds: dict[str, list[Any]],
    complete: dict[str, bool],
    options: CompareOptions,
    seed: int,
) -> dict[str, Any]:
    """What the per-episode records give, under FROM_RECORDS' keys: each family's draws,
    each controller's statistics (against the own bounds), the bounds' times and the
    paired ratios, of the scenarios whose records are `complete`."""
    out: dict[str, Any] = {
        "episode_distributions": {
            s: episodes_mod.distribution(episodes_mod.family_of(s)) for s in records
        },
        "statistics": {},
    }
    for s, by_law in records.items():
        if not complete[s]:
            continue
        own = own_bounds.get(s)
        out["statistics"][s] = {}
        for c, recs in by_law.items():
            summ = stats_mod.summary(recs, seed=seed)
            if own is not None:
                summ["own_bound"] = stats_mod.own_bound_summary(recs, own, seed=seed)
            out["statistics"][s][c] = summ
    out["own_bounds"] = {
        s: stats_mod.bound_times(own) for s, own in own_bounds.items() if complete[s]
    }
    out["paired"] = {}
    pairs = list(PAIRS) + [(s, *MPC_PAIR) for s in options.scenarios]
    pairs += [(s, a, b) for s in options.scenarios for a, b in PLAN_PAIRS]
    pairs += [(s, *PD_PAIR) for s in options.scenarios if (s, *PD_PAIR) not in PAIRS]
    for s, a, b in pairs:
        recs_of = records.get(s, {})
        if a in recs_of and b in recs_of and complete.get(s):
            out["paired"].setdefault(s, {})[f"{a}/{b}"] = stats_mod.paired(
                recs_of[a], recs_of[b], seed=seed
            )
    return out


def from_records(result: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """FROM_RECORDS' entries of the comparison `result` (its JSON, read back) recomputed
    from its per-episode records at `path` (the run's episodes.jsonl, or a gzip of it),
    every record checked as a resume checks it: its schema, its physics, and its draws
    against the seed's.

    Raises:
        OptionError: the records are unreadable, of another comparison or incomplete.
    """
    import gzip
    import tempfile

    from arm_control.scenario.spec import from_record

    base = from_record(result["base_scenario"], name=str(path))
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(path)
        if plain.suffix == ".gz":
            plain = Path(tmp) / "episodes.jsonl"
            try:
                plain.write_bytes(gzip.decompress(Path(path).read_bytes()))
            except (OSError, EOFError, gzip.BadGzipFile) as exc:
                raise OptionError(f"{path}: cannot be read as gzip ({exc})") from None
        # The run's options as its header gives them; the header must then be the one this
        # JSON's scenario, seed and network give (`Checkpoint.read`).
        try:
            with open(plain, "rb") as f:
                h = json.loads(f.readline(records_mod.MAX_LINE_BYTES))
        except (OSError, ValueError) as exc:
            raise OptionError(f"{path}: its first line cannot be read ({exc})") from None
        try:
            options = CompareOptions(
                scenarios=tuple(h["scenarios"]), controllers=tuple(h["controllers"]),
                episodes=h["episodes"], bound=h["bound"], grid_dt=h["grid_dt"],
            )  # fmt: skip
        except (KeyError, TypeError, ArmControlError):
            raise OptionError(f"{path}: line 1 is not a comparison's header") from None
        cp = Checkpoint(plain, base, options, result["models"])
        cp.read(str(path))
        records, bounds = cp.complete()
    complete = dict.fromkeys(records, True)
    return statistics_of(records, bounds, complete, options, base.run.seed)


def result_of(
    base: Scenario,
    models: Models,
    options: CompareOptions,
    cmp: Comparison,
    no_de: dict[str, Any] | None,
) -> dict[str, Any]:
    """The comparison as JSON: tables, bounds, statistics, paired ratios and claims."""
    table = ladder.metrics_table(cmp.runs)
    bounds = {s: b.to_dict() for s, b in cmp.bounds.items()}
    for s, row in table.items():
        b = bounds.get(s)
        for m in row.values():
            ok = b is not None and b["status"] == "ok" and m.get("iae") is not None
            ratio = m["iae"] / b["iae"] if b is not None and ok and m["status"] == "ok" else None
            m["iae_over_bound"] = ratio
    seed = base.run.seed
    result: dict[str, Any] = {
        "base_scenario": base.to_dict(),
        "models": models.note,
        # Why the network is not its search's result (an interrupted identification).
        "models_partial": models.partial,
        "settings": {
            "episodes": options.episodes,
            "no_de_seeds": options.no_de_seeds,
            "seed": seed,
            "bootstrap_resamples": stats_mod.RESAMPLES,
        },
        "umax": {s: _umax(ladder.variant(base, s)) for s in table},
        "controllers": list(options.controllers),
        "scenarios": table,
        "bound": bounds,
        "interrupted": cmp.interrupted,
    }
    complete = {
        s: len(row) == len(options.controllers) and all(len(v) for v in row.values())
        and (not options.bound or len(cmp.own_bounds.get(s, ())) == options.episodes)
        for s, row in cmp.records.items()
    }  # fmt: skip
    if cmp.records:
        result.update(statistics_of(cmp.records, cmp.own_bounds, complete, options, seed))
    if no_de is not None:
        result["no_de"] = {r: {k: v for k, v in d.items() if k != "runs"} | {"runs": d["runs"]}
                           for r, d in no_de.items()}  # fmt: skip
    judged = claims_mod.claims(result, cmp.records or None, no_de)
    result["claims"] = judged["claims"]
    result["checks"] = judged["checks"]
    result["not_judged"] = judged["not_judged"]
    if cmp.ablation:
        result["ablation"] = ladder.metrics_table(cmp.ablation)
    return result
