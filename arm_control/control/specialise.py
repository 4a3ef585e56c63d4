"""A law's step on one arm as straight-line Python, generated from its one definition by tracing.

Every law is written once over the ops layer (`control.ops`), on arrays: the sliding
surface, the estimator, the fuzzy map and the phi loop are functions that call one
another, and on one arm's (1, n) numbers most of a tick's time goes to those calls and to
numpy's per-call cost rather than to the arithmetic. `install(law, shapes)` removes that
overhead without writing the law a second time. It runs the law's own step on `ops.ARRAY`
once on numpy object arrays of traced numbers (`Sym`), entry by entry (`_TracedArrayOps`:
libm's functions, and maximum, minimum and clip as numpy computes them on floats). Each
traced number carries its float value, computed by the same Python operation as on a
float, and the operation that produced it. The record of that run is written out as one
Python function with no calls but the math functions, which then serves the later ticks:

- arithmetic and comparisons are the same operations on the same operands in the same
  order, and tanh, erf, cos and abs the same functions, so the function returns the bits
  the law's step returns; maximum, minimum and clip become their conditional expressions.
  Only rewrites exact for every float are made: a repeated operation on the same operands
  is computed once, x * 1.0, 1.0 * x, x / 1.0 and x - 0.0 are x, a result nothing uses is
  dropped (unless its operation can raise), and a result used once, just after, is
  computed where it is used;
- a Python branch on a number (numpy turns each comparison of an entry into a bool, and
  `o.all`, `o.any`) becomes an `if`; a branch that no traced run took ends in
  `return miss(...)`, which traces that case (one more run of the law's own step, on this
  tick's inputs, which gives this tick's result) and writes the function anew with the new
  branch, up to MAX_PATHS branches;
- the attributes that the step writes (its state and telemetry) are read from the law
  and written back to it at the end of the step; every other attribute is a constant of
  the run (gains, the estimator's weights, dt), passed into the function as a value, so
  that one compiled function (cached by its source) serves every law of the same shape;
- a computation outside the ops (MuJoCo's rigid-body model, `ops.external`) is one opaque
  call on the entries' floats.

The generated function takes the (1, n) inputs as arrays or nested tuples of floats, keeps
the law's array state as nested tuples between ticks (`settle` makes them arrays again),
and returns the command as nested tuples. Where Python's floats raise and numpy's do not
(a division by zero), the tick runs the law's own step.

The constants are those of the law when it was traced: a law whose configuration changes
mid-run must be traced again (`refresh`), which the loop does after `Law.on_plant_change`.
A step the tracer cannot follow (a number turned into an int, an unsupported operation,
`super()` on the law) raises inside the trace, and the law then keeps its own step. A law
opts in with `specialise = True` on the class that defines its step (a subclass may set it
False again); `tests/test_specialise_n.py` holds every law's trace on one, two and seven
hinges to the bits of its own step.
"""

from __future__ import annotations

import inspect
import linecache
import math
import operator
import types
from collections.abc import Callable
from typing import Any

import numpy as np

from arm_control.control import ops as ops_mod

#: A law's telemetry (`control.law.TELEMETRY`; not imported: law imports this module).
TELEMETRY = ("s", "v_fa", "f_hat", "g_hat")

#: The most branches (leaves) one law's function grows; beyond, misses run the law's step.
MAX_PATHS = 64

Step = Callable[..., Any]
#: One recorded event: ("op", name, format, args, inlinable), ("load", name, attr),
#: ("if", cond, answer), ("write", attr, arg) or ("return", arg).
Event = tuple[Any, ...]


class NotSpecialisable(Exception):
    """The law's step did something with a traced number that straight-line code cannot."""


class Sym:
    """A float (or bool) of a traced step: its value, and the name that holds it."""

    __slots__ = ("v", "n", "tr")
    # numpy must not turn a Sym into an object array: its ufuncs then raise TypeError.
    __array_ufunc__ = None

    def __init__(self, v: Any, n: str, tr: _Tracer):
        self.v, self.n, self.tr = v, n, tr

    def __add__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "+")

    def __radd__(self, o: Any) -> Any:
        return self.tr.binary(o, self, "+")

    def __sub__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "-")

    def __rsub__(self, o: Any) -> Any:
        return self.tr.binary(o, self, "-")

    def __mul__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "*")

    def __rmul__(self, o: Any) -> Any:
        return self.tr.binary(o, self, "*")

    def __truediv__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "/")

    def __rtruediv__(self, o: Any) -> Any:
        return self.tr.binary(o, self, "/")

    def __pow__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "**")

    def __rpow__(self, o: Any) -> Any:
        return self.tr.binary(o, self, "**")

    def __lt__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "<")

    def __le__(self, o: Any) -> Any:
        return self.tr.binary(self, o, "<=")

    def __gt__(self, o: Any) -> Any:
        return self.tr.binary(self, o, ">")

    def __ge__(self, o: Any) -> Any:
        return self.tr.binary(self, o, ">=")

    def __eq__(self, o: Any) -> Any:  # type: ignore[override]
        return self.tr.binary(self, o, "==")

    def __ne__(self, o: Any) -> Any:  # type: ignore[override]
        return self.tr.binary(self, o, "!=")

    __hash__ = None  # type: ignore[assignment]

    def __neg__(self) -> Any:
        return self.tr.node(-self.v, "-{0}", (self.n,), (True,))

    def __pos__(self) -> Any:
        return self.tr.node(+self.v, "+{0}", (self.n,), (True,))

    def __abs__(self) -> Any:
        return self.tr.node(abs(self.v), "abs({0})", (self.n,), (True,))

    def __bool__(self) -> bool:
        return self.tr.decide(self)

    def _refuse(self, *args: Any) -> Any:
        raise NotSpecialisable("a traced number was used as something other than a float")

    __float__ = __int__ = __index__ = __complex__ = __round__ = __trunc__ = _refuse
    __floor__ = __ceil__ = __floordiv__ = __rfloordiv__ = __mod__ = __rmod__ = _refuse
    __iter__ = __len__ = __getitem__ = __format__ = __array__ = _refuse


def _value(x: Any) -> Any:
    return x.v if isinstance(x, Sym) else x


def _tracer_of(*xs: Any) -> _Tracer | None:
    for x in xs:
        if isinstance(x, Sym):
            return x.tr
    return None


def _nest(x: np.ndarray, fn: Callable[[Any], Any]) -> Any:
    """fn of every entry of x, as nested tuples of x's shape (a 0-d array: fn of its entry)."""
    if x.ndim == 0:
        return fn(x[()])
    return tuple(_nest(row, fn) if x.ndim > 1 else fn(row) for row in x)


def _flat(names: Any) -> list[str]:
    """The names of a nest (or the one name), in order."""
    if isinstance(names, tuple):
        return [n for part in names for n in _flat(part)]
    return [names]


def _values(x: Any) -> Any:
    """A traced result's values: an array's as nested tuples, a number's itself."""
    if isinstance(x, np.ndarray):
        return _nest(x, _values)
    x = _value(x)
    return x.item() if isinstance(x, np.generic) else x


_BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
    "**": operator.pow,
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}
#: Operations that can raise on some float (0 division, cos(inf)): never dropped.
_MAY_RAISE = ("/", "**", "cos(")


def _is(x: Any, value: float) -> bool:
    """x is the float `value` itself (not a Sym, and of the same sign if zero)."""
    return (
        isinstance(x, float)
        and not isinstance(x, Sym)
        and x == value
        and math.copysign(1.0, x) == math.copysign(1.0, value)
    )


class _Consts:
    """The constants of one law's function: each a parameter k0, k1, ... of its maker."""

    def __init__(self) -> None:
        self.names: dict[tuple[type, str], str] = {}
        self.values: list[Any] = []

    def name(self, x: Any) -> str:
        if isinstance(x, np.bool_):
            x = bool(x)
        if isinstance(x, bool):
            key: tuple[type, str] = (bool, repr(x))
        elif isinstance(x, int):
            key = (int, repr(x))
        elif isinstance(x, float):
            # repr tells 0.0 from -0.0 (which compare equal), and keeps every bit.
            x = float(x)
            key = (float, repr(x))
        elif callable(x):
            key = (object, _callable_key(x))
        else:
            raise NotSpecialisable(f"a traced step used a {type(x).__name__} as a number")
        name = self.names.get(key)
        if name is None:
            name = self.names[key] = f"k{len(self.values)}"
            self.values.append(x)
        return name


class _Tracer:
    """One run of a law's step on traced numbers: the events it produced, in order."""

    def __init__(self, consts: _Consts):
        self.consts = consts
        self.events: list[Event] = []
        self.count = 0
        self.seen: dict[tuple[str, tuple[str, ...]], Sym] = {}

    def name(self, x: Any) -> Any:
        """The name of a number; of an array, its names as nested tuples (its shape)."""
        if isinstance(x, Sym):
            if x.tr is not self:
                raise NotSpecialisable("a number of another trace")
            return x.n
        if isinstance(x, np.ndarray):
            return _nest(x, self.name)
        return self.consts.name(x)

    def node(self, value: Any, fmt: str, args: tuple[str, ...], inl: tuple[bool, ...]) -> Sym:
        key = (fmt, args)
        old = self.seen.get(key)
        if old is not None:
            return old  # the same operation on the same operands: the same value
        n = f"t{self.count}"
        self.count += 1
        self.events.append(("op", n, fmt, args, inl))
        sym = self.seen[key] = Sym(value, n, self)
        return sym

    def binary(self, a: Any, b: Any, op: str) -> Any:
        # Identities exact for every float, NaN and signed zeros included (on a float:
        # an int or a bool times 1.0 would change its type).
        if isinstance(_value(a), float) and (
            op == "*" and _is(b, 1.0) or op == "/" and _is(b, 1.0) or op == "-" and _is(b, 0.0)
        ):
            return a
        if op == "*" and _is(a, 1.0) and isinstance(_value(b), float):
            return b
        value = _BINARY[op](_value(a), _value(b))
        return self.node(value, f"{{0}} {op} {{1}}", (self.name(a), self.name(b)), (True, True))

    def call(self, fn: Callable[[float], float], name: str, x: Any) -> Any:
        if not isinstance(x, Sym):
            return fn(x)
        return self.node(fn(x.v), f"{name}({{0}})", (x.n,), (True,))

    def load(self, attr: str, value: Any) -> Any:
        if isinstance(value, np.ndarray | tuple):
            # One arm's state on arrays, an array of traced numbers, one per entry.
            values = np.asarray(value)
            if values.dtype.kind not in "fb":
                raise NotSpecialisable(f"the law's {attr} is an array of {values.dtype}")
            syms = np.empty(values.shape, dtype=object)
            for i, v in enumerate(values.ravel().tolist()):
                syms.flat[i] = Sym(v, f"t{self.count}", self)
                self.count += 1
            self.events.append(("load", _nest(syms, self.name), attr))
            return syms
        if isinstance(value, np.floating | np.bool_):
            value = value.item()
        if not isinstance(value, (float, int)):
            raise NotSpecialisable(f"the law's {attr} is a {type(value).__name__}")
        n = f"t{self.count}"
        self.count += 1
        self.events.append(("load", n, attr))
        return Sym(value, n, self)

    def decide(self, x: Sym) -> bool:
        answer = bool(x.v)
        self.events.append(("if", x.n, "1" if answer else "0"))
        return answer


def _erf(x: Any) -> Any:
    return x.tr.call(math.erf, "erf", x) if isinstance(x, Sym) else math.erf(x)


def _tanh(x: Any) -> Any:
    return x.tr.call(math.tanh, "tanh", x) if isinstance(x, Sym) else math.tanh(x)


def _cos(x: Any) -> Any:
    return x.tr.call(math.cos, "cos", x) if isinstance(x, Sym) else math.cos(x)


def _where(c: Any, a: Any, b: Any) -> Any:
    if not isinstance(c, Sym):
        return a if c else b
    tr = c.tr
    value = _value(a) if c.v else _value(b)
    args = (c.n, tr.name(a), tr.name(b))
    return tr.node(value, "({1} if {0} else {2})", args, (True, False, False))


def _np_maximum(a: Any, b: Any) -> Any:
    # numpy's maximum on two floats: a NaN wins, and of two equal numbers (0.0 and -0.0)
    # the second.
    return a if a > b or a != a else b


def _np_minimum(a: Any, b: Any) -> Any:
    return a if a < b or a != a else b


def _callable_key(fn: Any) -> str:
    """What makes two callables the same constant of a step (a bound method is made anew
    at each read of it)."""
    if isinstance(fn, types.MethodType):
        return f"{id(fn.__self__)} {fn.__func__.__qualname__}"
    if isinstance(fn, _Opaque):
        return f"opaque {_callable_key(fn.fn)} {fn.shapes}"
    return str(id(fn))


class _Opaque:
    """A function of arrays called by a generated step on its inputs' entries: the floats
    in, as arrays of the traced shapes; the floats of its arrays out, as one flat tuple."""

    def __init__(self, fn: Callable[..., Any], shapes: list[tuple[int, ...]]):
        self.fn, self.shapes = fn, shapes
        self.sizes = [int(np.prod(s)) for s in shapes]

    def __call__(self, *floats: float) -> tuple[Any, ...]:
        args, lo = [], 0
        for shape, size in zip(self.shapes, self.sizes, strict=True):
            args.append(np.array(floats[lo : lo + size]).reshape(shape))
            lo += size
        out = self.fn(*args)
        return tuple(v for a in out for v in np.ravel(a).tolist())


class _TracedArrayOps:
    """`ops.ARRAY` on one arm's arrays of traced numbers (numpy object arrays of Sym): the
    same functions entry by entry, recorded; maximum, minimum and clip as numpy computes
    them on floats. numpy turns each comparison of an entry into a bool, which the
    tracer records as a branch."""

    scalar = False
    exact = True
    name = "traced array"
    full = staticmethod(ops_mod.ARRAY.full)
    zeros = staticmethod(ops_mod.ARRAY.zeros)
    falses = staticmethod(ops_mod.ARRAY.falses)
    weighted_sum = staticmethod(ops_mod.weighted_sum)
    abs = staticmethod(np.abs)  # abs() of each entry

    def __init__(self) -> None:
        self.erf = np.frompyfunc(_erf, 1, 1)
        self.tanh = np.frompyfunc(_tanh, 1, 1)
        self.cos = np.frompyfunc(_cos, 1, 1)
        self.where = np.frompyfunc(_where, 3, 1)
        self.maximum = np.frompyfunc(self._maximum, 2, 1)
        self.minimum = np.frompyfunc(self._minimum, 2, 1)
        self.tanh_layer = ops_mod.tanh_layer_of(self.tanh)

    @staticmethod
    def _pick(a: Any, b: Any, fmt: str, fn: Callable[[Any, Any], Any]) -> Any:
        tr = _tracer_of(a, b)
        if tr is None:
            return fn(a, b)
        value = fn(_value(a), _value(b))
        return tr.node(value, fmt, (tr.name(a), tr.name(b)), (False, False))

    def _maximum(self, a: Any, b: Any) -> Any:
        return self._pick(a, b, "({0} if {0} > {1} or {0} != {0} else {1})", _np_maximum)

    def _minimum(self, a: Any, b: Any) -> Any:
        return self._pick(a, b, "({0} if {0} < {1} or {0} != {0} else {1})", _np_minimum)

    def clip(self, x: Any, lo: Any, hi: Any) -> Any:
        return self.minimum(self.maximum(x, lo), hi)

    @staticmethod
    def external(fn: Callable[..., Any], *args: Any, floats: Any = None) -> Any:
        """fn on the arrays' values, recorded as one call of their entries: `floats`, fn's
        own form on the flat floats with fn's bits, or else fn through `_Opaque`."""
        entries = [x for a in args for x in np.asarray(a, dtype=object).ravel().tolist()]
        tr = _tracer_of(*entries)
        if tr is None:
            return fn(*args)
        values = [np.asarray(_values(a), dtype=np.float64) for a in args]
        out = fn(*values)
        results = []
        names: list[str] = []
        for a in out:
            a = np.asarray(a, dtype=np.float64)
            syms = np.empty(a.shape, dtype=object)
            for i, v in enumerate(a.ravel().tolist()):
                syms.flat[i] = Sym(v, f"t{tr.count}", tr)
                names.append(f"t{tr.count}")
                tr.count += 1
            results.append(syms)
        call = floats if floats is not None else _Opaque(fn, [np.shape(v) for v in values])
        ins = tuple(tr.name(x) for x in entries)
        tr.events.append(("call", tuple(names), tr.consts.name(call), ins))
        return tuple(results)

    @staticmethod
    def all(x: Any) -> bool:
        return all(np.asarray(x, dtype=object).ravel().tolist())

    @staticmethod
    def any(x: Any) -> bool:
        return any(np.asarray(x, dtype=object).ravel().tolist())


TRACED_ARRAY = _TracedArrayOps()


class _Self:
    """The law as its traced step sees it: state read and written through the tracer."""

    def __init__(self, law: Any, tracer: _Tracer, state: set[str]):
        d = object.__getattribute__(self, "__dict__")
        d.update(_law=law, _tr=tracer, _state=state, _written={}, _loaded={})

    def __getattribute__(self, name: str) -> Any:
        d = object.__getattribute__(self, "__dict__")
        if name in d["_written"]:
            return d["_written"][name]
        if name in d["_loaded"]:
            return d["_loaded"][name]
        law = d["_law"]
        if name == "ops":
            return TRACED_ARRAY
        if name in d["_state"]:
            sym = d["_loaded"][name] = d["_tr"].load(name, getattr(law, name))
            return sym
        if name not in vars(law):
            # The law's methods and properties run on this view of it, not on the law.
            static = inspect.getattr_static(law, name)
            if isinstance(static, types.FunctionType):
                return types.MethodType(static, self)
            if isinstance(static, property) and static.fget is not None:
                return static.fget(self)
        return getattr(law, name)

    def __setattr__(self, name: str, value: Any) -> None:
        object.__getattribute__(self, "__dict__")["_written"][name] = value


def _written(me: _Self) -> dict[str, Any]:
    written: dict[str, Any] = object.__getattribute__(me, "__dict__")["_written"]
    return written


class _Node:
    """A stretch of events up to a branch on `cond` (then `kids`) or up to the return."""

    def __init__(self, segment: list[Event]):
        self.segment = segment
        self.cond: str | None = None
        self.kids: dict[str, _Node] = {}


def _segments(events: list[Event]) -> list[tuple[list[Event], Any]]:
    """The events cut at the branches: [(segment, (cond, answer) or None), ...]."""
    out: list[tuple[list[Event], Any]] = []
    seg: list[Event] = []
    for ev in events:
        if ev[0] == "if":
            out.append((seg, (ev[1], ev[2])))
            seg = []
        else:
            seg.append(ev)
    out.append((seg, None))
    return out


def _uses(node: _Node, counts: dict[str, int]) -> dict[str, int]:
    """How often each name is read in the node's segment, its branch and below."""
    for ev in node.segment:
        kind = ev[0]
        names = ev[3] if kind in ("op", "call") else _flat(ev[2]) if kind == "write" else ()
        if kind == "return":
            names = _flat(ev[1])
        for n in names:
            counts[n] = counts.get(n, 0) + 1
    if node.cond is not None:
        counts[node.cond] = counts.get(node.cond, 0) + 1
    for kid in node.kids.values():
        _uses(kid, counts)
    return counts


def _key(node: _Node) -> tuple[Any, ...]:
    """The node and its branches as one hashable value (the source follows from it)."""
    kids = tuple((answer, _key(kid)) for answer, kid in sorted(node.kids.items()))
    return (tuple(node.segment), node.cond, kids)


#: The compiled makers, by shape (the traced branches, the parameters and the number of
#: constants): a law of the same shape reuses one, whatever its constants.
_MAKERS: dict[tuple[Any, ...], Callable[..., Step]] = {}
#: The state attributes each law class was found to write, so that a new law of the class
#: starts its trace with them (an attribute read as state is always right; one read as a
#: constant and then written means tracing again).
_STATE: dict[type, set[str]] = {}


class Specialised:
    """One law's generated step as it grows: its branches, its constants, its state."""

    def __init__(self, law: Any, generic: Step, params: list[str], shapes: tuple[Any, ...]):
        self.law, self.generic, self.params = law, generic, params
        #: One arm's inputs: each parameter's shape ((1, n), or (n,)).
        self.shapes = shapes
        self.consts = _Consts()
        self.root: _Node | None = None
        self.state: set[str] = set(_STATE.get(type(law), ()))
        self.paths = 0
        self.failed = False
        self.current: Step | None = None  # the latest generated step
        self.forwarding = False

    def _trace(self, args: tuple[Any, ...]) -> tuple[Any, _Tracer, dict[str, Any]]:
        """Run the law's own step once on traced inputs: its result, events and writes."""
        for _ in range(8):
            tr = _Tracer(self.consts)
            me = _Self(self.law, tr, self.state)
            inputs = [_inputs(a, p, tr) for a, p in zip(args, self.params, strict=True)]
            if tuple(x.shape for x in inputs) != self.shapes:
                raise NotSpecialisable("the inputs' shapes changed between ticks")
            result = self.generic(me, *inputs)
            written = _written(me)
            new = set(written) - self.state
            if not new:
                for attr, value in written.items():
                    tr.events.append(("write", attr, tr.name(value)))
                tr.events.append(("return", tr.name(result)))
                return result, tr, written
            # A state attribute found only now may have been read as a constant, here or
            # in an earlier trace: start over with it as state.
            self.state |= new
            _STATE.setdefault(type(self.law), set()).update(new)
            self.consts = _Consts()
            self.root = None
            self.paths = 0
            self.current = None
        raise NotSpecialisable("the step's state did not settle")

    def miss(self, *args: Any) -> Any:
        """A case not yet traced: trace it (this tick's result) and grow the function."""
        law = self.law
        if self.failed or self.paths >= MAX_PATHS:
            return self._generic(args)
        current = self.current
        if current is not None and not self.forwarding:
            # Called from an older generated step (or the first one) that a caller kept:
            # the latest may know the case. A miss there comes back here, and is traced.
            self.forwarding = True
            try:
                return current(*args)
            finally:
                self.forwarding = False
        try:
            result, tr, written = self._trace(args)
            grew = self._merge(tr.events)
            step = self.current if not grew and self.current is not None else self.build()
        except Exception:
            # NotSpecialisable, or an operation the traced numbers do not support; a
            # genuine error of the law's step is raised by the step itself, just below.
            # The law keeps its own step for the rest of the run (this tick included: the
            # trace wrote nothing to the law).
            self.failed = True
            return self._generic(args)
        for attr, value in written.items():
            setattr(law, attr, _values(value))
        if grew:
            self.paths += 1
        self.current = law.step = step
        return _values(result)

    def _generic(self, args: tuple[Any, ...]) -> Any:
        """The law's own step on these inputs, and the state, as numpy arrays again (as the
        law's step takes them)."""
        settle(self.law)
        return self.generic(self.law, *(np.asarray(a, dtype=np.float64) for a in args))

    def _merge(self, events: list[Event]) -> bool:
        """Add a traced run to the branches; whether it was a new one."""
        parts = _segments(events)
        grew = self.root is None
        if self.root is None:
            self.root = _Node(parts[0][0])
        node = self.root
        for i, (seg, branch) in enumerate(parts):
            # Equal segments also agree on whether they end in the return or in a branch.
            if node.segment != seg:
                raise NotSpecialisable("the step's trace changed between ticks")
            if branch is None:
                return grew
            cond, answer = branch
            if node.cond is None:
                node.cond = cond
            elif node.cond != cond:
                raise NotSpecialisable("the step's trace changed between ticks")
            kid = node.kids.get(answer)
            if kid is None:
                kid = node.kids[answer] = _Node(parts[i + 1][0])
                grew = True
            node = kid
        return grew

    def source(self) -> str:
        """The maker of the step: `make(law, miss, tanh, erf, cos, k0, k1, ...) -> step`."""
        if self.root is None:
            raise ValueError("nothing traced yet")
        ks = "".join(f", k{i}" for i in range(len(self.consts.values)))
        params = ", ".join(self.params)
        lines = [f"def make(law, miss, tanh, erf, cos{ks}):", f"    def step({params}):"]
        # One arm's arrays (or nested tuples) unpacked into their entries' floats.
        for p, shape in zip(self.params, self.shapes, strict=True):
            entries = np.array([f"{p}_{i}" for i in range(int(np.prod(shape)))])
            names = _nest(entries.reshape(shape), str)
            lines.append(f"        {_render_nest(names, str)} = {p}")

        def emit(node: _Node, indent: str) -> None:
            # A name read once only, in this stretch and at a place where it is always
            # evaluated, is computed there; a name nobody reads is not computed at all.
            uses = _uses(node, {})
            dropped: set[str] = set()
            changed = True
            while changed:
                changed = False
                for ev in node.segment:
                    if ev[0] != "op" or ev[1] in dropped or uses.get(ev[1], 0):
                        continue
                    if not any(r in ev[2] for r in _MAY_RAISE):
                        dropped.add(ev[1])
                        changed = True
                        for a in ev[3]:
                            uses[a] -= 1
            body: list[str] = []
            pending: dict[str, Event] = {}

            def render(name: str) -> str:
                ev = pending.pop(name, None)
                if ev is None:
                    return name
                return "(" + expr(ev) + ")"

            def expr(ev: Event) -> str:
                _, _, fmt, args, inl = ev
                return fmt.format(
                    *(render(a) if ok else a for a, ok in zip(args, inl, strict=True))
                )

            for ev in node.segment:
                kind = ev[0]
                if kind == "op":
                    if ev[1] in dropped:
                        continue
                    if uses.get(ev[1], 0) == 1 and self._inlinable(ev[1], node, dropped):
                        pending[ev[1]] = ev
                        continue
                    body.append(f"{ev[1]} = {expr(ev)}")
                elif kind == "call":
                    args = ", ".join(render(a) for a in ev[3])
                    body.append(f"{', '.join(ev[1])}, = {ev[2]}({args})")
                elif kind == "load":
                    if any(uses.get(n, 0) for n in _flat(ev[1])):
                        body.append(f"{_render_nest(ev[1], str)} = law.{ev[2]}")
                elif kind == "write":
                    body.append(f"law.{ev[1]} = {_render_nest(ev[2], render)}")
                else:
                    body.append(f"return {_render_nest(ev[1], render)}")
            for ev in pending.values():
                body.append(f"{ev[1]} = {expr(ev)}")  # not reached at a kept place
            lines.extend(indent + b for b in body)
            if node.cond is None:
                return
            if len(node.kids) == 1:
                # A branch only one side of which was traced: a guard, and the traced side
                # at the same depth (so that a step of many such branches, one per entry of
                # an n-hinge arm's comparisons, stays within Python's 100 levels of
                # indentation: with MAX_PATHS leaves, at most MAX_PATHS - 1 nest).
                ((traced, only),) = node.kids.items()
                guard = f"if not {node.cond}:" if traced == "1" else f"if {node.cond}:"
                lines.append(indent + guard)
                lines.append(f"{indent}    return miss({params})")
                emit(only, indent)
                return
            for answer, head in (("1", f"if {node.cond}:"), ("0", "else:")):
                lines.append(indent + head)
                kid = node.kids.get(answer)
                if kid is None:
                    lines.append(f"{indent}    return miss({params})")
                else:
                    emit(kid, indent + "    ")

        # Where Python's floats raise and numpy's give inf or NaN (a division by zero, an
        # overflowing power), the tick goes to `miss`, which ends on the law's own step on
        # arrays (tracing it raises too).
        lines.append("        try:")
        emit(self.root, "            ")
        lines.append("        except (ZeroDivisionError, OverflowError):")
        lines.append(f"            return miss({params})")
        lines.append("    return step")
        return "\n".join(lines) + "\n"

    @staticmethod
    def _inlinable(name: str, node: _Node, dropped: set[str]) -> bool:
        """Whether `name`'s one read is in `node`'s own stretch, at an always-evaluated
        place (an operand marked inlinable, a write or the return), not in its branch."""
        if node.cond == name:
            return False
        for ev in node.segment:
            kind = ev[0]
            if kind == "op" and ev[1] not in dropped and name in ev[3]:
                return all(ok for a, ok in zip(ev[3], ev[4], strict=True) if a == name)
            if kind == "call" and name in ev[3]:
                return True
            if kind in ("write", "return") and name in _flat(ev[-1]):
                return True
        return False

    def build(self) -> Step:
        """The step of the branches traced so far (compiled once per shape)."""
        assert self.root is not None
        key = (tuple(self.params), self.shapes, len(self.consts.values), _key(self.root))
        maker = _MAKERS.get(key)
        if maker is None:
            src = self.source()
            filename = f"<specialised step {len(_MAKERS)}>"
            # Known to linecache, so that a traceback shows the generated line.
            linecache.cache[filename] = (len(src), None, src.splitlines(True), filename)
            namespace: dict[str, Any] = {}
            exec(compile(src, filename, "exec"), namespace)
            maker = _MAKERS[key] = namespace["make"]
        return maker(self.law, self.miss, math.tanh, math.erf, math.cos, *self.consts.values)


def _inputs(a: Any, param: str, tr: _Tracer) -> np.ndarray:
    """One arm's input array (or nested tuples) as an array of traced numbers, entry i
    named <param>_i."""
    values = np.asarray(a, dtype=np.float64)
    syms = np.empty(values.shape, dtype=object)
    for i, v in enumerate(values.ravel().tolist()):
        syms.flat[i] = Sym(v, f"{param}_{i}", tr)
    return syms


def _render_nest(names: Any, render: Callable[[str], str]) -> str:
    """A nest of names as a Python display of tuples (a target or a value)."""
    if not isinstance(names, tuple):
        return render(names)
    inner = ", ".join(_render_nest(n, render) for n in names)
    return f"({inner},)" if len(names) == 1 else f"({inner})"


def _defining_class(law: Any) -> type:
    for cls in type(law).__mro__:
        if "step" in vars(cls):
            return cls
    raise TypeError(f"{type(law).__name__} has no step")


def install(law: Any, shapes: tuple[Any, ...], keep: bool = False) -> bool:
    """Give `law` (just reset on `ops.ARRAY`, one arm) a step generated from its own over
    its inputs' entries, traced at once at zero inputs (the law's state untouched) and
    grown from then on; whether the law runs one.

    `shapes` are its inputs' shapes: (1, n) states and (1, n) or (n,) references. The step
    takes the inputs as arrays or nested tuples of floats, keeps the law's array state as
    nested tuples between ticks (`settle` turns them back into arrays), and returns the
    command as nested tuples, with the bits of the law's own step on `ops.ARRAY`.

    A law that did not opt in (`specialise = True` on the class that defines its step, and
    not False on the law's own class), or whose step cannot be traced (an operation that
    traced numbers do not support), keeps its own step; with `keep` (a law whose loop
    already hands it nested tuples) a step that cannot be traced is kept as a generated
    step whose every tick runs the law's own step on arrays. Either way a generated step of
    an earlier run is removed first.
    """
    remove(law)
    cls = _defining_class(law)
    # A subclass may opt out; one that writes its own step is out unless it opts in.
    if not (getattr(law, "specialise", False) and vars(cls).get("specialise", False)):
        return False
    generic = vars(cls)["step"]
    params = list(inspect.signature(generic).parameters)[1:]
    spec = Specialised(law, generic, params, shapes)
    law.__dict__["_specialised"] = spec
    law.__dict__["step"] = spec.miss
    try:
        _, tr, _ = spec._trace(tuple(np.zeros(shape) for shape in shapes))
        spec._merge(tr.events)
        spec.paths += 1
        spec.current = law.step = spec.build()
    except (ZeroDivisionError, OverflowError):
        # Arithmetic that zero inputs break (not the law's form): traced at its first tick.
        pass
    except Exception:
        if not keep:
            remove(law)
            return False
        spec.failed = True
    # The telemetry the step does not write, as the tuples it writes the rest in (the
    # loop reads one arm's telemetry at every tick).
    for attr in TELEMETRY:
        value = law.__dict__.get(attr)
        if isinstance(value, np.ndarray) and value.ndim == 2:
            setattr(law, attr, tuple(map(tuple, value.tolist())))
    return True


def settle(law: Any) -> None:
    """The law's array state kept as nested tuples by a generated step on arrays (see
    `install`) as numpy arrays again, as its own step leaves it."""
    spec = specialised(law)
    if spec is None:
        return
    for attr in (*spec.state, *TELEMETRY):
        value = law.__dict__.get(attr)
        if isinstance(value, tuple):
            setattr(law, attr, np.asarray(value))


def remove(law: Any) -> None:
    """Put the law back on its own step (for a run on arrays)."""
    settle(law)
    law.__dict__.pop("step", None)
    law.__dict__.pop("_specialised", None)


def specialised(law: Any) -> Specialised | None:
    """The law's generated step as it stands, or None if it has none."""
    spec = law.__dict__.get("_specialised")
    return spec if isinstance(spec, Specialised) else None


def refresh(law: Any) -> None:
    """Trace the law's step anew, if it runs a generated one.

    For a law whose configuration changed mid-run (`Law.on_plant_change`): the generated
    step holds the constants of the old one. The law's state is kept, and so is the form
    of its inputs: a step that no longer traces runs the law's own step at every tick.
    """
    spec = specialised(law)
    if spec is not None:
        install(law, spec.shapes, keep=True)
