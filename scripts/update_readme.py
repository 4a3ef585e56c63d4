"""Regenerate the results blocks of the README and the docs, and their figures.

    .venv/bin/python scripts/update_readme.py            # run the comparison (see below)
    .venv/bin/python scripts/update_readme.py --plan N   # run afsmc_plan's comparison
    .venv/bin/python scripts/update_readme.py --from-json # re-render from docs/results/

The comparison is `arm-control compare --ablation --episodes 100 --no-de-seeds 20` on the
default scenario: every controller compare runs by default, the MPC included, on the same
100 episodes per scenario, each against its own physical limit. afsmc_plan, which compare
runs only when named, has its own comparison (`--plan N`: `compare --controllers
afsmc,mpc,afsmc_plan --episodes N`, the same episodes, seeds and bounds, so that
its afsmc and mpc rows are the first N of the full one's), kept in
docs/results/plan_compare.json and rendered between the `plan:begin` and `plan:end`
markers of "Plan, then track". The bounds and the MPC's and afsmc_plan's episodes are
solved on every core and kept in the solve cache (`optimal.solves`), so a rerun
solves nothing twice. Its JSON is kept in
docs/results/compare.json, the block between the `results:begin` and `results:end` markers
(in docs/results.md) and the README's "At a glance" are rendered from it, and its figures
are copied to docs/figures/. Each block lives in the one page of README.md and docs/*.md
that holds its markers. tests/test_experiments.py checks that every block is the rendering
of its JSON, and that the JSON's numbers are what the code computes today.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path
from typing import Any

from arm_control.experiments.factory import CONTROLLERS

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
FIGURES = ROOT / "docs" / "figures"
RESULTS = ROOT / "docs" / "results" / "compare.json"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
#: The "At a glance" bullets on the comparison, rendered from the same JSON.
GLANCE = ("<!-- glance:begin -->", "<!-- glance:end -->")
#: The afsmc_plan block of "Plan, then track", rendered from afsmc_plan's comparison.
PLAN = ("<!-- plan:begin -->", "<!-- plan:end -->")
PLAN_RESULTS = ROOT / "docs" / "results" / "plan_compare.json"
#: afsmc_plan's comparison: it and the two laws it combines.
PLAN_CONTROLLERS = ("afsmc", "mpc", "afsmc_plan")
#: The n-hinge arms' comparisons (`--two-link N`, `--seven-link N`), each rendered in "Arms
#: with n hinges": its markers, its JSON, its scenario and the run's duration (None: the
#: scenario's; the seven-link arm's limit takes a minute of CPU per second of horizon).
ARMS = {
    name: (
        (f"<!-- {name}:begin -->", f"<!-- {name}:end -->"),
        ROOT / "docs" / "results" / f"compare_{name}.json",
        ROOT / "scripts" / "scenarios" / f"{name}.toml",
        duration,
        controllers,
    )
    for name, duration, controllers in (
        # Every law on two links, the plan and the coupled AFSMC included.
        ("two_link", None, CONTROLLERS),
        ("seven_link", 0.5, None),
    )
}
#: The limit's cost per IPOPT iteration against n (docs/limit.md), rendered from the bench
#: of the n-hinge limit (scripts/bench_bound_n.py --json docs/results/bench_bound_n.json).
ITERATIONS = ("<!-- iterations:begin -->", "<!-- iterations:end -->")
ITERATIONS_RESULTS = ROOT / "docs" / "results" / "bench_bound_n.json"
#: The two forms of the dynamics side by side (docs/limit.md), rendered from
#: scripts/bench_dynamics.py --json docs/results/bench_dynamics.json.
DYNAMICS = ("<!-- dynamics:begin -->", "<!-- dynamics:end -->")
DYNAMICS_RESULTS = ROOT / "docs" / "results" / "bench_dynamics.json"
#: docs/limit.md's table of the limit compiled and interpreted, from scripts/bench_bound_n.py
#: --compile always,never --json docs/results/bench_bound_compiled.json.
COMPILED = ("<!-- compiled:begin -->", "<!-- compiled:end -->")
COMPILED_RESULTS = ROOT / "docs" / "results" / "bench_bound_compiled.json"
#: The settings of the README's comparison.
EPISODES, NO_DE_SEEDS = 100, 20
#: The scenarios without a disturbance, where the plan aims at a sum-ratio <= 1.2.
UNDISTURBED = ("nominal", "mismatch", "noise", "payload")


def documents() -> list[Path]:
    """The pages a block may live in: the README and the docs site's pages."""
    return [README, *sorted((ROOT / "docs").glob("*.md"))]


def holder(markers: tuple[str, str] = (BEGIN, END)) -> Path:
    """The one page that holds a block's markers."""
    found = [p for p in documents() if markers[0] in p.read_text()]
    if len(found) != 1:
        names = ", ".join(str(p.relative_to(ROOT)) for p in found) or "no page"
        raise SystemExit(f"{markers[0]} must be in exactly one page, found in {names}")
    return found[0]


def splice_into(markers: tuple[str, str], block: str) -> None:
    """Write `block` between `markers` in the page that holds them."""
    page = holder(markers)
    page.write_text(splice(page.read_text(), block, markers))


def splice(text: str, block: str, markers: tuple[str, str] = (BEGIN, END)) -> str:
    """`text` with the part between the markers replaced by `block`."""
    begin, end = markers
    head, sep, rest = text.partition(begin)
    _, sep2, tail = rest.partition(end)
    if not sep or not sep2:
        raise SystemExit(f"README.md lacks the {begin} ... {end} markers")
    return f"{head}{begin}\n{block}\n{end}{tail}"


def block_of(text: str, markers: tuple[str, str] = (BEGIN, END)) -> str:
    """The part of `text` between the markers."""
    return text.partition(markers[0])[2].partition(markers[1])[0].strip("\n")


def render_glance(result: dict) -> str:
    from arm_control.outputs import report

    return report.glance_markdown(result).strip("\n")


def render(result: dict) -> str:
    from arm_control.outputs import report

    return report.results_markdown(result).strip("\n")


def _f(x: float | None) -> str:
    return "–" if x is None else f"{x:.3f}"


def _ci(v: list[float] | None) -> str:
    return "" if not v else f" [{v[0]:.3f}, {v[1]:.3f}]"


def render_plan(result: dict) -> str:
    """afsmc_plan on its comparison's episodes: its ratios, its pairs and its aims."""
    stats, pairs = result.get("statistics", {}), result.get("paired", {})
    n = result.get("settings", {}).get("episodes")
    head = [
        "| scenario | N | afsmc_plan: sum IAE / sum own bound [95% CI] | median ratio [95% CI] "
        "| least | afsmc | mpc | afsmc_plan/afsmc [95% CI] | afsmc_plan/mpc [95% CI] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    rows, aims = [], []
    for sname, row in stats.items():
        if "afsmc_plan" not in row:
            continue
        o = row["afsmc_plan"]["own_bound"]
        pa, pm = pairs[sname]["afsmc_plan/afsmc"], pairs[sname]["afsmc_plan/mpc"]
        rows.append(
            f"| {sname} | {o['n']} | {_f(o['sum_ratio'])}{_ci(o['sum_ratio_ci95'])} "
            f"| {_f(o['median_ratio'])}{_ci(o['median_ratio_ci95'])} | {_f(o['min_ratio'])} "
            f"| {_f(row['afsmc']['own_bound']['sum_ratio'])} "
            f"| {_f(row['mpc']['own_bound']['sum_ratio'])} "
            f"| {_f(pa['ratio'])}{_ci(pa['ratio_ci95'])} "
            f"| {_f(pm['ratio'])}{_ci(pm['ratio_ci95'])} |"
        )
    if not rows:
        return "(no afsmc_plan comparison in docs/results/plan_compare.json)"
    single = result["scenarios"]["nominal"]["afsmc_plan"]["iae_over_bound"]
    aims.append(("nominal single run <= 1.05x the bound", _f(single), single <= 1.05))
    for sname in UNDISTURBED:
        o = stats[sname]["afsmc_plan"]["own_bound"]
        got = f"{_f(o['sum_ratio'])}{_ci(o['sum_ratio_ci95'])}"
        aims.append((f"sum-ratio <= 1.2, {sname}", got, o["sum_ratio"] <= 1.2))
    dist = {c: v["own_bound"]["sum_ratio"] for c, v in stats["disturbance"].items()}
    best_other = min((v, c) for c, v in dist.items() if c != "afsmc_plan")
    aims.append((
        "the lowest sum-ratio under the disturbance (of afsmc and mpc; the rest of the "
        "ladder is far above them in the full comparison)",
        f"{_f(dist['afsmc_plan'])}; next {best_other[1]} {_f(best_other[0])}",
        dist["afsmc_plan"] < best_other[0],
    ))  # fmt: skip
    for sname in ("disturbance", "mismatch"):
        for other in ("afsmc", "mpc"):
            p = pairs[sname][f"afsmc_plan/{other}"]
            aims.append((f"better than {other}, {sname} (CI under 1)",
                         f"afsmc_plan/{other} {_f(p['ratio'])}{_ci(p['ratio_ci95'])}",
                         p["ratio_ci95"][1] < 1.0))  # fmt: skip
    aim_rows = ["| aim | measured | met |", "|---|---|---|"] + [
        f"| {a} | {m} | {'yes' if ok else '**no**'} |" for a, m, ok in aims
    ]
    met = sum(ok for *_, ok in aims)
    which = f"the comparison's {n}" if n == EPISODES else f"the first {n} of the comparison's"
    return "\n".join([
        f"Over {which} episodes per scenario (seed "
        f"{result['settings']['seed']}; `docs/results/plan_compare.json`, from "
        f"`scripts/update_readme.py --plan {n}`; the paired ratios are of mean IAE on the "
        "same episodes, 95% paired-bootstrap CIs; the afsmc and mpc columns are their "
        "sum-ratios on the same episodes):",
        "", *head, *rows, "", f"Against the plan's aims ({met} of {len(aims)} met):", "",
        *aim_rows,
    ])  # fmt: skip


def render_arm(result: dict, name: str = "two_link") -> str:
    """An n-hinge arm's comparison: each controller's sum IAE / sum own bound per scenario
    with its CI, the limit of each scenario's own run per joint, and the MPC against afsmc."""
    if not result:
        return f"(no comparison in docs/results/compare_{name}.json)"
    stats, pairs = result.get("statistics", {}), result.get("paired", {})
    n = result["settings"]["episodes"]
    laws = list(result["controllers"])
    duration = result["base_scenario"]["run"]["duration"]
    flag = name.replace("_", "-")
    lines = [
        f"Over {n} episodes of {duration:g} s per scenario (seed {result['settings']['seed']}; "
        f"`docs/results/compare_{name}.json`, from `scripts/update_readme.py --{flag} "
        f"{n}`): each controller's sum IAE / sum of the episodes' own limits, with 95% "
        "paired-bootstrap CIs (every controller on the same episodes, each episode's limit "
        "solved for its link masses, damping, start, disturbance and payload; an episode a "
        "law lost or ran on a solver's fallback is out of its ratio, and counted beside it).",
        "",
        "| scenario | " + " | ".join(laws) + " |",
        "|---|" + "---|" * len(laws),
    ]
    for sname, row in stats.items():
        cells = []
        for c in laws:
            o = row[c]["own_bound"]
            # Episodes a law lost or ran on a solver's fallback are out of its ratio: say so.
            out = row[c]["n"] - row[c]["n_finished"]
            note = f" ({out} of {row[c]['n']} lost or failed)" if out else ""
            cells.append(f"{_f(o['sum_ratio'])}{_ci(o['sum_ratio_ci95'])}{note}")
        lines.append(f"| {sname} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The limit of each scenario's own run (its start, no episode draw), per joint "
        f"({', '.join(next(iter(result['bound'].values()))['joints'])}), with its IPOPT "
        'iterations and solve time on this shared VM ("cached": every start was read from '
        "the solve cache, solved by an earlier run):",
        "",
        "| scenario | limit IAE (rad s) | per joint | replayed by the loop | iterations "
        "| solve (s) |",
        "|---|---|---|---|---|---|",
    ]
    for sname, b in result.get("bound", {}).items():
        per = ", ".join(_f(x) for x in b.get("iae_per_joint") or [])
        # A limit whose starts all came from the cache took no solve time in this run.
        solve = "cached" if b["solve_s"] == 0.0 else f"{b['solve_s']:.1f}"
        lines.append(
            f"| {sname} | {b['iae']:.5f} | {per} | {b['replay_iae']:.5f} | "
            f"{b['iterations']} | {solve} |"
        )
    own = result.get("own_bounds", {})
    if own:
        solve = [o["cpu_s_median"] for o in own.values() if o.get("cpu_s_median") is not None]
        lines += [
            "",
            f"The episodes' own limits: {sum(o['n'] for o in own.values())} solved, "
            f"{sum(o['n_failed'] for o in own.values())} failed; median CPU time per solve "
            f"{min(solve):.1f} to {max(solve):.1f} s over the scenarios.",
        ]
    for pair in ("mpc/afsmc", "afsmc/pd", "afsmc_plan/afsmc", "afsmc_plan/mpc"):
        got = [(sname, d[pair]) for sname, d in pairs.items() if pair in d]
        if got:
            a, b = pair.split("/")
            lines += [
                "",
                f"{a} against {b} on the same episodes (ratio of mean IAE [95% CI]): "
                + "; ".join(f"{sname} {_f(p['ratio'])}{_ci(p['ratio_ci95'])}" for sname, p in got)
                + ".",
            ]
    return "\n".join(lines)


def render_iterations(bench: dict) -> str:
    """The limit's cost per iteration against n and the horizon, from the bench's rows on
    the default path (IPOPT, from the reference, not expanded)."""
    rows = [
        r for r in bench.get("rows", [])
        if not r.get("expand") and r.get("solver") in (None, "ipopt")
        and r.get("start") == "reference"
    ]  # fmt: skip
    if not rows:
        return "(no bench rows in docs/results/bench_bound_n.json)"
    dt = bench["control_dt"]
    lines = [
        "| n | horizon (s) | grid intervals | shooting nodes per interval | variables "
        "| iterations | CPU-s (build + solve) | ms per iteration "
        "| ms per iteration per grid interval |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    per_interval: dict[int, tuple[float, float]] = {}  # n -> (horizon, ms) of its longest
    for r in sorted(rows, key=lambda r: (r["n"], r["horizon_s"])):
        intervals = round(r["horizon_s"] / dt)
        ms = 1000 * r["cpu_s"] / r["iterations"]
        if r["horizon_s"] >= per_interval.get(r["n"], (0.0, 0.0))[0]:
            per_interval[r["n"]] = (r["horizon_s"], ms / intervals)
        lines.append(
            f"| {r['n']} | {r['horizon_s']:g} | {intervals} | {r['nodes_per_interval']} "
            f"| {r['variables']} | {r['iterations']} | {r['cpu_s']:.2f} | {ms:.1f} "
            f"| {ms / intervals:.3f} |"
        )
    ns = sorted(per_interval)
    growth = []
    for a, b in zip(ns, ns[1:], strict=False):
        power = math.log(per_interval[b][1] / per_interval[a][1]) / math.log(b / a)
        growth.append(f"n = {a} to {b}: n^{power:.1f}")
    return "\n".join([
        f"From `docs/results/bench_bound_n.json` ({len(rows)} solves, 2-core VM shared by other "
        f"jobs, load {bench.get('load_1min_at_end', float('nan')):.1f} at the end; CPU-s of the "
        "solving process, the NLP's build included, so the short horizons' figures are high):",
        "", *lines, "",
        "The cost per iteration per grid interval at each n's longest horizon grows as "
        + "; ".join(growth) + ".",
    ])  # fmt: skip


def render_compiled(bench: dict) -> str:
    """Each problem's limit solved with each form of its derivatives (each segment's own, or
    casadi's through the map), interpreted and compiled: the CPU of the solving process and
    of the compiling, and whether two solves of one form are the same bits."""
    rows = [r for r in bench.get("rows", []) if r.get("compile") in ("always", "never")]
    if not rows:
        return "(no rows in docs/results/bench_bound_compiled.json)"
    lines = [
        "| model | n | horizon (s) | derivatives | evaluated | iterations | CPU-s of the "
        "solving process (build + solve) | CPU-s compiling | CPU-s in all | IAE rolled out "
        "(rad s) | IAE at the nodes (the objective) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    by_problem: dict[tuple[str, float], dict[tuple[str, bool], dict]] = {}

    def total(r: dict) -> float:
        return float(r["cpu_s"] + r["compile_cpu_s"])

    for r in sorted(rows, key=lambda r: (r["n"], r["horizon_s"], r.get("derivatives", "casadi"),
                                         r["compiled"])):  # fmt: skip
        form = r.get("derivatives", "casadi")
        by_problem.setdefault((r["model"], r["horizon_s"]), {})[form, bool(r["compiled"])] = r
        lines.append(
            f"| {r['model']} | {r['n']} | {r['horizon_s']:g} | {form} "
            f"| {'compiled' if r['compiled'] else 'interpreted'} | {r['iterations']} "
            f"| {r['cpu_s']:.1f} | {r['compile_cpu_s']:.1f} | {total(r):.1f} | {r['iae']!r} "
            f"| {r.get('objective', float('nan')):.6g} |"
        )
    notes = []
    for (model, horizon), runs in by_problem.items():
        base = runs.get(("casadi", False))
        if base is None:
            continue
        parts = []
        for (form, is_compiled), r in sorted(runs.items()):
            if (form, is_compiled) == ("casadi", False):
                continue
            twin = runs.get((form, not is_compiled))
            bits = ""
            if is_compiled and twin is not None:
                bits = (
                    ", the same bits as interpreted"
                    if r["iae"] == twin["iae"]
                    else (f", IAE {r['iae'] / twin['iae'] - 1:+.1e} from interpreted")
                )
            parts.append(
                f"{form} {'compiled' if is_compiled else 'interpreted'} "
                f"{total(r) / base['cpu_s']:.2f} times the CPU (with the compiling){bits}"
            )
        notes.append(f"{model} over {horizon:g} s, against casadi's interpreted: "
                     + "; ".join(parts))  # fmt: skip
    return "\n".join([
        f"From `docs/results/bench_bound_compiled.json` ({len(rows)} solves, load "
        f"{bench.get('load_1min_at_end', float('nan')):.1f} at the end):",
        "", *lines, "", ". ".join(notes) + ".",
    ])  # fmt: skip


#: The names of the dynamics' forms in the tables (`rigid_body.ALGORITHMS`).
FORMS = {"crba": "CRBA", "aba": "ABA", "aba_local": "ABA local"}


def render_dynamics(bench: dict) -> str:
    """The forms of the dynamics side by side (CRBA plus solve, ABA in world coordinates,
    ABA in the hinges' frames): the expressions' sizes and the limit's solves."""
    size_rows, solves = bench.get("sizes", []), bench.get("solves", [])
    if not size_rows:
        return "(no dynamics bench in docs/results/bench_dynamics.json)"
    forms = [f for f in FORMS if any(r["algorithm"] == f for r in size_rows)]
    names = " / ".join(FORMS[f] for f in forms)
    by = {(r["model"], r["algorithm"]): r for r in size_rows}
    lines = [
        f"| model | n | step, {names} | step's Hessian, {names} "
        f"| segment's Lagrangian Hessian, {names} | its evaluation (us), {names} | load |",
        "|---|---|---|---|---|---|---|",
    ]
    for model in dict.fromkeys(r["model"] for r in size_rows):
        rows = [by[(model, f)] for f in forms]

        def each(key: str, fmt: str = "{:,}", rows: list[dict] = rows) -> str:
            return " / ".join(fmt.format(r[key]) for r in rows)

        lines.append(
            f"| {model} | {rows[0]['n']} | {each('step')} | {each('step_hessian')} "
            f"| {each('interval_hessian')} | {each('interval_hessian_eval_us', '{:.0f}')} "
            f"| {rows[0]['load_before']:.1f} to {rows[-1]['load_after']:.1f} |"
        )
    lines += [
        "",
        "| problem | dynamics | round | build (s) | CPU-s (build + solve) | iterations "
        "| IAE (rad s) | IAE vs CRBA's (relative) | load before, after |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    problems: dict[str, dict[str, list[dict]]] = {}
    for r in solves:
        problem = f"{r['model'].removesuffix('.xml')}, {r['horizon_s']:g} s"
        problems.setdefault(problem, {}).setdefault(r["algorithm"], []).append(r)
    verdicts = []
    for problem, runs in problems.items():
        ref = runs["crba"][0]["iae"]
        least = min(r["cpu_s"] for r in runs["crba"])
        for form in FORMS:
            for r in runs.get(form, []):
                rel = abs(r["iae"] - ref) / ref
                lines.append(
                    f"| {problem} | {FORMS[form]} | {r['round'] + 1} | {r['build_s']:.2f} "
                    f"| {r['cpu_s']:.2f} | {r['iterations']} | {r['iae']:.10f} | {rel:.1e} "
                    f"| {r['load_before']:.1f}, {r['load_after']:.1f} |"
                )
            if form == "crba" or form not in runs:
                continue
            ratio = min(r["cpu_s"] for r in runs[form]) / least
            same = all(abs(r["iae"] - ref) <= 1e-6 * ref for r in runs[form])
            optimum = "the same optimum to 1e-6" if same else "ANOTHER optimum"
            verdicts.append(f"{problem}: {FORMS[form]}'s least CPU-s {ratio:.2f} times "
                            f"CRBA's, {optimum}")  # fmt: skip
    return "\n".join([
        "From `docs/results/bench_dynamics.json` (`scripts/bench_dynamics.py`; instruction "
        "counts of casadi SX Functions; each solve from the reference, IPOPT to 1e-10, the "
        "forms interleaved in one process on the shared 2-core VM, the 1-minute load beside):",
        "", *lines, "", "; ".join(verdicts) + ".",
    ])  # fmt: skip


def records_of(results: Path) -> Path:
    """Where a results JSON's per-episode records are shipped: beside it, gzipped."""
    return results.with_name(f"{results.stem}.episodes.jsonl.gz")


def first_difference(a: Any, b: Any, where: str = "") -> str | None:
    """The first path at which two JSON values differ ("statistics.nominal.pd...: x in the
    JSON, y from the records"), or None; NaN equals NaN, as the JSON writes both."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            here = f"{where}.{k}" if where else str(k)
            if k not in a or k not in b:
                return f"{here}: only {'from the records' if k in b else 'in the JSON'}"
            got = first_difference(a[k], b[k], here)
            if got:
                return got
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            got = first_difference(x, y, f"{where}[{i}]")
            if got:
                return got
        return None
    if json.dumps(a) != json.dumps(b):
        return f"{where}: {json.dumps(a)} in the JSON, {json.dumps(b)} from the records"
    return None


def check_results() -> int:
    """Every statistic, bound time and paired ratio of each results JSON that ships its
    per-episode records, recomputed from them (`compare.from_records`); 1 on a difference."""
    from arm_control.errors import ArmControlError
    from arm_control.experiments.compare import FROM_RECORDS, from_records

    bad = 0
    for results in [RESULTS, PLAN_RESULTS, *(arm[1] for arm in ARMS.values())]:
        records = records_of(results)
        if not records.is_file():
            print(f"{results.name}: no per-episode records ({records.name}); not checked")
            continue
        result = json.loads(results.read_text())
        try:
            got = json.loads(json.dumps(from_records(result, records)))
        except ArmControlError as exc:
            print(f"{results.name}: error: {exc}")
            bad += 1
            continue
        wrong = first_difference({k: result.get(k) for k in FROM_RECORDS}, got)
        if wrong:
            print(f"{results.name}: differs from its records at {wrong}")
            bad += 1
            continue
        n = sum(len(row) for row in got["statistics"].values())
        print(f"{results.name}: {', '.join(FROM_RECORDS)} recomputed from {records.name} "
              f"({len(got['statistics'])} scenarios, {n} controller rows): the same")  # fmt: skip
    return 1 if bad else 0


def ship_records(results: Path, out_dir: Path) -> None:
    """The run's per-episode records, gzipped beside its results JSON (mtime 0, so that the
    same records give the same bytes)."""
    import gzip

    src = out_dir / "episodes.jsonl"
    if src.is_file():
        records_of(results).write_bytes(gzip.compress(src.read_bytes(), mtime=0))


def run_compare(results: Path, folder: str, **options: Any) -> list[Path] | None:
    """One comparison through the CLI's own path (`compare_cli.run`, the solve cache on),
    its JSON written to `results`: the files it wrote, None if it was interrupted.

    Options: `scenario` and `duration` of the command; the rest `CompareOptions`'."""
    from arm_control.cli import compare as compare_cli
    from arm_control.experiments.compare import CompareOptions
    from arm_control.optimal.solves import default_cache_dir

    scenario, duration = options.pop("scenario", None), options.pop("duration", None)
    cmd = compare_cli.CompareCommand(
        scenario=None if scenario is None else str(scenario),
        duration=duration,
        options=CompareOptions(cache=str(default_cache_dir()), **options),
        out_dir=ROOT / "runs" / folder,
        rrd=False,
        force=True,
    )
    cmp, written = compare_cli.run(cmd)
    if cmp.interrupted:
        return None
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text(json.dumps(cmp.result, indent=1) + "\n")
    ship_records(results, cmd.out_dir)
    return list(written)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from-json", action="store_true", help="re-render from docs/results/")
    ap.add_argument("--check", action="store_true",
                    help="recompute every statistic of each results JSON from its shipped "
                    "per-episode records; exit 1 on a difference")  # fmt: skip
    ap.add_argument("--plan", type=int, metavar="N", help="run afsmc_plan's comparison on N")
    for name in ARMS:
        flag = name.replace("_", "-")
        ap.add_argument(f"--{flag}", type=int, metavar="N",
                        help=f"run the {flag} arm's comparison on N episodes")  # fmt: skip
    args = ap.parse_args()
    if args.check:
        return check_results()
    arm = next(((k, getattr(args, k)) for k in ARMS if getattr(args, k)), None)
    if arm is not None:
        name, episodes = arm
        _, results, scenario, duration, controllers = ARMS[name]
        more = {} if controllers is None else {"controllers": controllers}
        written = run_compare(results, f"readme_{name}", scenario=scenario, duration=duration,
                              episodes=episodes, **more)  # fmt: skip
        if written is None:
            return 130
        # Its ratios' figure, which the README shows.
        for p in written:
            if p.name == "iae_over_bound.png":
                shutil.copy(p, FIGURES / f"{name}_{p.name}")
    elif args.plan:
        if run_compare(PLAN_RESULTS, "readme_plan", controllers=PLAN_CONTROLLERS,
                       episodes=args.plan) is None:  # fmt: skip
            return 130
    elif not args.from_json:
        written = run_compare(RESULTS, "readme", ablation=True, episodes=EPISODES,
                              no_de_seeds=NO_DE_SEEDS)  # fmt: skip
        if written is None:
            return 130
        FIGURES.mkdir(parents=True, exist_ok=True)
        for p in written:
            if p.suffix == ".png":
                shutil.copy(p, FIGURES / p.name)
    result = json.loads(RESULTS.read_text())
    splice_into((BEGIN, END), render(result))
    splice_into(GLANCE, render_glance(result))
    plan = json.loads(PLAN_RESULTS.read_text()) if PLAN_RESULTS.is_file() else {}
    splice_into(PLAN, render_plan(plan))
    for name, (markers, results, _, _, _) in ARMS.items():
        got = json.loads(results.read_text()) if results.is_file() else {}
        splice_into(markers, render_arm(got, name))
    for markers, path, renderer in ((ITERATIONS, ITERATIONS_RESULTS, render_iterations),
                                    (DYNAMICS, DYNAMICS_RESULTS, render_dynamics),
                                    (COMPILED, COMPILED_RESULTS, render_compiled)):  # fmt: skip
        splice_into(markers, renderer(json.loads(path.read_text()) if path.is_file() else {}))
    print(f"updated the README and docs/ from {RESULTS.parent}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
