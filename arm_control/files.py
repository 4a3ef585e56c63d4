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
- One writer at a time: every costly output is held under an advisory lock (`fcntl.flock`
  on a hidden `.<name>.lock` beside it, and on the output itself where it exists, so that
  a second name of one file, a hard link, meets the same lock) from the check to the end
  of the run; a second run on it is refused at once, naming the holder's PID (`lock`,
  `release_locks`). The refusal
  to replace results without --force is made again at the moment of replacing.
- No output destroys an input of its run: every input read (`check_input`, and the
  cache) is checked against the run's outputs (`not_an_output`), --force or not.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from arm_control import interrupts
from arm_control.errors import OptionError

#: The figure formats matplotlib writes here.
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")

#: The longest file name (one path component) the file systems here take, bytes.
NAME_MAX = 255
#: The suffix of the folder where an interrupted folder output keeps what it finished.
PARTIAL = ".partial"


def short_name(name: str, room: int) -> str:
    """`name` if it takes at most `room` bytes, else its start and a hash of the whole name
    (so still one name per output): for the hidden temporary and lock names made from an
    output's name, which must fit NAME_MAX however long a legal name the user gave.

    Args:
        name: a file name (one component).
        room: bytes it may take.
    """
    raw = os.fsencode(name)
    if len(raw) <= room:
        return name
    digest = hashlib.sha256(raw).hexdigest()[:16]
    # fsdecode keeps a multibyte character cut in two as the same bytes (surrogateescape).
    return f"{os.fsdecode(raw[: max(0, room - 17)])}~{digest}"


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
        lock: held under a lock for the run even if not costly (sweep results, resumed).
    """

    option: str
    path: Path
    suffixes: tuple[str, ...] = ()
    costly: bool = False
    kind: str = "file"
    lock: bool = False  # held under the run's lock also when not costly (a resumable file)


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
    seen_inodes: dict[tuple[int, int], str] = {}
    taken: list[Path] = []
    added = len(_OUTPUTS)
    try:
        for out in outputs:
            if out is not None:
                _check_one(out, seen, seen_inodes, taken, force=force, resume_hint=resume_hint)
                _OUTPUTS.append(out)
    except BaseException:
        del _OUTPUTS[added:]
        for lf in taken:
            _release(lf)
        raise


#: The outputs of the run in progress (from `check` and `add_output`), until
#: `release_locks`: every input the run reads is checked against them (`not_an_output`).
_OUTPUTS: list[Output] = []


def add_output(out: Output) -> None:
    """Count `out` among the run's outputs without the checks of `check` (a folder the run
    may remove, such as compare's `<out>.partial`), so that no input may lie there."""
    _OUTPUTS.append(out)


def _inside(path: str, folder: str) -> bool:
    """Whether the real path `path` is `folder` or lies under it (both real paths)."""
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def not_an_output(path: str | os.PathLike[str], what: str) -> None:
    """Refuse an input of the run that an output of the run would destroy.

    An input may not be an output file (by its real path or, for a second name of the
    same file, its device and inode), and may not lie in a folder the run writes as a
    whole (that folder is replaced, and everything in it goes); an input folder (the
    cache) may not hold such a folder either, or be one.

    Raises:
        OptionError: naming the output's option, the output and the input.
    """
    if not _OUTPUTS:
        return
    real = os.path.realpath(path)
    for out in _OUTPUTS:
        o = os.path.realpath(out.path)
        where = f"{out.option} {out.path}"
        if out.kind == "folder":
            if _inside(real, o):
                raise OptionError(
                    f"{where}: holds the {what} {path} that this run reads, and is replaced "
                    "as a whole: the run would delete its own input (even with --force); "
                    "write the results to a folder of their own"
                )
            if os.path.isdir(real) and _inside(o, real):
                raise OptionError(
                    f"{where}: lies in the {what} {path} that this run reads, and would "
                    "replace part of it; write the results to a folder of their own"
                )
        elif real == o or _same_file(path, out.path):
            raise OptionError(
                f"{where}: is the {what} this run reads ({path}); it would be overwritten "
                "(even with --force); give the output a path of its own"
            )


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def _check_one(
    out: Output,
    seen: dict[Path, str],
    seen_inodes: dict[tuple[int, int], str],
    taken: list[Path],
    *,
    force: bool,
    resume_hint: str,
) -> None:
    p = out.path
    where = f"{out.option} {p}"
    key = Path(os.path.abspath(p))
    if key in seen:
        raise OptionError(f"{where}: the same path as {seen[key]}; give each output its own")
    seen[key] = out.option
    try:
        st = os.stat(p)
        inode: tuple[int, int] | None = (st.st_dev, st.st_ino)
    except OSError:
        inode = None
    if inode is not None:
        if inode in seen_inodes:
            raise OptionError(
                f"{where}: the same file as {seen_inodes[inode]} under another name; give "
                "each output its own"
            )
        seen_inodes[inode] = out.option
    _check_name(p, where)
    if out.kind == "folder":
        if p.exists() and not p.is_dir():
            raise OptionError(f"{where}: exists and is not a folder")
        if len(os.fsencode(Path(os.path.abspath(p)).name + PARTIAL)) > NAME_MAX:
            raise OptionError(
                f"{where}: a name over {NAME_MAX - len(PARTIAL)} bytes leaves no room for "
                f"<name>{PARTIAL}, where an interrupted run keeps what it finished; shorten it"
            )
        real, cwd = os.path.realpath(p), os.path.realpath(os.getcwd())
        if real == cwd or cwd.startswith(real.rstrip(os.sep) + os.sep):
            raise OptionError(
                f"{where}: is the working folder or one above it; a folder written as a "
                "whole must be a folder of its own"
            )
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
    _check_writable(folder, where)
    if out.costly or out.lock:
        # Before the refusal below: a run in progress is named as such.
        if lock_file(p) not in _LOCKS:
            taken.append(lock(p, where))
    if out.costly and p.exists() and not force and _has_content(p):
        also = f" or {resume_hint}" if resume_hint else ""
        raise OptionError(f"{where}: exists and holds results; pass --force to replace it{also}")


def check_name(p: Path, where: str) -> None:
    """Every component of the path fits the file system, and no folder above is a loop.

    Raises:
        OptionError: naming `where` and what is wrong.
    """
    _check_name(p, where)


def _check_name(p: Path, where: str) -> None:
    for part in Path(os.path.abspath(p)).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise OptionError(
                f"{where}: a path component is longer than {NAME_MAX} bytes "
                f"({len(os.fsencode(part))}), more than a file name may have"
            )
    try:
        os.path.realpath(p, strict=False)
        parent = Path(os.path.abspath(p)).parent
        while not parent.exists() and not parent.is_symlink():
            parent = parent.parent
        if parent.is_symlink() or not parent.is_dir():
            parent.stat()  # a dangling link or a loop raises here
    except OSError as exc:
        raise OptionError(f"{where}: {exc.strerror} in the folders above it") from None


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


def unusable_folder(folder: Path) -> str | None:
    """Why files cannot be kept in `folder` (e.g. "/x is not a folder"), or None if they can:
    the folder, or the nearest folder above it that exists, is a folder this user may
    write. Nothing is made (for a default folder, such as a cache, that may be done without).
    """
    existing = folder
    while not existing.exists() and existing.parent != existing:
        if existing.is_symlink():
            return f"{existing} is a dangling symbolic link"
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable"
    return None


#: The locks this process holds: lock file -> (open file, folders made for it).
_LOCKS: dict[Path, tuple[IO[str], list[Path]]] = {}


def lock_file(path: str | os.PathLike[str]) -> Path:
    """The hidden lock file beside `path`: `.<name>.lock` in its real folder, so that every
    spelling of one output (relative, `sub/..`, through a symlinked folder) shares one."""
    p = Path(os.path.abspath(path))
    if not p.name:
        raise OptionError(f"{path}: names the root folder; name a file or folder in it")
    return Path(os.path.realpath(p.parent)) / f".{short_name(p.name, NAME_MAX - 6)}.lock"


def lock(path: str | os.PathLike[str], where: str | None = None) -> Path:
    """Hold `path` for this run: an exclusive `fcntl.flock` on its lock file, until
    `release_locks` (or the process ends: the kernel drops the lock with the process).

    Missing folders above `path` are made (and removed again by `release_locks` if left
    empty), so that two runs always meet at the same lock file.

    Raises:
        OptionError: another process holds it (naming its PID), or the lock file cannot be
            made.
    """
    import fcntl

    where = where or str(path)
    lf = lock_file(path)
    if lf in _LOCKS:
        return lf
    made: list[Path] = []
    try:
        folder = lf.parent
        missing = []
        while not folder.exists():
            missing.append(folder)
            folder = folder.parent
        for f in reversed(missing):
            f.mkdir()
            made.append(f)
        while True:
            fh = _open_lock_file(lf)
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown"
                fh.close()
                _remove_made(made)
                raise OptionError(
                    f"{where}: in use by another run (PID {holder}); wait for it to end "
                    "or write elsewhere"
                ) from None
            # The holder before us may have removed the file after we opened it: then
            # the lock is on a file nobody else can see; take the one that is there.
            try:
                same = os.stat(lf).st_ino == os.fstat(fh.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            fh.close()
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
    except OSError as exc:
        _remove_made(made)
        raise OptionError(f"{where}: cannot make its lock file {lf} ({exc.strerror})") from None
    try:
        inode = _lock_inode(path, where)
    except BaseException:
        fh.close()
        with contextlib.suppress(OSError):
            lf.unlink()
        _remove_made(made)
        raise
    _LOCKS[lf] = (fh, made)
    if inode is not None:
        _INODE_LOCKS[lf] = inode
    return lf


#: The output files (and folders) themselves that this process holds: lock file -> the
#: descriptor `flock`ed on the output, so that a second name (a hard link) meets the lock.
_INODE_LOCKS: dict[Path, int] = {}


def _open_lock_file(lf: Path) -> IO[str]:
    """The lock file, made if missing; never through a link planted at its name (the PID
    written into it would truncate the file the link names)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    return os.fdopen(os.open(lf, flags, 0o666), "r+", encoding="utf-8")


def _lock_inode(path: str | os.PathLike[str], where: str) -> int | None:
    """An exclusive `flock` on the output itself, if it exists: one file under two names
    (hard links) has two lock files beside it, but one inode.

    Returns:
        The locked descriptor, or None where there is nothing to lock (a new output).

    Raises:
        OptionError: another run holds the file under another name (naming its PID where
            /proc/locks tells it).
    """
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0) | os.O_NONBLOCK)
    except OSError:  # missing, or unreadable: the lock beside it stands alone
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        st = os.fstat(fd)
        os.close(fd)
        raise OptionError(
            f"{where}: in use by another run (PID {_flock_holder(st) or 'unknown'}) under "
            "another name of the same file (a hard link); wait for it to end or write "
            "elsewhere"
        ) from None
    except OSError:
        os.close(fd)
        return None
    return fd


def _flock_holder(st: os.stat_result) -> str | None:
    """The PID holding an flock on the file of `st`, from Linux's /proc/locks, or None."""
    want = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as f:
            for line in f:
                parts = line.split()
                # "1: FLOCK  ADVISORY  WRITE 1234 08:02:56789 0 EOF"
                if len(parts) > 5 and parts[1] == "FLOCK" and parts[5] == want:
                    return parts[4]
    except OSError:
        pass
    return None


def _remove_made(made: list[Path]) -> None:
    for f in reversed(made):
        with contextlib.suppress(OSError):
            f.rmdir()


def release_locks() -> None:
    """Let go of every lock this process holds, removing the lock files (and the empty
    folders made for them)."""
    for lf in list(_LOCKS):
        _release(lf)
    # The run is over: its outputs no longer constrain what a next run (in-process) reads.
    _OUTPUTS.clear()


def _release(lf: Path) -> None:
    fh, made = _LOCKS.pop(lf)
    inode = _INODE_LOCKS.pop(lf, None)
    if inode is not None:
        os.close(inode)
    with contextlib.suppress(OSError):
        lf.unlink()
    fh.close()
    _remove_made(made)


def check_input(
    path: str | os.PathLike[str], what: str, limit: int, error: type[Exception] = OptionError
) -> None:
    """Refuse an input that exists but is not a regular file (a FIFO would block, a device
    such as /dev/zero would be read until memory runs out), or is larger than `limit`
    bytes, before anything reads it. A missing file or a folder is left to the caller, which
    names it in its own words. An input that an output of the run would destroy is refused
    too (`not_an_output`).

    Raises:
        error: one line naming the path and what it is.
        OptionError: an output of the run would destroy the input.
    """
    not_an_output(path, what)
    check_regular(path, what, limit, error)


def check_regular(
    path: str | os.PathLike[str], what: str, limit: int, error: type[Exception] = OptionError
) -> None:
    """`check_input` without the check against the run's outputs: for a file the run
    both reads and writes (a resume file).

    Raises:
        error: the file exists and is not a regular file, or is larger than `limit` bytes.
    """
    import stat

    try:
        st = os.stat(path)
    except OSError:
        return
    if stat.S_ISDIR(st.st_mode):
        return
    if not stat.S_ISREG(st.st_mode):
        kind = "a named pipe" if stat.S_ISFIFO(st.st_mode) else "a device or socket"
        raise error(f"{path}: is {kind}, not a regular file; a {what} must be a regular file")
    if st.st_size > limit:
        raise error(f"{path}: {st.st_size} bytes, more than the {limit} bytes a {what} may have")


def atomic_write(
    path: str | os.PathLike[str], write: Callable[[str], None], *, replace: bool = True
) -> Path:
    """Call write(tmp) on a temporary file beside `path`, then rename it into place.

    `path` then holds either its old contents or the whole new file, never a part, also
    after an error or Ctrl-C in `write`.

    Args:
        path: the file.
        write: writes the whole file at the path it is given.
        replace: False for results that must not replace a file without --force: the file
            is then linked into place only if `path` does not exist at that moment, and
            otherwise kept beside it as `<stem>-<PID><suffix>`.

    Raises:
        OptionError: `path` exists and is not a regular file, or cannot be written, or
            (with replace False) appeared while the file was written.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise OptionError(f"{path}: exists and is not a regular file; will not replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # mkstemp adds 8 characters between prefix and suffix.
        prefix = f".{short_name(path.name, NAME_MAX - 14)}."
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    except OSError as exc:
        raise OptionError(f"{path}: cannot write ({exc.strerror})") from None
    os.close(fd)
    try:
        write(tmp)
        # mkstemp makes the file private; give it the usual permissions of a new file.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        if replace:
            os.replace(tmp, path)
        else:
            _link_new(Path(tmp), path)
    except OptionError:
        raise
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OptionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _link_new(tmp: Path, path: Path) -> None:
    """Put `tmp` at `path` only if nothing is there now (a link fails on an existing name)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        tag = f"-{os.getpid()}{path.suffix}"
        kept = path.with_name(short_name(path.stem, NAME_MAX - len(tag)) + tag)
        os.replace(tmp, kept)
        raise OptionError(
            f"{path}: a file appeared there during this run; not replaced without --force; "
            f"this run's result is in {kept}"
        ) from None
    tmp.unlink()


def _discard(_: object) -> None:
    """Drop a writer's return value (the count of what it wrote)."""


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write `text` to `path` atomically."""
    return atomic_write(path, lambda tmp: _discard(Path(tmp).write_text(text)))


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` atomically."""
    return atomic_write(path, lambda tmp: _discard(Path(tmp).write_bytes(data)))


@contextlib.contextmanager
def staged_folder(
    path: str | os.PathLike[str], *, force: bool, kept: tuple[str, ...] = ()
) -> Iterator[Path]:
    """A folder written as a whole: files go to a staging folder beside `path`, which
    replaces `path` when the block ends without error, so no stale file of an earlier run
    is left beside the new ones. On an error or interrupt the staging folder is renamed
    to `<path>.partial` (replacing an older one), keeping what was finished without
    touching `path`.

    Args:
        path: the folder.
        force: replace a `path` that holds results.
        kept: names of files that `<path>.partial` may already hold, whole, from this run
            (a checkpoint written there as the run went): an existing one is kept as it is
            rather than replaced by the staging folder's copy, which may be cut short.
            Every other file of the staging folder is moved into `<path>.partial`.

    Raises:
        OptionError: `path` holds results when the block ends and `force` is not set (the
            files written are then in `<path>.partial`), or it cannot be written.
    """
    path = Path(path)
    if path.is_symlink():
        # A link to a folder: the folder it names is replaced, the link kept.
        path = Path(os.path.realpath(path))
    if path.exists() and not path.is_dir():
        raise OptionError(f"{path}: exists and is not a folder")
    # Whether `path` holds results is checked at the moment of replacing (below), so that
    # what this run writes is kept in `<path>.partial` if it may not replace them.
    path.parent.mkdir(parents=True, exist_ok=True)
    hidden = short_name(path.name, NAME_MAX - 16)  # with ".", ".", 8 random, ".stage"
    stage = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{hidden}.", suffix=".stage"))
    partial = path.with_name(path.name + PARTIAL)

    def keep_partial() -> None:
        if not partial.is_dir():
            if any(stage.iterdir()):
                os.replace(stage, partial)
            else:
                stage.rmdir()
            return
        # Merged, not replaced: the partial folder may hold what this run finished before
        # (its checkpoint), which the staging folder's copy of it must not undo.
        for entry in stage.iterdir():
            target = partial / entry.name
            if entry.name in kept and target.is_file():
                continue
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target, ignore_errors=True)
            os.replace(entry, target)
        shutil.rmtree(stage, ignore_errors=True)

    try:
        # mkdtemp makes the folder private; give it the usual permissions of a new folder.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(stage, 0o777 & ~umask)
        yield stage
    except OptionError as exc:
        with signals_held():
            keep_partial()
        # The error names a file in the hidden staging folder: name the output instead,
        # and where what was written went.
        message = str(exc).replace(str(stage), str(path))
        saved = f"; the files written are in {partial}" if partial.exists() else ""
        raise OptionError(message + saved) from None
    except BaseException:
        with signals_held():
            keep_partial()
        raise
    # Two renames and a removal that a Ctrl-C must not split: it would leave no `path`.
    with signals_held():
        if not force and path.is_dir() and any(path.iterdir()):
            # Results that appeared while this run ran (another program wrote them):
            # not replaced without --force, checked again now, at the moment of replacing.
            keep_partial()
            raise OptionError(
                f"{path}: results appeared there during this run; not replaced without "
                f"--force; this run's files are in {partial}"
            )
        old = None
        if path.exists():
            tag = f".old-{os.getpid()}"
            old = path.with_name(f".{short_name(path.name, NAME_MAX - 1 - len(tag))}{tag}")
            os.replace(path, old)
        os.replace(stage, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def signals_held() -> contextlib.AbstractContextManager[object]:
    """SIGINT and SIGTERM held back for the block, then acted on as they would have been
    (for a few renames that must happen together); see `interrupts.held`."""
    return interrupts.held()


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
        try:
            if fresh and self.path.is_symlink():
                # A link to a missing file: a new file replaces the link, as an atomic write
                # does, rather than being made wherever the link points.
                self.path.unlink()
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "a", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise OptionError(f"{self.path}: cannot write ({exc.strerror or exc})") from None
        return self

    def truncate_to(self, size: int) -> None:
        try:
            with open(self.path, "r+b") as f:
                f.truncate(size)
        except OSError as exc:
            raise OptionError(f"{self.path}: cannot write ({exc.strerror or exc})") from None

    def write_lines(self, lines: Iterable[str]) -> None:
        assert self._f is not None, "AppendLog.open() first"
        try:
            same = os.stat(self.path).st_ino == os.fstat(self._f.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            raise OptionError(
                f"{self.path}: removed or replaced by another program during this run; "
                "stopped rather than write into a file nobody can see"
            )
        try:
            self._f.write("".join(line + "\n" for line in lines))
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as exc:
            # A full disk: the lines before are whole (a resume drops a torn last one).
            raise OptionError(
                f"{self.path}: cannot write ({exc.strerror or exc}); the records written "
                "before are kept, free space and resume"
            ) from None

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
