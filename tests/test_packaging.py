"""The built wheel: it carries the models, scenarios and weights, and runs outside the checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _wheel(tmp_path: Path) -> Path:
    out = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(ROOT)],
        check=True,
        timeout=600,
    )
    (wheel,) = out.glob("arm_control-*.whl")
    return wheel


@pytest.mark.slow
def test_the_wheel_runs_simulate_next_to_the_local_torch(tmp_path):
    wheel = _wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("models/arm.xml", "models/scene.xml", "models/paper_weights.safetensors",
              "scenarios/paper.toml", "scenarios/minimal.toml"):  # fmt: skip
        assert f"arm_control/_data/{f}" in names, f
    meta = next(n for n in names if n.endswith("METADATA"))
    text = zipfile.ZipFile(wheel).read(meta).decode()
    assert "Requires-Python: >=3.11" in text
    assert "License-Expression: Apache-2.0" in text and "Classifier: Topic :: " in text
    assert any(n.endswith("licenses/LICENSE") for n in names)
    torch_req = [ln for ln in text.splitlines() if ln.startswith("Requires-Dist: torch")]
    assert torch_req and "<" not in torch_req[0]  # no upper cap on torch
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet",
           "--disable-pip-version-check"]  # fmt: skip
    # The CPU build first, as scripts/setup.sh does; then the wheel must keep it.
    subprocess.run([*pip, "torch==2.13.0"], check=True, timeout=900)
    subprocess.run([*pip, str(wheel)], check=True, timeout=1800)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = "egl"
    done = subprocess.run(
        [str(venv / "bin" / "arm-control"), "simulate", "--duration", "1", "--json", "r.json"],
        cwd=work, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    r = json.loads((work / "r.json").read_text())
    assert r["status"] == "ok" and r["controller"] == "afsmc"
    assert "_data" in r["scenario"]["plant"]["model_path"]  # the packaged model, not the checkout
    # init copies the packaged model and scenario, and the copy runs.
    arm = [str(venv / "bin" / "arm-control")]
    done = subprocess.run([*arm, "init", "mine"], cwd=work, env=env, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    done = subprocess.run(
        [*arm, "simulate", "--scenario", "mine/scenario.toml", "--controller", "pd",
         "--duration", "0.5", "--json", "-"],
        cwd=work, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["scenario"]["plant"]["model_path"] == str(
        (work / "mine" / "scene.xml").resolve()
    )
    version = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import torch; print(torch.__version__)"],
        capture_output=True, text=True, check=True, env=env, cwd=work,
    ).stdout.strip()  # fmt: skip
    assert version.startswith("2.13.0")


def test_the_citation_file_parses_and_names_this_version_and_the_paper():
    import tomllib

    import yaml

    root = Path(__file__).resolve().parents[1]
    cff = yaml.safe_load((root / "CITATION.cff").read_text())
    version = tomllib.loads((root / "pyproject.toml").read_text())["project"]["version"]
    assert cff["cff-version"] == "1.2.0" and cff["version"] == version
    paper = cff["preferred-citation"]
    assert paper["title"].startswith("Adaptive Neural Network Sliding Mode Control")
    assert [a["family-names"] for a in paper["authors"]] == ["Wang", "Chen", "Wu", "Zhang"]
    assert (root / "CHANGELOG.md").read_text().startswith("# Changelog")
