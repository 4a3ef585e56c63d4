"""The Python blocks of the README and the docs run as written and print what they say."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CLI_PAGE = ROOT / "docs" / "cli.md"


def _blocks(section: str, page: Path = README) -> tuple[str, str]:
    """The section's first ```python block and the ``` block of output after it."""
    text = page.read_text()
    start = text.index(f"\n## {section}")
    end = text.find("\n## ", start + 1)
    body = text[start : end if end > 0 else None]
    code = re.search(r"```python\n(.*?)```", body, re.S)
    assert code, f"no python block in {section}"
    out = re.search(r"```\n(.*?)```", body[code.end() :], re.S)
    assert out, f"no output block after the code in {section}"
    return code.group(1), out.group(1)


def _run(code: str) -> str:
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    return buffer.getvalue()


@pytest.mark.slow
def test_the_python_api_block():
    code, printed = _blocks("Python API")
    assert "ac.load_scenario(" in code and "ac.run(" in code and "ac.compare(" in code
    assert _run(code) == printed


@pytest.mark.slow
def test_the_gymnasium_block():
    pytest.importorskip("gymnasium")
    code, printed = _blocks("A Gymnasium environment", CLI_PAGE)
    assert _run(code) == printed
