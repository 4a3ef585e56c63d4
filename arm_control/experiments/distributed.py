"""Sweeps on Ray: every (chunk, controller) unit one Ray task, appended to the file as it ends.

How it runs
    The driver (this process) puts the sweep's spec and models into Ray's object store once,
    submits every unit still missing as one task, `compute`, which is `sweep.run_chunk`, and
    `ray.wait`s: as each task finishes its chunk is appended to the results file
    (`Sweep.add`) and reported (`on_chunk`). Ray does all the scheduling. A chunk is a pure
    function of (spec, chunk, controller), so the records are bit for bit those of a local
    run whatever the order, the node or the number of workers; only the order of the lines
    differs (completion order). Local and Ray runs resume each other's files.

Models
    The driver's, shipped through the object store, rather than loaded by each worker: the
    network every worker runs is the one the file's header names (with its sha256), no node
    needs the weights file, and a task pays one unpickle (about 2 kB, 0.1 ms). A worker
    process's first task still imports the package and torch (about 4 s, once). An actor
    pool would also hold the models, but then retrying a lost worker's chunk and balancing
    the load would be ours to write; plain tasks get both from Ray.

Faults
    A lost worker (its process killed, its node gone) has its chunk rerun, up to
    `MAX_RETRIES` times, and so does a chunk that raised one of `RETRY_EXCEPTIONS` (the
    machine's trouble, not the input's). An `ArmControlError` is the input's fault and the
    same on every rerun: it stops the sweep at once and comes back as itself, one line in the
    CLI. Ctrl-C cancels the outstanding tasks; every chunk that finished is already in the
    file, and the KeyboardInterrupt goes on to the caller.

Where (the `address`)
    "local": a Ray instance on this machine, one CPU per core this process may use, no
    dashboard, shut down at the end (also on an error or Ctrl-C). Its workers import the
    driver's own copy of arm_control: the folder holding it goes on their PYTHONPATH unless
    it is installed.

    "auto" (the cluster this node belongs to, or $RAY_ADDRESS), "ray://host:port" (Ray
    Client, port 10001 by default) or "host:port" (the head's GCS, 6379 by default): an
    existing cluster, joined and left at the end, never shut down. Every node must have
    arm-control installed with Ray, the same version as the driver (each task checks it):
    `pip install 'arm-control[ray]'` or the wheel of `python -m build`, which carries the
    shipped models and scenarios. A --scenario whose MJCF is not a shipped one needs that
    MJCF at the same path on every node (a shared folder). Nothing else is read there.

    A process already connected to Ray (it called `ray.init` itself) is used as it is,
    whatever the address, and left connected.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import logging
import os
import re
import signal
import socket
import sysconfig
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import arm_control
from arm_control import checks, interrupts
from arm_control.closed_loop.engines import local_cpus
from arm_control.errors import ArmControlError, OptionError
from arm_control.experiments import sweep as sweep_mod
from arm_control.experiments.factory import Models
from arm_control.experiments.sweep import ChunkResult, Sweep, SweepSpec

#: Reruns of a chunk whose worker was lost or which raised one of RETRY_EXCEPTIONS.
MAX_RETRIES = 3
#: The longest a wait for chunks runs before Python sees a pending Ctrl-C (s).
WAIT_SLICE_S = 0.1
#: The seconds a signal may wait in Ray's start before `run`'s on_stuck ends the process.
STUCK_GRACE_S = 0.8
#: The exceptions of a chunk that are the machine's trouble (a full disk, a dropped
#: connection, memory taken by a neighbour), and so worth a rerun. No ArmControlError is one.
RETRY_EXCEPTIONS: tuple[type[BaseException], ...] = (OSError, MemoryError)
#: s, how long a cluster's port may take to accept a connection before it is called dead.
CONNECT_TIMEOUT_S = 5.0
NEEDS_RAY = "--ray needs Ray: pip install 'arm-control[ray]'"
_ADDRESS = re.compile(r"(ray://)?(?P<host>[^\s:/]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})")


def compute(
    spec: SweepSpec, models: Models, j: int, name: str, threads: int, version: str
) -> ChunkResult:
    """One unit as a Ray task runs it: chunk j of the law `name`, on the driver's models.

    Args:
        spec: the sweep.
        models: the driver's models (`sweep.load_models(spec)`).
        j: the chunk.
        name: the controller.
        threads: the batch's threads (>= 1).
        version: the driver's arm-control version, which this worker's must equal.

    Raises:
        OptionError: this worker runs another version of arm-control than the driver.
    """
    if arm_control.__version__ != version:
        raise OptionError(
            f"--ray: the worker on {socket.gethostname()} runs arm-control "
            f"{arm_control.__version__}, the driver {version}; install the same on every node"
        )
    return sweep_mod.run_chunk(spec, j, name, models=models, threads=threads)


def run(
    sweep: Sweep,
    address: str,
    *,
    on_chunk: Callable[[ChunkResult], None] | None = None,
    threads_per_task: int = 1,
    num_cpus: int | None = None,
    models: Models | None = None,
    runtime_env: dict[str, Any] | None = None,
    on_stuck: Callable[[int], None] | None = None,
) -> None:
    """Run every unit of `sweep` still missing as a Ray task, adding each as it finishes.

    The sweep must be started (`Sweep.start`); its file is closed at the end.

    Args:
        sweep: the sweep, started.
        address: "local", "auto", "ray://host:port" or "host:port" (see the module).
        on_chunk: called with each finished chunk, after it is in the file.
        threads_per_task: the batch threads of a chunk, and so the CPUs each task asks Ray
            for (>= 1).
        num_cpus: the CPUs of a local instance (default: one per core); a cluster has its own.
        models: `sweep.load_models(sweep.spec)`, if the caller has them already.
        runtime_env: Ray's runtime_env for the job, instead of the default (see the module),
            e.g. {"env_vars": {"PYTHONPATH": "/shared/arm-control"}} on a cluster that
            shares a folder holding the checkout.
        on_stuck: for the command line, which must exit within 2 s of a signal: called
            with the signal's number where one comes while a local instance starts and is
            not acted on within STUCK_GRACE_S (Ray waits in C++ for its raylet, seconds at
            a time, where no signal reaches), once every process the start made is killed
            and the file is closed; it must end the process.

    Raises:
        OptionError: Ray is not installed, the address is not one or nothing answers there,
            or an option is out of range.
        ArmControlError: the one a chunk raised (an OptionError where a worker runs
            another version of arm-control).
        RuntimeError: a chunk failed on a worker for another reason, or its worker was lost
            more than MAX_RETRIES times; the message names the chunk.
        KeyboardInterrupt: Ctrl-C; what finished is in the file.
    """
    checks.integer(threads_per_task, "threads_per_task", minimum=1, error=OptionError)
    _check_num_cpus(address, num_cpus)
    ray = check(address)
    if not sweep.units():
        # A finished sweep resumed: nothing to start Ray for (10 s and more).
        sweep.log.close()
        return
    models = sweep_mod.load_models(sweep.spec) if models is None else models
    ours = not ray.is_initialized()
    before = _descendants() if ours else set()
    cut = False
    try:
        if ours:
            _connect(ray, address, num_cpus, runtime_env, _stuck(sweep, on_stuck))
        _run_tasks(ray, sweep, models, threads_per_task, on_chunk, cancel=not ours)
    except KeyboardInterrupt:
        cut = True
        raise
    finally:
        sweep.log.close()
        if ours:
            # A local instance stops; a joined cluster is only left (the driver disconnects).
            # A second Ctrl-C must not cut the shutdown short (it would leave Ray's
            # processes behind): held for it, then acted on.
            with interrupts.held():
                if cut:
                    _shutdown_now(ray, before)
                else:
                    ray.shutdown()


def _shutdown_now(ray: Any, before: set[int]) -> None:
    """Ray's shutdown after an interrupt, which must exit within 2 s: the driver disconnects
    as always, but Ray's processes are killed at once rather than each asked to stop and
    waited for up to a second in turn (2.1-2.5 s at load 8, 0.7-0.9 s this way), and those
    it does not know of (its agents) with them: every process started since `before`."""
    started = _descendants() - before
    worker = getattr(getattr(ray, "_private", None), "worker", None)
    node: Any = getattr(worker, "_global_node", None)
    real = getattr(node, "kill_all_processes", None)
    if node is not None and callable(real):

        def kill_all_processes(*args: Any, **kwargs: Any) -> Any:
            return real(check_alive=False, allow_graceful=False, wait=kwargs.get("wait", False))

        node.kill_all_processes = kill_all_processes
    try:
        ray.shutdown()
    finally:
        for pid in sorted(started):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)


def check(address: str) -> Any:
    """Check, before a sweep starts, that Ray is there and `address` may be one of it.

    Returns:
        The ray module, imported.

    Raises:
        OptionError: Ray is not installed; `address` is not "local", "auto",
            "ray://host:port" or "host:port"; or nothing accepts a connection at its port.
    """
    try:
        import ray
    except ImportError:
        raise OptionError(NEEDS_RAY) from None
    if address in ("local", "auto"):
        return ray
    m = _ADDRESS.fullmatch(address)
    if m is None:
        raise OptionError(
            f"--ray {address!r} is not an address: use local, auto, ray://host:port or host:port"
        )
    # Ray itself would retry for 30 s (Ray Client) to minutes (GCS) before it gave up.
    host, port = m["host"].strip("[]"), int(m["port"])
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        why = exc.strerror or str(exc) or type(exc).__name__
        raise OptionError(
            f"--ray {address}: nothing answers at {host}:{port} ({why}); is the cluster up "
            "(ray start --head)?"
        ) from None
    return ray


def connect(
    address: str, *, num_cpus: int | None = None, runtime_env: dict[str, Any] | None = None
) -> None:
    """Connect this process to Ray as `run` does: start a local instance or join a cluster.

    For a caller that holds one instance over several runs (a benchmark, tests); `run`
    then uses it and leaves it connected, and `ray.shutdown()` ends it.

    Args:
        address: as for `run`.
        num_cpus: the CPUs of a local instance (default: one per core).
        runtime_env: as for `run`.

    Raises:
        OptionError: as `check`, or no Ray cluster answers at `address`.
    """
    _check_num_cpus(address, num_cpus)
    _connect(check(address), address, num_cpus, runtime_env)


def _check_num_cpus(address: str, num_cpus: int | None) -> None:
    if num_cpus is not None and (address != "local" or num_cpus < 1):
        raise OptionError(
            f"num_cpus sizes a local instance (>= 1); got {num_cpus} for --ray {address}"
        )


def _stuck(
    sweep: Sweep, on_stuck: Callable[[int], None] | None
) -> Callable[[set[int], int], None] | None:
    """What ends the process when a signal is stuck in Ray's start: the processes the start
    made killed (`before`: those there before it), the file closed, then `on_stuck`."""
    if on_stuck is None:
        return None
    callback = on_stuck

    def end(before: set[int], signum: int) -> None:
        for pid in sorted(_descendants() - before):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        sweep.log.close()
        # Ray's own atexit shutdown would wait on the start the main thread is still in.
        atexit.unregister(ray_shutdown())
        callback(signum)

    return end


def ray_shutdown() -> Callable[..., Any]:
    """ray.shutdown, which Ray registers with atexit."""
    import ray

    return ray.shutdown  # type: ignore[no-any-return]


def _connect(
    ray: Any,
    address: str,
    num_cpus: int | None,
    runtime_env: dict[str, Any] | None,
    on_stuck: Callable[[set[int], int], None] | None = None,
) -> None:
    """Start a local Ray instance, or join the cluster at `address` (already checked).

    Raises:
        OptionError: no Ray cluster answers at `address`.
    """
    # Ray's INFO lines and the workers' output would tear through the progress bar; the
    # errors that matter come back as the tasks' exceptions.
    quiet: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False}
    # ray.init puts in its own SIGTERM handler (sys.exit): a handler the caller had put in
    # (the CLI's, which keeps what finished and prints how to resume) is put back.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    before = _descendants() if address == "local" else set()
    try:
        if address == "local":
            stuck: Any = contextlib.nullcontext()
            if on_stuck is not None:
                stuck = interrupts.ended_if_stuck(
                    lambda signum: on_stuck(before, signum), STUCK_GRACE_S
                )
            with stuck:
                ray.init(
                    address="local",
                    num_cpus=num_cpus or local_cpus(),
                    include_dashboard=False,
                    runtime_env=runtime_env if runtime_env is not None else local_runtime_env(),
                    **quiet,
                )
            # ray.shutdown imports ray.dag (a fifth of a second): now, not in an exit.
            with contextlib.suppress(ImportError):
                importlib.import_module("ray.dag")
        else:
            ray.init(address=address, runtime_env=runtime_env, **quiet)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        _stop_started(ray, before)
        if address == "local":
            raise
        raise OptionError(
            f"--ray {address}: cannot join a Ray cluster there ({_first_line(exc)})"
        ) from None
    except BaseException as exc:
        # Ctrl-C, or SIGTERM through Ray's own handler (SystemExit(15)), while Ray starts:
        # the processes it started so far are not yet Ray's to shut down; end them here.
        _stop_started(ray, before)
        if isinstance(exc, SystemExit) and exc.code == signal.SIGTERM and callable(previous):
            signal.signal(signal.SIGTERM, previous)
            previous(signal.SIGTERM, None)  # the CLI's: Terminated, exit 143
        raise
    finally:
        if callable(previous):
            signal.signal(signal.SIGTERM, previous)


def _descendants() -> set[int]:
    """The PIDs of every process this one started, directly or not (empty without psutil)."""
    try:
        import psutil
    except ImportError:
        return set()
    try:
        return {c.pid for c in psutil.Process().children(recursive=True)}
    except psutil.Error:
        return set()


def _stop_started(ray: Any, before: set[int]) -> None:
    """End a Ray start cut short: shut down what Ray knows of, then kill every process
    started since (gcs_server, raylet, its agents and workers), so that none is left."""
    # The tree first: once a parent is gone its children are no longer ours to find.
    started = _descendants() - before
    with contextlib.suppress(Exception):
        if ray.is_initialized():
            ray.shutdown()
    for pid in sorted(started):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


def local_runtime_env() -> dict[str, Any] | None:
    """The runtime_env of a local instance: its workers import this process's arm_control.

    Ray starts workers with the driver's interpreter and environment, and adds only the
    driver's script folder to their sys.path: a checkout that the driver found through a
    sys.path changed at run time (pytest, a notebook) would be missed, or an older install
    found instead. So the folder holding arm_control goes first on their PYTHONPATH, unless
    it is site-packages (there every worker finds it already, and putting site-packages
    ahead of the standard library would let a package shadow it).
    """
    root = str(Path(arm_control.__file__).resolve().parent.parent)
    installed = {sysconfig.get_path(k) for k in ("purelib", "platlib")}
    if root in {str(Path(p).resolve()) for p in installed if p}:
        return None
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    return {"env_vars": {"PYTHONPATH": path}}


def _run_tasks(
    ray: Any,
    sweep: Sweep,
    models: Models,
    threads: int,
    on_chunk: Callable[[ChunkResult], None] | None,
    *,
    cancel: bool = True,
) -> None:
    """Submit every missing unit, then add the chunks in the order they finish.

    With `cancel`, Ctrl-C or a failed chunk cancels the outstanding tasks (on a joined
    cluster, which goes on running). A local instance of our own is shut down at once
    instead, which ends its workers anyway: a force-cancel there can race a task's reply
    and make Ray's core worker abort ("Tried to complete task that was not pending", exit 1;
    seen twice in this build's test runs of the Ctrl-C test).
    """
    task = ray.remote(compute).options(
        num_cpus=threads,
        max_retries=MAX_RETRIES,
        retry_exceptions=list(RETRY_EXCEPTIONS),
    )
    # Put once, so that the spec and the models are serialised once, not once per task.
    spec_ref, models_ref = ray.put(sweep.spec), ray.put(models)
    version = arm_control.__version__
    units = {
        task.remote(spec_ref, models_ref, j, name, threads, version): (j, name)
        for j, name in sweep.units()
    }
    pending = list(units)
    try:
        while pending:
            # Block for the first to finish, then take all that have: ray.wait costs about
            # 1 us per pending task, so a pass per batch of finished ones, not per chunk.
            # In slices: a Ctrl-C is seen only when ray.wait returns (about once a second
            # without a timeout), and the exit has 2 s, of which Ray's shutdown takes most.
            ready, pending = ray.wait(pending, num_returns=1, timeout=WAIT_SLICE_S)
            if not ready:
                continue
            if pending:
                more, pending = ray.wait(pending, num_returns=len(pending), timeout=0)
                ready += more
            for ref in ready:
                result = _get(ray, ref, *units[ref])
                sweep.add(result)
                if on_chunk is not None:
                    on_chunk(result)
    finally:
        # Ctrl-C or a failed chunk: the rest would run for nothing. A running task is
        # killed with its worker (force), rather than left to finish its chunk.
        if cancel:
            for ref in pending:
                ray.cancel(ref, force=True)


def _get(ray: Any, ref: Any, j: int, name: str) -> ChunkResult:
    """A finished task's chunk, or its failure as one line naming the chunk.

    Raises:
        ArmControlError: the one the chunk raised.
        RuntimeError: any other failure of the chunk or its worker.
    """
    try:
        result: ChunkResult = ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = exc.cause
        if isinstance(cause, ArmControlError):
            raise cause from None
        raise RuntimeError(
            f"chunk {j} of {name} failed on a Ray worker: {type(cause).__name__}: "
            f"{_first_line(cause)}"
        ) from exc
    except ray.exceptions.RayError as exc:
        raise RuntimeError(
            f"chunk {j} of {name} is lost on Ray (rerun up to {MAX_RETRIES} times): "
            f"{type(exc).__name__}: {_first_line(exc)}"
        ) from exc
    return result


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [""])[0]
