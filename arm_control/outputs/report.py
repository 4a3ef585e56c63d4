"""Markdown tables and the paper's claims checked against a comparison."""

from __future__ import annotations

from typing import Any

#: The columns of the comparison tables: (metric key, header).
COLUMNS = (
    ("iae", "IAE (rad s)"),
    ("rms_error_after_1s", "RMS e after 1 s (rad)"),
    ("max_error_after_1s", "max abs e after 1 s (rad)"),
    ("t_reach", "t_reach (s)"),
    ("saturation_fraction", "saturated ticks"),
    ("max_abs_u", "max abs u (N m)"),
)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def markdown_table(table: dict[str, dict[str, dict[str, Any]]], first: str = "controller") -> str:
    """One markdown table: a row per (scenario, controller), the COLUMNS as columns.

    A run that did not finish shows its status instead of a partial IAE.
    """
    head = ["scenario", first, *(h for _, h in COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sname, row in table.items():
        for cname, m in row.items():
            cells = [sname, cname]
            for key, _ in COLUMNS:
                if key == "iae" and m.get("status", "ok") != "ok":
                    cells.append(f"{m['status']} at {m.get('t_diverged', 0) or 0:.2f} s")
                else:
                    cells.append(_cell(m.get(key)))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims_markdown(items: list[dict[str, Any]]) -> str:
    lines = ["| claim | measured | holds |", "|---|---|---|"]
    for c in items:
        lines.append(f"| {c['claim']} | {c['measured']} | {'yes' if c['holds'] else '**no**'} |")
    return "\n".join(lines)


def results_markdown(result: dict[str, Any]) -> str:
    """The results as markdown: the ladder, the claims and the ablation (the README's block)."""
    from arm_control.experiments.factory import ABLATIONS
    from arm_control.experiments.ladder import SCENARIO_NOTES

    parts = ["Scenarios (each a variant of the base scenario, same seed):", ""]
    parts += [f"- `{n}`: {SCENARIO_NOTES[n]}" for n in result["scenarios"]]
    parts += ["", "#### The controller ladder", "", markdown_table(result["scenarios"]), ""]
    parts += ["#### The paper's claims and the project's targets", ""]
    parts += [claims_markdown(result["claims"]), ""]
    if "ablation" in result:
        parts += ["#### Ablation of the AFSMC", ""]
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
