"""The Markdown the project writes, read back by a Markdown parser: every table keeps its
columns, and every claim its verdict in the verdict column."""

from __future__ import annotations

import json
from pathlib import Path

from markdown_it import MarkdownIt

from arm_control.experiments.claims import VERDICTS
from arm_control.outputs import report

ROOT = Path(__file__).resolve().parent.parent


def _tables(text: str) -> list[list[list[str]]]:
    """Every table of `text` as rendered by markdown-it (GFM tables): rows of cell texts,
    the header row first."""
    tokens = MarkdownIt("commonmark").enable("table").parse(text)
    tables: list[list[list[str]]] = []
    row: list[str] | None = None
    for i, tok in enumerate(tokens):
        if tok.type == "table_open":
            tables.append([])
        elif tok.type == "tr_open":
            row = []
        elif tok.type in ("th_open", "td_open"):
            inline = tokens[i + 1]
            assert row is not None
            # The text as rendered: escapes resolved, emphasis markers dropped.
            kids = inline.children or [] if inline.type == "inline" else []
            row.append("".join(k.content for k in kids if k.type in ("text", "code_inline")))
        elif tok.type == "tr_close":
            assert row is not None
            tables[-1].append(row)
    return tables


def _check_claims_tables(text: str, where: str) -> int:
    """Every table keeps as many cells per row as its header; in each claims or checks
    table the verdict column holds a verdict. Returns how many claim rows were read."""
    tables = _tables(text)
    assert tables, where
    claim_rows = 0
    for t in tables:
        head = t[0]
        for row in t[1:]:
            assert len(row) == len(head), (where, head, row)
        if head[-1] == "verdict":
            for row in t[1:]:
                word = row[-1].split("(")[0].strip()
                assert word in VERDICTS, (where, row)
                claim_rows += head[0] == "claim"
    return claim_rows


def test_a_pipe_in_a_cell_is_escaped_and_keeps_its_column():
    md = report.table(["claim", "verdict"], [["max |u| <= umax", "holds"], ["a\\|b", "fails"]])
    rows = _tables(md)[0]
    assert rows[1] == ["max |u| <= umax", "holds"]
    assert rows[2] == ["a\\|b", "fails"]


def test_the_results_page_and_a_report_parse_with_every_verdict_in_its_column(tmp_path):
    results = (ROOT / "docs" / "results.md").read_text()
    assert _check_claims_tables(results, "docs/results.md") > 0
    result = json.loads((ROOT / "docs" / "results" / "compare.json").read_text())
    md = report.report_markdown(result, ["iae_over_bound.png"])
    assert _check_claims_tables(md, "report.md") == len(result["claims"])
    # A claim whose text holds pipes, as the torque checks once did, stays in its row.
    result = dict(result)
    result["claims"] = [dict(result["claims"][0], claim="max |u| | over | runs")]
    assert _check_claims_tables(report.report_markdown(result, []), "report.md") == 1


def test_the_terminal_summary_orders_by_ratio_and_says_what_is_missing():
    result = {
        "settings": {"episodes": 3},
        "statistics": {
            "nominal": {
                "pd": {"own_bound": {"sum_ratio": 9.5, "n_diverged": 0}},
                "afsmc": {"own_bound": {"sum_ratio": 1.25, "n_diverged": 1}},
                "smc": {"own_bound": {"sum_ratio": None, "n_diverged": 3}},
            }
        },
        "claims": [{"verdict": "holds"}, {"verdict": "fails"}, {"verdict": "holds"}],
    }
    lines = report.summary_lines(result)
    assert "3 episodes a scenario" in lines[0]
    assert lines[1].split(":", 1)[1].strip() == "afsmc 1.25 (1 lost), pd 9.5, smc - (3 lost)"
    assert lines[2] == "The paper's claims, 3 readings: fails 1, holds 2."
    assert report.summary_lines({})[1:] == []
