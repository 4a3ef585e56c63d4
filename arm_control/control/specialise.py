"""A law's float step as straight-line Python, generated from its one definition by tracing.

Every law is written once over the ops layer (`control.ops`): the sliding surface, the
estimator, the fuzzy map and the phi loop are functions that call one another, and on one
arm's Python floats most of a tick's time goes to those calls rather than to the
arithmetic. `install(law)` removes that overhead without writing the law a second time.
The first call of the installed step runs the law's own `step` on traced numbers (`Sym`):
each carries its float value, computed by the same Python operation as on a float, and
the operation that produced it. The record of that run is written out as one Python
function with no calls but the math functions, which then serves the later ticks:

- arithmetic and comparisons are the same operations on the same operands in the same
  order, and tanh, erf, cos and abs the same functions, so the function returns the bits
  the law's step returns; `ops.FLOAT`'s clip, where, maximum and minimum become their
  conditional expressions. Only rewrites exact for every float are made: a repeated
  operation on the same operands is computed once, x * 1.0, 1.0 * x, x / 1.0 and
  x - 0.0 are x, a result nothing uses is dropped (unless its operation can raise), and
  a result used once, just after, is computed where it is used;
- a Python branch on a number (`if`, `and`, `o.all`, `o.any`) becomes an `if`; a branch
  that no traced run took ends in `return miss(...)`, which traces that case (one more run
  of the law's own step, on this tick's inputs, which gives this tick's result) and
  writes the function anew with the new branch, up to MAX_PATHS branches;
- the attributes that the step writes (its state and telemetry) are read from the law
  and written back to it at the end of the step; every other attribute is a constant of
  the run (gains, the estimator's weights, dt), passed into the function as a value, so
  that one compiled function (cached by its source) serves every law of the same shape.

The constants are those of the law when it was traced: a law whose configuration changes
mid-run must be traced again (`refresh`), which the loop does after `Law.on_plant_change`.
A step the tracer cannot follow (a number turned into an int or an array, an unsupported
operation, `super()` on the law) raises inside the trace, and the law then keeps its own
step. A law opts in with `specialise = True` on the class that defines its step (a
subclass may set it False again); `tests/test_control.py` runs each opted-in law both
ways on the same inputs and asserts the same bits.
"""

from __future__ import annotations

import inspect
import linecache
import math
import operator
import types
from collections.abc import Callable
from typing import Any

from arm_control.control import ops as ops_mod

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
        if isinstance(x, bool):
            key: tuple[type, str] = (bool, repr(x))
        elif isinstance(x, int):
            key = (int, repr(x))
        elif isinstance(x, float):
            # repr tells 0.0 from -0.0 (which compare equal), and keeps every bit.
            x = float(x)
            key = (float, repr(x))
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

    def name(self, x: Any) -> str:
        if isinstance(x, Sym):
            if x.tr is not self:
                raise NotSpecialisable("a number of another trace")
            return x.n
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

    def load(self, attr: str, value: Any) -> Sym:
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


class _TracedOps:
    """`ops.FLOAT` on traced numbers: the same functions, recorded where a Sym goes in."""

    scalar = True
    name = "traced float"
    any = all = bool
    abs = abs
    full = staticmethod(ops_mod.FLOAT.full)
    zeros = staticmethod(ops_mod.FLOAT.zeros)
    falses = staticmethod(ops_mod.FLOAT.falses)

    weighted_sum = staticmethod(ops_mod.weighted_sum)

    def __init__(self) -> None:
        self.tanh_layer = ops_mod.tanh_layer_of(self.tanh)

    def erf(self, x: Any) -> Any:
        return x.tr.call(math.erf, "erf", x) if isinstance(x, Sym) else math.erf(x)

    def tanh(self, x: Any) -> Any:
        return x.tr.call(math.tanh, "tanh", x) if isinstance(x, Sym) else math.tanh(x)

    def cos(self, x: Any) -> Any:
        return x.tr.call(math.cos, "cos", x) if isinstance(x, Sym) else math.cos(x)

    def where(self, c: Any, a: Any, b: Any) -> Any:
        if not isinstance(c, Sym):
            return ops_mod.FLOAT.where(c, a, b)
        tr = c.tr
        value = _value(a) if c.v else _value(b)
        args = (c.n, tr.name(a), tr.name(b))
        return tr.node(value, "({1} if {0} else {2})", args, (True, False, False))

    def clip(self, x: Any, lo: Any, hi: Any) -> Any:
        tr = _tracer_of(x, lo, hi)
        if tr is None:
            return ops_mod.FLOAT.clip(x, lo, hi)
        value = ops_mod.FLOAT.clip(_value(x), _value(lo), _value(hi))
        fmt = "({1} if {0} < {1} else ({2} if {0} > {2} else {0}))"
        args = (tr.name(x), tr.name(lo), tr.name(hi))
        return tr.node(value, fmt, args, (False, False, False))

    def maximum(self, a: Any, b: Any) -> Any:
        tr = _tracer_of(a, b)
        if tr is None:
            return ops_mod.FLOAT.maximum(a, b)
        value = ops_mod.FLOAT.maximum(_value(a), _value(b))
        args = (tr.name(a), tr.name(b))
        return tr.node(value, "({0} if {0} > {1} else {1})", args, (False, False))

    def minimum(self, a: Any, b: Any) -> Any:
        tr = _tracer_of(a, b)
        if tr is None:
            return ops_mod.FLOAT.minimum(a, b)
        value = ops_mod.FLOAT.minimum(_value(a), _value(b))
        args = (tr.name(a), tr.name(b))
        return tr.node(value, "({0} if {0} < {1} else {1})", args, (False, False))


TRACED = _TracedOps()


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
            return TRACED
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
        names = ev[3] if kind == "op" else (ev[2],) if kind == "write" else ()
        if kind == "return":
            names = (ev[1],)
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

    def __init__(self, law: Any, generic: Step, params: list[str]):
        self.law, self.generic, self.params = law, generic, params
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
            result = self.generic(
                me, *(Sym(a, p, tr) for a, p in zip(args, self.params, strict=True))
            )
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
            return self.generic(law, *args)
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
            law.__dict__.pop("step", None)
            return self.generic(law, *args)
        for attr, value in written.items():
            setattr(law, attr, _value(value))
        if grew:
            self.paths += 1
        self.current = law.step = step
        return _value(result)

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
                elif kind == "load":
                    if uses.get(ev[1], 0):
                        body.append(f"{ev[1]} = law.{ev[2]}")
                elif kind == "write":
                    body.append(f"law.{ev[1]} = {render(ev[2])}")
                else:
                    body.append(f"return {render(ev[1])}")
            for ev in pending.values():
                body.append(f"{ev[1]} = {expr(ev)}")  # not reached at a kept place
            lines.extend(indent + b for b in body)
            if node.cond is None:
                return
            for answer, head in (("1", f"if {node.cond}:"), ("0", "else:")):
                lines.append(indent + head)
                kid = node.kids.get(answer)
                if kid is None:
                    lines.append(f"{indent}    return miss({params})")
                else:
                    emit(kid, indent + "    ")

        emit(self.root, "        ")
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
            if kind in ("write", "return") and name == ev[-1]:
                return True
        return False

    def build(self) -> Step:
        """The step of the branches traced so far (compiled once per shape)."""
        assert self.root is not None
        key = (tuple(self.params), len(self.consts.values), _key(self.root))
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


def _defining_class(law: Any) -> type:
    for cls in type(law).__mro__:
        if "step" in vars(cls):
            return cls
    raise TypeError(f"{type(law).__name__} has no step")


def install(law: Any) -> bool:
    """Give `law` (just reset on `ops.FLOAT`) a generated step, grown from its first call.

    Returns:
        Whether the law opted in (`specialise = True` on the class that defines its step,
        and not False on the law's own class). Either way a generated step of an earlier
        run is removed first.
    """
    remove(law)
    cls = _defining_class(law)
    # A subclass may opt out; one that writes its own step is out unless it opts in.
    if not (getattr(law, "specialise", False) and vars(cls).get("specialise", False)):
        return False
    generic = vars(cls)["step"]
    params = list(inspect.signature(generic).parameters)[1:]
    spec = Specialised(law, generic, params)
    law.__dict__["_specialised"] = spec
    law.__dict__["step"] = spec.miss
    return True


def remove(law: Any) -> None:
    """Put the law back on its own step (for a run on arrays)."""
    law.__dict__.pop("step", None)
    law.__dict__.pop("_specialised", None)


def specialised(law: Any) -> Specialised | None:
    """The law's generated step as it stands, or None if it has none."""
    spec = law.__dict__.get("_specialised")
    return spec if isinstance(spec, Specialised) else None


def refresh(law: Any) -> None:
    """Trace the law's step anew from its next call, if it runs a generated one.

    For a law whose configuration changed mid-run (`Law.on_plant_change`): the generated
    step holds the constants of the old one. The law's state is kept.
    """
    if specialised(law) is not None:
        install(law)
