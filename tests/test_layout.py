"""The architecture as the folders name it: layers that only import below, and no cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import arm_control

PACKAGE = Path(arm_control.__file__).parent

#: The layers, lowest first: a module may import its own layer and those before it.
LAYERS = (
    ("errors", "resources", "interrupts", "sizes", "files"),
    ("plant",),
    ("signals",),
    ("control",),
    ("scenario",),
    ("identification",),
    ("closed_loop",),
    ("experiments",),
    ("api",),
    ("envs",),
    ("outputs",),
    ("bench",),
    ("cli",),
)
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}
#: The package root re-exports names lazily; `python -m arm_control` runs the command line.
EXEMPT = {"arm_control", "arm_control.__main__"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(path: Path, type_only: bool = False) -> set[str]:
    """The arm_control modules a file imports at run time, deferred imports included, and
    with `type_only` those of its TYPE_CHECKING blocks too."""
    tree = ast.parse(path.read_text())
    skip: set[int] = set()
    for node in ast.walk(tree):
        if not type_only and isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("arm_control"))
        elif (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.module.startswith("arm_control")
        ):
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def _graph(type_only: bool = False) -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(p, type_only) if i in mods and i != m} for m, p in mods.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_is_in_a_layer():
    for m in _modules():
        if m not in EXEMPT:
            assert _layer(m) in RANK, f"{m} is in no layer of tests/test_layout.py"


def test_no_module_imports_a_higher_layer_not_even_for_its_types():
    bad = []
    for m, deps in _graph(type_only=True).items():
        if m in EXEMPT:
            continue
        for d in deps:
            if d not in EXEMPT and d != "arm_control" and RANK[_layer(d)] > RANK[_layer(m)]:
                bad.append(f"{m} imports {d}")
    assert not bad, "\n".join(sorted(bad))


def test_the_scenario_reads_the_gains_and_imports_no_law():
    # A scenario checks its [controller.*] tables against the gains' dataclasses, which are
    # data only (control/gains.py); no law, type-only imports included.
    bad = [
        f"{m} imports {d}"
        for m, deps in _graph(type_only=True).items()
        if _layer(m) == "scenario"
        for d in deps
        if _layer(d) == "control" and d != "arm_control.control.gains"
    ]
    assert not bad, "\n".join(sorted(bad))
    gains = _imports(_modules()["arm_control.control.gains"], type_only=True)
    assert not gains, f"control/gains.py imports {sorted(gains)}"


def test_the_import_graph_has_no_cycle():
    graph = {m: {d for d in deps if d not in EXEMPT} for m, deps in _graph().items()}
    # Tarjan's strongly connected components: a component of two or more is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_library_code_never_imports_the_command_line():
    for m, path in _modules().items():
        if _layer(m) == "cli" or m in EXEMPT:
            continue
        tree = ast.parse(path.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert "argparse" not in names, f"{m} imports argparse"
