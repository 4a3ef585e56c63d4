"""The output policy of every command: paths checked before any work, files written atomically.

- Every output path is checked up front (`check`): its folder exists or can be made, it is
  not a directory or another non-regular file, its extension is one the writer knows, no
  two outputs of one run share a path, and a file can be created in its folder.
- Every file is written whole or not at all (`atomic_write`): into a temporary file from
  `tempfile` in the same folder, then renamed over the target. A failure or Ctrl-C leaves
  the old file as it was. A folder written as a whole (`staged_folder`) replaces the old
  one with Ctrl-C held back for the two renames, so that one is always there.
- Results that cost time (sweep results, identified weights, a compare folder) are never
  replaced without `--force`; the refusal names `--force` (or `--resume`, where there is one).
- The one exception to atomic writes is an append-only results file (`AppendLog`), written
  line by line and flushed; a reader tolerates its torn last line.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO

from arm_control.errors import OptionError

#: The figure formats matplotlib writes here.
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


@dataclass(frozen=True)
class Output:
    """One output a command will write.

    Attributes:
        option: the option that names it, e.g. "--json", for error messages.
        path: where.
        suffixes: the extensions its writer knows (lower case, with the dot); () for any.
        costly: whether an existing file is results that cost time (then `--force` is
            needed to replace it).
        kind: "file" or "folder".
    """

    option: str
    path: Path
    suffixes: tuple[str, ...] = ()
    costly: bool = False
    kind: str = "file"


def check(outputs: Iterable[Output | None], *, force: bool = False, resume_hint: str = "") -> None:
    """Check every output of a run before any work starts.

    Args:
        outputs: the outputs (None entries are skipped: options not given).
        force: existing costly results may be replaced.
        resume_hint: an option to name beside --force in a refusal, e.g. "--resume".

    Raises:
        OptionError: one line naming the option, the path and what to do.
    """
    seen: dict[Path, str] = {}
    for out in outputs:
        if out is None:
            continue
        p = out.path
        where = f"{out.option} {p}"
        key = Path(os.path.abspath(p))
        if key in seen:
            raise OptionError(f"{where}: the same path as {seen[key]}; give each output its own")
        seen[key] = out.option
        if out.kind == "folder":
            if p.exists() and not p.is_dir():
                raise OptionError(f"{where}: exists and is not a folder")
            folder = p
        else:
            if p.is_dir():
                raise OptionError(f"{where}: is a folder; give a file name")
            if p.exists() and not p.is_file():
                raise OptionError(f"{where}: exists and is not a regular file; will not replace it")
            if out.suffixes and p.suffix.lower() not in out.suffixes:
                got = f"extension {p.suffix!r}" if p.suffix else "no extension"
                raise OptionError(f"{where}: {got}; use one of {', '.join(out.suffixes)}")
            folder = p.parent
        if out.costly and p.exists() and not force and _has_content(p):
            also = f" or {resume_hint}" if resume_hint else ""
            raise OptionError(
                f"{where}: exists and holds results; pass --force to replace it{also}"
            )
        _check_writable(folder, where)


def _has_content(p: Path) -> bool:
    return any(p.iterdir()) if p.is_dir() else True


def _check_writable(folder: Path, where: str) -> None:
    """Check that `folder` can be made (if missing) and written, without making it.

    The nearest folder that exists must be a folder and take a file; nothing is left
    behind, so a refused or interrupted run leaves no empty folder where its output was to go.
    """
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise OptionError(f"{where}: {existing} exists and is not a folder")
    try:
        fd, tmp = tempfile.mkstemp(dir=existing, prefix=".arm-control-check-")
    except OSError as exc:
        raise OptionError(f"{where}: cannot write in {existing} ({exc.strerror})") from None
    try:
        os.write(fd, b"x")
    except OSError as exc:
        raise OptionError(f"{where}: cannot write in {existing} ({exc.strerror})") from None
    finally:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], None]) -> Path:
    """Call write(tmp) on a temporary file beside `path`, then rename it into place.

    `path` then holds either its old contents or the whole new file, never a part, also
    after an error or Ctrl-C in `write`.

    Raises:
        OptionError: `path` exists and is not a regular file, or cannot be written.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise OptionError(f"{path}: exists and is not a regular file; will not replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OptionError(f"{path}: cannot write ({exc.strerror})") from None
    os.close(fd)
    try:
        write(tmp)
        # mkstemp makes the file private; give it the usual permissions of a new file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OptionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _discard(_: object) -> None:
    """Drop a writer's return value (the count of what it wrote)."""


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write `text` to `path` atomically."""
    return atomic_write(path, lambda tmp: _discard(Path(tmp).write_text(text)))


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically."""
    return atomic_write(path, lambda tmp: _discard(Path(tmp).write_bytes(data)))


@contextlib.contextmanager
def staged_folder(path: str | os.PathLike[str], *, force: bool) -> Iterator[Path]:
    """A folder written as a whole: files go to a staging folder beside `path`, which
    replaces `path` when the block ends without error, so no stale file of an earlier run
    is left beside the new ones. On an error or interrupt the staging folder is renamed
    to `<path>.partial` (replacing an older one), keeping what was finished without
    touching `path`.

    Raises:
        OptionError: `path` holds results and `force` is not set, or cannot be written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OptionError(f"{path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise OptionError(f"{path}: exists and holds results; pass --force to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".stage"))
    try:
        # mkdtemp makes the folder private; give it the usual permissions of a new folder.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(stage, 0o777 & ~umask)
        yield stage
    except BaseException:
        with signals_held():
            partial = path.with_name(path.name + ".partial")
            shutil.rmtree(partial, ignore_errors=True)
            if any(stage.iterdir()):
                os.replace(stage, partial)
            else:
                stage.rmdir()
        raise
    # Two renames and a removal that a Ctrl-C must not split: it would leave no `path`.
    with signals_held():
        old = None
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
        os.replace(stage, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back for the block, then acted on as they would have been.

    For a few renames that must happen together. Only in the main thread, where Python
    handles signals; elsewhere the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        got.append(signum)

    before = {s: signal.signal(s, hold) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in before.items():
            # None: a handler installed outside Python, which cannot be put back.
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        if got:
            handler = before[signal.Signals(got[0])]
            if callable(handler):
                handler(got[0], None)  # Python's raises KeyboardInterrupt, the CLI's Terminated
            elif handler == signal.SIG_DFL:
                signal.raise_signal(got[0])


class AppendLog:
    """An append-only results file: one line at a time, flushed, never rewritten.

    The only way the file shrinks is `truncate_to`, which a resume uses to drop a line
    torn by an interruption before appending after it.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self._f: IO[str] | None = None

    def open(self, *, fresh: bool) -> AppendLog:
        """Open for appending; `fresh` makes a new file, refusing to replace one."""
        if fresh and self.path.exists() and self.path.stat().st_size > 0:
            raise OptionError(
                f"{self.path}: exists and holds results; pass --resume to continue it "
                "or --force to replace it"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
        return self

    def truncate_to(self, size: int) -> None:
        with open(self.path, "r+b") as f:
            f.truncate(size)

    def write_lines(self, lines: Iterable[str]) -> None:
        assert self._f is not None, "AppendLog.open() first"
        self._f.write("".join(line + "\n" for line in lines))
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
