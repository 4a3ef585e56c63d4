"""The `arm-control` command line: one thin module per command, every error as one line.

Exit codes: 0 done; 1 a run failed (diverged, a failed solve) or an unexpected error; 2 bad
input (a wrong option, scenario, model or weights file, or an output that cannot be
written); 130 after Ctrl-C and 143 after SIGTERM, in both cases with what was finished
written and marked as such; 141 when the reader of stdout went away (`simulate | head -1`),
quietly, as a Unix tool killed by SIGPIPE.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any

from arm_control import __version__, interrupts
from arm_control.errors import ArmControlError
from arm_control.outputs import gl

# MuJoCo picks its GL backend when it is first imported, which no command has done yet:
# without a display, offscreen rendering (simulate --video) needs EGL. A value MuJoCo would
# refuse at its import is put aside, so that only what renders is refused.
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "egl")
gl.sanitise()

#: command -> (module under arm_control.cli, one-line help). Each module has
#: configure(parser) and main(args) -> exit code.
COMMANDS = {
    "simulate": ("simulate", "run one closed-loop simulation"),
    "identify": ("identify", "identify f_hat, g_hat and phi_hat by differential evolution"),
    "compare": ("compare", "the controller ladder on every scenario, and the ablation"),
    "demo": ("demo", "the informative comparison on the default arm, into runs/latest/"),
    "sweep": ("sweep", "every controller on N randomised arms, batched"),
    "bound": ("bound", "the physical limit: the least IAE any controller could reach"),
    "tune": ("tune", "a law's gains tuned for the arm by DE, against each episode's own limit"),
    "bench": ("bench", "measure the speed of every part, in one run"),
    "init": ("init", "copy the shipped arm and a commented scenario into a folder, to edit"),
}

#: Examples shown at the end of each command's --help.
EXAMPLES = {
    "simulate": [
        ("the AFSMC on the default arm for 10 s", "arm-control simulate"),
        (
            "PD for 2 s, metrics as JSON on stdout",
            "arm-control simulate --controller pd --duration 2 --json - | jq .metrics.iae",
        ),
        (
            "your own arm, with a rerun recording",
            "arm-control simulate --scenario "
            "my_arm/scenario.toml --weights my_arm/weights.safetensors --rrd run.rrd",
        ),
        ("watch it live (needs a display)", "arm-control simulate --viewer"),
    ],
    "identify": [
        (
            "the network of your own arm",
            "arm-control identify --scenario my_arm/scenario.toml --out my_arm/weights.safetensors",
        ),
        (
            "both modes on the same data, with a plot",
            "arm-control identify --compare-modes --plot identify.png",
        ),
    ],
    "compare": [
        (
            "the ladder on nominal and disturbance",
            "arm-control compare --scenarios nominal,disturbance --out-dir runs/cmp",
        ),
        (
            "with statistics over 100 episodes, figures as SVG",
            "arm-control compare --episodes 100 --figure-format svg --force",
        ),
    ],
    "demo": [("the informative comparison into runs/latest/", "arm-control demo")],
    "sweep": [
        (
            "pd and afsmc on 200 random arms",
            "arm-control sweep --n 200 --controllers pd,afsmc --json sweep.json",
        ),
        (
            "continue a stopped sweep",
            "arm-control sweep --n 200 --controllers pd,afsmc --json sweep.json --resume",
        ),
    ],
    "bound": [("the physical limit, on a 5 ms grid", "arm-control bound --grid-dt 0.005")],
    "tune": [
        (
            "pd's gains for your own arm, written into its scenario",
            "arm-control tune --scenario my_arm/scenario.toml --controller pd",
        ),
        (
            "the AFSMC's, on more episodes, printed only",
            "arm-control tune --scenario my_arm/scenario.toml --weights "
            "my_arm/weights.safetensors --controller afsmc --episodes 8 --no-write",
        ),
        (
            "the plan's disturbance estimate chosen for the arm (after afsmc's gains)",
            "arm-control tune --scenario my_arm/scenario.toml --weights "
            "my_arm/weights.safetensors --controller afsmc_plan",
        ),
        (
            "then its inner AFSMC's gains by DE too (6 members, 3 generations)",
            "arm-control tune --scenario my_arm/scenario.toml --weights "
            "my_arm/weights.safetensors --controller afsmc_plan --generations 3",
        ),
    ],
    "bench": [("a quick smoke run", "arm-control bench --quick --repeats 5")],
    "init": [
        ("a copy of the arm to edit", "arm-control init my_arm"),
        ("then run it", "arm-control simulate --scenario my_arm/scenario.toml --controller pd"),
    ],
}

EXIT_INPUT = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
#: 128 + SIGPIPE: what a shell shows for a Unix tool whose reader went away.
EXIT_BROKEN_PIPE = 141
#: The seconds the exit handlers get when a thread ends the program (`end_now`): a signal
#: stuck in C code waits STUCK_GRACE_S (0.8) first, and the exit must come within 2 s.
EXIT_HOOKS_S = 0.5


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be, so that the same code keeps what finished."""


#: Set when SIGTERM arrived: a library may turn the KeyboardInterrupt into its own
#: (carrying what it finished), and the exit code must still say SIGTERM.
_terminated = [False]


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    _terminated[0] = True
    raise Terminated()


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line and exit code 2, and options it does not
    know named with the command and the nearest option it has."""

    commands: dict[str, argparse.ArgumentParser]

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")

    def parse_args(self, args: Any = None, namespace: Any = None) -> argparse.Namespace:  # type: ignore[override]
        parsed, extra = self.parse_known_args(args, namespace)
        if extra:
            command = getattr(parsed, "command", None) or ""
            owner = self.commands.get(command, self) if hasattr(self, "commands") else self
            owner.error(_unrecognized(owner, extra))
        return parsed


def _unrecognized(parser: argparse.ArgumentParser, extra: list[str]) -> str:
    """What argparse says of arguments it does not know, with the nearest option for each
    mistyped one (`--controler` -> `--controller`)."""
    options = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    hints = []
    for word in extra:
        if word.startswith("--"):
            near = difflib.get_close_matches(word.split("=")[0].lower(), options, n=1, cutoff=0.6)
            if near:
                hints.append(f"did you mean {near[0]}?")
    return f"unrecognized arguments: {' '.join(extra)}" + (f"; {' '.join(hints)}" if hints else "")


def _epilog(command: str) -> str:
    lines = ["examples:"]
    for what, line in EXAMPLES.get(command, []):
        lines += [f"  # {what}", f"  {line}"]
    return "\n".join(lines)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only `command`'s module is imported, so start-up stays fast."""
    parser = _Parser(
        prog="arm-control",
        description=__doc__.splitlines()[0],
        epilog="examples:\n  arm-control simulate --controller pd --duration 2\n"
        "  arm-control init my_arm\n  arm-control COMMAND --help",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"arm-control {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an unexpected error"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    parser.commands = {}
    for name, (module, help_text) in COMMANDS.items():
        p = parser.commands[name] = sub.add_parser(
            name,
            help=help_text,
            description=help_text,
            epilog=_epilog(name),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.set_defaults(_module=f"arm_control.cli.{module}")
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        if name == command:
            importlib.import_module(f"arm_control.cli.{module}").configure(p)
            _refuse_empty_paths(p)
    return parser


def _no_mujoco_log_file() -> None:
    """MuJoCo's warnings go to stderr only: by default MuJoCo also appends them to
    MUJOCO_LOG.TXT in the working folder, a file the user never asked for."""
    import mujoco

    config = mujoco.MjLogConfig.get()
    config.logto_file = False
    config.set()


def _nonempty_path(text: str) -> str:
    # An empty path would name the working folder, or be dropped as if not given.
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; name a file")
    return text


def _refuse_empty_paths(p: argparse.ArgumentParser) -> None:
    """Every FILE or DIR option refuses an empty value (a one-line usage error, exit 2)."""
    for action in p._actions:
        if action.metavar in ("FILE", "DIR") and action.type is None:
            action.type = _nonempty_path


def _interrupted(name: str, what: str = "what finished is written") -> int:
    """The one line and the exit code of a Ctrl-C (130) or a SIGTERM (143)."""
    if _terminated[0]:
        print(f"{name}: terminated (SIGTERM); {what}", file=sys.stderr)
        return EXIT_TERMINATED
    print(f"{name}: interrupted; {what}", file=sys.stderr)
    return EXIT_INTERRUPTED


def _redeliver(unraisable: Any, fallback: Callable[[Any], None]) -> None:
    """For sys.unraisablehook: a signal that struck where Python prints the exception and
    drops it (a finalizer, or a hook that os.fork runs) is sent again, so that it stops the
    command after all.

    The signal's exception is KeyboardInterrupt (Ctrl-C, or the command line's Terminated)
    or SystemExit(SIGTERM), what Ray's own SIGTERM handler raises while `ray.init` runs.
    Ray starts its processes with a preexec_fn, so os.fork runs logging's fork hooks: a
    signal there used to print "Exception ignored in: <function _releaseLock>" and its
    traceback, drop the SIGTERM, and leave logging's module lock held by the main thread,
    where the thread ending a stuck Ray start (`interrupts.ended_if_stuck`) then waited on it
    in logging's exit hook while the main thread's start failed on its own (exit 1).
    """
    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt):
        sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
    elif isinstance(exc, SystemExit) and exc.code == signal.SIGTERM:
        sig = signal.SIGTERM
    else:
        fallback(unraisable)
        return
    _release_logging_lock(unraisable.object)
    # From another thread, a moment later: the handler then runs in the command's own
    # code, not here (where it would be dropped again). Starting the thread waits for
    # it, and a signal resent earlier could strike in that wait and escape this hook
    # (the control callback then fails, and MuJoCo resets the run): recorded instead.
    with interrupts.recorded():
        resend = threading.Timer(0.01, os.kill, (os.getpid(), sig))
        resend.daemon = True
        resend.start()


def _release_logging_lock(dropped_in: object) -> None:
    """After a signal's exception struck logging's fork hook `_releaseLock` before it
    released the module lock that the hook before the fork took: release it. The fork's
    own acquisition is the only one the main thread can hold there (a fork from inside a
    logging call is not something this program does), so a lock still held is that one."""
    import logging

    lock = getattr(logging, "_lock", None)
    if dropped_in is getattr(logging, "_releaseLock", None) and lock is not None:
        if lock._is_owned():
            lock.release()


def _one_line(text: str) -> str:
    """A message as one line: its line breaks as spaces, any other control character
    escaped (a path or a key can hold ESC, which would drive the terminal)."""
    from arm_control.checks import printable

    return printable(" ".join(text.splitlines()))


def _unknown_command(argv: list[str]) -> str | None:
    """A one-line error for a mistyped command, with the nearest command, or None."""
    # The top-level options take no value, so the first word that is not an option is the
    # command.
    words = [a for a in argv if not a.startswith("-")]
    if not words or words[0] in COMMANDS:
        return None
    near = difflib.get_close_matches(words[0], list(COMMANDS), n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]!r}?" if near else f"; commands are: {', '.join(COMMANDS)}"
    return f"arm-control: error: unknown command {words[0]!r}{hint}"


def _matplotlib_config() -> None:
    """Point matplotlib at a fresh temporary folder (MPLCONFIGDIR) when its config or cache
    folder cannot be written (a read-only $HOME, XDG_CACHE_HOME naming a file): matplotlib
    would do the same, but with two lines of its own on stderr. Removed at exit."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    from pathlib import Path

    from arm_control import files

    try:
        home = Path.home()
    except (KeyError, RuntimeError):  # no home folder at all
        home = None
    bases = [os.environ.get("XDG_CONFIG_HOME"), os.environ.get("XDG_CACHE_HOME")]
    defaults = [".config", ".cache"]
    folders = []
    for base, default in zip(bases, defaults, strict=True):
        if base:
            folders.append(Path(base) / "matplotlib")
        elif home is not None:
            folders.append(home / default / "matplotlib")
    if home is not None and all(files.unusable_folder(f) is None for f in folders):
        return
    import atexit
    import shutil
    import tempfile

    folder = tempfile.mkdtemp(prefix="arm-control-matplotlib-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    os.environ["MPLCONFIGDIR"] = folder


def _deleted_working_folder() -> str | None:
    """What to say when the working folder was deleted (by another program, while the
    shell was in it), or None: every relative path would fail later without a name, and
    torch's import dies in oneMKL, so this is said first, in one line."""
    try:
        os.getcwd()
    except FileNotFoundError:
        # The shell's $PWD names it, unless it was changed since.
        pwd = os.environ.get("PWD", "")
        where = f" {pwd}" if pwd and not os.path.isdir(pwd) else ""
        return (
            f"the working folder{where} no longer exists (it was deleted); cd to a folder "
            "that exists and run again"
        )
    return None


class _PipeGuard:
    """stdout, where a reader that went away (`simulate | head -1`) stops the printing and
    nothing else: the command goes on and writes every file it was asked for, and `broken`
    says so at the end. A stdout that cannot be written (`> /dev/full`: `failed` holds why)
    or that was closed before the start (`closed`) is silenced the same way, and the end
    says so in one line. Everything else is the wrapped stream's."""

    def __init__(self, stream: Any):
        #: Whether stdout was closed when the command started (Python then gives None).
        self.closed = stream is None
        self._stream = open(os.devnull, "w", encoding="utf-8") if stream is None else stream  # noqa: SIM115
        self.broken = False
        #: Why a write to stdout failed (e.g. "No space left on device"), or None.
        self.failed: str | None = None

    def _silence(self) -> None:
        self.broken = True
        # What is still buffered would fail again at the interpreter's exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, self._stream.fileno())
        except (OSError, ValueError, AttributeError):  # not a file (a test's capture)
            pass
        finally:
            os.close(devnull)

    def _failed(self, exc: OSError) -> None:
        self.failed = self.failed or exc.strerror or str(exc)
        self._silence()
        self.broken = False  # not a reader that went away: an error, said at the end

    def write(self, text: str) -> int:
        if not (self.broken or self.failed):
            try:
                return int(self._stream.write(text))
            except BrokenPipeError:
                self._silence()
            except OSError as exc:
                self._failed(exc)
        return len(text)

    def flush(self) -> None:
        if not (self.broken or self.failed):
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._silence()
            except OSError as exc:
                self._failed(exc)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


#: Whether main() runs as the program (argv from the command line): only then may a
#: command end the process itself (`_exit_now`, `end_now`), never for a caller of main().
_PROGRAM = [False]


def main(argv: Sequence[str] | None = None) -> int:
    _PROGRAM[0] = argv is None
    code = _run_command(argv)
    if argv is None and code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        _exit_now(code)
    return code


def is_program() -> bool:
    """Whether main() runs as the program, which a command may end itself (`end_now`)."""
    return _PROGRAM[0]


def end_now(name: str, signum: int, what: str) -> None:
    """End the program from a thread watching a command stuck in C code that no signal
    reaches (`interrupts.ended_if_stuck`): the interrupt's last line, then `_exit_now`.
    Only where `is_program()`; a caller of main() is never ended."""
    term = signum == signal.SIGTERM
    print(f"{name}: {'terminated (SIGTERM)' if term else 'interrupted'}; {what}", file=sys.stderr)
    _exit_now(EXIT_TERMINATED if term else EXIT_INTERRUPTED)


def _exit_now(code: int) -> None:
    """End the process now, after a signal, once the command has written what it keeps
    and its last line: the interpreter's own teardown of torch's and MuJoCo's modules
    takes seconds (2.1-2.5 s measured after an interrupted identify) and does nothing for
    the user, while an exit after a signal must come within 2 s. The atexit handlers still
    run (they remove temporary folders, stop worker pools); only the teardown is skipped.
    Only for the program itself (argv from the command line), never for a caller of main().
    """
    import atexit

    # The solve pool's workers are otherwise ended by concurrent.futures at the
    # interpreter's shutdown, which os._exit skips: killed here (they hold nothing).
    solves = sys.modules.get("arm_control.optimal.solves")
    if solves is not None:
        solves.kill()
    if threading.current_thread() is threading.main_thread():
        atexit._run_exitfuncs()
    else:
        # From the thread ending a command stuck in C code: the exit handlers run beside the
        # main thread, which still holds whatever it held (a lock one of them waits on would
        # hold the exit past its 2 s), so they get EXIT_HOOKS_S and the exit comes anyway.
        hooks = threading.Thread(target=atexit._run_exitfuncs, name="exit hooks", daemon=True)
        hooks.start()
        hooks.join(EXIT_HOOKS_S)
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _run_command(argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not [a for a in argv if a != "--debug"]:
        # A bare `arm-control`: what it can do, not an error.
        build_parser().print_help()
        return 0
    unknown = _unknown_command(argv)
    if unknown:
        print(unknown, file=sys.stderr)
        return EXIT_INPUT
    command = next((a for a in argv if a in COMMANDS), None)
    gone = _deleted_working_folder()
    if gone:
        name = f"arm-control {command}" if command else "arm-control"
        print(f"{name}: error: {gone}", file=sys.stderr)
        return EXIT_INPUT
    _matplotlib_config()
    _terminated[0] = False
    # Building the parser imports the command's module (MuJoCo, torch: seconds), so the
    # signals are handled from here on: Ctrl-C or SIGTERM there ends the process at once
    # (`interrupts.quit_at_start`), and once the command runs it is an interrupt (`_run_handlers`).
    quit_now = interrupts.quit_at_start(f"arm-control {command}" if command else "arm-control")
    previous = signal.signal(signal.SIGTERM, quit_now)
    previous_int = signal.getsignal(signal.SIGINT)
    # Ctrl-C while the command runs: KeyboardInterrupt, unless SIGINT is ignored (a
    # background job) or handled by whoever called main().
    run_int = previous_int
    if previous_int in (None, signal.SIG_DFL) or getattr(previous_int, "at_start", False):
        run_int = signal.default_int_handler
    if run_int is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, quit_now)
    hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: _redeliver(unraisable, hook)
    stdout = sys.stdout
    guard = sys.stdout = _PipeGuard(stdout)  # type: ignore[assignment]
    try:
        code = _main(argv, command, run_int, guard)
        # Flushed here, so that a closed pipe shows up now and not at the interpreter's exit.
        guard.flush()
        if guard.failed:
            name = f"arm-control {command}" if command else "arm-control"
            print(
                f"{name}: error: cannot write to stdout ({guard.failed}); what it was to "
                "show is lost, the files asked for are written",
                file=sys.stderr,
            )
            return code or EXIT_FAILED
        return EXIT_BROKEN_PIPE if guard.broken and code == 0 else code
    finally:
        sys.stdout = stdout
        signal.signal(signal.SIGTERM, previous)
        if previous_int is not None:
            signal.signal(signal.SIGINT, previous_int)
        sys.unraisablehook = hook


def _run_handlers(run_int: Any) -> None:
    """The signal handlers of a running command: Ctrl-C is KeyboardInterrupt (`run_int`),
    SIGTERM Terminated, so that what finished is written."""
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(signal.SIGINT, run_int)


def _main(
    argv: list[str],
    command: str | None,
    run_int: Any = signal.default_int_handler,
    guard: _PipeGuard | None = None,
) -> int:
    try:
        args = build_parser(command).parse_args(argv)
        _no_mujoco_log_file()
    except SystemExit as exc:  # --help, or a usage error already printed as one line
        return int(exc.code or 0)
    except KeyboardInterrupt:
        name = f"arm-control {command}" if command else "arm-control"
        return _interrupted(name, "stopped before it began, nothing was written")
    finally:
        _run_handlers(run_int)
    name = f"arm-control {args.command}"

    def one_line(message: Warning | str, category: type[Warning], *rest: object) -> None:
        # A warning is one line naming the command, never the source line Python shows.
        print(f"{name}: warning: {_one_line(str(message))}", file=sys.stderr)

    shown = warnings.showwarning
    warnings.showwarning = one_line  # type: ignore[assignment]
    # `--json -`: the JSON alone goes to stdout, written once at the end, and every other
    # line of the command goes to stderr.
    json_stdout = getattr(args, "json", None) == "-"
    real_stdout = sys.stdout
    if guard is not None and guard.closed:
        if json_stdout:
            print(f"{name}: error: --json -: stdout is closed; name a file", file=sys.stderr)
            return EXIT_INPUT
        print(f"{name}: warning: stdout is closed; what it would show is dropped", file=sys.stderr)
    if json_stdout:
        sys.stdout = sys.stderr
    try:
        return int(importlib.import_module(args._module).main(args))
    except ArmControlError as exc:
        # One line whatever the message holds (a line break in a path or a key).
        print(f"{name}: error: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as exc:
        if isinstance(exc, interrupts.Stopped):
            return _interrupted(name, exc.what)
        return _interrupted(name)
    except Exception as exc:  # the last resort: one line, and the traceback on request
        if getattr(args, "debug", False):
            traceback.print_exc()
        first = _one_line((str(exc).strip().splitlines() or [""])[0])
        print(
            f"{name}: error: unexpected {type(exc).__name__}: {first} "
            "(run with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    finally:
        warnings.showwarning = shown
        # The outputs this run held (files.lock) are free for the next one.
        from arm_control import files

        files.release_locks()
        if json_stdout:
            from arm_control.cli import common

            sys.stdout = real_stdout
            common.flush_stdout_json(real_stdout)


if __name__ == "__main__":
    sys.exit(main())
