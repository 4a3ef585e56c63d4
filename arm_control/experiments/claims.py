"""The paper's claims and this project's targets, each judged as a test with its criterion.

Every claim is one object: `claim` (what is asserted, and by whom), `criterion` (the
measured quantity and its threshold), `measured`, `bound_measured` (for a time claim, what
the physical limit itself achieves on the same run; null otherwise), `ci95` and `verdict`,
which is "holds", "fails", "inconclusive" or "infeasible" and nothing else:

- with episodes (`compare --episodes N`), a comparison of two controllers is paired: both
  run on the same N draws, and the ratio of their mean IAE gets a bootstrap 95% interval
  over the episodes both finished. A claim holds when the whole interval is on its side of
  the threshold, fails when the whole interval is on the other side, and is inconclusive
  when the interval straddles it;
- without episodes, the single-seed ladder decides, and `ci95` is null;
- a run that did not finish (diverged or interrupted) is never judged: a claim that would
  need one is listed under `not_judged` instead;
- a time claim whose criterion the physical limit itself cannot meet on the same run (it
  never enters the band by then, or never stays in it) is "infeasible" on this plant: no
  controller could meet it, so it says nothing about the controller.

Engineering checks (the torque within umax, every run finishing, no controller below its
episode's own bound, every bound solved) are not claims: they are the `checks` list, each
{check, measured, verdict} with the verdict "holds" or "fails".

A paper claim that is not reproduced has the verdict "fails"; the prose says "not
reproduced".
"""

from __future__ import annotations

import math
from typing import Any

from arm_control.experiments import no_de as no_de_mod

#: The relative accuracy of a solved bound's IAE. Its u is feasible and its IAE that of u
#: rolled out, so it can only sit above the true optimum, by what IPOPT's tolerance (1e-8 on
#: the scaled problem) leaves: where a controller saturates throughout, as the optimum does,
#: the two agree to 4e-12 here. A controller below bound x (1 - IAE_RTOL) is a defect.
IAE_RTOL = 1e-6

VERDICTS = ("holds", "fails", "inconclusive", "infeasible")


def _verdict(value: float | None, ci: Any, threshold: float, *, below: bool) -> str:
    """Holds when the interval (or, without one, the value) lies on the claimed side."""
    if ci is None:
        if value is None:
            return "inconclusive"
        return "holds" if (value <= threshold if below else value >= threshold) else "fails"
    lo, hi = ci
    if below:
        return "holds" if hi <= threshold else ("fails" if lo > threshold else "inconclusive")
    return "holds" if lo >= threshold else ("fails" if hi < threshold else "inconclusive")


def _fmt(x: float | None) -> str:
    """A number to 4 significant digits, "-" for None or a number that is not finite."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _time(x: float | None) -> str:
    """A time, "never" for an event that did not happen (None or inf)."""
    return "never" if x is None or math.isinf(x) else f"{_fmt(x)} s"


def _ratio(a: float, b: float) -> float | None:
    """a / b, None where b is 0 or the ratio is not finite: it does not exist."""
    if b == 0:
        return None
    r = a / b
    return r if math.isfinite(r) else None


def _ci(ci: Any) -> str:
    return "" if ci is None else f" [{_fmt(ci[0])}, {_fmt(ci[1])}]"


class _Claims:
    def __init__(self, result: dict[str, Any], records: dict[str, dict[str, Any]] | None):
        self.table = result.get("scenarios", {})
        self.stats = result.get("statistics")
        self.pairs = result.get("paired", {})
        self.bound = result.get("bound", {})
        self.records = records
        self.own = result.get("own_bounds", {})
        self.out: list[dict[str, Any]] = []
        self.checks: list[dict[str, Any]] = []
        self.not_judged: list[str] = []

    def add(
        self,
        claim: str,
        criterion: str,
        measured: str,
        ci: Any,
        verdict: str,
        bound_measured: str | None = None,
    ) -> None:
        self.out.append(
            {
                "claim": claim,
                "criterion": criterion,
                "measured": measured,
                "bound_measured": bound_measured,
                "ci95": None if ci is None else list(ci),
                "verdict": verdict,
            }
        )

    def check(self, check: str, measured: str, ok: bool) -> None:
        self.checks.append(
            {"check": check, "measured": measured, "verdict": "holds" if ok else "fails"}
        )

    def single(self, s: str, c: str) -> dict[str, Any] | None:
        """The single-seed metrics of controller c on s, if that run finished."""
        m = self.table.get(s, {}).get(c)
        return m if m is not None and m.get("status") == "ok" else None

    def why_missing(self, s: str, *controllers: str) -> str:
        """Why a single-seed claim on s has no run to judge: not part of this comparison
        (the scenario or a controller was not asked for), or a run that did not finish."""
        row = self.table.get(s)
        if row is None:
            return f"not run here: this comparison has no {s} scenario"
        absent = [c for c in controllers if c not in row]
        if absent:
            return f"not run here: this comparison has no {', '.join(absent)} on {s}"
        return "a run did not finish"

    def ratio_claim(self, claim: str, s: str, a: str, b: str, threshold: float) -> None:
        """mean IAE of a / mean IAE of b <= threshold, paired over episodes if there are any."""
        criterion = f"IAE {a} / IAE {b} on {s} <= {threshold:g}"
        pair = self.pairs.get(s, {}).get(f"{a}/{b}")
        if pair is not None:
            if pair["ratio"] is None:
                self.not_judged.append(f"{claim} (no episode both finished)")
                return
            measured = f"{_fmt(pair['ratio'])} over {pair['n_pairs']} paired episodes"
            if pair["n_excluded"]:
                measured += f" ({pair['n_excluded']} not finished by both, left out)"
            verdict = _verdict(pair["ratio"], pair["ratio_ci95"], threshold, below=True)
            self.add(claim, criterion, measured, pair["ratio_ci95"], verdict)
            return
        ma, mb = self.single(s, a), self.single(s, b)
        if ma is None or mb is None:
            self.not_judged.append(f"{claim} ({self.why_missing(s, a, b)})")
            return
        r = _ratio(ma["iae"], mb["iae"])
        if r is None:
            self.not_judged.append(f"{claim} (the IAE of {b} on {s} is 0: no ratio)")
            return
        self.add(
            claim,
            criterion + " (single seed)",
            f"{_fmt(ma['iae'])} / {_fmt(mb['iae'])} = {_fmt(r)}",
            None,
            _verdict(r, None, threshold, below=True),
        )

    def time_claim(self, claim: str, s: str, c: str, key: str, threshold: float) -> None:
        """`key` (t_reach or t_settle) of c on s <= threshold, from the scenario's own start.

        The paper's times are for its initial state x(0) = [pi/20, 0]; the episodes start
        within +-0.3 rad of it, which changes the time to reach the band. So the verdict
        comes from the run that starts where the paper does (deterministic: no interval),
        and the episodes' median, with its CI, is given beside it as context.
        """
        criterion = f"{key} of {c} on {s}, from the scenario's initial state, <= {threshold:g} s"
        m = self.single(s, c)
        if m is None:
            self.not_judged.append(f"{claim} ({self.why_missing(s, c)})")
            return
        v = m.get(key)
        measured = "never" if v is None else f"{_fmt(v)} s"
        recs = None if self.records is None else self.records.get(s, {}).get(c)
        if recs:
            import numpy as np

            from arm_control.experiments.statistics import bootstrap_ci

            ok = [r for r in recs if r["status"] == "ok"]
            vals = np.array(
                [np.inf if r["metrics"][key] is None else r["metrics"][key] for r in ok]
            )
            if len(vals):
                # A time that never happened counts as later than any (inf), and is
                # "never", with the count of such episodes: no "inf s [nan, nan]".
                ci = bootstrap_ci(vals, lambda x: np.median(x, axis=1), seed=11, events=True)
                never = int(np.isinf(vals).sum())
                interval = "" if ci is None else f" [{_time(ci[0])}, {_time(ci[1])}]"
                measured += (
                    f"; over {len(vals)} episodes started within +-0.3 rad of it, median "
                    f"{_time(float(np.median(vals)))}{interval}"
                    + (f", {never} of {len(vals)} never" if never else "")
                )
        b = self.bound.get(s, {})
        bv = b.get(key) if b.get("status") == "ok" else None
        bound_measured = None
        if b.get("status") == "ok":
            bound_measured = "never" if bv is None else f"{_fmt(bv)} s"
            own = self.own.get(s, {}).get(f"{key}_median")
            if self.own.get(s):
                bound_measured += f"; over its {self.own[s]['n']} episodes' own bounds, median " + (
                    "never" if own is None else f"{_fmt(own)} s"
                )
        if b.get("status") == "ok" and (bv is None or bv > threshold):
            verdict = "infeasible"
        else:
            verdict = "fails" if v is None else _verdict(v, None, threshold, below=True)
        self.add(claim, criterion, measured, None, verdict, bound_measured)

    def own_bound_claim(self, claim: str, s: str, c: str, threshold: float) -> None:
        """sum IAE of c / sum of the episodes' own bounds on s <= threshold, paired."""
        st = (self.stats or {}).get(s, {}).get(c, {}).get("own_bound")
        criterion = f"sum IAE {c} / sum own bound over the episodes of {s} <= {threshold:g}"
        if st is None or st.get("sum_ratio") is None:
            b = self.bound.get(s, {})
            m = self.single(s, c)
            if m is None or b.get("status") != "ok":
                self.not_judged.append(f"{claim} (no bound or no finished run)")
                return
            r = _ratio(m["iae"], b["iae"])
            if r is None:
                self.not_judged.append(f"{claim} (the bound's IAE on {s} is 0: no ratio)")
                return
            self.add(
                claim,
                f"IAE {c} / bound on {s} <= {threshold:g} (one deterministic run)",
                f"{_fmt(m['iae'])} / {_fmt(b['iae'])} = {_fmt(r)}",
                None,
                _verdict(r, None, threshold, below=True),
            )
            return
        measured = f"{_fmt(st['sum_ratio'])} over {st['n']} episodes, each against its own bound"
        if st["n_bound_failed"]:
            measured += f" ({st['n_bound_failed']} bounds not solved, left out)"
        self.add(
            claim,
            criterion,
            measured,
            st["sum_ratio_ci95"],
            _verdict(st["sum_ratio"], st["sum_ratio_ci95"], threshold, below=True),
        )


def claims(
    result: dict[str, Any],
    records: dict[str, dict[str, Any]] | None = None,
    no_de: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Judge every claim the comparison can decide.

    Args:
        result: the comparison: its single-seed `scenarios` table, and where present its
            `statistics`, `paired` ratios and `bound`.
        records: the episode records, {scenario: {controller: [record]}}, for the medians.
        no_de: the three readings of "DE deactivated" (`experiments.no_de.run`).

    Returns:
        {"claims": [claim objects], "checks": [check objects], "not_judged": [claims left
        out, with why]}.
    """
    c = _Claims(result, records)
    paper, target = "paper", "project target"
    c.time_claim(
        f"afsmc reaches the 0.01 rad band within 0.3 s on nominal ({paper})",
        "nominal",
        "afsmc",
        "t_reach",
        0.3,
    )
    c.time_claim(
        f"afsmc is in the 0.01 rad band for good within 0.3 s on nominal ({paper}'s "
        "0.3 s read as settling)",
        "nominal",
        "afsmc",
        "t_settle",
        0.3,
    )
    if no_de is not None:
        _no_de_claims(c, no_de)
    c.ratio_claim(
        f"afsmc IAE <= 1.5 x oracle IAE on nominal ({target}, aim 1.2)",
        "nominal",
        "afsmc",
        "oracle",
        1.5,
    )
    c.ratio_claim(
        f"DE earns its place: afsmc IAE <= 1/3 of nnsmc_no_de's on nominal ({target})",
        "nominal",
        "afsmc",
        "nnsmc_no_de",
        1 / 3,
    )
    c.ratio_claim(f"afsmc IAE below pd's on nominal ({target})", "nominal", "afsmc", "pd", 1.0)
    for s in ("disturbance", "mismatch", "payload", "noise"):
        c.ratio_claim(
            f"v_FA earns its place: afsmc IAE below nnsmc's on {s} ({target})",
            s,
            "afsmc",
            "nnsmc",
            1.0,
        )
    c.ratio_claim(
        f"afsmc IAE <= 1.5 x oracle IAE on disturbance ({target})",
        "disturbance",
        "afsmc",
        "oracle",
        1.5,
    )
    c.ratio_claim(
        "afsmc beats the oracle under velocity noise (a single-seed finding of the first build)",
        "noise",
        "afsmc",
        "oracle",
        1.0,
    )
    for s, row in c.table.items():
        if "mpc" in row and "afsmc" in row:
            c.ratio_claim(
                f"mpc IAE below afsmc's on {s} (project comparison)", s, "mpc", "afsmc", 1.0
            )
    if "nominal" in c.table:
        c.own_bound_claim(
            f"mpc IAE <= 1.15 x the physical limit on nominal ({target})", "nominal", "mpc", 1.15
        )
    _checks(c, result)
    return {"claims": c.out, "checks": c.checks, "not_judged": c.not_judged}


def _no_de_claims(c: _Claims, no_de: dict[str, Any]) -> None:
    """The paper's "tracks from about 2.2 s without DE", per reading: by tracking until the
    saturation phase, by settling (infeasible where the limit itself cannot settle by
    then), and by the IAE degradation against the trained network's NNSMC."""
    claim = "without DE the arm tracks from about 2.2 s on (paper, Fig. 9), reading"
    b = c.bound.get("nominal", {})
    b_ok = b.get("status") == "ok"
    by = no_de_mod.TRACKS_BY
    nn = c.single("nominal", "nnsmc")
    for reading, r in no_de.items():
        until = r.get("tracks_until")
        feasible = not b_ok or (
            b.get("t_reach") is not None
            and b["t_reach"] <= by
            and (b.get("t_leave") is None or b["t_leave"] >= until)
        )
        bm = None
        if b_ok:
            bm = (
                f"the limit is in the band from {_fmt(b.get('t_reach'))} s to "
                f"{_fmt(b.get('t_leave'))} s"
            )
        c.add(
            f"{claim} `{reading}`",
            f"share of {r['n']} seeds whose NNSMC stays in the band from {by:g} s until the "
            f"saturation phase ({_fmt(until)} s, where the limit leaves it) >= 0.5",
            _fmt(r["tracks"]),
            r["tracks_ci95"],
            _verdict(r["tracks"], r["tracks_ci95"], 0.5, below=False) if feasible else "infeasible",
            bm,
        )
        settle_ok = not b_ok or (b.get("t_settle") is not None and b["t_settle"] <= by)
        c.add(
            f"{claim} `{reading}`, read as settling",
            f"share of {r['n']} seeds whose NNSMC settles in the band by {by:g} s >= 0.5",
            _fmt(r["settled_by"]),
            r["settled_by_ci95"],
            _verdict(r["settled_by"], r["settled_by_ci95"], 0.5, below=False)
            if settle_ok
            else "infeasible",
            None if not b_ok else f"the limit settles at {_fmt(b.get('t_settle'))} s",
        )
        if nn is not None and r.get("iae_median") is not None and nn["iae"] > 0:
            ratio = r["iae_median"] / nn["iae"]
            ci = r.get("iae_median_ci95")
            ci_r = None if ci is None else [ci[0] / nn["iae"], ci[1] / nn["iae"]]
            c.add(
                f"without DE the control degrades (paper, Fig. 9), reading `{reading}`",
                f"median IAE of {r['n']} seeds' NNSMC without DE / IAE of the NNSMC with DE "
                "on nominal >= 1",
                f"{_fmt(r['iae_median'])} / {_fmt(nn['iae'])} = {_fmt(ratio)}",
                ci_r,
                _verdict(ratio, ci_r, 1.0, below=False),
            )


def _checks(c: _Claims, result: dict[str, Any]) -> None:
    """The engineering checks of every scenario: torque, finishing, the own bounds."""
    expected = result.get("controllers")
    for s, row in c.table.items():
        umax = result.get("umax", {}).get(s)
        cut = [n for n, mm in row.items() if mm.get("status") == "interrupted"]
        missing = [n for n in (expected or []) if n not in row]
        if cut or missing:
            # A check about every run of a scenario cannot be judged on part of them.
            why = ", ".join([f"{n} interrupted" for n in cut] + [f"{n} not run" for n in missing])
            c.not_judged.append(f"the applied torque and every run finishing on {s} ({why})")
            continue
        runs = [mm for mm in row.values() if mm.get("status") == "ok"]
        peak = max((mm.get("max_abs_u") or 0.0) for mm in runs) if runs else None
        st = (c.stats or {}).get(s, {})
        ep_peak = max((v.get("max_abs_u") or 0.0) for v in st.values()) if st else None
        if isinstance(umax, list):
            # n hinges: max |u| is the worst joint's, against that joint's own limit, which
            # the table's aggregate no longer says.
            c.not_judged.append(
                f"the applied torque within each joint's umax on {s} (n = {len(umax)} joints: "
                "see simulate --json's metrics_per_joint)"
            )
        elif peak is not None and umax is not None:
            top = max(peak, ep_peak or 0.0)
            c.check(
                f"the applied torque stays within umax = {umax:g} N m on {s}",
                f"max |u| over every run that finished: {_fmt(top)} N m",
                top <= umax + 1e-9,
            )
        bad = [name for name, mm in row.items() if mm.get("status") == "diverged"]
        ep_bad = [
            f"{name} ({v['n_diverged']} of {v['n']})"
            for name, v in st.items()
            if v.get("n_diverged")
        ]
        c.check(
            f"every controller finishes on {s} (single seed" + (" and episodes)" if st else ")"),
            "diverged: " + (", ".join(bad + ep_bad) or "none"),
            not (bad or ep_bad),
        )
        own = [(name, v["own_bound"]) for name, v in st.items() if v.get("own_bound")]
        if own:
            lows = [(name, o["min_ratio"]) for name, o in own if o["min_ratio"] is not None]
            low = min(lows, key=lambda x: x[1]) if lows else None
            c.check(
                f"no controller's IAE is below its episode's own bound on {s}",
                "least IAE / own bound: " + ("-" if low is None else f"{_fmt(low[1])} ({low[0]})"),
                low is None or low[1] >= 1.0 - IAE_RTOL,
            )
            failed = own[0][1]["n_bound_failed"]
            n_eps = st[own[0][0]]["n"]
            c.check(
                f"every episode's own bound is solved on {s}",
                f"{failed} of {n_eps} not solved",
                failed == 0,
            )
