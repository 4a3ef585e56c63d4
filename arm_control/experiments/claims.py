"""The paper's claims and this project's targets, judged on a comparison."""

from __future__ import annotations

from typing import Any


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def claims(
    table: dict[str, dict[str, dict[str, Any]]], umax: float, duration: float
) -> list[dict[str, Any]]:
    """The paper's claims and this project's targets, each with the measured figure.

    Returns:
        One dict per claim that the table can decide: `claim`, `measured` and `holds`.
    """
    out: list[dict[str, Any]] = []

    def iae(s: str, c: str) -> float | None:
        m = table.get(s, {}).get(c)
        return None if m is None or m.get("status") != "ok" else m.get("iae")

    def add(claim: str, measured: str, holds: bool) -> None:
        out.append({"claim": claim, "measured": measured, "holds": bool(holds)})

    nom = table.get("nominal", {})
    if "afsmc" in nom:
        tr = nom["afsmc"].get("t_reach")
        add(
            "afsmc reaches the 0.01 rad band within 0.3 s on nominal (paper: 0.3 s)",
            f"t_reach = {_cell(tr)} s",
            tr is not None and tr <= 0.3,
        )
    if "afsmc" in nom and "oracle" in nom:
        a, o = iae("nominal", "afsmc"), iae("nominal", "oracle")
        if a is not None and o is not None:
            add(
                "afsmc IAE <= 1.5 x oracle IAE on nominal (target 1.2)",
                f"{a:.4g} / {o:.4g} = {a / o:.3f}",
                a <= 1.5 * o,
            )
    if "afsmc" in nom and "nnsmc_no_de" in nom:
        a, n = iae("nominal", "afsmc"), iae("nominal", "nnsmc_no_de")
        if a is not None:
            add(
                "afsmc IAE <= 1/3 of nnsmc_no_de IAE on nominal (DE earns its place)",
                f"{a:.4g} vs {_cell(n)}"
                + ("" if n is not None else " (nnsmc_no_de did not finish)"),
                n is None or a <= n / 3,
            )
        # "Tracks after about 2.2 s" read as: from then on |e| stays in the band.
        m_n = nom["nnsmc_no_de"]
        settle = m_n.get("t_settle")
        settled = settle is not None and settle < duration
        where = (
            f"settles in the band at {_cell(settle)} s" if settled else "never settles in the band"
        )
        add(
            "without DE the arm still tracks, from about 2.2 s on (paper, Fig. 9)",
            f"nnsmc_no_de {where}; first reach {_cell(m_n.get('t_reach'))} s, "
            f"RMS e after 1 s {_cell(m_n.get('rms_error_after_1s'))} rad",
            settled and settle is not None and 1.0 <= settle <= 4.0,
        )
    if "afsmc" in nom and "pd" in nom:
        a, p = iae("nominal", "afsmc"), iae("nominal", "pd")
        if a is not None and p is not None:
            add("afsmc IAE below pd IAE on nominal", f"{a:.4g} vs {p:.4g}", a < p)
    dist = table.get("disturbance", {})
    if "afsmc" in dist and "nnsmc" in dist:
        a, n = iae("disturbance", "afsmc"), iae("disturbance", "nnsmc")
        if a is not None and n is not None:
            add(
                "afsmc IAE below nnsmc IAE on disturbance (v_FA earns its place)",
                f"{a:.4g} vs {n:.4g}",
                a < n,
            )
    if "afsmc" in dist and "oracle" in dist:
        a, o = iae("disturbance", "afsmc"), iae("disturbance", "oracle")
        if a is not None and o is not None:
            add("afsmc IAE <= 1.5 x oracle IAE on disturbance", f"{a / o:.3f}", a <= 1.5 * o)
    for s, row in table.items():
        if "afsmc" in row and "nnsmc" in row:
            a, n = iae(s, "afsmc"), iae(s, "nnsmc")
            if a is not None and n is not None:
                add(f"afsmc IAE at most 5% above nnsmc IAE on {s}", f"{a / n:.3f}", a <= 1.05 * n)
        peak = max((m.get("max_abs_u") or 0.0) for m in row.values())
        add(
            f"the applied torque stays within umax = {umax:g} N m on {s}",
            f"max {peak:.4g} N m",
            peak <= umax,
        )
        bad = [c for c, m in row.items() if m.get("status") != "ok"]
        add(f"every controller finishes on {s}", "diverged: " + (", ".join(bad) or "none"), not bad)
    return out
