"""The limit's derivatives compiled to machine code: the interpreted solve's bits, a signal
stops the compiling at once, and a compiler that fails leaves the solve interpreted."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from arm_control.errors import OptionError
from arm_control.optimal import bound_n as bn
from arm_control.optimal import compiled, solves
from arm_control.resources import MODELS_DIR

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = MODELS_DIR / "two_link.xml"
REFERENCE = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))
Q0 = (np.pi / 20, 0.0)

needs_cc = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler on PATH")


def _solve(monkeypatch: pytest.MonkeyPatch, mode: str, **kwargs) -> bn.BoundN:
    monkeypatch.delenv(compiled.MODE_ENV, raising=False)
    monkeypatch.setattr(bn, "COMPILE", mode)
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    return bn.solve(model, REFERENCE, horizon=0.2, control_dt=0.01, q0=Q0, **kwargs)


@needs_cc
@pytest.mark.parametrize("derivatives", ["segments", "casadi"])
@pytest.mark.parametrize("payload", [False, True], ids=["one_arm", "payload"])
def test_a_compiled_limit_gives_the_interpreted_solves_bits(monkeypatch, payload, derivatives):
    monkeypatch.setattr(bn, "DERIVATIVES", derivatives)
    kwargs = {}
    if payload:  # two segment functions, both compiled
        after = mujoco.MjModel.from_xml_path(str(TWO_LINK))
        after.body_mass[-1] *= 1.5
        kwargs["payload"] = (10, after)
    interpreted = _solve(monkeypatch, "never", **kwargs)
    fast = _solve(monkeypatch, "always", **kwargs)
    assert not interpreted.compiled and fast.compiled
    assert fast.success and fast.iterations == interpreted.iterations
    assert fast.iae == interpreted.iae  # to the bit, not to a tolerance
    np.testing.assert_array_equal(fast.u, interpreted.u)
    np.testing.assert_array_equal(fast.q_nodes, interpreted.q_nodes)


def test_a_compiler_that_fails_leaves_the_solve_interpreted_with_a_warning(monkeypatch, tmp_path):
    broken = tmp_path / "cc"
    broken.write_text("#!/bin/sh\necho 'cc: out of order' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv(compiled.COMPILER_ENV, str(broken))
    interpreted = _solve(monkeypatch, "never")
    with pytest.warns(UserWarning, match="not compiled"):
        res = _solve(monkeypatch, "always")
    assert not res.compiled and res.success
    np.testing.assert_array_equal(res.u, interpreted.u)


def test_no_compiler_is_named_none_and_found_on_path(monkeypatch, tmp_path):
    monkeypatch.setenv(compiled.COMPILER_ENV, "none")
    assert compiled.compiler() is None
    monkeypatch.setenv(compiled.COMPILER_ENV, "")
    assert compiled.compiler() is None
    cc = tmp_path / "mycc"
    cc.write_text("#!/bin/sh\n")
    cc.chmod(0o755)
    monkeypatch.setenv(compiled.COMPILER_ENV, str(cc))
    assert compiled.compiler() == str(cc)
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(compiled.COMPILER_ENV)
    assert compiled.compiler() is None  # gcc, cc and clang are not in tmp_path


def test_auto_compiles_the_large_limits_only(monkeypatch):
    """The rule's boundary, on the segments of the shipped arms (COMPILE_FROM's comment)."""
    monkeypatch.delenv(compiled.MODE_ENV, raising=False)
    from arm_control.plant import rigid_body as rb

    seven = rb.hinge_tree(mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seven_link.xml")))
    two = rb.hinge_tree(mujoco.MjModel.from_xml_path(str(TWO_LINK)))
    seven_segment = bn.interval_function(seven, 1)  # one physics step a node on seven links
    two_segment = bn.interval_function(two, 10)  # the 10 ms interval of two links
    monkeypatch.setattr(bn, "COMPILE", "auto")
    assert bn.compiles(10_000, seven_segment)  # seven links over 10 s
    assert bn.compiles(2_000, seven_segment)  # over 2 s
    assert not bn.compiles(200, seven_segment)  # over 0.2 s
    assert not bn.compiles(1_000, two_segment)  # two links over 10 s
    monkeypatch.setattr(bn, "COMPILE", "never")
    assert not bn.compiles(10**6, seven_segment)
    monkeypatch.setattr(bn, "COMPILE", "always")
    assert bn.compiles(1, two_segment)
    monkeypatch.setattr(bn, "COMPILE", "sometimes")
    with pytest.raises(OptionError, match="COMPILE must be auto, always or never"):
        bn.compiles(1, two_segment)
    monkeypatch.setattr(bn, "COMPILE", "never")
    monkeypatch.setenv(compiled.MODE_ENV, "always")  # the variable overrides the constant
    assert bn.compiles(1, two_segment)
    monkeypatch.setenv(compiled.MODE_ENV, "yes")
    with pytest.raises(OptionError, match=r"\$ARM_CONTROL_COMPILE must be auto, always or never"):
        bn.compiles(1, two_segment)


def _descendants(pid: int) -> set[int]:
    out: set[int] = set()
    for child in solves.children(pid):
        out |= {child} | _descendants(child)
    return out


def _name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _signal_while_compiling(args: list[str], env: dict[str, str], sig: int,
                            cwd: Path) -> tuple[int, str, float, set[int]]:  # fmt: skip
    """Run `python ARGS`, send `sig` once a C compiler runs below it, and return (exit code,
    output, s from the signal to the exit, every process below it at the signal)."""
    p = subprocess.Popen([sys.executable, *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)  # fmt: skip
    try:
        compiling: set[int] = set()
        deadline = time.monotonic() + 120
        while not compiling and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
            compiling = {c for c in _descendants(p.pid) if _name(c) in ("cc1", "gcc", "cc")}
        assert compiling, f"no compiler seen running: {p.communicate()[0]}"
        below = _descendants(p.pid)
        p.send_signal(sig)
        sent = time.monotonic()
        out, _ = p.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    time.sleep(0.5)
    return p.returncode, out, took, {c for c in below if _alive(c)}


@needs_cc
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_signal_stops_the_compiling_at_once_and_the_compiler_with_it(sig, tmp_path):
    """`bound` solves in a pool's worker, which compiles in place; the parent kills it and
    what it started."""
    scenario = ROOT / "scripts" / "scenarios" / "two_link.toml"
    env = {**os.environ, "ARM_CONTROL_CACHE": str(tmp_path / "cache"), compiled.MODE_ENV: "always"}
    code, out, took, left = _signal_while_compiling(
        ["-m", "arm_control", "bound", "--scenario", str(scenario), "--duration", "1"], env, sig,
        tmp_path,
    )  # fmt: skip
    assert code == (130 if sig == signal.SIGINT else 143), out
    assert "interrupted" in out or "terminated" in out, out
    assert "the solve failed" not in out and "status ok" not in out, out
    assert took < 6.0, out  # the aim is 2 s; the machine may be shared
    assert not left, f"left running: {left}"


#: A limit solved in this very process (no pool's worker): `compiled.derivatives` compiles
#: in a worker of its own, which a signal kills with its compiler.
_IN_PROCESS = """
import mujoco, numpy as np
from arm_control.optimal import bound_n as bn
from arm_control.resources import MODELS_DIR
model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml"))
ref = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))
bn.solve(model, ref, horizon=0.5, control_dt=0.01, q0=(0.15, 0.0))
print("solved")
"""


@needs_cc
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_a_signal_stops_the_compiling_worker_of_a_solve_in_process(sig, tmp_path):
    env = {**os.environ, compiled.MODE_ENV: "always"}
    code, out, took, left = _signal_while_compiling(["-c", _IN_PROCESS], env, sig, tmp_path)
    # Python's own ending of an uncaught interrupt: killed by the signal it got.
    assert code == -sig, out
    assert "solved" not in out, out
    assert took < 6.0, out
    assert not left, f"left running: {left}"
