"""The contract every command keeps, as checks shared by test_properties and test_faults.

A command exits 0 with valid outputs, or 2 (bad input) or 1 (a failed run) with one line
on stderr, or 130 after SIGINT / 143 after SIGTERM with what finished written and marked;
never a traceback, and never a changed pre-existing file that is not one of its outputs.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]

#: The exit codes of the contract.
EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2
#: The exit code after each signal, and the return code of a child killed by it: CPython
#: ends itself with the signal (which a shell also shows as 128 + N) when a KeyboardInterrupt
#: was raised inside C code that ran Python (an import of an extension module), even though
#: the command caught it and printed its line.
SIGNAL_CODES = {
    signal.SIGINT: (130, -signal.SIGINT),
    signal.SIGTERM: (143, -signal.SIGTERM),
}

#: The option -> what it writes, per command: "file" (the extension says the format) or
#: "folder" (a compare folder).
OUTPUT_OPTIONS = {
    "simulate": {"--json": "file", "--plot": "file", "--rrd": "file", "--video": "file"},
    "identify": {"--out": "file", "--json": "file", "--plot": "file"},
    "sweep": {"--out": "file", "--json": "file", "--plot": "file"},
    "compare": {"--out-dir": "folder", "--json": "file"},
    "demo": {"--out-dir": "folder"},
    "bound": {"--json": "file", "--plot": "file"},
    "bench": {"--json": "file"},
}

PNG = b"\x89PNG\r\n\x1a\n"


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(folder: Path) -> dict[str, str]:
    """Every regular file under `folder` (relative path -> sha256)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(folder))] = digest(p)
    return out


def leftovers(folder: Path) -> list[Path]:
    """Temporary files or folders of the output policy left behind under `folder`."""
    bad = []
    for p in folder.rglob(".*"):
        name = p.name
        if name.endswith((".tmp", ".stage")) or ".old-" in name or "arm-control-check" in name:
            bad.append(p)
    return bad


def stderr_lines(err: str, command: str | None) -> list[str]:
    """stderr's lines bar empty ones and the command's one-line warnings."""
    warn = f"arm-control {command}: warning:" if command else "arm-control: warning:"
    return [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(warn)]


def check_error(code: int, err: str, command: str | None) -> str:
    """An exit 1 or 2 says so in one line, starting `arm-control <command>: error:`."""
    assert "Traceback" not in err, err
    lines = stderr_lines(err, command)
    assert len(lines) == 1, f"exit {code}, stderr is not one line:\n{err}"
    prefix = f"arm-control {command}: error:" if command else "arm-control: error:"
    if code == EXIT_INPUT:
        # A usage error before the command is known is argparse's top-level one.
        assert lines[0].startswith((prefix, "arm-control: error:")), lines[0]
    else:
        assert lines[0].startswith(f"arm-control {command}:"), lines[0]
    return lines[0]


# ---------------------------------------------------------------------------------------
# Outputs


def check_file(path: Path, *, torn_ok: bool = False) -> Any:
    """A file is whole and in the format its extension names; returns what it holds.

    Args:
        path: the file.
        torn_ok: a JSON-lines file may end in a line cut short (an interrupted sweep).
    """
    assert path.is_file(), f"{path} is missing"
    data = path.read_bytes()
    suffix = path.suffix.lower()
    if suffix == ".json":
        # The commands write NaN for a metric that has no value, as Python's json does.
        value = json.loads(data.decode("utf-8"))
        assert isinstance(value, dict), f"{path}: not a JSON object"
        return value
    if suffix == ".jsonl":
        return check_jsonl(path, torn_ok=torn_ok)
    if suffix == ".png":
        assert data.startswith(PNG), f"{path}: not a PNG"
        return data
    if suffix == ".pdf":
        assert data.startswith(b"%PDF") and b"%%EOF" in data[-1024:], f"{path}: not a PDF"
        return data
    if suffix == ".svg":
        head = data[:2000]
        assert head.lstrip().startswith((b"<?xml", b"<svg")) and b"<svg" in head, path
        assert data.rstrip().endswith(b"</svg>"), f"{path}: a cut SVG"
        return data
    if suffix == ".mp4":
        assert data[4:8] == b"ftyp", f"{path}: not an MP4"
        return data
    if suffix == ".rrd":
        from arm_control.outputs import recording

        recordings = recording.read_rrd(path)
        assert recordings, f"{path}: no recording"
        return recordings
    if suffix == ".safetensors":
        from arm_control.identification import weights

        return weights.read(path)
    if suffix == ".md":
        text = data.decode("utf-8")
        assert text.strip(), f"{path}: empty"
        return text
    assert data, f"{path}: empty"
    return data


def check_jsonl(path: Path, *, torn_ok: bool = False) -> list[dict[str, Any]]:
    """A sweep's results or a compare checkpoint: a header line, then whole JSON records
    (bar a torn last line), episodes (and a checkpoint's own bounds)."""
    data = path.read_bytes()
    assert data, f"{path}: empty"
    if not data.endswith(b"\n"):
        assert torn_ok, f"{path}: its last line is cut short"
        data = data[: data.rfind(b"\n") + 1]
    rows = [json.loads(line) for line in data.decode("utf-8").splitlines()]
    assert rows and rows[0].get("type") == "header", f"{path}: no header line"
    assert all(r.get("type") in ("episode", "bound") for r in rows[1:]), path
    return rows


def check_folder(path: Path, *, interrupted: bool | None = None) -> dict[str, Any]:
    """A compare folder: every file valid, metrics.json marked as the run ended."""
    assert path.is_dir(), f"{path} is missing"
    for p in path.iterdir():
        assert not p.name.startswith("."), f"{p}: a temporary file in the folder"
        if p.is_file():
            check_file(p, torn_ok=p.suffix == ".jsonl")
    metrics = check_file(path / "metrics.json")
    if interrupted is not None:
        assert metrics.get("interrupted") is interrupted, (path, metrics.get("interrupted"))
    return metrics


def named_outputs(command: str, argv: Sequence[str]) -> dict[str, tuple[str, Path]]:
    """The outputs `argv` names: option -> (kind, path); the last value of an option wins."""
    kinds = OUTPUT_OPTIONS.get(command, {})
    out: dict[str, tuple[str, Path]] = {}
    for i, a in enumerate(argv[:-1]):
        if a in kinds:
            out[a] = (kinds[a], Path(argv[i + 1]))
    return out


def check_outputs(command: str, argv: Sequence[str], cwd: Path) -> None:
    """After exit 0, every output `argv` names exists and is valid."""
    for option, (kind, path) in named_outputs(command, argv).items():
        p = path if path.is_absolute() else cwd / path
        if command == "bound" and option == "--plot" and not p.exists():
            continue  # bound draws its plot only when the replay exists: checked by exit 0
        if kind == "folder":
            check_folder(p, interrupted=False)
        else:
            check_file(p)


# ---------------------------------------------------------------------------------------
# Subprocesses


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"  # the header line arrives when it is printed
    env.setdefault("MUJOCO_GL", "egl")
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _restore_sigint() -> None:
    # A non-interactive shell starts background jobs with SIGINT ignored, and a child
    # inherits that (then Python installs no KeyboardInterrupt handler): restore it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_cli(argv: Sequence[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """`python -m arm_control argv` in `cwd`, to its end."""
    return subprocess.run(
        [sys.executable, "-m", "arm_control", *argv],
        cwd=cwd,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_restore_sigint,
    )


class Child:
    """`python -m arm_control argv` running, with its stdout and stderr read as they come."""

    def __init__(self, argv: Sequence[str], cwd: Path):
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "arm_control", *argv],
            cwd=cwd,
            env=child_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            preexec_fn=_restore_sigint,
        )
        self._out = bytearray()
        self._err = bytearray()
        self._readers = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self._out), daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, self._err), daemon=True),
        ]
        for t in self._readers:
            t.start()

    @staticmethod
    def _read(stream: Any, sink: bytearray) -> None:
        fd = stream.fileno()
        while chunk := os.read(fd, 65536):
            sink.extend(chunk)

    @property
    def stdout(self) -> str:
        return bytes(self._out).decode("utf-8", "replace")

    @property
    def stderr(self) -> str:
        return bytes(self._err).decode("utf-8", "replace")

    def wait_for(self, needles: Iterable[str], timeout: float = 90) -> bool:
        """Wait until one of `needles` is on stdout or stderr, or the child ended."""
        wanted = tuple(n.encode() for n in needles)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(n in self._out or n in self._err for n in wanted):
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.01)
        raise AssertionError(f"no {needles} within {timeout} s:\n{self.stdout}\n{self.stderr}")

    def signal(self, sig: int) -> float:
        """Send `sig` unless the child ended; returns when it was sent (monotonic s)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return time.monotonic()

    def finish(self, timeout: float = 120) -> int:
        code = self.proc.wait(timeout=timeout)
        for t in self._readers:
            t.join(timeout=10)
        self.proc.stdout.close()  # type: ignore[union-attr]
        self.proc.stderr.close()  # type: ignore[union-attr]
        return code


def check_ctrl_c_within_2_s(argv: Sequence[str], cwd: Path, delay: float) -> None:
    """`arm-control argv` in a child, SIGINT `delay` s after its header line: it exits 130
    within 2 s, with no traceback and the interrupt's one line last."""
    child = Child(list(argv), cwd)
    child.wait_for(["scenario "])
    time.sleep(delay)
    sent = child.signal(signal.SIGINT)
    code = child.finish()
    assert time.monotonic() - sent < 2.0, child.stderr
    assert code == SIGNAL_CODES[signal.SIGINT][0], child.stderr
    assert "Traceback" not in child.stderr, child.stderr
    assert "interrupted;" in child.stderr.splitlines()[-1], child.stderr
