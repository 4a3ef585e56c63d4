"""Properties of every command on random input: scenario TOML, MJCF, weights, resume files
and argument lists. Whatever the input, the contract of tests/cli_contract.py holds.

Profiles: HYPOTHESIS_PROFILE=ci (the default, a few dozen examples a test) or slow (ten
times more); the heavier tests are marked slow as well.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import json
import math
import os
import signal
import struct
import tempfile
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_contract import (
    EXIT_INPUT,
    OUTPUT_OPTIONS,
    check_error,
    check_file,
    check_folder,
    check_jsonl,
    leftovers,
    named_outputs,
    run_cli,
    snapshot,
)
from hypothesis import event, given, note, settings
from hypothesis import strategies as st
from safetensors.numpy import save_file

from arm_control.cli import main as cli
from arm_control.identification import weights
from arm_control.resources import DEFAULT_SCENARIO, MODELS_DIR
from arm_control.scenario import spec

#: The selected profile (registered in conftest.py, with the stored examples), applied
#: test by test, so that other modules keep their own.
PROFILE = settings.get_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def examples(fraction: float = 1.0) -> settings:
    """The profile, with `fraction` of its examples (at least 2)."""
    return settings(PROFILE, max_examples=max(2, int(PROFILE.max_examples * fraction)))


SHIPPED = MODELS_DIR / "paper_weights.safetensors"
ARM_XML = (MODELS_DIR / "arm.xml").read_text()
SCENE_XML = (MODELS_DIR / "scene.xml").read_text()
PAPER = DEFAULT_SCENARIO.read_text()
#: What an example may take before it is given up (a long run the strategy did not mean).
EXAMPLE_TIMEOUT_S = 60


# ---------------------------------------------------------------------------------------
# Running one example


class _Timeout(BaseException):
    """An example ran past EXAMPLE_TIMEOUT_S (a BaseException, so no command catches it)."""


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    def expire(signum: int, frame: Any) -> None:
        raise _Timeout()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@contextlib.contextmanager
def workdir() -> Iterator[Path]:
    """A fresh folder per example, the working directory and the temp folder meanwhile,
    with sentinel files: one named by no option, one a strategy may name."""
    with tempfile.TemporaryDirectory(prefix="arm-prop-") as name:
        w = Path(name)
        (w / "sentinel.json").write_text('{"sentinel": true}\n')
        (w / "unrelated.bin").write_bytes(bytes(range(256)))
        (w / "folder").mkdir()
        (w / "folder" / "keep.txt").write_text("kept\n")
        (w / "tmp").mkdir()
        old_tmp = tempfile.tempdir
        tempfile.tempdir = str(w / "tmp")
        try:
            with contextlib.chdir(w):
                yield w
        finally:
            tempfile.tempdir = old_tmp


#: The options that name a file or folder a run reads.
INPUT_OPTIONS = ("--scenario", "--weights", "--cache")

COSTLY = {
    ("sweep", "--out"),
    ("identify", "--out"),
    ("compare", "--out-dir"),
    ("compare", "--json"),
}


def run_example(
    capsys: Any, w: Path, argv: Sequence[str], *, strict: bool = False
) -> tuple[int, str, str] | None:
    """Run `arm-control argv` in-process in `w` and check the contract.

    Args:
        strict: bad input must be exit 2: an exit 1 may only be a failed run (diverged, a
            failed solve), never an unexpected error.

    Returns:
        (exit code, stdout, stderr), or None if it was given up after EXAMPLE_TIMEOUT_S.
    """
    argv = list(argv)
    note(f"argv: {argv}")
    command = next((a for a in argv if a in OUTPUT_OPTIONS), None)
    before = snapshot(w)
    capsys.readouterr()
    try:
        with _time_limit(EXAMPLE_TIMEOUT_S):
            code = cli.main(argv)
    except _Timeout:
        capsys.readouterr()
        event("given up: ran past the example time limit")
        assert not leftovers(w), leftovers(w)
        return None
    out, err = capsys.readouterr()
    note(f"exit {code}; stderr: {err!r}")
    event(f"exit {code}")
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err, err
    if code:
        line = check_error(code, err, command)
        if strict:
            assert "error: unexpected" not in line, line
        if "error: unexpected" in line:
            event(f"unexpected error: {line.split('unexpected ')[1].split(':')[0]}")
    else:
        check_outputs_of(command, argv, w)
    _check_preexisting(command, argv, w, before, code)
    assert not leftovers(w), leftovers(w)
    return code, out, err


def check_outputs_of(command: str | None, argv: Sequence[str], w: Path) -> None:
    """After exit 0, every output the argv names exists and is valid."""
    if command is None:
        return
    for option, (kind, path) in named_outputs(command, argv).items():
        p = path if path.is_absolute() else w / path
        if command == "bound" and option == "--plot" and not p.exists():
            continue  # bound draws its plot only for a replayed solve
        if kind == "folder":
            check_folder(p, interrupted=False)
        else:
            check_file(p)
    if command == "sweep" and "--out" not in argv:
        # --out defaults beside --json, else to runs/sweep.jsonl.
        outs = named_outputs(command, argv)
        if "--json" in outs:
            j = outs["--json"][1]
            check_jsonl((w / j).with_name(j.stem + ".jsonl"))
        else:
            check_jsonl(w / "runs" / "sweep.jsonl")


def _check_preexisting(
    command: str | None, argv: Sequence[str], w: Path, before: dict[str, str], code: int
) -> None:
    """Files that were there are unchanged, but outputs the run was allowed to replace."""
    now = snapshot(w)
    outs = named_outputs(command, argv) if command else {}
    files_out, folders_out, costly = set(), set(), set()
    for option, (kind, path) in outs.items():
        p = Path(os.path.abspath(w / path))
        (folders_out if kind == "folder" else files_out).add(p)
        if (command, option) in COSTLY:
            costly.add(p)
        if kind == "folder":
            # A compare folder's <out>.partial is its own: written on an interrupt,
            # continued by --resume and removed when the folder is whole.
            partial = p.with_name(p.name + ".partial")
            folders_out.add(partial)
            if (command, option) in COSTLY:
                costly.add(partial)
    allowed = "--force" in argv or "--resume" in argv
    # What the run reads is never changed, whatever it writes (issue 24, defect 1).
    for flag, value in zip(argv, argv[1:], strict=False):
        if flag in INPUT_OPTIONS and value:
            rel = os.path.relpath(os.path.abspath(w / value), w)
            if rel in before:
                assert now.get(rel) == before[rel], f"{flag} {value}: an input was changed"
    for rel, h in before.items():
        p = Path(os.path.abspath(w / rel))
        inside = [f for f in folders_out if f in p.parents]
        is_output = p in files_out or bool(inside)
        if now.get(rel) == h:
            continue
        assert is_output, f"{rel}: changed or removed, and no option names it"
        assert code != EXIT_INPUT, f"{rel}: changed by a run refused as bad input"
        if p in costly or any(f in costly for f in inside):
            assert allowed, f"{rel}: results replaced without --force or --resume"
        if rel in now:
            if inside:
                check_folder(inside[0])
            else:
                check_file(w / rel, torn_ok=p.suffix == ".jsonl")
    if code == EXIT_INPUT:
        new = sorted(set(now) - set(before))
        assert not new, f"files written by a run refused as bad input: {new}"


# ---------------------------------------------------------------------------------------
# TOML


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        o = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04x}")
        elif 0xD800 <= o <= 0xDFFF:
            out.append("?")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_document(doc: dict[str, Any]) -> str:
    """TOML text of a dict of tables (dicts) and top-level values; [a.b] for nested tables."""
    lines = [
        f"{_toml_string(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)
    ]

    def table(path: list[str], body: dict[str, Any]) -> None:
        lines.append("[" + ".".join(_toml_string(p) for p in path) + "]")
        subs = []
        for k, v in body.items():
            if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
                subs.append((k, v))
            else:
                lines.append(f"{_toml_string(k)} = {toml_value(v)}")
        for k, v in subs:
            for kk, vv in v.items():
                table([*path, k, kk], vv)

    for k, v in doc.items():
        if isinstance(v, dict):
            if k == "controller" and v and all(isinstance(x, dict) for x in v.values()):
                for law, gains in v.items():
                    table(["controller", law], gains)
            else:
                table([k], v)
    return "\n".join(lines) + "\n"


INTERESTING_FLOATS = [0.0, -0.0, 1.0, -1.0, 0.05, 0.001, 1e-300, 5e-324, 1e-7, 1e308, -1e308,
                      1e11, math.nan, math.inf, -math.inf]  # fmt: skip
floats = st.one_of(st.sampled_from(INTERESTING_FLOATS), st.floats(allow_nan=True))
ints = st.one_of(
    st.sampled_from([0, -1, 1, 2, 2**63 - 1, -(2**63), 10**11]), st.integers(-(2**63), 2**63 - 1)
)
NAMES = ["", "mujoco", "analytic", "analytic-paper-gain", "sine", "multisine", "step", "none",
         "scene.xml", "arm.xml", "/", ".", "missing.xml", "folder", "sentinel.json"]  # fmt: skip
strings = st.one_of(st.sampled_from(NAMES), st.text(max_size=12))
scalars = st.one_of(floats, ints, st.booleans(), strings)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=3),
    st.dictionaries(st.text(max_size=5), scalars, max_size=2),
)

TABLES: dict[str, type] = {
    **spec._TABLES,
    **{f"controller.{k}": v for k, v in spec._CONTROLLER_TABLES.items()},
}


def _field_type(cls: type, name: str) -> type:
    default = getattr(cls(), name)
    return float if default is None else type(default)


def typed_value(t: type) -> st.SearchStrategy[Any]:
    """A value of the type a key wants, often of an odd magnitude; now and then another type."""
    own = {float: floats, int: ints, bool: st.booleans(), str: strings}[t]
    return st.one_of(own, own, own, values)


@st.composite
def scenario_docs(draw: st.DrawFn) -> dict[str, Any]:
    """A scenario as a dict: known and unknown tables and keys, right and wrong types."""
    doc: dict[str, Any] = {}
    if draw(st.booleans()):
        doc["name"] = draw(st.one_of(strings, values))
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.integers(0, 5)) == 0:
            doc[draw(st.text(min_size=1, max_size=6))] = draw(st.one_of(values, st.just({})))
            continue
        tname = draw(st.sampled_from(sorted(TABLES)))
        cls = TABLES[tname]
        fields = [f.name for f in dataclasses.fields(cls)]
        body: dict[str, Any] = {}
        for _ in range(draw(st.integers(0, 4))):
            if draw(st.integers(0, 6)) == 0:
                body[draw(st.text(min_size=1, max_size=6))] = draw(values)
            else:
                key = draw(st.sampled_from(fields))
                body[key] = draw(typed_value(_field_type(cls, key)))
        if tname.startswith("controller."):
            doc.setdefault("controller", {})
            if isinstance(doc["controller"], dict):
                doc["controller"][tname.split(".", 1)[1]] = body
        else:
            doc[tname] = body
    return doc


scenario_files = st.one_of(
    scenario_docs().map(toml_document).map(str.encode),
    st.just(b""),
    st.binary(max_size=64),
    st.text(max_size=64).map(lambda s: s.encode("utf-8", "surrogatepass")),
    st.sampled_from([b"\xff\xfe\x00\x00", b"[run]\nduration = 1e400\n", b"\xef\xbb\xbf[run]\n"]),
)


def _mutate_paper(draw: st.DrawFn) -> bytes:
    doc = tomllib.loads(PAPER)
    text_edits: list[str] = []
    for _ in range(draw(st.integers(1, 3))):
        tables = [k for k, v in doc.items() if isinstance(v, dict)]
        op = draw(
            st.sampled_from(["drop", "alter", "retype", "scale", "add", "duplicate", "table"])
        )
        if not tables:
            op = "add"
        if op == "table" and draw(st.booleans()):
            doc.pop(draw(st.sampled_from(tables)), None)
            continue
        tname = draw(st.sampled_from(tables)) if tables else "run"
        body = doc.setdefault(tname, {})
        if tname == "controller":
            laws = [k for k, v in body.items() if isinstance(v, dict)]
            if laws:
                body = body[draw(st.sampled_from(laws))]
        keys = [k for k, v in body.items() if not isinstance(v, dict)]
        if op == "add" or not keys:
            body[draw(st.text(min_size=1, max_size=6))] = draw(values)
            continue
        key = draw(st.sampled_from(keys))
        old = body[key]
        if op == "drop":
            del body[key]
        elif op == "alter":
            body[key] = draw(values)
        elif op == "retype":
            body[key] = draw(
                st.sampled_from([str(old), [old], {"v": old}, bool(old) if old == old else True])
            )
        elif op == "scale":
            if isinstance(old, (int, float)) and not isinstance(old, bool):
                k = draw(st.sampled_from([-300, -12, -7, -1, 1, 7, 12, 300]))
                sign = draw(st.sampled_from([1, -1]))
                with np.errstate(all="ignore"):
                    new = float(np.float64(old) * np.float64(10.0) ** k) * sign
                body[key] = int(new) if isinstance(old, int) and math.isfinite(new) else new
            else:
                body[key] = draw(values)
        elif op == "duplicate":
            # A key given twice is a TOML error: appended after the table's own lines.
            text_edits.append(f"{_toml_string(key)} = {toml_value(old)}")
    text = toml_document(doc)
    for line in text_edits:
        if "[run]" in text:
            text = text.replace("[run]\n", "[run]\n" + line + "\n" + line + "\n", 1)
        else:
            text = line + "\n" + line + "\n" + text
    return text.encode()


paper_mutations = st.composite(_mutate_paper)()


def _write(w: Path, name: str, data: bytes | str) -> str:
    p = w / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(p)


SIM_SHORT = ["simulate", "--duration", "0.05", "--controller", "pd"]


@pytest.mark.parametrize("source", ["random", "paper_mutation"])
@examples()
@given(data=st.data())
def test_any_scenario_file_is_run_or_refused_in_one_line(capsys, source, data):
    body = data.draw(scenario_files if source == "random" else paper_mutations, label="toml")
    with workdir() as w:
        sc = _write(w, "s.toml", body)
        run_example(capsys, w, [*SIM_SHORT, "--scenario", sc, "--json", "run.json"], strict=True)


@pytest.mark.slow
@examples(0.2)
@given(body=paper_mutations)
def test_bound_on_a_mutated_scenario_is_solved_or_refused_in_one_line(capsys, body):
    with workdir() as w:
        sc = _write(w, "s.toml", body)
        run_example(
            capsys, w, ["bound", "--duration", "0.05", "--scenario", sc, "--json", "b.json"]
        )


# ---------------------------------------------------------------------------------------
# MJCF

ATTRIBUTES: dict[str, list[str]] = {
    "type": ["hinge", "slide", "ball", "free", "bogus", ""],
    "axis": ["0 -1 0", "1 0 0", "0 0 0", "nan 0 0", "1 2", "0 -1e308 0"],
    "ctrlrange": ["-11 11", "0 0", "11 -11", "-1e308 1e308", "-inf inf", "a b", "-5 5"],
    "gear": ["1", "0", "-1", "1e300", "nan", "2 0 0 0 0 0"],
    "mass": ["2", "0", "-2", "1e-300", "1e300", "nan"],
    "timestep": ["0.001", "0", "-0.001", "1e-7", "0.5", "1e300", "nan", "0.0005"],
    "integrator": ["Euler", "RK4", "implicit", "implicitfast", "bogus"],
    "damping": ["4", "0", "-4", "1e300", "nan"],
    "diaginertia": ["0.0001 0.1 0.1", "0 0 0", "-1 1 1", "1e300 1 1"],
    "gravity": ["0 0 -9.8", "0 0 0", "0 0 1e300", "nan 0 0"],
    "pos": ["0.4 0 0", "0 0 0", "1e300 0 0"],
    "joint": ["shoulder", "missing", ""],
    "ctrllimited": ["true", "false", "maybe"],
    "limited": ["true", "false"],
    "range": ["-1 1", "1 -1"],
    "angle": ["radian", "degree", "grad"],
    "forcerange": ["-5 5", "-20 20", "-5 3", "5 -5", "0 0", "-inf inf", "-1e300 1e300"],
    "forcelimited": ["true", "false", "auto"],
}
_XML_TAGS = ["option", "joint", "motor", "inertial", "geom", "body", "compiler", "key", "default",
             "actuator", "site", "keyframe"]  # fmt: skip


@st.composite
def mjcf_mutations(draw: st.DrawFn) -> bytes:
    root = ET.fromstring(ARM_XML)
    for _ in range(draw(st.integers(1, 3))):
        elements = [e for e in root.iter() if e is not root]
        op = draw(st.sampled_from(["set", "set", "delete_attr", "delete", "duplicate", "add"]))
        el = draw(st.sampled_from(elements))
        if op == "set":
            attr = draw(st.sampled_from(sorted(ATTRIBUTES)))
            el.set(attr, draw(st.sampled_from(ATTRIBUTES[attr])))
        elif op == "delete_attr" and el.attrib:
            del el.attrib[draw(st.sampled_from(sorted(el.attrib)))]
        elif op in ("delete", "duplicate"):
            parent = next(p for p in root.iter() if el in list(p))
            if op == "delete":
                parent.remove(el)
            else:
                twin = copy.deepcopy(el)
                if "name" in twin.attrib and draw(st.booleans()):
                    twin.set("name", twin.get("name", "") + "2")
                parent.append(twin)
        else:
            ET.SubElement(el, draw(st.sampled_from(_XML_TAGS)))
    text = ET.tostring(root, encoding="unicode").encode()
    garbage = draw(st.sampled_from(["none", "none", "none", "truncate", "insert"]))
    if garbage == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif garbage == "insert":
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.binary(min_size=1, max_size=8)) + text[at:]
    return text


@examples()
@given(arm=mjcf_mutations(), through=st.sampled_from(["scene.xml", "arm.xml"]), umax=st.booleans())
def test_any_mjcf_is_run_or_refused_in_one_line(capsys, arm, through, umax):
    with workdir() as w:
        (w / "arm.xml").write_bytes(arm)
        (w / "scene.xml").write_text(SCENE_XML)
        text = f'[plant]\nmodel = "{through}"\n' + ("umax = 11.0\n" if umax else "")
        sc = _write(w, "s.toml", text)
        run_example(capsys, w, [*SIM_SHORT, "--scenario", sc, "--json", "run.json"], strict=True)


# ---------------------------------------------------------------------------------------
# Weights files

_META_VALUES = [4.7, "6", -1, 0, None, [], {}, True, 1e308, "nan", "scene.xml", 10**12]


@functools.lru_cache(maxsize=1)
def _shipped() -> tuple[dict[str, np.ndarray], dict[str, Any], bytes]:
    net, meta = weights.read(SHIPPED)
    blocks = {k: np.ascontiguousarray(v) for k, v in net.arch.split(net.params).items()}
    return blocks, meta, SHIPPED.read_bytes()


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    return out


@st.composite
def weights_files(draw: st.DrawFn) -> bytes:
    """The shipped weights with their bytes, header, tensors or metadata damaged."""
    blocks, meta, raw = _shipped()
    kind = draw(st.sampled_from(["bytes", "header", "tensors", "metadata", "metadata"]))
    if kind == "bytes":
        data = bytearray(raw)
        op = draw(st.sampled_from(["truncate", "flip", "length", "append"]))
        if op == "truncate":
            return bytes(data[: draw(st.integers(0, len(data) - 1))])
        if op == "flip":
            for _ in range(draw(st.integers(1, 4))):
                i = draw(st.integers(0, len(data) - 1))
                data[i] ^= draw(st.integers(1, 255))
            return bytes(data)
        if op == "length":
            n = draw(st.sampled_from([0, 1, 7, 2**63, 2**64 - 1, len(data)]))
            return struct.pack("<Q", n) + bytes(data[8:])
        return bytes(data) + draw(st.binary(min_size=1, max_size=16))
    if kind == "header":
        (n,) = struct.unpack("<Q", raw[:8])
        header = json.loads(raw[8 : 8 + n])
        name = draw(st.sampled_from(sorted(k for k in header if k != "__metadata__")))
        entry = header[name]
        field = draw(st.sampled_from(["dtype", "shape", "data_offsets", "delete"]))
        if field == "dtype":
            entry["dtype"] = draw(
                st.sampled_from(["F32", "F16", "BF16", "I64", "I32", "U8", "BOOL", "X"])
            )
        elif field == "shape":
            entry["shape"] = draw(st.lists(st.integers(-1, 10), max_size=3))
        elif field == "data_offsets":
            entry["data_offsets"] = draw(st.lists(st.integers(-1, 2**40), min_size=0, max_size=3))
        else:
            del header[name]
        text = json.dumps(header).encode()
        return struct.pack("<Q", len(text)) + text + raw[8 + n :]
    if kind == "tensors":
        new = dict(blocks)
        name = draw(st.sampled_from(sorted(new)))
        op = draw(st.sampled_from(["int", "float32", "nan", "shape", "drop", "extra", "huge"]))
        if op == "int":
            new[name] = new[name].astype(np.int64)
        elif op == "float32":
            new = {k: v.astype(np.float32) for k, v in new.items()}
        elif op == "nan":
            new[name] = np.full_like(new[name], draw(st.sampled_from([np.nan, np.inf])))
        elif op == "shape":
            new[name] = np.zeros((draw(st.integers(0, 3)), 2))
        elif op == "drop":
            del new[name]
        elif op == "extra":
            new["extra"] = np.zeros(2)
        else:
            new[name] = np.full_like(new[name], 1e300)
        return _container(new, {"format": weights.FORMAT, "arm_control": json.dumps(meta)})
    # metadata
    m = json.loads(json.dumps(meta))
    op = draw(st.sampled_from(["set", "set", "delete", "not_object", "not_json", "format"]))
    header = {"format": weights.FORMAT}
    if op == "not_object":
        header["arm_control"] = json.dumps(draw(st.sampled_from([[1, 2], 3, "x", None, 4.7])))
    elif op == "not_json":
        header["arm_control"] = draw(st.sampled_from(["{", "", "nan", "{'a': 1}"]))
    elif op == "format":
        header["format"] = draw(st.sampled_from(["", "arm_control.network/0", "x"]))
        header["arm_control"] = json.dumps(m)
    else:
        path = draw(st.sampled_from(_paths(m)))
        node = m
        for k in path[:-1]:
            node = node[k]
        if op == "delete":
            del node[path[-1]]
        else:
            node[path[-1]] = draw(st.sampled_from(_META_VALUES))
        header["arm_control"] = json.dumps(m)
    return _container(blocks, header)


def _container(blocks: dict[str, np.ndarray], header: dict[str, str]) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "w.safetensors"
        save_file(blocks, str(p), metadata=header)
        return p.read_bytes()


@examples()
@given(body=weights_files(), force=st.booleans())
def test_any_weights_file_is_run_or_refused_in_one_line(capsys, body, force):
    with workdir() as w:
        f = _write(w, "w.safetensors", body)
        argv = ["simulate", "--controller", "afsmc", "--duration", "0.05", "--weights", f,
                "--json", "run.json"] + (["--force"] if force else [])  # fmt: skip
        run_example(capsys, w, argv, strict=True)


# ---------------------------------------------------------------------------------------
# Resume files

SWEEP_SHORT = ["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
               "--quiet"]  # fmt: skip


@functools.lru_cache(maxsize=1)
def _full_sweep() -> bytes:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "s.jsonl"
        with contextlib.redirect_stdout(open(os.devnull, "w")):  # noqa: SIM115
            assert cli.main([*SWEEP_SHORT, "--out", str(out)]) == 0
        return out.read_bytes()


def _sorted(data: bytes) -> list[bytes]:
    lines = data.splitlines()
    return lines[:1] + sorted(lines[1:])


#: Edits that keep every record a whole one of this sweep: a resume must then finish the
#: file to exactly the uninterrupted run's lines.
FAITHFUL = {"drop", "reorder", "torn", "none"}


RESUME_EDITS = ["drop", "reorder", "torn", "duplicate", "episode", "controller", "status",
                "metrics", "metric_value", "header", "nonjson", "blank", "notdict",
                "identity", "nonfinite"]  # fmt: skip
#: Values no record of this sweep holds: another seed's draws, hash or seed, or a number
#: that is not finite. A record carrying one must never survive a resume.
_FOREIGN = [float("nan"), float("inf"), -float("inf"), 99.0, -1.0, 0.0, "x", None]


@st.composite
def resume_files(draw: st.DrawFn) -> tuple[bytes, set[str]]:
    full = _full_sweep()
    lines = full.decode().splitlines()
    header, rows = json.loads(lines[0]), [json.loads(x) for x in lines[1:]]
    ops: set[str] = set()
    texts: list[str] | None = None
    for _ in range(draw(st.integers(1, 3))):
        records = [r for r in rows if isinstance(r, dict)]
        op = draw(st.sampled_from(RESUME_EDITS))
        ops.add(op)
        if op == "drop" and rows:
            rows.pop(draw(st.integers(0, len(rows) - 1)))
        elif op == "reorder":
            rows = draw(st.permutations(rows))
        elif op == "duplicate" and rows:
            rows.append(copy.deepcopy(draw(st.sampled_from(rows))))
        elif op == "episode" and records:
            r = draw(st.sampled_from(records))
            value = draw(st.sampled_from([None, -1, 4, 99, 1.0, "1", True, [1], 2**70]))
            if value is None and draw(st.booleans()):
                r.pop("episode", None)
            else:
                r["episode"] = value
        elif op == "controller" and records:
            r = draw(st.sampled_from(records))
            r["controller"] = draw(st.sampled_from(["lqr", None, 3, "oracle"]))
        elif op == "status" and records:
            r = draw(st.sampled_from(records))
            r["status"] = draw(st.sampled_from(["", None, "interrupted", 1]))
        elif op == "metrics" and records:
            r = draw(st.sampled_from(records))
            if draw(st.booleans()) and isinstance(r.get("metrics"), dict) and r["metrics"]:
                key = draw(st.sampled_from(sorted(r["metrics"])))
                if draw(st.booleans()):
                    del r["metrics"][key]
                else:
                    r["metrics"][key] = draw(st.sampled_from(["x", None, [], {}, -1.0, 1e308]))
            else:
                r["metrics"] = draw(st.sampled_from([None, [], "x", {}]))
        elif op == "metric_value" and records:
            r = draw(st.sampled_from(records))
            if isinstance(r.get("metrics"), dict) and r["metrics"]:
                key = draw(st.sampled_from(sorted(r["metrics"])))
                r["metrics"][key] = draw(st.sampled_from(["x", None, [], True, -1.0, 1e308, 7]))
        elif op == "header":
            key = draw(st.sampled_from(sorted(header)))
            if draw(st.booleans()):
                del header[key]
            else:
                header[key] = draw(st.sampled_from([None, 0, 3, "x", [], 4.7, True, "pd"]))
        elif op == "notdict" and rows:
            rows[draw(st.integers(0, len(rows) - 1))] = draw(st.sampled_from([[], 3, "x", None]))
        elif op == "identity" and records:
            r = draw(st.sampled_from(records))
            key = draw(st.sampled_from(["seed", "scenario_hash", "params"]))
            if key == "params" and isinstance(r.get("params"), dict) and r["params"]:
                name = draw(st.sampled_from(sorted(r["params"])))
                r["params"][name] = draw(st.sampled_from(_FOREIGN[3:]))
            else:
                r[key] = draw(st.sampled_from([1, 2**40, "0" * 16, None, -1]))
        elif op == "nonfinite" and records:
            r = draw(st.sampled_from(records))
            where = draw(st.sampled_from(["metrics", "params", "t_diverged"]))
            value = draw(st.sampled_from(_FOREIGN[:3]))
            if where == "t_diverged":
                r["t_diverged"] = value
            elif isinstance(r.get(where), dict) and r[where]:
                r[where][draw(st.sampled_from(sorted(r[where])))] = value
    texts = [json.dumps(header)] + [json.dumps(r) for r in rows]
    if "nonjson" in ops:
        texts.insert(
            draw(st.integers(0, len(texts))), draw(st.sampled_from(["{", "nan x", "\x00"]))
        )
    if "blank" in ops:
        texts.insert(draw(st.integers(1, len(texts))), "")
    data = "".join(t + "\n" for t in texts).encode()
    if "torn" in ops and len(texts) > 1:
        last = len(texts[-1]) + 1
        data = data[: len(data) - draw(st.integers(1, last))]
    if draw(st.integers(0, 20)) == 0:
        data = draw(st.sampled_from([b"", b"\xff\xfe\n", data + b"\xff"]))
        ops.add("garbage")
    return data, ops


@examples()
@given(case=resume_files(), also=st.sampled_from(["", "--json", "--json", "--plot"]))
def test_any_resume_file_finishes_to_the_uninterrupted_results_or_is_refused(capsys, case, also):
    body, ops = case
    note(f"edits: {sorted(ops)}")
    with workdir() as w:
        out = w / "s.jsonl"
        out.write_bytes(body)
        argv = [*SWEEP_SHORT, "--out", str(out), "--resume"]
        if also:
            argv += [also, str(w / ("s.json" if also == "--json" else "s.png"))]
        result = run_example(capsys, w, argv, strict=True)
        if result is None:
            return
        code, _, _ = result
        if code == EXIT_INPUT:
            assert out.read_bytes() == body, "a refused resume changed the results"
        if ops <= FAITHFUL:
            assert code == 0, "a resume of whole records of this sweep was refused"
        if code == 0:
            rows = check_jsonl(out)
            keys = [(r["episode"], r["controller"]) for r in rows[1:]]
            assert sorted(keys) == [(i, "pd") for i in range(4)], keys
            if ops <= FAITHFUL:
                assert _sorted(out.read_bytes()) == _sorted(_full_sweep())
            # What identifies each record kept is what this sweep draws, and every number
            # in it is finite: a foreign or non-finite record never survives a resume.
            truth = {
                r["episode"]: r for r in (json.loads(x) for x in _full_sweep().splitlines()[1:])
            }
            for r in rows[1:]:
                for key in ("seed", "scenario_hash", "params"):
                    assert r[key] == truth[r["episode"]][key], (key, r[key])
                numbers = [*r["metrics"].values(), *r["params"].values(), r["t_diverged"]]
                assert all(v is None or math.isfinite(v) for v in numbers), r


# ---------------------------------------------------------------------------------------
# Comparison checkpoints: the same property for `compare --resume`, whose records are
# checked against a declared schema per kind.

CMP_STATS = ["compare", "--scenarios", "nominal", "--controllers", "pd,smc", "--episodes", "4",
             "--no-bound", "--duration", "0.2", "--quiet", "--no-rrd"]  # fmt: skip


@functools.lru_cache(maxsize=1)
def _full_checkpoint() -> bytes:
    with tempfile.TemporaryDirectory() as d:
        with contextlib.redirect_stdout(open(os.devnull, "w")):  # noqa: SIM115
            assert cli.main([*CMP_STATS, "--out-dir", str(Path(d) / "out")]) == 0
        return (Path(d) / "out" / "episodes.jsonl").read_bytes()


@st.composite
def checkpoint_edits(draw: st.DrawFn) -> tuple[bytes, bool]:
    """A checkpoint with one record edited at one key (nested keys too); whether the edit
    left it as it was."""
    lines = _full_checkpoint().decode().splitlines()
    i = draw(st.integers(1, len(lines) - 1))
    rec = json.loads(lines[i])
    where = draw(st.sampled_from(["top", "metrics", "params"]))
    d = rec if where == "top" else rec[where]
    key = draw(st.sampled_from(sorted(d)))
    before = copy.deepcopy(rec)
    d[key] = draw(
        st.sampled_from([*_FOREIGN, 10**6, "lqr", "mismatch", "interrupted", True, [], 3])
    )
    lines[i] = json.dumps(rec)
    # As JSON: 0.0 for 0 is an edit (the episode must be an integer), though 0.0 == 0.
    return "".join(x + "\n" for x in lines).encode(), json.dumps(rec) == json.dumps(before)


@examples(0.4)
@given(case=checkpoint_edits())
def test_any_checkpoint_edit_is_refused_naming_its_line_or_resumes_to_the_same_records(
    capsys, case
):
    body, same = case
    with workdir() as w:
        (w / "out.partial").mkdir()
        (w / "out.partial" / "episodes.jsonl").write_bytes(body)
        result = run_example(capsys, w, [*CMP_STATS, "--out-dir", "out", "--resume"], strict=True)
        if result is None:
            return
        code, _, err = result
        if code == 0:
            # Only an edit to a value no check can tell from the truth (a metric within its
            # range) may resume; the identity and every number are then this run's.
            got = (w / "out" / "episodes.jsonl").read_text().splitlines()
            truth = _full_checkpoint().decode().splitlines()
            assert got[0] == truth[0]  # the header
            for g, t in zip(got[1:], truth[1:], strict=True):
                gr, tr = json.loads(g), json.loads(t)
                assert {k: gr[k] for k in gr if k != "metrics"} == {
                    k: tr[k] for k in tr if k != "metrics"
                }
                assert all(v is None or math.isfinite(v) for v in gr["metrics"].values())
        else:
            assert not same
            assert code == EXIT_INPUT and " line " in err, err
            assert (w / "out.partial" / "episodes.jsonl").read_bytes() == body


# ---------------------------------------------------------------------------------------
# Locks: every spelling of one output meets at one lock file.

SPELLINGS = ["out", "./out", "sub/../out", "{w}/out", "link/out", "sub/../link/out", "{w}/./out"]


@examples()
@given(a=st.sampled_from(SPELLINGS), b=st.sampled_from(SPELLINGS))
def test_every_spelling_of_an_output_shares_its_lock_file(a, b):
    from arm_control import files

    with workdir() as w:
        (w / "sub").mkdir()
        (w / "link").symlink_to(w)
        la, lb = (files.lock_file(x.format(w=w)) for x in (a, b))
        assert la == lb == Path(os.path.realpath(w)) / ".out.lock"


# ---------------------------------------------------------------------------------------
# Argument lists

#: Options never drawn: --debug asks for the traceback, --ray starts a cluster.
_NEVER = {"--debug", "--ray", "-h", "--help"}
#: Options whose large values start long runs rather than errors: only these values.
_SMALL = {"--no-de-seeds": ["0"], "--episodes": ["0", "1", "2"], "--mpc-episodes": ["0", "1"],
          "--generations": ["0", "1", "2"], "--population": ["0", "3", "4", "5"],
          "--repeats": ["-1", "0", "1"]}  # fmt: skip
OUT_PATHS = ["out.json", "out.png", "out.pdf", "out.svg", "out.rrd", "out.jsonl",
             "out.safetensors", "out.mp4", "out.txt", "noext", "OUT.PNG", "sub/deeper/out.json",
             "sentinel.json", "folder", "folder/x.png", "sentinel.json/x.json", "unrelated.bin",
             ".", "", "runs/sweep.jsonl"]  # fmt: skip
IN_PATHS = ["good.toml", "bad.toml", "empty.toml", "folder", "missing.toml", "sentinel.json",
            "unrelated.bin", str(SHIPPED), "w.safetensors", ""]  # fmt: skip
DIRS = ["cmpdir", "folder", "sentinel.json", "sentinel.json/sub", "new/deeper", ".", ""]
FLOATS_TXT = ["-1", "0", "1e-9", "0.01", "0.05", "0.2", "1e11", "nan", "inf", "-inf", "abc", ""]
INTS_TXT = ["-1", "0", "1", "2", "3", "100000000000", "1e11", "x", "2.5", ""]
#: Names for --controller(s) and --scenarios (mpc only for simulate: in compare its episodes
#: take minutes).
NAME_LISTS = ["pd", "pd,smc", "pd,pd", "lqr", "", ",", "all", "oracle,pd", "afsmc", "nominal",
              "nominal,disturbance", "nominal,nominal", "mars"]  # fmt: skip
#: Base options that keep each command's run short; drawn options come after (and win).
BASE = {
    "simulate": ["--controller", "pd", "--duration", "0.05"],
    "identify": ["--generations", "2", "--population", "4", "--quiet"],
    "sweep": ["--n", "2", "--chunk", "2", "--duration", "0.05", "--controller", "pd", "--quiet"],
    "compare": ["--scenarios", "nominal", "--controllers", "pd", "--no-bound", "--duration",
                "0.05", "--quiet"],
    "bound": ["--duration", "0.05"],
    "demo": ["--quiet", "--out-dir", "sentinel.json"],
    "bench": ["--quick", "--json", "noext"],
}  # fmt: skip


#: Values that a run accepts, drawn as often as the whole pool, so that many runs finish
#: and their outputs get checked.
VALID = {
    "--json": ["a.json", "sub/b.json"],
    "--plot": ["p.png", "p.pdf", "p.svg"],
    "--rrd": ["r.rrd"],
    "--video": ["v.mp4"],
    ("sweep", "--out"): ["s.jsonl", "sub/s.jsonl"],
    ("identify", "--out"): ["w2.safetensors"],
    "--out-dir": ["cmpdir", "new/deeper"],
    "--duration": ["0.05", "0.1", "0.2"],
    "--seed": ["0", "1", "7"],
    "--scenario": ["good.toml"],
    "--grid-dt": ["0.01", "0.05"],
    "--controller": ["pd", "oracle", "smc"],
    "--controllers": ["pd", "pd,smc", "oracle"],
    "--scenarios": ["nominal", "nominal,disturbance"],
}


def _option_values(command: str, action: Any) -> st.SearchStrategy[list[str]]:
    opt = max(action.option_strings, key=len)
    if action.nargs == 0:
        return st.just([opt])
    if action.choices:
        return st.sampled_from([*action.choices, "bogus"]).map(lambda v: [opt, v])
    if opt in OUTPUT_OPTIONS.get(command, {}):
        pool = DIRS if OUTPUT_OPTIONS[command][opt] == "folder" else OUT_PATHS
    elif action.type is float:
        pool = FLOATS_TXT
    elif action.type is int:
        pool = [*_SMALL[opt], "-1", "x"] if opt in _SMALL else INTS_TXT
    elif opt in ("--scenario", "--weights"):
        pool = IN_PATHS
    elif opt == "--controller" and command == "simulate":
        pool = [*NAME_LISTS, "mpc", "smc", "nnsmc", "nnsmc_no_de", "oracle"]
    else:
        pool = NAME_LISTS
    values = st.sampled_from(pool).map(lambda v: [opt, v])
    good = VALID.get((command, opt), VALID.get(opt))
    if good:
        values = st.one_of(values, st.sampled_from(good).map(lambda v: [opt, v]))
    # Now and then the option without its value.
    return st.one_of(values, values, values, st.just([opt]))


@functools.cache
def _actions(command: str) -> list[Any]:
    parser = cli.build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command")
    p = sub.choices[command]
    return [a for a in p._actions if a.option_strings and not set(a.option_strings) & _NEVER]


@st.composite
def argv_of(draw: st.DrawFn, command: str) -> list[str]:
    drawn: list[str] = []
    acts = _actions(command)
    for _ in range(draw(st.integers(0, 4))):
        drawn += draw(_option_values(command, draw(st.sampled_from(acts))))
    if draw(st.integers(0, 10)) == 0:
        drawn.append(draw(st.sampled_from(["--bogus", "extra", "-x", "--n=", "--"])))
    base = BASE[command]
    if command == "demo":
        # A demo that starts runs the whole comparison (minutes): draw what is refused.
        drawn = [a for a in drawn if a != "--quiet"] + ["--out-dir", draw(st.sampled_from(
            ["sentinel.json", "sentinel.json/sub", "unrelated.bin"]))]  # fmt: skip
    if command == "bench":
        # A bench measures for half a minute: its output path is always refused here.
        drawn = [a for a in drawn if a != "--json"] + ["--json", draw(st.sampled_from(
            ["noext", "folder", "out.png", "sentinel.json/x.json", "out.txt"]))]  # fmt: skip
    return [command, *base, *drawn]


def _inputs(w: Path) -> None:
    """The input files the argument strategies name."""
    (w / "good.toml").write_text(PAPER)
    (w / "bad.toml").write_text("[plant]\numax = -1\n")
    (w / "empty.toml").write_text("")
    (w / "w.safetensors").write_bytes(b"\x00" * 16)


COMMANDS = ["simulate", "identify", "sweep", "compare", "bound", "demo", "bench"]
#: How much of the profile each command gets (a share of the time, by its cost).
SHARE = {"simulate": 1.0, "identify": 1.0, "sweep": 1.0, "compare": 0.8, "bound": 1.0,
         "demo": 0.4, "bench": 0.4}  # fmt: skip


def _cli_test(command: str) -> Any:
    @examples(SHARE[command])
    @given(data=st.data())
    def test(capsys: Any, data: Any) -> None:
        argv = data.draw(argv_of(command), label="argv")
        with workdir() as w:
            _inputs(w)
            run_example(capsys, w, argv)

    test.__name__ = f"test_random_{command}_arguments_keep_the_contract"
    test.__doc__ = f"`{command}` with random options: the contract holds."
    return test


test_random_simulate_arguments_keep_the_contract = _cli_test("simulate")
test_random_identify_arguments_keep_the_contract = _cli_test("identify")
test_random_sweep_arguments_keep_the_contract = _cli_test("sweep")
test_random_compare_arguments_keep_the_contract = _cli_test("compare")
test_random_bound_arguments_keep_the_contract = _cli_test("bound")
test_random_demo_arguments_keep_the_contract = _cli_test("demo")
test_random_bench_arguments_keep_the_contract = _cli_test("bench")


@examples(0.2)
@given(command=st.sampled_from(["simulate", "sweep", "bound", "compare"]), data=st.data())
def test_random_arguments_at_the_top_level_print_no_traceback(command, data):
    """A few of the same argument lists through `python -m arm_control`, where an uncaught
    exception would print Python's own traceback."""
    argv = data.draw(argv_of(command), label="argv")
    with tempfile.TemporaryDirectory(prefix="arm-prop-") as name:
        w = Path(name)
        _inputs(w)
        (w / "sentinel.json").write_text('{"sentinel": true}\n')
        (w / "folder").mkdir()
        (w / "unrelated.bin").write_bytes(b"x")
        r = run_cli(argv, w, timeout=120)
        note(f"argv {argv}: exit {r.returncode}; stderr {r.stderr!r}")
        assert r.returncode in (0, 1, 2), r.stderr
        assert "Traceback" not in r.stderr, r.stderr
        if r.returncode:
            check_error(r.returncode, r.stderr, command)


@pytest.mark.slow
@settings(PROFILE, max_examples=1 if PROFILE.max_examples < 100 else 3)
@given(repeats=st.sampled_from(["1", "2"]))
def test_a_quick_bench_writes_valid_json(capsys, repeats):
    with workdir() as w:
        run_example(capsys, w, ["bench", "--quick", "--repeats", repeats, "--json", "b.json"])


# ---------------------------------------------------------------------------------------
# init: whatever DIR holds, and wherever the disk fills or Ctrl-C comes, init writes all
# three files or none, and nothing outside DIR (issue 24, defects 2 and 3).

_INIT_NAMES = ("arm.xml", "scene.xml", "scenario.toml")
_ENTRY = ["absent", "absent", "file", "link-missing", "link-file", "folder", "fifo"]


def _tree(root: Path) -> dict[str, Any]:
    """Everything under `root` (not following links): path -> its kind and content."""
    out: dict[str, Any] = {}
    if not root.exists() and not root.is_symlink():
        return out
    for folder, dirs, names in os.walk(root, followlinks=False):
        for name in [*dirs, *names]:
            p = Path(folder) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                out[rel] = ("folder",)
            elif p.is_fifo():
                out[rel] = ("fifo",)
            else:
                out[rel] = ("file", p.read_bytes())
    return out


@examples(2.0)
@given(
    where=st.sampled_from(["absent", "absent-parents", "empty", "link-to-folder",
                           "dangling-link"]),
    entries=st.tuples(*[st.sampled_from(_ENTRY) for _ in _INIT_NAMES]),
    force=st.booleans(),
    fault=st.one_of(st.none(), st.tuples(st.integers(1, 3), st.sampled_from(["full", "int"]))),
)  # fmt: skip
def test_init_writes_all_three_files_or_none_and_nothing_outside_dir(
    capsys, where, entries, force, fault
):
    import errno
    from unittest import mock

    from arm_control.cli import init as init_cli

    with workdir() as w:
        outside = w / "outside"
        outside.mkdir()
        (outside / "mine.txt").write_text("the user's own file\n")
        real = w / "real"
        d = w / ("a" / Path("b") / "d" if where == "absent-parents" else "d")
        if where == "link-to-folder":
            real.mkdir()
            d.symlink_to(real)
        elif where == "dangling-link":
            d.symlink_to(outside / "missing-folder")
        elif where == "empty":
            d.mkdir()
        exists = where in ("empty", "link-to-folder")
        present = []
        if exists:
            for name, entry in zip(_INIT_NAMES, entries, strict=True):
                p = d / name
                if entry == "file":
                    p.write_text(f"the user's {name}\n")
                elif entry == "link-missing":
                    p.symlink_to(outside / f"{name}.target")
                elif entry == "link-file":
                    p.symlink_to(outside / "mine.txt")
                elif entry == "folder":
                    p.mkdir()
                    (p / "keep").write_text("kept\n")
                elif entry == "fifo":
                    os.mkfifo(p)
                if entry != "absent":
                    present.append(entry)
        before_dir = _tree(real if where == "link-to-folder" else d)
        before_out = _tree(outside)
        real_write = init_cli.write_file
        copies: list[str] = []

        def write_file(path: Path, data: bytes) -> None:
            # Every file init writes goes through write_file: the disk fills (half the
            # file written) or Ctrl-C comes at the fault's file.
            copies.append(str(path))
            if fault is not None and len(copies) == fault[0]:
                if fault[1] == "int":
                    raise KeyboardInterrupt
                real_write(path, data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            real_write(path, data)

        note(f"DIR {where}, entries {entries}, force {force}, fault {fault}")
        capsys.readouterr()
        with mock.patch.object(init_cli, "write_file", write_file):
            code = cli.main(["init", str(d), *(["--force"] if force else [])])
        _, err = capsys.readouterr()
        assert "Traceback" not in err, err
        # Outside DIR nothing changed, whatever happened.
        assert _tree(outside) == before_out
        assert not leftovers(w), leftovers(w)
        refused = where == "dangling-link" or (present and not force)
        refused = refused or any(e in ("folder", "fifo") for e in present)
        faulted = not refused and fault is not None
        want = 2 if refused or (faulted and fault[1] == "full") else 130 if faulted else 0
        assert code == want, (code, err)
        after_dir = _tree(real if where == "link-to-folder" else d)
        if code == 0:
            for name, src in init_cli.sources(d).items():
                assert (d / name).is_file() and not (d / name).is_symlink(), name
                want_bytes = src if isinstance(src, bytes) else src.read_bytes()
                assert (d / name).read_bytes() == want_bytes, name
            assert set(after_dir) == set(_INIT_NAMES) | set(before_dir)
        else:
            if code == 2:
                assert err.count("\n") == 1 and err.startswith("arm-control init: error:"), err
            # All or none: DIR as it was, and no folder made above it.
            assert after_dir == before_dir
            if where == "absent-parents":
                assert not (w / "a").exists()


# ---------------------------------------------------------------------------------------
# Checkpoints with own bounds: cut at any byte, and any record's any field edited (issue
# 24, defects 5 and 8). A cut alone resumes to the uninterrupted run's bytes; an edit is
# refused naming its line, or resumes to records whose identity is this run's and whose
# numbers physics allows.

CMP_BOUNDS = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--episodes", "2",
              "--duration", "0.3", "--grid-dt", "0.02", "--workers", "1", "--quiet",
              "--no-rrd"]  # fmt: skip


@functools.lru_cache(maxsize=1)
def _bounds_checkpoint() -> tuple[bytes, str]:
    """The checkpoint of a comparison with own bounds, and the cache it filled (so that a
    resume reads the bounds' solve times back and its bytes are the uninterrupted run's)."""
    cache = tempfile.mkdtemp(prefix="arm-prop-cache-")
    with tempfile.TemporaryDirectory() as d:
        with contextlib.redirect_stdout(open(os.devnull, "w")):  # noqa: SIM115
            argv = [*CMP_BOUNDS, "--cache", cache, "--out-dir", str(Path(d) / "out")]
            assert cli.main(argv) == 0
        return (Path(d) / "out" / "episodes.jsonl").read_bytes(), cache


def _scaled(v: Any, factor: float) -> Any:
    return v * factor if isinstance(v, (int, float)) and not isinstance(v, bool) else v


@st.composite
def checkpoint_cuts(draw: st.DrawFn) -> tuple[bytes, bool]:
    """The checkpoint cut at any byte, then perhaps one field of one record edited (to a
    foreign value, a scaled one, or another field's); whether it was edited."""
    full, _ = _bounds_checkpoint()
    lines = full.decode().splitlines()
    edited = False
    if draw(st.booleans()):
        i = draw(st.integers(1, len(lines) - 1))
        rec = json.loads(lines[i])
        where = draw(st.sampled_from(["top", "metrics", "params"]))
        d = rec if where == "top" or where not in rec else rec[where]
        key = draw(st.sampled_from(sorted(d)))
        how = draw(st.sampled_from(["foreign", "scaled", "swap"]))
        if how == "foreign":
            d[key] = draw(st.sampled_from([*_FOREIGN, 1e308, 1e6, 2, "ok", "failed", True]))
        elif how == "scaled":
            d[key] = _scaled(d[key], draw(st.sampled_from([1e6, 2.0, 0.5, -1.0, 1e-6])))
        else:
            other = draw(st.sampled_from(sorted(d)))
            d[key], d[other] = d[other], d[key]
        edited = json.dumps(rec) != lines[i]
        lines[i] = json.dumps(rec)
    body = "".join(x + "\n" for x in lines).encode()
    cut = draw(st.integers(len(lines[0]) + 1, len(body)))
    return body[:cut], edited


@examples(0.6)
@given(case=checkpoint_cuts())
def test_any_cut_or_edited_checkpoint_resumes_to_the_uninterrupted_run_or_is_refused(capsys, case):
    from arm_control import api
    from arm_control.experiments import ladder, records

    body, edited = case
    full, cache = _bounds_checkpoint()
    with workdir() as w:
        (w / "out.partial").mkdir()
        (w / "out.partial" / "episodes.jsonl").write_bytes(body)
        argv = [*CMP_BOUNDS, "--cache", cache, "--out-dir", "out", "--resume"]
        result = run_example(capsys, w, argv, strict=True)
        if result is None:
            return
        code, _, err = result
        if not edited:
            # A cut at any byte is an interrupted checkpoint: it resumes to the same bytes.
            assert code == 0, err
            assert (w / "out" / "episodes.jsonl").read_bytes() == full
            return
        if code != 0:
            assert code == EXIT_INPUT and " line " in err, err
            assert (w / "out.partial" / "episodes.jsonl").read_bytes() == body
            return
        got = [json.loads(x) for x in (w / "out" / "episodes.jsonl").read_text().splitlines()]
        truth = [json.loads(x) for x in full.decode().splitlines()]
        assert got[0] == truth[0]
        base = api.load_scenario(None, duration=0.3)
        for g, t in zip(got[1:], truth[1:], strict=True):
            # What identifies a record is this run's, and its numbers are ones physics allows.
            for k in ("type", "scenario", "episode", "controller", "seed", "scenario_hash",
                      "params", "key"):  # fmt: skip
                assert g.get(k) == t.get(k), (k, g.get(k), t.get(k))
            limits = records.Limits.of(ladder.variant(base, g["scenario"]))
            if g["type"] == "bound":
                records.check_bound(g, limits, "kept")
            else:
                records.check_physics(g, limits, "kept")


# ---------------------------------------------------------------------------------------
# Every file an MJCF names (issue 24, defect 10): meshes, textures, height fields, skins,
# models and includes, under any compiler folder, in any state a user's disk can hold.

_NAMED_ELEMENTS = {
    "mesh": ("asset", '<mesh name="m" file="{f}"/>'),
    "texture": ("asset", '<texture name="t" type="2d" file="{f}"/>'),
    "cube texture": ("asset", '<texture name="t" type="cube" fileright="{f}"/>'),
    "hfield": ("asset", '<hfield name="h" file="{f}" size="1 1 1 1"/>'),
    "model": ("asset", '<model name="sub" file="{f}"/>'),
    "skin": ("deformable", '<skin name="s" file="{f}"/>'),
    "include": ("worldbody", '<include file="{f}"/>'),
}
_NAMED_STATES = ["valid", "valid", "absent", "empty", "bytes", "text", "mjcf", "folder", "fifo",
                 "dangling link", "link to a file", "device", "huge"]  # fmt: skip


def _png(width: int = 2, height: int = 2) -> bytes:
    """A grey RGB PNG."""
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    rows = b"".join(b"\0" + b"\x80" * 3 * width for _ in range(height))
    head = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head) + chunk(b"IDAT", zlib.compress(rows))
            + chunk(b"IEND", b""))  # fmt: skip


def _stl() -> bytes:
    """A binary STL of one tetrahedron."""
    v = [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    tris = b"".join(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0) for a, b, c in faces)
    return b"\0" * 80 + struct.pack("<I", len(faces)) + tris


#: What a file of each element holds when it is "valid": these must run (exit 0).
_VALID = {
    "mesh": _stl,
    "texture": _png,
    "cube texture": _png,
    "hfield": _png,
    "include": lambda: b'<mujoco><site name="included" pos="0 0 0"/></mujoco>\n',
}
_NAMES = st.sampled_from(["m.stl", "a b.png", "ü.obj", "x", "sub/m.stl", "up/../m2.stl", ".h"])


@examples()
@given(
    element=st.sampled_from(sorted(_NAMED_ELEMENTS)),
    state=st.sampled_from(_NAMED_STATES),
    name=_NAMES,
    folder=st.sampled_from(["", "meshdir", "texturedir", "assetdir"]),
    content=st.binary(max_size=64),
)
def test_any_file_an_mjcf_names_is_run_or_refused_in_one_line(
    capsys, element, state, name, folder, content
):
    from arm_control.plant.mujoco_arm import MAX_ASSET_BYTES

    if state == "valid" and element in _VALID:
        # MuJoCo picks a file's decoder by its extension.
        ext = {"mesh": ".stl", "include": ".xml"}.get(element, ".png")
        name = name.rsplit(".", 1)[0] + ext if "." in name.split("/")[-1] else name + ext

    where, xml = _NAMED_ELEMENTS[element]
    with workdir() as w:
        arm = ARM_XML
        if folder:
            arm = arm.replace("<worldbody>", f'<compiler {folder}="d"/>\n  <worldbody>', 1)
        tag = xml.format(f=name)
        if f"<{where}>" in arm:
            arm = arm.replace(f"<{where}>", f"<{where}>{tag}", 1)
        else:
            arm = arm.replace("<worldbody>", f"<{where}>{tag}</{where}>\n  <worldbody>", 1)
            if where == "worldbody":  # the replace above made a second worldbody: undo
                arm = ARM_XML.replace("<worldbody>", f"<worldbody>{tag}", 1)
        (w / "arm.xml").write_text(arm)
        # MuJoCo resolves the file under the compiler's folder for its kind (an include is
        # always against the main file's folder); either may be where the state is put.
        for base in {w, w / "d"} if folder else {w}:
            target = base / name
            target.parent.mkdir(parents=True, exist_ok=True)
            if state == "valid":
                target.write_bytes(_VALID[element]() if element in _VALID else content)
            elif state == "empty":
                target.write_bytes(b"")
            elif state == "bytes":
                target.write_bytes(content)
            elif state == "text":
                target.write_text("solid x\nendsolid x\n")
            elif state == "mjcf":
                target.write_text("<mujoco><worldbody/></mujoco>\n")
            elif state == "folder":
                target.mkdir(exist_ok=True)
            elif state == "fifo":
                os.mkfifo(target)
            elif state == "dangling link":
                target.symlink_to(w / "nowhere")
            elif state == "link to a file":
                target.symlink_to(w / "unrelated.bin")
            elif state == "device":
                target.symlink_to("/dev/zero")
            elif state == "huge":
                with open(target, "wb") as f:
                    f.truncate(MAX_ASSET_BYTES + 1)  # sparse: no disk used
        sc = _write(w, "s.toml", '[plant]\nmodel = "arm.xml"\n')
        got = run_example(capsys, w, [*SIM_SHORT, "--scenario", sc, "--json", "run.json"],
                          strict=True)  # fmt: skip
        assert got is not None, "a file an MJCF names hung the run"
        code, _, err = got
        event(f"{state}: exit {code}")
        if state in ("fifo", "device", "huge"):
            # Refused before MuJoCo reads it, in C, where no signal reaches.
            assert code == EXIT_INPUT, err
        if state == "valid" and element in _VALID:
            assert code == 0, err
