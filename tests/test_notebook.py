"""examples/quickstart.ipynb runs from top to bottom, and prints what the API computes."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest

import arm_control as ac
from arm_control.resources import SCENARIOS_DIR

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"


def _outputs(cell: dict) -> tuple[str, list[bytes]]:
    """A cell's printed text and its PNG images."""
    text, images = "", []
    for out in cell.get("outputs", []):
        if out.get("output_type") == "stream":
            text += out["text"]
        elif out.get("output_type") == "error":
            raise AssertionError(f"{out['ename']}: {out['evalue']}")
        png = out.get("data", {}).get("image/png")
        if png:
            images.append(base64.b64decode(png))
    return text, images


@pytest.mark.slow
def test_the_quickstart_notebook_runs_and_prints_what_the_api_computes(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()  # fmt: skip
    code = [c for c in nb.cells if c.cell_type == "code"]
    printed = {i: _outputs(c) for i, c in enumerate(code)}
    # The runs: the IAE the notebook printed is the API's, in this process.
    sc = ac.load_scenario(duration=5)
    for name in ("pd", "afsmc"):
        iae = ac.metrics(ac.run(sc, name))["iae"]
        assert f"{name}: IAE {iae:.4f} rad s" in printed[1][0], printed[1][0]
    # The ratios to the limit: both at or above 1 (nothing beats the limit), afsmc the lower.
    ratios = dict(re.findall(r"'(\w+)': ([0-9.]+)", printed[3][0]))
    assert set(ratios) == {"pd", "afsmc"}, printed[3][0]
    assert 0.999 <= float(ratios["afsmc"]) < float(ratios["pd"]), ratios
    # The two-link run: two joints, and its IAE as the API gives it.
    two = ac.metrics(ac.run(ac.load_scenario(SCENARIOS_DIR / "two_link.toml", duration=2), "pd"))
    assert f"joints: 2 | IAE {round(two['iae'], 4)} rad s | ok" in printed[4][0], printed[4][0]
    # Each plot cell drew one figure.
    for i in (2, 4):
        (png,) = printed[i][1]
        assert png.startswith(b"\x89PNG") and len(png) > 5000
        (tmp_path / f"cell{i}.png").write_bytes(png)
