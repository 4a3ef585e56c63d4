"""Markdown of a comparison: the ladder, the physical limit, the statistics and the claims.

Every table goes through `table`, which escapes each cell (`cell_text`): a `|` inside a
cell (as in "max |u|") would otherwise end the cell and shift every later column.
"""

from __future__ import annotations

import math
from typing import Any

#: The columns of the single-seed tables: (metric key, header).
COLUMNS = (
    ("iae", "IAE (rad s)"),
    ("iae_over_bound", "IAE / bound"),
    ("rms_error_after_1s", "RMS e after 1 s (rad)"),
    ("t_reach", "t_reach (s)"),
    ("t_settle", "t_settle (s)"),
    ("saturation_fraction", "saturated ticks"),
    ("max_abs_u", "max abs u (N m)"),
)


def cell_text(text: str) -> str:
    """`text` safe inside a Markdown table cell: `|` escaped, line breaks made spaces."""
    return " ".join(str(text).replace("\\", "\\\\").replace("|", "\\|").split())


def table(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown (GFM) table of `rows` under `head`, every cell escaped."""
    lines = ["| " + " | ".join(cell_text(h) for h in head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cell_text(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _cell(value: Any) -> str:
    """A number to 4 significant digits; "-" for None and for a number that is not finite
    (a figure that does not exist, e.g. a ratio to zero)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _ci(ci: Any) -> str:
    return "-" if ci is None else f"[{_cell(ci[0])}, {_cell(ci[1])}]"


def markdown_table(runs: dict[str, dict[str, dict[str, Any]]], first: str = "controller") -> str:
    """One markdown table: a row per (scenario, controller), the COLUMNS as columns.

    A run that did not finish shows its status instead of a partial IAE; the columns no
    row has (IAE / bound without a bound) are left out.
    """
    cols = [
        (k, h) for k, h in COLUMNS if any(k in m for row in runs.values() for m in row.values())
    ]
    head = ["scenario", first, *(h for _, h in cols)]
    rows = []
    for sname, row in runs.items():
        for cname, m in row.items():
            cells = [sname, cname]
            for key, _ in cols:
                if key == "iae" and m.get("status", "ok") != "ok":
                    cells.append(f"{m['status']} at {m.get('t_diverged', 0) or 0:.2f} s")
                elif key in ("t_reach", "t_settle") and m.get(key) is None:
                    cells.append("never")
                else:
                    cells.append(_cell(m.get(key)))
            rows.append(cells)
    return table(head, rows)


def _time(value: Any) -> str:
    """A time in s, or "never" for an event that did not happen."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "never"
    return _cell(value)


def _median_time(stats: dict[str, Any], key: str) -> str:
    """The median of an event's time over episodes, with how many never had it: "0.31 (2
    of 20 never)", "never (12 of 20 never)"."""
    text = _time(stats.get(f"{key}_median"))
    never = stats.get(f"{key}_never")
    if never:
        text += f" ({never} of {stats.get('n_finished', stats.get('n'))} never)"
    return text


def bound_markdown(bounds: dict[str, dict[str, Any]]) -> str:
    """The physical limit of every scenario, from its initial state, with its own times."""
    head = ["scenario", "status", "bound IAE (rad s)", "ISE (rad^2 s)", "RMS e after 1 s (rad)",
            "replayed IAE", "t_reach (s)", "t_settle (s)", "leaves the band (s)", "grid (ms)",
            "solve (s)"]  # fmt: skip
    rows = [
        [s, b["status"], _cell(b["iae"]), _cell(b["ise"]), _cell(b["rms_error_after_1s"]),
         _cell(b["replay_iae"]), _time(b.get("t_reach")), _time(b.get("t_settle")),
         _time(b.get("t_leave")), _cell(b["grid_dt"] * 1e3), f"{b['solve_s']:.1f}"]
        for s, b in bounds.items()
    ]  # fmt: skip
    return table(head, rows)


def statistics_markdown(
    stats: dict[str, dict[str, dict[str, Any]]],
    distributions: dict[str, Any] | None = None,
    own_bounds: dict[str, Any] | None = None,
) -> str:
    """One table per scenario, headed by its episode distribution: per controller the
    episodes, their IAE with 95% CIs, the ratio to the episodes' own bounds (sum over sum,
    median, least) and the median times."""
    from arm_control.experiments.episodes import describe

    parts = []
    for s, row in stats.items():
        dist = (distributions or {}).get(s)
        head = f"##### `{s}`"
        if dist is not None:
            head += f": episodes draw {describe_keys(dist, describe, s)}"
        parts += [head, ""]
        ob = (own_bounds or {}).get(s)
        if ob:
            parts += [
                f"Own bounds: {ob['n']} episodes, {ob['n_failed']} not solved; bound IAE "
                f"{_cell(ob['iae_min'])} to {_cell(ob['iae_max'])} rad s (median "
                f"{_cell(ob['iae_median'])}); the bound's median t_reach "
                f"{_time(ob['t_reach_median'])} s, t_settle {_time(ob['t_settle_median'])}"
                f"{'' if ob['t_settle_median'] is None else ' s'}; solve "
                f"{_cell(ob['solve_s_median'])} s per episode (median), "
                f"{_cell(ob['solve_s_max'])} s at most (CPU {_cell(ob.get('cpu_s_median'))} s "
                f"and {_cell(ob.get('cpu_s_max'))} s).",
                "",
            ]
        head_row = [
            "controller",
            "episodes",
            "diverged",
            "IAE mean [95% CI]",
            "sum IAE / sum own bound [95% CI]",
            "median IAE / own bound [95% CI]",
            "least IAE / own bound",
            "median t_reach (s)",
            "median t_settle (s)",
        ]
        rows = []
        for c, v in row.items():
            o = v.get("own_bound") or {}
            rows.append([
                c, str(v["n"]), str(v["n_diverged"]),
                f"{_cell(v['iae_mean'])} {_ci(v['iae_ci95'])}",
                f"{_cell(o.get('sum_ratio'))} {_ci(o.get('sum_ratio_ci95'))}" if o else "-",
                f"{_cell(o.get('median_ratio'))} {_ci(o.get('median_ratio_ci95'))}" if o else "-",
                _cell(o.get("min_ratio")) if o else "-",
                _median_time(v, "t_reach"), _median_time(v, "t_settle"),
            ])  # fmt: skip
        parts += [table(head_row, rows), ""]
    return "\n".join(parts).rstrip("\n")


def describe_keys(dist: dict[str, Any], describe: Any, scenario: str) -> str:
    """A scenario's episode distribution in words (from its JSON entry)."""
    from arm_control.experiments.episodes import FAMILIES, family_of

    family = family_of(scenario)
    if set(dist) == set(FAMILIES[family]):
        return str(describe(family))
    return ", ".join(f"{k} {v}" for k, v in dist.items())


def claims_markdown(items: list[dict[str, Any]]) -> str:
    """Every claim with its criterion, what was measured, what the limit itself achieves,
    the CI and the verdict."""
    rows = []
    for c in items:
        verdict = c["verdict"] if c["verdict"] == "holds" else f"**{c['verdict']}**"
        if c["verdict"] == "fails" and "(paper" in c["claim"]:
            verdict += " (not reproduced)"
        if c["verdict"] == "infeasible":
            verdict += " (on this plant)"
        rows.append([c["claim"], c["criterion"], c["measured"], c.get("bound_measured") or "-",
                     _ci(c["ci95"]), verdict])  # fmt: skip
    return table(["claim", "criterion", "measured", "the limit itself", "95% CI", "verdict"], rows)


def checks_markdown(items: list[dict[str, Any]]) -> str:
    """The engineering checks: what was measured and whether it holds."""
    rows = [[c["check"], c["measured"], c["verdict"] if c["verdict"] == "holds"
             else f"**{c['verdict']}**"] for c in items]  # fmt: skip
    return table(["check", "measured", "verdict"], rows)


def no_de_markdown(no_de: dict[str, Any]) -> str:
    """The three readings of "DE deactivated": shares that track, settle or reach, with CIs."""
    from arm_control.experiments.no_de import TRACKS_BY

    first: dict[str, Any] = next(iter(no_de.values()), {})
    until = first.get("tracks_until")
    head = ["reading", "seeds", f"tracks from {TRACKS_BY:g} s to {_cell(until)} s [95% CI]",
            f"settles by {TRACKS_BY:g} s [95% CI]", f"first reaches by {TRACKS_BY:g} s [95% CI]",
            "diverged", "median IAE (rad s) [95% CI]"]  # fmt: skip
    rows = [
        [f"`{reading}`", str(r["n"]), f"{_cell(r.get('tracks'))} {_ci(r.get('tracks_ci95'))}",
         f"{_cell(r['settled_by'])} {_ci(r['settled_by_ci95'])}",
         f"{_cell(r['reached_by'])} {_ci(r['reached_by_ci95'])}", str(r["diverged"]),
         f"{_cell(r['iae_median'])} {_ci(r.get('iae_median_ci95'))}"]
        for reading, r in no_de.items()
    ]  # fmt: skip
    return table(head, rows)


def results_markdown(result: dict[str, Any]) -> str:
    """The results as markdown: every table of a comparison (the README's block)."""
    from arm_control.experiments.factory import ABLATIONS
    from arm_control.experiments.ladder import nominal_reading, scenario_note

    st = result.get("settings", {})
    # The saturation of the first scenario: a number for one hinge, a list of n for n.
    umax = next(iter(result.get("umax", {}).values()), None)
    n = len(umax) if isinstance(umax, list) else 1
    parts = []
    if result.get("models_partial"):
        parts += [
            f"**Warning: the network was {result['models_partial']}** (run with "
            "--allow-partial-weights): every figure below is of that network.",
            "",
        ]
    parts += ["Scenarios (each a variant of the base scenario):", ""]
    parts += [f"- `{s}`: {scenario_note(s, n)}" for s in result["scenarios"]]
    parts += ["", nominal_reading(n), ""]
    if result.get("bound"):
        parts += ["#### The physical limit", "", bound_markdown(result["bound"]), ""]
    parts += ["#### The controller ladder, one seed", "", markdown_table(result["scenarios"]), ""]
    if result.get("statistics"):
        parts += [
            f"#### Statistics over {st.get('episodes')} episodes per scenario, every "
            "controller on the same episodes",
            "",
            "IAE in rad s over the episodes that finished. Each episode is measured against "
            "its own physical limit: the bound solved for that episode's arm, initial angle "
            "and disturbance. CIs are percentile bootstraps "
            f"({st.get('bootstrap_resamples')} resamples, seeded), resampling the episodes "
            "with their bounds.",
            "",
            statistics_markdown(result["statistics"], result.get("episode_distributions"),
                                result.get("own_bounds")),
            "",
        ]  # fmt: skip
    if result.get("no_de"):
        parts += ['#### "DE deactivated", three readings', "", no_de_markdown(result["no_de"]), ""]
    parts += ["#### The paper's claims and the project's targets", ""]
    parts += [claims_markdown(result["claims"]), ""]
    if result.get("checks"):
        parts += ["#### Engineering checks", "", checks_markdown(result["checks"]), ""]
    if result.get("not_judged"):
        parts += ["Not judged: " + "; ".join(result["not_judged"]), ""]
    if "ablation" in result:
        parts += ["#### Ablation of the AFSMC, one seed", ""]
        parts += [f"- `{name}`: {v.description}" for name, v in ABLATIONS.items()]
        parts += ["", markdown_table(result["ablation"], first="variant"), ""]
    return "\n".join(parts)


def report_markdown(result: dict[str, Any], figures: list[str]) -> str:
    """report.md: the tables, the claims and the figures."""
    parts = ["# arm-control comparison", "", "IAE in rad s; e = theta - theta_d.", ""]
    if result.get("interrupted"):
        parts += ["**Interrupted**: the tables hold the runs that finished; no claim is judged", ""]
        parts += ["on a run that did not finish.", ""]
    parts += [results_markdown(result), ""]
    if figures:
        parts += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    return "\n".join(parts)


def _num(x: Any, digits: int = 3) -> str:
    """A number to `digits` significant digits, "-" for None or one that is not finite."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def glance_markdown(result: dict[str, Any]) -> str:
    """The README's "At a glance" bullets on the comparison, every number read from the
    comparison's JSON (so no sentence can drift from it)."""
    out = []
    b = result.get("bound", {}).get("nominal")
    table_ = result.get("scenarios", {})
    nom = table_.get("nominal", {})
    if b and b.get("status") == "ok":
        line = (
            f"- **The physical limit** on the default arm (the least IAE any controller on a "
            f"10 ms grid could reach, knowing everything): {_num(b['iae'])} rad s; the limit "
            f"itself first enters the 0.01 rad band at {_num(b.get('t_reach'))} s, leaves it at "
            f"{_num(b.get('t_leave'))} s while saturated and stays in it only from "
            f"{_num(b.get('t_settle'))} s."
        )
        ratios = [(c, m["iae_over_bound"]) for c, m in nom.items() if m.get("iae_over_bound")]
        if ratios:
            line += (
                " From the same start, "
                + ", ".join(f"{c} gets {_num(r)} times it" for c, r in ratios)
                + "."
            )
        out.append(line)
    stats = result.get("statistics") or {}
    if stats:
        n = result.get("settings", {}).get("episodes")
        parts = []
        for s, row in stats.items():
            cells = []
            for c in ("afsmc", "mpc", "oracle"):
                o = (row.get(c) or {}).get("own_bound") or {}
                if o.get("sum_ratio") is not None:
                    lo, hi = o["sum_ratio_ci95"]
                    cells.append(f"{c} {_num(o['sum_ratio'])} [{_num(lo)}, {_num(hi)}]")
            if cells:
                parts.append(f"{s}: " + ", ".join(cells))
        out.append(
            f"- **Against each episode's own limit**, over {n} episodes per scenario, every "
            "controller on the same episodes, sum IAE / sum of the episodes' own bounds "
            "[95% CI]: " + "; ".join(parts) + "."
        )
        pairs = result.get("paired", {})
        mp = [
            f"{s} {_num(p['mpc/afsmc']['ratio'])} [{_num(p['mpc/afsmc']['ratio_ci95'][0])}, "
            f"{_num(p['mpc/afsmc']['ratio_ci95'][1])}]"
            for s, p in pairs.items()
            if p.get("mpc/afsmc", {}).get("ratio_ci95")
        ]
        if mp:
            out.append(
                "- **The MPC against the AFSMC**, paired on the same episodes (mean IAE ratio "
                "[95% CI]): " + "; ".join(mp) + "."
            )
    claims = result.get("claims", [])
    paper = [c for c in claims if "(paper" in c["claim"]]
    if paper:
        counts: dict[str, int] = {}
        for c in paper:
            counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
        out.append(
            f"- **The paper's claims**, {len(paper)} readings: "
            + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
            + " (a reading is *infeasible* where the physical limit itself cannot meet its "
            "criterion on this plant; see the claims table)."
        )
    abl = result.get("ablation")
    if abl:
        worse = []
        for s, row in abl.items():
            base = row.get("afsmc", {}).get("iae")
            if not base:
                continue
            better = [v for v, m in row.items() if m.get("iae") is not None and m["iae"] < base]
            if better:
                worse.append(f"{s}: " + ", ".join(f"{v} {_num(row[v]['iae'] / base, 4)}"
                                                    for v in better))  # fmt: skip
        line = (
            "- **The ablation** (one seed): removing phi_hat multiplies the IAE on nominal by "
            f"{_num(abl['nominal']['no_phi_hat']['iae'] / abl['nominal']['afsmc']['iae'])}, "
            "the paper's one-tick delay of the phi loop by "
            f"{_num(abl['nominal']['phi_delay']['iae'] / abl['nominal']['afsmc']['iae'])}."
        )
        if worse:
            line += (
                " The defaults are not the best of every switch everywhere; variants below "
                "the default's IAE (as a ratio to it): " + "; ".join(worse) + "."
            )
        out.append(line)
    return "\n".join(out)


def summary_lines(result: dict[str, Any]) -> list[str]:
    """A comparison in a few lines for the terminal: per scenario each controller's sum IAE
    over the sum of its episodes' own limits, best first (the lost episodes counted), and
    the claims' verdicts by count; the tables are report.md's."""
    stats = result.get("statistics") or {}
    n = (result.get("settings") or {}).get("episodes")
    lines = [
        f"Sum IAE / sum of each episode's own limit, {n} episodes a scenario "
        "(1 is the limit; lower is better):"
    ]
    width = max((len(s) for s in stats), default=0) + 1
    for scenario, row in stats.items():
        cells: list[tuple[float, str]] = []
        for c, v in row.items():
            own = v.get("own_bound") or {}
            got = own.get("sum_ratio")
            ratio = float(got) if isinstance(got, (int, float)) else math.nan
            lost = own.get("n_diverged") or 0
            known = math.isfinite(ratio)
            text = f"{c} {ratio:.3g}" if known else f"{c} -"
            cells.append((ratio if known else math.inf,
                          text + (f" ({lost} lost)" if lost else "")))  # fmt: skip
        cells.sort(key=lambda x: x[0])
        lines.append(f"  {scenario + ':':<{width}} " + ", ".join(text for _, text in cells))
    return lines + claims_lines(result)


def claims_lines(result: dict[str, Any]) -> list[str]:
    """The claims' verdicts by count, in one line (none where nothing was judged)."""
    verdicts: dict[str, int] = {}
    for claim in result.get("claims") or []:
        verdicts[claim.get("verdict", "?")] = verdicts.get(claim.get("verdict", "?"), 0) + 1
    if not verdicts:
        return []
    counted = ", ".join(f"{k} {v}" for k, v in sorted(verdicts.items()))
    return [f"The paper's claims, {sum(verdicts.values())} readings: {counted}."]
