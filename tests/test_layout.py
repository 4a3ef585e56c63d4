"""The architecture as the folders name it: layers that only import below, and no cycle."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import arm_control

PACKAGE = Path(arm_control.__file__).parent

#: The layers, lowest first: a module may import its own layer and those before it.
LAYERS = (
    ("errors", "checks", "resources", "interrupts", "sizes", "files", "jsontext"),
    ("plant",),
    ("signals",),
    ("control",),
    ("scenario",),
    ("identification",),
    ("closed_loop",),
    ("optimal",),
    ("experiments",),
    ("api",),
    ("outputs",),
    # The Gymnasium environment renders its frames with `outputs.video`.
    ("envs",),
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


def _imports(path: Path) -> set[str]:
    """Every arm_control module a file imports: at the top, in a function (deferred) and
    under TYPE_CHECKING (type-only). Each is a dependency, so each counts for the layers and
    for the cycles."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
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


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(p) if i in mods and i != m} for m, p in mods.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_is_in_a_layer():
    for m in _modules():
        if m not in EXEMPT:
            assert _layer(m) in RANK, f"{m} is in no layer of tests/test_layout.py"


def test_no_module_imports_a_higher_layer_not_even_for_its_types():
    bad = []
    for m, deps in _graph().items():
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
        for m, deps in _graph().items()
        if _layer(m) == "scenario"
        for d in deps
        if _layer(d) == "control" and d != "arm_control.control.gains"
    ]
    assert not bad, "\n".join(sorted(bad))
    # The gains' fields are checked by the bottom layer's `checks`, which imports nothing.
    gains = _imports(_modules()["arm_control.control.gains"]) - {"arm_control"}
    assert all(RANK[_layer(d)] == 0 for d in gains), f"control/gains.py imports {sorted(gains)}"


def _cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """The shortest cycle through the first module of a strongly connected component, as a
    path that ends where it starts."""
    inside, start = set(component), component[0]
    came = {start: start}
    frontier = [start]
    while frontier:
        v = frontier.pop(0)
        for w in sorted(graph[v] & inside):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(came[path[-1]])
                return [*reversed(path), start]
            if w not in came:
                came[w] = v
                frontier.append(w)
    raise AssertionError(f"{component} is not a cycle")


def test_the_import_graph_has_no_cycle():
    # Type-only and deferred imports count: either one still makes one module know the other.
    graph = {m: {d for d in deps if d not in EXEMPT} for m, deps in _graph().items()}
    # Tarjan's strongly connected components: a component of two or more is a cycle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[str] = []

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
                cycles.append(" -> ".join(_cycle(graph, sorted(comp))))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_graph_sees_type_only_and_deferred_imports(tmp_path):
    # The two kinds of import that a run-time-only graph misses are edges here.
    src = tmp_path / "m.py"
    src.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from arm_control.scenario.spec import Scenario\n"
        "def f():\n"
        "    import arm_control.control.smc\n"
    )
    found = _imports(src)
    assert {"arm_control.scenario.spec", "arm_control.control.smc"} <= found


def test_library_code_never_imports_the_command_line():
    for m, path in _modules().items():
        if _layer(m) == "cli" or m in EXEMPT:
            continue
        tree = ast.parse(path.read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert "argparse" not in names, f"{m} imports argparse"


#: Files whose range checks are still to move to arm_control/checks.py (none now); each
#: must still hold one, so that the list only shrinks.
CHECKS_PENDING: set[str] = set()
#: How a range refusal reads ("must be a finite number > 0", "must be an integer >= 1").
RANGE_WORDS = re.compile(
    r"must be (a finite|finite|an integer|a positive|positive|non-?negative|a number [<>]"
    r"|[<>]=? ?-?\d|in [\[(][^,]*, )|is not (a finite number|an integer)|is outside \["
)
#: The names the old helper families went by (_check_number, check_positive, _finite, ...);
#: a function of such a name that calls checks (experiments/records' schema checks) is fine.
HELPER_NAMES = re.compile(
    r"_?(check_?)?(positive|nonnegative|non_negative|number|integer|finite|in_range)"
)


def _range_checks(path: Path) -> list[str]:
    """Where a module words a range refusal or defines a range-check helper of its own."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(n.value)
        for n in ast.walk(tree)
        if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)
    }
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and HELPER_NAMES.fullmatch(node.name):
            # A helper of that name is one of its own unless it hands the test to checks.
            if not any(
                isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
                and n.value.id == "checks"
                for n in ast.walk(node)
            ):  # fmt: skip
                found.append(f"line {node.lineno}: def {node.name}")
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and id(node) not in docstrings
            and RANGE_WORDS.search(node.value)
        ):
            found.append(f"line {node.lineno}: {node.value.strip()!r}")
    return found


def test_a_number_s_range_is_checked_only_by_checks():
    # One check, one helper: every other module calls checks.number, integer or numbers
    # (or checks.problem) instead of testing and wording a range itself.
    bad, pending = [], set()
    for path in _modules().values():
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "checks.py":
            continue
        found = _range_checks(path)
        if rel in CHECKS_PENDING:
            pending.update([rel] if found else [])
            continue
        bad += [f"{rel} {f}" for f in found]
    assert not bad, "range checks outside arm_control/checks.py:\n" + "\n".join(bad)
    assert pending == CHECKS_PENDING, f"now through checks: {sorted(CHECKS_PENDING - pending)}"


def test_the_range_check_test_sees_an_inline_check_and_a_helper_family(tmp_path):
    src = tmp_path / "m.py"
    src.write_text(
        "def _check_number(v):\n"
        '    """Refuse v unless it is a finite number > 0."""\n'
        "    if not v > 0:\n"
        '        raise ValueError(f"{v} must be a finite number > 0")\n'
        "def hold(n):\n"
        "    if n < 1:\n"
        '        raise ValueError(f"hold must be >= 1, got {n}")\n'
    )
    assert [f.split(":")[0] for f in _range_checks(src)] == ["line 1", "line 4", "line 7"]


DEVELOPMENT = PACKAGE.parent / "docs" / "development.md"


def _layer_table() -> list[tuple[str, set[str]]]:
    """The rows of the layer table in docs/development.md: (layer, the modules it names)."""
    rows = []
    for line in DEVELOPMENT.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] and cells[0] not in ("layer", "---"):
            if cells[0] == "base" or cells[0].startswith("`"):
                layer = cells[0].strip("`").rstrip("/")
                rows.append((layer, set(re.findall(r"`([a-z_]+)`", cells[1]))))
    return rows


def test_every_module_of_the_package_is_named_in_the_documented_layer_table():
    table = _layer_table()
    # The table lists the layers in the order the test enforces.
    assert [name for name, _ in table] == [
        "base" if len(names) > 1 else names[0] for names in LAYERS
    ], "docs/development.md's layer table is not in tests/test_layout.py's order"
    named = {("base" if name == "base" else name, m) for name, mods in table for m in mods}
    missing = []
    for m, path in _modules().items():
        parts = m.split(".")[1:]
        if m in EXEMPT or path.name == "__init__.py":
            continue
        if len(parts) == 1:  # a module of the package root: the base layer, or a layer alone
            layer = "base" if parts[0] in LAYERS[0] else parts[0]
        else:
            layer = parts[0]
        if (layer, parts[-1]) not in named:
            missing.append(m)
    assert not missing, f"modules not named in docs/development.md's layer table: {missing}"
