"""Ctrl-C and SIGTERM inside C code: recorded while it runs, polled by it, acted on after.

Python runs a signal handler only between bytecodes, and casadi's IPOPT polls Python's
signals itself: a handler that raises there turns the interrupt into a failed solve
("NonIpopt_Exception_Thrown") or swallows it. So around a C solver the signals are only
recorded (`held`), the solver polls the record (`pending`, or the IPOPT iteration callback
of `ipopt_stop`) and stops at its next iteration, and when the block ends the first signal
is acted on as it would have been: KeyboardInterrupt, or the command line's Terminated.

In a worker process the same block works as in the main process (each process has its own
main thread): a pool's worker runs its solve inside `held()`, and the parent, on its own
interrupt, calls `stop_workers` with the workers' PIDs, so each running solve stops at its
next iteration instead of running to its end. In a thread other than the main one no
handler can be installed: there the solver polls `request_stop()`, which whoever runs the
threads calls on an interrupt.
"""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import Any

#: The signals a command treats as an interrupt.
SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Signals recorded by the innermost `held` block of the main thread, first first.
_got: list[int] = []
#: Set by `request_stop`: polled by solvers in any thread.
_stop = threading.Event()


class Stopped(KeyboardInterrupt):
    """An interrupt a command has acted on, carrying what its one last line says of what
    was kept (e.g. "what finished is in out.partial; continue with --resume")."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def request_stop() -> None:
    """Ask every solver polling `pending` to stop (for threads, which get no signals)."""
    _stop.set()


def clear_stop() -> None:
    """Undo `request_stop`, before a new run."""
    _stop.clear()


def stop_workers(pids: Iterable[int]) -> None:
    """Send SIGINT to worker processes (a pool's, after the parent's own interrupt): each
    solve they run inside `held()` stops at its next IPOPT iteration and raises there."""
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGINT)


def pending() -> bool:
    """Whether an interrupt arrived that the running solver should stop for."""
    return bool(_got) or _stop.is_set()


@contextlib.contextmanager
def held() -> Iterator[Callable[[], bool]]:
    """SIGINT and SIGTERM recorded for the block, then acted on as they would have been.

    Yields `pending`, for a loop or a solver to poll. Only in the main thread, where Python
    handles signals; elsewhere the block runs as it is (and `pending` reads `request_stop`).
    Nested blocks keep the outer one's record.
    """
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return
    start = len(_got)

    def record(signum: int, frame: FrameType | None) -> None:
        _got.append(signum)

    before = {s: signal.signal(s, record) for s in SIGNALS}
    try:
        yield pending
    finally:
        for s, handler in before.items():
            # None: a handler installed outside Python, which cannot be put back.
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        got = _got[start:]
        del _got[start:]
        if got:
            # An outer block's handler records it again; Python's raises KeyboardInterrupt,
            # the command line's Terminated.
            handler = before[signal.Signals(got[0])]
            if callable(handler):
                handler(got[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(got[0])


@contextlib.contextmanager
def recorded() -> Iterator[list[int]]:
    """SIGINT and SIGTERM recorded for the block and not acted on: yields the list of the
    signals that arrived (for a clean-up that must finish, whose caller then decides).
    Only in the main thread; elsewhere the list stays empty."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return

    def record(signum: int, frame: FrameType | None) -> None:
        got.append(signum)

    before = {s: signal.signal(s, record) for s in SIGNALS}
    try:
        yield got
    finally:
        for s, handler in before.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """The block raises KeyboardInterrupt once `seconds` have passed (in the main thread
    only; elsewhere it runs as it is): for a clean-up after an interrupt that is worth
    having but must not hold the exit past its 2 s, e.g. an interrupted run's recording.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    lock = threading.Lock()
    active = [True]

    def expire() -> None:
        with lock:
            if active[0]:
                _thread.interrupt_main(signal.SIGINT)

    timer = threading.Timer(max(seconds, 0.0), expire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with lock:
            active[0] = False
        timer.cancel()


@contextlib.contextmanager
def ended_if_stuck(on_stuck: Callable[[int], None], grace: float) -> Iterator[None]:
    """For a block that waits in C code no signal reaches (Ray's start waits in C++ for its
    raylet to register, seconds at a time): a SIGINT or SIGTERM that the block has not
    acted on within `grace` s calls `on_stuck(signum)` from a watching thread, which must
    end the process (the block itself is still waiting). A signal the block acts on in time
    (the KeyboardInterrupt leaves the block) calls nothing. Main thread only; elsewhere the
    block runs as it is.

    The watch reads `signal.set_wakeup_fd`, where Python's C-level handler writes each
    signal's number as it arrives, whatever the main thread is doing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    import socket

    ours, theirs = socket.socketpair()
    theirs.setblocking(False)
    ended = threading.Event()
    watched = {int(s) for s in SIGNALS}

    def watch() -> None:
        while not ended.is_set():
            try:
                got = ours.recv(64)
            except OSError:
                return
            for signum in got:
                if signum in watched and not ended.wait(grace):
                    on_stuck(signum)
                    return

    previous = signal.set_wakeup_fd(theirs.fileno(), warn_on_full_buffer=False)
    watcher = threading.Thread(target=watch, name="ended_if_stuck", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        ended.set()
        signal.set_wakeup_fd(previous)
        with contextlib.suppress(OSError):
            theirs.send(b"\0")  # wakes the watcher, which sees the block ended
        watcher.join(timeout=1.0)
        ours.close()
        theirs.close()


def quit_at_start(name: str) -> Callable[[int, FrameType | None], None]:
    """The handler of SIGINT and SIGTERM while a command starts (its modules imported).

    A KeyboardInterrupt raised inside the import of an extension module (MuJoCo's, torch's)
    becomes "ImportError: initialization failed" with a traceback; nothing has been written
    yet, so the process ends at once, with the command line's one line and exit code
    (130 after SIGINT, 143 after SIGTERM).

    Args:
        name: the command, e.g. "arm-control simulate", that starts the line.
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        term = signum == signal.SIGTERM
        what = "terminated (SIGTERM)" if term else "interrupted"
        with contextlib.suppress(Exception):
            sys.stderr.write(f"{name}: {what}; stopped before it began, nothing was written\n")
            sys.stderr.flush()
        os._exit(128 + signum)

    handler.at_start = True  # type: ignore[attr-defined]
    return handler


def ipopt_stop(nx: int, ng: int, np_: int = 0) -> dict[str, Any]:
    """nlpsol options that make IPOPT stop at its next iteration once `pending()` is true.

    Args:
        nx, ng, np_: the sizes of the problem's x, g and p.

    Returns:
        {"iteration_callback": ...}: merge into the options of `casadi.nlpsol`. Keep this
        dict as long as the solver: casadi holds no Python reference to the callback.
        IPOPT then returns "User_Requested_Stop"; call the solver inside `held()`, so the
        interrupt is raised once it returned. The callback also stops IPOPT once it has
        made `budget` iterations (an attribute, None for no budget; set it and reset
        `calls` before each solve: `arm(budget)`); it then sets `spent` to True, and
        `stopped_at_budget()` tells it from a signal. casadi's sqpmethod calls it back as
        IPOPT does (the MPC's SQP, `optimal.mpc`).
    """
    import casadi as ca

    class _Stop(ca.Callback):  # type: ignore[misc]
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("interrupt_poll", {})
            self.budget: int | None = None
            self.calls, self.spent = 0, False

        def get_n_in(self) -> int:
            return int(ca.nlpsol_n_out())

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return str(ca.nlpsol_out(i))

        def get_name_out(self, i: int) -> str:
            return "stop"

        def get_sparsity_in(self, i: int) -> Any:
            n = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
            return ca.Sparsity.dense(n.get(str(ca.nlpsol_out(i)), 0), 1)

        def arm(self, budget: int | None) -> None:
            """Before a solve: stop after `budget` iterations (None: never), none made yet."""
            self.budget, self.calls, self.spent = budget, 0, False

        def stopped_at_budget(self) -> bool:
            """After a solve: whether the budget, not a signal, stopped it."""
            return self.spent and not pending()

        def eval(self, arg: Any) -> list[int]:
            # IPOPT calls back at iteration 0 too: after k + 1 calls it has made k.
            self.calls += 1
            if self.budget is not None and self.calls > self.budget:
                self.spent = True
                return [1]
            return [1 if pending() else 0]

    return {"iteration_callback": _Stop()}


__all__ = [
    "SIGNALS",
    "Stopped",
    "clear_stop",
    "held",
    "ipopt_stop",
    "pending",
    "quit_at_start",
    "recorded",
    "request_stop",
    "stop_workers",
]
