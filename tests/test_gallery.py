"""docs/gallery.md: every block is what the arms' models, their scenarios and the committed
comparisons give today (scripts/gallery.py), and every frame it shows is a small PNG of
the arm."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
import script_module
from PIL import Image

os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parent.parent


def _gallery():
    return script_module.load("gallery")


GALLERY = _gallery()
KEYS = [arm.key for arm in GALLERY.ARMS]


@pytest.mark.parametrize("arm", GALLERY.ARMS, ids=KEYS)
def test_each_gallery_block_is_what_the_arm_gives_today(arm):
    page = GALLERY.PAGE.read_text()
    begin, end = GALLERY.markers(arm.key)
    assert page.count(begin) == 1 and page.count(end) == 1, f"{arm.key}'s markers"
    assert GALLERY.block_of(page, arm.key) == GALLERY.render(arm), (
        f"the gallery's {arm.key} block is stale: run .venv/bin/python scripts/gallery.py"
    )


def test_the_gallery_shows_every_shipped_scenario_and_every_init_from_test_arm():
    shipped = {p.name for p in GALLERY.SCENARIOS.glob("*.toml")} - {"minimal.toml"}
    assert {a.scenario.name for a in GALLERY.ARMS if a.scenario} == shipped
    # The arms tests/test_convert.py converts whole, as public collections ship them (its
    # module-level UR5E and PANDA; the other files there are single refusals).
    convert_tests = (ROOT / "tests" / "test_convert.py").read_text()
    tested = set(re.findall(r'^[A-Z0-9_]+ = DATA / "(\w+)" / "(\w+\.xml)"', convert_tests, re.M))
    assert len(tested) == 2
    assert {(a.source.parent.name, a.source.name) for a in GALLERY.ARMS if a.source} == tested
    assert "gallery.md" in (ROOT / "mkdocs.yml").read_text()


def test_the_table_gives_each_joint_its_limits_from_the_model():
    """The table's numbers are the model's, read independently here: the two-link arm's
    motors are ±14 and ±3 N m (models/two_link.xml), and the UR5e-like arm's converted
    motors are its servos' forcerange, ±150 and ±28 N m."""
    rows = {}
    for key in ("two_link", "ur5e_like"):
        block = GALLERY.block_of(GALLERY.PAGE.read_text(), key)
        rows[key] = [r.split(" | ") for r in block.splitlines() if r.startswith("| `")]
    assert [(r[0], r[4]) for r in rows["two_link"]] == [
        ("| `shoulder`", "±14"),
        ("| `elbow`", "±3"),
    ]
    assert [r[4] for r in rows["ur5e_like"]] == ["±150"] * 3 + ["±28"] * 3
    assert all("servo" in r[6] for r in rows["ur5e_like"])


@pytest.mark.parametrize("arm", GALLERY.ARMS, ids=KEYS)
def test_every_gallery_figure_is_a_small_png_that_exists(arm):
    block = GALLERY.block_of(GALLERY.PAGE.read_text(), arm.key)
    shown = re.findall(r"\]\((figures/[^)]+)\)", block)
    assert f"figures/gallery_{arm.key}.png" in shown
    assert (f"figures/gallery_{arm.key}_compare.png" in shown) == (arm.comparison is not None)
    for rel in shown:
        path = ROOT / "docs" / rel
        assert path.is_file(), f"{rel} is missing: run scripts/gallery.py"
        assert path.stat().st_size < GALLERY.MAX_PNG_BYTES, rel
        with Image.open(path) as im:
            assert im.format == "PNG"


@pytest.mark.slow
def test_a_rendered_frame_shows_the_arm(tmp_path):
    """The frame is the arm, not an empty scene: posed elsewhere, the arm's pixels move."""
    arm = next(a for a in GALLERY.ARMS if a.key == "two_link")
    path = GALLERY.render_frame(arm, tmp_path / "frame.png")
    with Image.open(path) as im:
        assert im.size == GALLERY.FRAME_SIZE
        frame = np.asarray(im.convert("RGB"), dtype=int)
    # The committed frame is the same arm at the same pose: at most a few pixels differ
    # (a software renderer may round an edge differently).
    with Image.open(ROOT / "docs" / "figures" / "gallery_two_link.png") as im:
        committed = np.asarray(im.convert("RGB"), dtype=int)
    assert np.mean(np.any(np.abs(frame - committed) > 24, axis=2)) < 0.01
    # The arm's orange (rgba 0.85 0.45 0.1) covers a visible part of the frame.
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    orange = (r > 150) & (r > g + 40) & (g > b + 40)
    assert 0.005 < orange.mean() < 0.5
