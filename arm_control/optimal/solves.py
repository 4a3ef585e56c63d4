"""Costly solves across episodes: a content-keyed cache, and a process pool a signal stops.

The statistics solve an optimal control problem per episode twice over: the episode's own
physical limit (`optimal.bound`) and the MPC's run. Both are pure functions of what
they are given, so

- `Cache` keeps each result under the sha256 of its inputs (`BoundProblem.key()`, or the
  scenario, episode and network of an MPC run): a rerun, a larger N or a scenario whose
  episodes share a problem (`noise` shares `nominal`'s bounds) never solves one twice;
- `run_tasks` spreads them over worker processes (IPOPT holds the GIL, so threads would not
  help), one BLAS thread each, and hands each result to the caller as it finishes, so the
  caller can cache it at once. On Ctrl-C or SIGTERM in the parent the workers are killed at
  once (well within 2 s, whatever IPOPT is doing: workers ignore SIGINT and never see the
  parent's handlers), what finished stays in the cache, and the interrupt is re-raised.

Cache layout: `<folder>/<kind>/<key[:2]>/<key>.json`, one JSON object per file, written
atomically (`files.write_text`), so that two processes writing one key write the same
bytes and a reader never sees half a file. A file that cannot be read back as JSON is
treated as missing and solved again.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from arm_control import files, jsontext
from arm_control.errors import OptionError

#: Where the cache lives unless told: $ARM_CONTROL_CACHE, else $XDG_CACHE_HOME/arm-control,
#: else ~/.cache/arm-control.
CACHE_ENV = "ARM_CONTROL_CACHE"


def default_cache_dir() -> Path:
    """The cache folder of this user (see CACHE_ENV)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "arm-control"


#: The largest cache entry read: an entry is one summary or record of about 1 kB (an own
#: bound of seven hinges, with its per-joint IAE, about 1.5 kB), or one start's torques
#: (`bound_n.StartMemo`: 11 bytes a torque, 75 kB for seven links over 10 s on the 10 ms
#: grid, 160 kB for one hinge over 30 s on a 2 ms grid).
MAX_ENTRY_BYTES = 8 << 20


def _read_entry(path: Path) -> bytes:
    """A cache entry's bytes, opened without blocking: a FIFO, a device or a file past
    MAX_ENTRY_BYTES put there by something else raises ValueError (a miss, not a hang)."""
    import stat

    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_ENTRY_BYTES:
            raise ValueError(f"{path}: not a cache entry")
        return f.read(MAX_ENTRY_BYTES + 1)


class Cache:
    """Results by content key; `Cache(None)` keeps nothing.

    Attributes:
        hits, misses: lookups answered and not, since creation.
        optional: the default cache, not one the user named: a write that fails drops the
            cache with one warning (the run goes on without it) instead of stopping the run.
    """

    def __init__(self, folder: str | os.PathLike[str] | None, *, optional: bool = False):
        self.folder = None if folder is None else Path(folder)
        self.hits = 0
        self.misses = 0
        self.optional = optional

    def _path(self, kind: str, key: str) -> Path:
        assert self.folder is not None
        return self.folder / kind / key[:2] / f"{key}.json"

    def get(self, kind: str, key: str) -> dict[str, Any] | None:
        """The result stored under (kind, key), or None."""
        if self.folder is None:
            return None
        try:
            value = json.loads(_read_entry(self._path(kind, key)))
        except (OSError, ValueError, RecursionError):  # a damaged entry is a miss
            self.misses += 1
            return None
        if not isinstance(value, dict):
            self.misses += 1
            return None
        self.hits += 1
        return value

    def put(self, kind: str, key: str, value: dict[str, Any]) -> None:
        """Store a result (JSON-ready) under (kind, key)."""
        if self.folder is None:
            return
        path = self._path(kind, key)
        if path.is_symlink() or (path.exists() and not path.is_file()):
            return  # not an entry this cache wrote (a FIFO, a folder): left alone, a miss
        try:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OptionError(
                    f"--cache {self.folder}: cannot write there ({exc.strerror or exc})"
                ) from None
            files.write_text(path, jsontext.dumps(value, sort_keys=True))
        except OptionError as exc:
            if not self.optional:
                raise
            import warnings

            warnings.warn(f"{exc}; going on without a cache", stacklevel=2)
            self.folder = None


def worker_cache(cache: Cache | None) -> Cache | None:
    """The cache a worker process writes each solved start to (`bound_n.StartMemo`): the
    same folder, optional (a write that fails warns once and the solve goes on), or None
    where there is none."""
    if cache is None or cache.folder is None:
        return None
    return Cache(cache.folder, optional=True)


#: BLAS and OpenMP thread counts of each worker: one, as the workers are one per core.
_ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


#: The file names of casadi's own OpenBLAS, the BLAS under IPOPT's MUMPS, by platform.
_CASADI_BLAS = ("libcasadi-tp-openblas.so.0", "libcasadi-tp-openblas.0.dylib",
                "libcasadi-tp-openblas.dll")  # fmt: skip


@functools.cache
def one_blas_thread() -> bool:
    """Run casadi's bundled OpenBLAS on one thread in this process; whether it could.

    The threads cost more than they give on these problems: MUMPS's dense blocks are small,
    and each hand-off between threads is a trip through the kernel. On the single hinge's
    limit over 10 s (2 cores, idle) a solve took 2.2 to 2.9 CPU-s on OpenBLAS's two threads,
    about 0.8 of them kernel time, and 1.0 to 1.3 on one, at the same optimum to the last
    bit (docs/limit.md, "Solver speed"). A pool's workers start with OPENBLAS_NUM_THREADS=1
    (`_ONE_THREAD`); this does the same in the command's own process, where that variable,
    read when the library loads, comes too late.
    Called before every solver is built (`bound_n.Transcription`, `mpc.MPC`). A casadi
    without its own OpenBLAS is left as it is.
    """
    import ctypes

    import casadi

    folder = Path(casadi.__file__).parent
    for name in _CASADI_BLAS:
        try:
            lib = ctypes.CDLL(str(folder / name))
            lib.openblas_set_num_threads(1)
        except (OSError, AttributeError):
            continue
        return True
    return False


#: Whether this process is one of a pool's workers (`_worker_start` says so).
_IN_WORKER: list[bool] = [False]


#: s between a worker's looks at its parent (`_watch_parent`).
PARENT_POLL_S = 0.25


def _worker_start() -> None:
    # The parent alone decides on Ctrl-C (the terminal sends it to the whole group): a
    # worker that raised KeyboardInterrupt inside IPOPT would only delay the kill.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _IN_WORKER[0] = True
    threading.Thread(
        target=_watch_parent, args=(os.getppid(),), name="parent-watch", daemon=True
    ).start()


def _watch_parent(parent: int) -> None:
    """End this worker once its parent is gone: a parent killed without its own cleanup
    (SIGKILL, or SIGTERM to a script that handles none) would leave it solving, its
    results to nobody, for minutes. The solves give the thread its turn between IPOPT
    iterations (their interrupt callback), so it ends a worker within one iteration."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


#: The seconds `_Pool.kill` waits for the executor's manager thread to see its workers dead.
MANAGER_JOIN_S = 0.5


class _Pool:
    """The worker processes of this process, started once and kept between calls (spawning
    a worker and importing the package in it costs seconds), until `shutdown`."""

    def __init__(self) -> None:
        self.executor: ProcessPoolExecutor | None = None
        self.workers = 0
        self.saved: dict[str, str | None] = {}

    def get(self, workers: int) -> ProcessPoolExecutor:
        if self.executor is not None and self.workers != workers:
            self.shutdown()
        if self.executor is None:
            self.saved = {k: os.environ.get(k) for k in _ONE_THREAD}
            os.environ.update(_ONE_THREAD)  # inherited by the workers at their start
            self.executor = ProcessPoolExecutor(
                max_workers=workers, mp_context=get_context("spawn"), initializer=_worker_start
            )
            self.workers = workers
        return self.executor

    def kill(self) -> None:
        """Kill the workers now: a solve in C does not return to Python to be asked.

        The executor's manager thread, which notices the dead workers and closes its wake-up
        pipe, is waited for (MANAGER_JOIN_S at most): at the interpreter's exit
        concurrent.futures writes to that pipe, and on Python 3.11 a close racing that write
        printed "Exception ignored ... OSError: [Errno 9] Bad file descriptor" under an
        error's one line."""
        manager = None
        if self.executor is not None:
            manager = getattr(self.executor, "_executor_manager_thread", None)
            procs: Iterable[Any] = (getattr(self.executor, "_processes", None) or {}).values()
            for p in list(procs):
                try:
                    kill_tree(p.pid)
                except (OSError, ValueError, AttributeError):
                    pass
        self.shutdown(wait=False)
        if manager is not None:
            manager.join(MANAGER_JOIN_S)

    def shutdown(self, wait: bool = True) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=wait, cancel_futures=True)
            self.executor = None
            for k, v in self.saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


_POOL = _Pool()


def kill_tree(pid: int) -> None:
    """SIGKILL to `pid` and, first, to every process below it: a worker killed alone would
    leave what it started running on (the C compiler of `optimal.compiled`, for seconds).
    The processes below are read from Linux's /proc; elsewhere only `pid` is killed."""
    for child in children(pid):
        kill_tree(child)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.kill(pid, signal.SIGKILL)


def children(pid: int) -> list[int]:
    """The processes `pid` started that are still there (Linux's /proc; elsewhere none)."""
    out: list[int] = []
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            with contextlib.suppress(OSError, ValueError):
                out += [int(c) for c in (task / "children").read_text().split()]
    return out


def shutdown() -> None:
    """Stop this process's workers (they are kept between run_tasks calls)."""
    _POOL.shutdown()


def kill() -> None:
    """Kill this process's workers now, whatever they run (for an exit after a signal)."""
    _POOL.kill()


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    *,
    workers: int,
    on_result: Callable[[int, Any], None],
    ray: bool = False,
    isolate: bool = False,
) -> None:
    """fn(*task) for every task, on `workers` processes, each result to on_result(i, r).

    With workers <= 1 or a single task the tasks run here, in order (the same results: each
    task is a pure function of its arguments). `fn` must be a module-level function, its
    arguments and result picklable. The workers stay up for the next call; `shutdown` ends
    them. With `isolate` and workers <= 1 they run one after another in one worker
    (`isolated`), so that a signal stops them at once in any phase (a solve's build, an
    iteration, a replay), where this process would see it between IPOPT iterations only.
    With `ray`, the tasks are Ray tasks on the instance this process is connected to
    (`distributed.connect`), whatever `workers` says; the results are the same.

    Raises:
        KeyboardInterrupt: on Ctrl-C or SIGTERM; the workers are killed first, and the
            results handed over so far are all that finished.
    """
    if ray and tasks:
        _run_on_ray(fn, tasks, on_result)
        return
    if workers <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            on_result(i, isolated(fn, *task) if isolate else fn(*task))
        return
    try:
        pool = _POOL.get(workers)
        pending: dict[Future[Any], int] = {pool.submit(fn, *t): i for i, t in enumerate(tasks)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                on_result(pending.pop(fut), fut.result())
    except BaseException:
        _POOL.kill()
        raise


def isolated(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """fn(*args, **kwargs) in a worker process, which Ctrl-C or SIGTERM kills at once: for
    a solve whose IPOPT iterations each take longer than a signal may wait (the signal is
    otherwise seen only between iterations). In a worker already, it runs here.

    Raises:
        KeyboardInterrupt: on Ctrl-C or SIGTERM, the worker killed first.
    """
    if _IN_WORKER[0]:
        return fn(*args, **kwargs)
    try:
        return _POOL.get(1).submit(fn, *args, **kwargs).result()
    except BaseException:
        _POOL.kill()
        raise


def _run_on_ray(
    fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], on_result: Callable[[int, Any], None]
) -> None:
    """The tasks as Ray tasks, each result handed over as it finishes; on an error or
    Ctrl-C the outstanding ones are cancelled with their workers (force)."""
    import ray

    remote = ray.remote(fn).options(num_cpus=1, max_retries=3)
    refs = {remote.remote(*t): i for i, t in enumerate(tasks)}
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                on_result(refs[ref], ray.get(ref))
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
