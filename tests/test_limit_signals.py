"""A signal stops every solve of the limit at once, in any phase: `bound`, `compare` and
`simulate` with the MPC or the plan exit 130 (SIGINT) or 143 (SIGTERM) saying
"interrupted", never "the solve failed" and never "ok"."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from arm_control.optimal import bound

ROOT = Path(__file__).resolve().parents[1]
#: s, the most a command may take to exit after the signal here: the aim is 2 s, and the
#: machine the tests run on may be shared.
EXIT_WITHIN = 6.0


def _signalled(args: list[str], after: float, sig: int, tmp_path: Path) -> tuple[int, str, float]:
    """Run `arm-control ARGS`, send `sig` `after` s after its first line (the scenario's
    header, printed before any solve), and return (exit code, output, s from the signal to
    the exit)."""
    env = {**os.environ, "ARM_CONTROL_CACHE": str(tmp_path / "cache")}
    p = subprocess.Popen(
        [sys.executable, "-m", "arm_control", *args], cwd=tmp_path, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    assert p.stdout is not None
    lines = [p.stdout.readline()]
    time.sleep(after)
    assert p.poll() is None, "".join(lines)
    p.send_signal(sig)
    sent = time.perf_counter()
    try:
        rest, _ = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        rest, _ = p.communicate()
        raise AssertionError(
            f"still running 120 s after the signal: {''.join(lines)}{rest}"
        ) from None
    return p.returncode, "".join(lines) + rest, time.perf_counter() - sent


def _check(code: int, out: str, took: float, sig: int) -> None:
    assert code == (130 if sig == signal.SIGINT else 143), out
    assert "interrupted" in out or "terminated" in out, out
    assert "the solve failed" not in out and "status ok" not in out, out
    assert took < EXIT_WITHIN, out


CASES = {
    # The single hinge over 30 s on a 2 ms grid: the signal lands in the solve's build
    # (before: it ran to the end, 51 s later, and said "status ok").
    "bound-build": (["bound", "--duration", "30", "--grid-dt", "0.002"], 1.5, signal.SIGINT),
    # Over 30 s, in IPOPT's iterations or a later start (before: "the solve failed:
    # User_Requested_Stop", exit 1). Over 10 s the whole limit took 5.8 s on a faster
    # machine, and was done before the signal: each run here is long enough to be
    # running when the signal comes on any machine, which costs no test time.
    "bound-iterations": (["bound", "--duration", "30"], 6.0, signal.SIGINT),
    "bound-sigterm": (["bound", "--duration", "30"], 4.0, signal.SIGTERM),
    "bound-two-link": (
        [
            "bound",
            "--scenario",
            str(ROOT / "scripts" / "scenarios" / "two_link.toml"),
            "--duration",
            "3",
        ],
        3.0,
        signal.SIGINT,
    ),  # fmt: skip
    # The comparison's limits, the scenario's and each episode's own.
    "compare": (
        [
            "compare",
            "--scenarios",
            "payload",
            "--controllers",
            "pd",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--out-dir",
            "out",
            "--no-rrd",
            "--quiet",
        ],
        8.0,
        signal.SIGINT,
    ),  # fmt: skip
    "simulate-mpc": (
        # 60 s: over 10 s the run took 2.9 s on a faster machine, ending before the signal.
        ["simulate", "--controller", "mpc", "--duration", "60"],
        3.0,
        signal.SIGINT,
    ),  # fmt: skip
    "simulate-plan": (
        ["simulate", "--controller", "afsmc_plan", "--duration", "10"],
        1.0,
        signal.SIGTERM,
    ),  # fmt: skip
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_a_signal_stops_every_solve_at_once(case: str, tmp_path: Path) -> None:
    args, after, sig = CASES[case]
    _check(*_signalled(args, after, sig, tmp_path), sig)


@pytest.mark.slow
def test_a_signal_stops_a_multi_start_sweep_in_process() -> None:
    # Three starts of about a second or more each: the signal lands in the first, and
    # neither of the others runs. The NLP is built first (a build in this process is not
    # interruptible: the command line solves in a worker, which the cases above cover).
    problem = bound.BoundProblem(duration=10.0, grid_dt=0.01)
    bound.solve(problem)
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            bound.solve(problem, starts=["reference", "bang-bang", "reference"])
    finally:
        timer.cancel()
    assert time.perf_counter() - t0 < 1.0 + EXIT_WITHIN
