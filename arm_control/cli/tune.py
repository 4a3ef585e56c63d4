"""`arm-control tune`: a law's gains measured for the arm, against each episode's own limit."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from arm_control import checks, files
from arm_control.cli import common
from arm_control.errors import OptionError


@dataclass(frozen=True)
class TuneCommand:
    scenario: str | None
    controller: str
    weights: str | None
    force_weights: bool
    families: tuple[str, ...]
    episodes: int
    held_out: int
    population: int | None
    generations: int | None
    seed: int
    held_out_seed: int | None
    grid_dt: float | None
    duration: float | None
    write: bool
    json: Path | None
    cache: str | None
    workers: int
    quiet: bool


def configure(p: argparse.ArgumentParser) -> None:
    from arm_control.experiments import tune

    p.add_argument(
        "--scenario",
        metavar="FILE",
        help="scenario TOML; the tuned gains are "
        "written into it (default: the shipped paper.toml, which is never written)",
    )
    p.add_argument("--controller", required=True, help=f"the law to tune: {', '.join(tune.TUNED)}")
    p.add_argument("--weights", metavar="FILE", help="the network file (afsmc, afsmc_plan)")
    p.add_argument("--force-weights", action="store_true", help="accept another arm's network")
    p.add_argument(
        "--families",
        default=",".join(tune.FAMILIES),
        help=f"the episode families, comma-separated (default: {','.join(tune.FAMILIES)})",
    )
    p.add_argument("--episodes", type=int, default=4, help="training episodes a family (default 4)")
    p.add_argument(
        "--held-out",
        type=int,
        default=8,
        help="held-out episodes a family, other draws (default 8)",
    )
    p.add_argument(
        "--population", type=int, help="DE's population (default 12; afsmc_plan's inner gains: 6)"
    )
    p.add_argument(
        "--generations",
        type=int,
        help="DE's generations (default 10; afsmc_plan: 0, the choice alone, and N > 0 then "
        "tunes its inner AFSMC's c, K and lambda_a by DE)",
    )
    p.add_argument("--seed", type=int, default=0, help="the training draws' and DE's seed")
    p.add_argument("--held-out-seed", type=int, help="the held-out draws' seed (default seed+1)")
    p.add_argument("--grid-dt", type=float, metavar="S", help="the limits' grid, s")
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--no-write", action="store_true", help="print the gains, write no TOML")
    p.add_argument("--json", metavar="FILE", help="the result as JSON (.json; - for stdout)")
    common.add_cache_options(p, "solved limits")
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        help="processes for the limits and afsmc_plan's runs (0: cores)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _shown(v: object) -> str:
    """A tuned value as the summary prints it: per-joint numbers to 4 digits, a setting as is."""
    if isinstance(v, (tuple, list)):
        return ", ".join(f"{x:.4g}" for x in v)
    return str(v).lower() if isinstance(v, bool) else str(v)


def run(cmd: TuneCommand) -> int:
    import os
    import sys

    from arm_control.experiments import tune
    from arm_control.experiments.factory import Models
    from arm_control.optimal import solves

    files.check([common.json_output("--json", str(cmd.json) if cmd.json else None)])
    checks.integer(cmd.workers, "--workers", minimum=0, error=OptionError)
    sc = common.load_scenario(cmd.scenario, cmd.duration)
    opts = tune.TuneOptions(
        controller=cmd.controller,
        families=cmd.families,
        episodes=cmd.episodes,
        held_out=cmd.held_out,
        population=cmd.population,
        generations=cmd.generations,
        seed=cmd.seed,
        held_out_seed=cmd.seed + 1 if cmd.held_out_seed is None else cmd.held_out_seed,
        grid_dt=cmd.grid_dt,
    )
    if cmd.write and cmd.scenario is None:
        raise OptionError(
            "tune writes the gains into --scenario FILE; the shipped scenario is never "
            "written (pass --scenario, or --no-write to print them only)"
        )
    if cmd.write and cmd.duration is not None:
        raise OptionError(
            "--duration tunes on shorter runs than the scenario's; pass --no-write with it, "
            "so that the file is not given gains measured on other runs"
        )
    uses_network = cmd.controller in ("afsmc", "afsmc_plan")
    models = Models.load(
        sc, [cmd.controller], weights=cmd.weights if uses_network else None, force=cmd.force_weights
    )
    if cmd.weights and not uses_network:
        print(
            f"arm-control tune: warning: --weights is unused by {cmd.controller}", file=sys.stderr
        )
    print(common.header(sc))
    workers = cmd.workers or (os.cpu_count() or 1)
    bar = None if cmd.quiet or not common.on_terminal() else sys.stderr
    result = tune.tune(sc, opts, models, cache=solves.Cache(cmd.cache), workers=workers, output=bar)
    print(f"tune {cmd.controller}: sum IAE / sum own limit over {', '.join(opts.families)}")
    print(
        f"  training, {opts.episodes} a family (seed {opts.seed}): "
        f"{result.train_before.shown()} before, {result.train_after.shown()} after"
    )
    print(
        f"  held-out, {opts.held_out} a family (seed {opts.held_out_seed}): "
        f"{result.held_out_before.shown()} before, {result.held_out_after.shown()} after"
    )
    for choice, score in result.choices:
        shown = ", ".join(f"{k} {_shown(v)}" for k, v in choice.items())
        print(f"  tried {shown}: {score.shown()}")
    for k in result.after:
        print(f"  {k}: {_shown(result.before[k])} -> {_shown(result.after[k])}")
    if result.choices:
        print(f"  {result.status}; {result.evaluations} family runs, {result.wall_s:.1f} s")
    else:
        print(
            f"  DE {opts.population} x {result.generations} generations ({result.status}), "
            f"{result.evaluations} batched runs, {result.wall_s:.1f} s"
        )
    if cmd.json:
        common.write_json(cmd.json, {"scenario": sc.to_dict(), **result.to_dict()})
        print(f"wrote {cmd.json}")
    if cmd.write and cmd.scenario is not None:
        tune.write_gains(Path(cmd.scenario), result)
        print(f"wrote the tuned gains into {cmd.scenario}")
    return 0


def main(args: argparse.Namespace) -> int:
    families = tuple(x.strip() for x in args.families.split(",") if x.strip())
    return run(
        TuneCommand(
            scenario=args.scenario,
            controller=args.controller,
            weights=args.weights,
            force_weights=args.force_weights,
            families=families,
            episodes=args.episodes,
            held_out=args.held_out,
            population=args.population,
            generations=args.generations,
            seed=args.seed,
            held_out_seed=args.held_out_seed,
            grid_dt=args.grid_dt,
            duration=args.duration,
            write=not args.no_write,
            json=common.path_or_none(args.json),
            cache=common.cache_of(args),
            workers=args.workers,
            quiet=args.quiet,
        )
    )
