"""An NLP's derivatives in machine code: casadi's functions compiled by the system's C compiler.

casadi evaluates its SX functions in a virtual machine, one instruction at a time. For a
large limit (seven links over a whole run) that virtual machine is most of the solve: the
Hessian of the Lagrangian and the constraint Jacobian, each a map of one shooting segment's
derivatives over thousands of segments. Compiled, the same instructions run nine to
thirteen times faster (docs/limit.md, "The derivatives: each segment's own, and compiled").

What is compiled is the segment's function and the derivative functions casadi derives from
it (`jitted`), never the whole NLP, whose generated code grows with the horizon (154 MB of
C for seven links over 2 s). The NLP's derivative functions are then handed to the solver
whole (`nlpsol`'s `hess_lag`, `jac_g` and, for casadi's own derivatives, `grad_f`).

The compiler is run by casadi with C's `system()`, which ignores SIGINT in its caller, so
the compiling is done in a worker process of its own (`derivatives`): the caller waits for
it, polling `interrupts.pending`, and on a signal kills the worker and its compiler at once.

The compiled code does the same double-precision operations in the same order as the
virtual machine (`FLAGS`: no fused multiply-add, no fast math), so a compiled solve gives
the same bits as an interpreted one (tests/test_compiled.py), and the limit's cache keys do
not depend on whether it was compiled.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from typing import Any

import casadi as ca

from arm_control import interrupts

#: The compiler's flags. -O1: casadi's derivatives of the seven-link segment compile in 35
#: to 67 s and run nine times faster than in casadi's virtual machine (-O0: 15 s and four
#: times; -O2: 76 s and no faster), the segment's own in 20 to 31 s and about thirteen
#: times; -ffp-contract=off keeps each multiply and add rounded on its own, as the virtual
#: machine rounds them.
FLAGS = ("-O1", "-ffp-contract=off")

#: The compilers looked for on PATH, in order; $ARM_CONTROL_CC names another, and "none"
#: (or an empty value) turns compiling off.
COMPILERS = ("gcc", "cc", "clang")
COMPILER_ENV = "ARM_CONTROL_CC"

#: auto, always or never: overrides the limit's `bound_n.COMPILE`.
MODE_ENV = "ARM_CONTROL_COMPILE"

#: s between two looks at the worker and at `interrupts.pending`.
POLL_S = 0.05


def compiler() -> str | None:
    """The C compiler's path, or None where there is none (or $ARM_CONTROL_CC is "none")."""
    named = os.environ.get(COMPILER_ENV)
    if named is not None:
        if named.strip().lower() in ("", "none"):
            return None
        return shutil.which(named)
    for name in COMPILERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def jitted(f: ca.Function, cc: str) -> ca.Function:
    """`f` again, compiled by `cc` when it is built, with every derivative casadi derives
    from it compiled too (casadi passes the options on); the compiler's files go to the
    system's temporary folder under unique names and are removed once loaded."""
    sx_in = f.sx_in()
    options: dict[str, Any] = {
        "jit": True,
        "compiler": "shell",
        "jit_serialize": "embed",  # the machine code travels with the function
        "jit_options": {"compiler": cc, "linker": cc, "flags": list(FLAGS),
                        "directory": tempfile.gettempdir(), "cleanup": True},
    }  # fmt: skip
    return ca.Function(f.name(), sx_in, f.call(sx_in), f.name_in(), f.name_out(), options)


def derivatives(build: Callable[..., dict[str, str]], *args: Any) -> dict[str, ca.Function]:
    """The nlpsol options of compiled derivatives: `build(*args)`, run in a worker process of
    its own, returns {option name (`hess_lag`, `jac_g`, ...): the serialized Function},
    built on `jitted` functions; they come back here deserialized.

    Raises:
        KeyboardInterrupt: on SIGINT or SIGTERM while it compiles, the worker and its
            compiler killed first (the caller's `interrupts.held` block then acts on it).
            In a pool's worker already, `build` runs in place: its parent kills it.
        RuntimeError: where the compiler failed (casadi's message).
    """
    from arm_control.optimal import solves  # the workers' start: one BLAS thread each

    if solves._IN_WORKER[0]:  # a pool's worker, which its parent kills on a signal
        texts = build(*args)
        return {name: ca.Function.deserialize(t) for name, t in texts.items()}
    pool = solves._Pool()  # a worker of its own: one BLAS thread, killed with what it runs
    done = False
    try:
        future = pool.get(1).submit(build, *args)
        while not future.done():
            if interrupts.pending():
                raise KeyboardInterrupt
            time.sleep(POLL_S)
        texts = future.result()
        done = True
    finally:
        if done:
            pool.shutdown()
        else:
            pool.kill()
    return {name: ca.Function.deserialize(text) for name, text in texts.items()}
