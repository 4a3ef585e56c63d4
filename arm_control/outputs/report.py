"""Markdown of a comparison: the ladder, the physical limit, the statistics and the claims."""

from __future__ import annotations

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


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _ci(ci: Any) -> str:
    return "-" if ci is None else f"[{_cell(ci[0])}, {_cell(ci[1])}]"


def markdown_table(table: dict[str, dict[str, dict[str, Any]]], first: str = "controller") -> str:
    """One markdown table: a row per (scenario, controller), the COLUMNS as columns.

    A run that did not finish shows its status instead of a partial IAE; the columns no
    row has (IAE / bound without a bound) are left out.
    """
    cols = [
        (k, h) for k, h in COLUMNS if any(k in m for row in table.values() for m in row.values())
    ]
    head = ["scenario", first, *(h for _, h in cols)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sname, row in table.items():
        for cname, m in row.items():
            cells = [sname, cname]
            for key, _ in cols:
                if key == "iae" and m.get("status", "ok") != "ok":
                    cells.append(f"{m['status']} at {m.get('t_diverged', 0) or 0:.2f} s")
                else:
                    cells.append(_cell(m.get(key)))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def bound_markdown(bounds: dict[str, dict[str, Any]]) -> str:
    """The physical limit of every scenario."""
    lines = [
        "| scenario | status | bound IAE (rad s) | ISE (rad^2 s) | RMS e after 1 s (rad) | "
        "replayed IAE | grid (ms) | solve (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s, b in bounds.items():
        lines.append(
            f"| {s} | {b['status']} | {_cell(b['iae'])} | {_cell(b['ise'])} | "
            f"{_cell(b['rms_error_after_1s'])} | {_cell(b['replay_iae'])} | "
            f"{_cell(b['grid_dt'] * 1e3)} | {b['solve_s']:.1f} |"
        )
    return "\n".join(lines)


def statistics_markdown(stats: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Per scenario and controller: the episodes, their IAE with 95% CIs, and the times."""
    lines = [
        "| scenario | controller | episodes | diverged | IAE mean [95% CI] | IAE median [95% CI] | "
        "mean / bound [95% CI] | median t_reach (s) | median t_settle (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s, row in stats.items():
        for c, v in row.items():
            over = v.get("iae_mean_over_bound")
            over_ci = v.get("iae_ci95_over_bound")
            lines.append(
                f"| {s} | {c} | {v['n']} | {v['n_diverged']} | {_cell(v['iae_mean'])} "
                f"{_ci(v['iae_ci95'])} | {_cell(v['iae_median'])} {_ci(v['iae_median_ci95'])} | "
                f"{_cell(over)} {_ci(over_ci) if over is not None else ''} | "
                f"{_cell(v['t_reach_median'])} | {_cell(v['t_settle_median'])} |"
            )
    return "\n".join(lines)


def claims_markdown(items: list[dict[str, Any]]) -> str:
    """Every claim with its criterion, what was measured, the CI and the verdict."""
    lines = ["| claim | criterion | measured | 95% CI | verdict |", "|---|---|---|---|---|"]
    for c in items:
        verdict = c["verdict"] if c["verdict"] == "holds" else f"**{c['verdict']}**"
        if c["verdict"] == "fails" and "(paper" in c["claim"]:
            verdict += " (not reproduced)"
        lines.append(
            f"| {c['claim']} | {c['criterion']} | {c['measured']} | {_ci(c['ci95'])} | {verdict} |"
        )
    return "\n".join(lines)


def no_de_markdown(no_de: dict[str, Any]) -> str:
    """The three readings of "DE deactivated": shares that settle or reach, with CIs."""
    from arm_control.experiments.no_de import TRACKS_BY

    lines = [
        f"| reading | seeds | settle in the band by {TRACKS_BY:g} s [95% CI] | "
        f"reach it by {TRACKS_BY:g} s [95% CI] | diverged | median IAE (rad s) |",
        "|---|---|---|---|---|---|",
    ]
    for reading, r in no_de.items():
        lines.append(
            f"| `{reading}` | {r['n']} | {_cell(r['settled_by'])} {_ci(r['settled_by_ci95'])} | "
            f"{_cell(r['reached_by'])} {_ci(r['reached_by_ci95'])} | {r['diverged']} | "
            f"{_cell(r['iae_median'])} |"
        )
    return "\n".join(lines)


def results_markdown(result: dict[str, Any]) -> str:
    """The results as markdown: every table of a comparison (the README's block)."""
    from arm_control.experiments.factory import ABLATIONS
    from arm_control.experiments.ladder import SCENARIO_NOTES

    st = result.get("settings", {})
    parts = ["Scenarios (each a variant of the base scenario):", ""]
    parts += [f"- `{n}`: {SCENARIO_NOTES[n]}" for n in result["scenarios"]]
    parts += [
        "",
        "On `nominal` the MJCF is the truth, so `smc` on the nominal model is the oracle "
        "there, bit for bit, and the network's error on the trajectory is too small for "
        "v_FA to matter: the nominal row cannot tell the laws apart. The ladder is read on "
        "the other scenarios and in the statistics.",
        "",
    ]
    if result.get("bound"):
        parts += ["#### The physical limit", "", bound_markdown(result["bound"]), ""]
    parts += ["#### The controller ladder, one seed", "", markdown_table(result["scenarios"]), ""]
    if result.get("statistics"):
        parts += [
            f"#### Statistics over {st.get('episodes')} episodes per scenario (mpc: "
            f"{st.get('mpc_episodes')})",
            "",
            "IAE in rad s over the episodes that finished; the bound is that of the "
            "unperturbed scenario; CIs are percentile bootstraps "
            f"({st.get('bootstrap_resamples')} resamples, seeded).",
            "",
            statistics_markdown(result["statistics"]),
            "",
        ]
    if result.get("no_de"):
        parts += ['#### "DE deactivated", three readings', "", no_de_markdown(result["no_de"]), ""]
    parts += ["#### The paper's claims and the project's targets", ""]
    parts += [claims_markdown(result["claims"]), ""]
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
