"""`arm-control compare`: the controller ladder on every scenario: tables, figures, a .rrd."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from arm_control.closed_loop import core as loop
from arm_control.errors import OptionError
from arm_control.experiments import ladder as experiments
from arm_control.experiments.ladder import LADDER, SCENARIOS, Models
from arm_control.outputs import report
from arm_control.scenario import spec as scenario


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="FILE", help="the base scenario (default: paper.toml)")
    p.add_argument(
        "--scenarios",
        default=",".join(SCENARIOS),
        metavar="A,B",
        help=f"which variants (default: all of {', '.join(SCENARIOS)})",
    )
    p.add_argument(
        "--controllers",
        default=",".join(LADDER),
        metavar="A,B",
        help=f"which controllers (default: {', '.join(LADDER)})",
    )
    p.add_argument("--weights", metavar="FILE", help="network weights (default: the shipped ones)")
    p.add_argument(
        "--force", action="store_true", help="accept weights of another arm, with a warning"
    )
    p.add_argument("--ablation", action="store_true", help="also run the ablation of the AFSMC")
    p.add_argument(
        "--json", metavar="FILE", help="write {scenarios: {name: {controller: metrics}}}"
    )
    p.add_argument(
        "--out-dir",
        metavar="DIR",
        default="runs/compare",
        help="figures, recording and report (default: runs/compare)",
    )
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration, s")
    p.add_argument("--seed", type=int, metavar="N", help="override [run] seed")
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def load_models(
    base: scenario.Scenario,
    weights: str | None,
    force: bool,
    controllers: list[str] | tuple[str, ...] = LADDER,
    ablation: bool = False,
) -> Models:
    """The trained network (weights, or the shipped file) and the untrained one.

    Only the networks that `controllers` (or the ablation) use are loaded; the others are
    None, so a ladder without networks runs on any arm.
    """
    from arm_control.experiments import factory as ctrl_mod
    from arm_control.identification import network

    trained = untrained = None
    if ablation or {"nnsmc", "afsmc"} & set(controllers):
        trained = ctrl_mod.network_estimator(base, weights, force)
    if ablation or "nnsmc_no_de" in controllers:
        untrained = network.untrained_estimator(base, seed=ctrl_mod.UNTRAINED_SEED)
    return Models(trained=trained, untrained=untrained)


def _split(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _progress(total: int, quiet: bool, desc: str):  # type: ignore[no-untyped-def]
    from tqdm import tqdm

    return tqdm(
        total=total, desc=desc, unit="run", disable=quiet or None, file=sys.stderr, leave=False
    )


def write_figures(runs: dict[str, dict[str, loop.Trace]], out: Path) -> list[Path]:
    """Figs. 5-8 for afsmc and 9-12 for nnsmc_no_de on nominal; one error overlay per scenario."""
    from arm_control.outputs import plots

    written = []
    nominal = runs.get("nominal", {})
    if "afsmc" in nominal:
        written.append(
            plots.plot_run(
                nominal["afsmc"],
                out / "fig05-08_afsmc_nominal.png",
                title="AFSMC (DE + v_FA), nominal: paper Figs. 5-8",
            )
        )
    if "nnsmc_no_de" in nominal:
        written.append(
            plots.plot_run(
                nominal["nnsmc_no_de"],
                out / "fig09-12_nnsmc_no_de_nominal.png",
                title="NNSMC without DE, nominal: paper Figs. 9-12",
            )
        )
    for sname, row in runs.items():
        written.append(
            plots.plot_error_overlay(
                list(row.values()),
                out / f"error_{sname}.png",
                title=f"Tracking error, {sname}\n{experiments.SCENARIO_NOTES[sname]}",
            )
        )
    return written


def compute(
    base: scenario.Scenario,
    models: Models,
    *,
    scenarios: list[str],
    controllers: list[str],
    ablation: bool = False,
    on_run: Any = None,
) -> tuple[dict[str, Any], dict[str, dict[str, loop.Trace]], bool]:
    """The comparison (and the ablation) as JSON, with the ladder's traces.

    Returns:
        (result, {scenario: {controller: trace}}, interrupted). On Ctrl-C the runs that
        finished are kept and `interrupted` is True.
    """
    runs: dict[str, dict[str, loop.Trace]] = {}
    abl: dict[str, dict[str, loop.Trace]] = {}
    interrupted = False
    try:
        experiments.compare(
            base, models, scenarios=scenarios, controllers=controllers, on_run=on_run, sink=runs
        )
        if ablation:
            experiments.ablation(base, models, scenarios=scenarios, on_run=on_run, sink=abl)
    except KeyboardInterrupt:
        interrupted = True
    table = experiments.metrics_table(runs)
    result: dict[str, Any] = {
        "base_scenario": base.to_dict(),
        "scenarios": table,
        "claims": report.claims(table, base.plant.umax, base.run.duration),
    }
    if abl:
        result["ablation"] = experiments.metrics_table(abl)
    if interrupted:
        result["interrupted"] = True
    return result, runs, interrupted


def run_compare(args: argparse.Namespace) -> tuple[dict[str, Any], list[Path], int]:
    """Everything `compare` does; returns (json, files written, exit code)."""
    from arm_control.cli.simulate import apply_overrides

    base = apply_overrides(scenario.load(args.scenario), args.duration, args.seed)
    scen = experiments.check_names(_split(args.scenarios), SCENARIOS, "scenario")
    ctrl = experiments.check_names(_split(args.controllers), LADDER, "controller")
    if not scen or not ctrl:
        raise OptionError("--scenarios and --controllers must each name at least one")
    models = load_models(base, args.weights, args.force, ctrl, args.ablation)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_runs = len(scen) * (len(ctrl) + (len(experiments.ABLATIONS) if args.ablation else 0))
    bar = _progress(n_runs, args.quiet, "compare")
    try:
        result, runs, interrupted = compute(
            base,
            models,
            scenarios=scen,
            controllers=ctrl,
            ablation=args.ablation,
            on_run=lambda s, c: bar.update(1),
        )
    finally:
        bar.close()
    # Whatever finished is written, also after Ctrl-C.
    written = [_write_json(result, Path(args.json) if args.json else out / "metrics.json")]
    written += write_figures(runs, out)
    if not args.no_rrd:
        from arm_control.outputs import recording

        # Each run becomes its own recording, named "<controller> on <scenario>".
        traces = [tr for row in runs.values() for tr in row.values()]
        if traces:
            written.append(recording.write_rrd(out / "compare.rrd", traces))
    written.append(
        write_report(result, out / "report.md", [p.name for p in written if p.suffix == ".png"])
    )
    return result, written, 130 if interrupted else 0


def _write_json(result: dict[str, Any], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    return path


def results_markdown(result: dict[str, Any]) -> str:
    """The results as markdown: the ladder, the claims and the ablation (the README's block)."""
    parts = ["Scenarios (each a variant of the base scenario, same seed):", ""]
    parts += [f"- `{n}`: {experiments.SCENARIO_NOTES[n]}" for n in result["scenarios"]]
    parts += ["", "#### The controller ladder", "", report.markdown_table(result["scenarios"]), ""]
    parts += ["#### The paper's claims and the project's targets", ""]
    parts += [report.claims_markdown(result["claims"]), ""]
    if "ablation" in result:
        parts += ["#### Ablation of the AFSMC", ""]
        parts += [f"- `{v}`: {what}" for v, (what, *_rest) in experiments.ABLATIONS.items()]
        parts += ["", report.markdown_table(result["ablation"], first="variant"), ""]
    return "\n".join(parts)


def write_report(result: dict[str, Any], path: Path, figures: list[str]) -> Path:
    """report.md: the tables, the claims and the figures."""
    parts = ["# arm-control comparison", "", "IAE in rad s; e = theta - theta_d.", ""]
    if result.get("interrupted"):
        parts += ["**Interrupted**: the tables hold the runs that finished.", ""]
    parts += [results_markdown(result), ""]
    if figures:
        parts += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    path.write_text("\n".join(parts))
    return path


def main(args: argparse.Namespace) -> int:
    result, written, code = run_compare(args)
    print(report.markdown_table(result["scenarios"]))
    if "ablation" in result:
        print()
        print(report.markdown_table(result["ablation"], first="variant"))
    print()
    print(report.claims_markdown(result["claims"]))
    print()
    for p in written:
        print(f"wrote {p}")
    return code
