"""Regenerate docs/gallery.md's blocks and frames: every shipped arm and every test arm.

    .venv/bin/python scripts/gallery.py            # frames, comparison figures and tables
    .venv/bin/python scripts/gallery.py --tables   # only the tables (no rendering)

For each arm (the shipped one hinge, two links and seven links, and the two arms
`init --from` is tested on, converted as `init --from` converts them) it writes a frame
rendered offscreen by the video's renderer (`outputs.video.render_frames`) to
docs/figures/gallery_<arm>.png, the arm's comparison figure (`plots.plot_iae_over_bound`,
drawn from its committed docs/results/compare*.json; no comparison is run) to
docs/figures/gallery_<arm>_compare.png where one exists, and the block between the page's
`<!-- gallery:<arm>:begin -->` and `<!-- gallery:<arm>:end -->` markers: the frame, the
table of the arm's joints (range, the model's torque limit, the scenario's limit) and the
comparison's headline. tests/test_gallery.py checks that every block is what `render`
gives today. Rendering needs MUJOCO_GL=egl on a machine without a display.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# Offscreen by default, before anything imports mujoco (it reads MUJOCO_GL once).
os.environ.setdefault("MUJOCO_GL", "egl")

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "gallery.md"
FIGURES = ROOT / "docs" / "figures"
RESULTS = ROOT / "docs" / "results"
SCENARIOS = ROOT / "scripts" / "scenarios"
TESTS = ROOT / "tests" / "data"
#: (width, height) of a frame, pixels: small enough for a PNG well under 150 kB.
FRAME_SIZE = (480, 360)
#: The most bytes a gallery PNG may have (tests/test_gallery.py checks it).
MAX_PNG_BYTES = 150_000
#: The margin around the arm in a frame, as a fraction of the arm's size in it.
CROP_MARGIN = 0.12


@dataclass(frozen=True)
class GalleryArm:
    """One arm of the gallery.

    Attributes:
        key: its name in the markers and the figures' names.
        title: its heading.
        scenario: the shipped scenario it runs (None: the one `init --from` writes).
        source: the MJCF `init --from` converts (None: a shipped arm).
        comparison: its committed comparison JSON, or None where there is none.
        where: the page (and anchor) that renders the comparison's tables.
    """

    key: str
    title: str
    scenario: Path | None = None
    source: Path | None = None
    comparison: Path | None = None
    where: str = ""


ARMS = (
    GalleryArm(
        "one_hinge",
        "One hinge: the paper's arm",
        scenario=SCENARIOS / "paper.toml",
        comparison=RESULTS / "compare.json",
        where="[Results](results.md)",
    ),
    GalleryArm(
        "two_link",
        "Two links",
        scenario=SCENARIOS / "two_link.toml",
        comparison=RESULTS / "compare_two_link.json",
        where="[Arms with n hinges](n-hinge.md#the-two-link-arm-against-each-episodes-own-limit)",
    ),
    GalleryArm(
        "seven_link",
        "Seven links: the iiwa-like arm",
        scenario=SCENARIOS / "seven_link.toml",
        comparison=RESULTS / "compare_seven_link.json",
        where="[Arms with n hinges](n-hinge.md#tuned-gains-on-the-shipped-arms)",
    ),
    GalleryArm(
        "ur5e_like",
        "Six joints: the UR5e-like test arm, through `init --from`",
        source=TESTS / "ur5e_like" / "scene.xml",
    ),
    GalleryArm(
        "panda_like",
        "Seven joints and a gripper: the Panda-like test arm, through `init --from`",
        source=TESTS / "panda_like" / "panda_like.xml",
    ),
)


def markers(key: str) -> tuple[str, str]:
    """The begin and end markers of an arm's block."""
    return f"<!-- gallery:{key}:begin -->", f"<!-- gallery:{key}:end -->"


@contextmanager
def arm_scenario(arm: GalleryArm) -> Iterator[tuple[Any, Any]]:
    """The arm's scenario (a shipped one, or the one `init --from` writes, in a temporary
    folder that lives as long as the context) and the conversion (None for a shipped arm)."""
    from arm_control.scenario import convert
    from arm_control.scenario import spec as scenario

    if arm.source is None:
        assert arm.scenario is not None
        yield scenario.load(arm.scenario), None
        return
    converted = convert.convert(arm.source, name=arm.key)
    with tempfile.TemporaryDirectory(prefix=f"gallery_{arm.key}_") as tmp:
        folder = Path(tmp)
        for name, data in converted.files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        yield scenario.load(folder / "scenario.toml"), converted


def _n(x: float) -> str:
    """A number as the tables give it: four significant figures."""
    return f"{x:.4g}"


def _range(r: tuple[float, float] | None) -> str:
    if r is None:
        return "unlimited"
    lo, hi = r
    return f"{_n(lo)} to {_n(hi)} ({math.degrees(lo):.0f} to {math.degrees(hi):.0f} deg)"


def joint_table(sc: Any, converted: Any) -> list[str]:
    """The arm's joints, in dof order: range, the model file's torque limit (ctrlrange x
    gear), the scenario's limit and, for a converted arm, what the actuator was."""
    import mujoco

    arm = sc.arm
    model = mujoco.MjModel.from_xml_path(str(sc.model_path))
    head = "| joint | range rad (deg) | damping N m s/rad | armature kg m^2 | model's limit N m"
    head += " | scenario's limit N m |"
    rule = "|---|---|---|---|---|---|"
    if converted is not None:
        head += " in the original file |"
        rule += "---|"
    lines = [head, rule]
    was = {} if converted is None else {m.joint: m.was for m in converted.motors}
    for i, name in enumerate(arm.joints):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        dof = int(model.jnt_dofadr[j])
        own = arm.mjcf_umax_per_joint[i]
        cells = [
            f"`{name}`",
            _range(arm.joint_ranges[i]),
            _n(float(model.dof_damping[dof])),
            _n(float(model.dof_armature[dof])),
            "none" if own is None else f"±{_n(own)}",
            f"±{_n(float(arm.umax_per_joint[i]))}",
        ]
        if converted is not None:
            cells.append(was.get(name, ""))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _mass(sc: Any) -> float:
    """The arm's moving mass, kg: every body below the world's fixed ones."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(sc.model_path))
    moving = [b for b in range(1, model.nbody) if model.body_weldid[b] != 0]
    return float(sum(model.body_mass[b] for b in moving))


def _display(p: Path) -> str:
    return p.resolve().relative_to(ROOT).as_posix()


def comparison_lines(arm: GalleryArm) -> list[str]:
    """The comparison's headline from its committed JSON, or that there is none."""
    if arm.comparison is None:
        return [
            "No comparison of this arm is committed under docs/results/. To make one: "
            f"`arm-control init DIR --from {_display(arm.source or ROOT)}`, then "
            "`arm-control compare --scenario DIR/scenario.toml --episodes N`.",
        ]
    result = json.loads(arm.comparison.read_text())
    settings = result["settings"]
    duration = result["base_scenario"]["run"]["duration"]
    lines = [
        f"![{arm.title.replace('`', '')}: each controller's IAE over the physical limit]"
        f"(figures/gallery_{arm.key}_compare.png)",
        "",
        f"Its comparison (`{_display(arm.comparison)}`, {settings['episodes']} episodes of "
        f"{duration:g} s per scenario, seed {settings['seed']}; the tables are in "
        f"{arm.where}): on `nominal`, each controller's sum IAE / sum of the episodes' own "
        "limits (1 is the limit itself):",
        "",
    ]
    stats = result.get("statistics", {}).get("nominal", {})
    laws = [c for c in result["controllers"] if c in stats]
    lines += ["| " + " | ".join(laws) + " |", "|" + "---|" * len(laws)]
    ratios = []
    for c in laws:
        r = (stats[c].get("own_bound") or {}).get("sum_ratio")
        ratios.append("–" if r is None else f"{r:.3g}")
    lines.append("| " + " | ".join(ratios) + " |")
    return lines


def render(arm: GalleryArm) -> str:
    """The block of one arm: its frame, what it is, its joints and its comparison."""
    with arm_scenario(arm) as (sc, converted):
        where = _display(arm.source) if arm.source else _display(sc.model_path)
        theta0 = sc.per_joint("initial", "theta")
        alt = arm.title.replace("`", "")
        lines = [
            f"![{alt}, at its scenario's start](figures/gallery_{arm.key}.png)",
            "",
            f"`{where}`: {sc.arm.n_joints} hinge{'s' if sc.arm.n_joints > 1 else ''}, "
            f"{_n(_mass(sc))} kg moving, timestep {_n(sc.timestep * 1e3)} ms "
            f"({sc.arm.integrator}). The frame shows the arm at its scenario's start "
            f"(theta0 = {', '.join(f'{v:.3g}' for v in theta0)} rad).",
        ]
        if converted is not None:
            lines += [
                "",
                f"As `init --from` converts it: centred on the {converted.key}; "
                + (
                    "; ".join(html.escape(n, quote=False) for n in converted.notes)
                    or "nothing changed"
                )
                + ".",
            ]
        lines += ["", *joint_table(sc, converted), "", *comparison_lines(arm)]
    return "\n".join(lines)


def render_frame(arm: GalleryArm, path: Path) -> Path:
    """A frame of the arm at its scenario's start, rendered offscreen by the video's
    renderer (its camera, framed on all the arm can reach) at twice FRAME_SIZE, cropped to
    the arm (`arm_box`) and scaled to FRAME_SIZE, to a PNG at `path`."""
    import mujoco
    from PIL import Image

    from arm_control.outputs import video

    big = (2 * FRAME_SIZE[0], 2 * FRAME_SIZE[1])
    with arm_scenario(arm) as (sc, _):
        model = mujoco.MjModel.from_xml_path(str(sc.model_path))
        n = sc.arm.n_joints
        theta0 = sc.per_joint("initial", "theta").reshape(1, n)
        # The video's ghost (the reference) is left out: in a still it hides the arm.
        frames = video.render_frames(
            model, np.zeros(1), theta0, theta0, np.zeros((1, n)),
            umax=sc.arm.umax_per_joint, size=big, ghost_rgba=(0, 0, 0, 0), overlay=False,
        )  # fmt: skip
        frame = next(iter(frames))
        frames.close()
        camera = video.pick_camera(model, None, big, (0.0, 1.0))
        box = arm_box(model, theta0[0], camera, big)
    image = Image.fromarray(frame).crop(box).resize(FRAME_SIZE, Image.Resampling.LANCZOS)
    # An adaptive palette keeps a rendered scene's PNG a fraction of its RGB size.
    image.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def arm_box(
    model: Any, theta: np.ndarray, camera: Any, size: tuple[int, int]
) -> tuple[int, int, int, int]:
    """(left, top, right, bottom), pixels: the part of a frame of `size` from `camera` that
    holds the arm at `theta` (every geom not on the world body: the floor is left out),
    with a margin of CROP_MARGIN of its size, widened to the frame's aspect ratio."""
    import copy

    import mujoco

    model = copy.copy(model)
    model.vis.global_.offwidth = max(size[0], model.vis.global_.offwidth)
    model.vis.global_.offheight = max(size[1], model.vis.global_.offheight)
    data = mujoco.MjData(model)
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    data.qpos[model.jnt_qposadr[hinges]] = theta
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    with mujoco.Renderer(model, height=size[1], width=size[0]) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=camera)
        seg = renderer.render()
    arm_geoms = np.flatnonzero(model.geom_bodyid != 0)
    mask = (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], arm_geoms)
    if not mask.any():
        raise SystemExit("the arm is not in the frame")
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    w = (cols[-1] - cols[0] + 1) * (1 + 2 * CROP_MARGIN)
    h = (rows[-1] - rows[0] + 1) * (1 + 2 * CROP_MARGIN)
    aspect = size[0] / size[1]
    # Never closer than half the frame: a small arm is not scaled up past 2x.
    w = min(max(w, h * aspect, size[0] / 2), size[0])
    h = w / aspect
    cx = min(max((cols[0] + cols[-1]) / 2, w / 2), size[0] - w / 2)
    cy = min(max((rows[0] + rows[-1]) / 2, h / 2), size[1] - h / 2)
    return (round(cx - w / 2), round(cy - h / 2), round(cx + w / 2), round(cy + h / 2))


def render_comparison(arm: GalleryArm, path: Path) -> Path | None:
    """The comparison's IAE / limit figure from its committed JSON (None: no comparison)."""
    if arm.comparison is None:
        return None
    from arm_control.outputs import plots

    plots.plot_iae_over_bound(json.loads(arm.comparison.read_text()), path)
    return path


def splice(text: str, block: str, key: str) -> str:
    """`text` with the arm's block replaced by `block`."""
    begin, end = markers(key)
    head, sep, rest = text.partition(begin)
    _, sep2, tail = rest.partition(end)
    if not sep or not sep2:
        raise SystemExit(f"{PAGE} lacks the {begin} ... {end} markers")
    return f"{head}{begin}\n{block}\n{end}{tail}"


def block_of(text: str, key: str) -> str:
    """The part of `text` between the arm's markers."""
    begin, end = markers(key)
    return text.partition(begin)[2].partition(end)[0].strip("\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", action="store_true", help="only the blocks, no rendering")
    args = ap.parse_args()
    text = PAGE.read_text()
    for arm in ARMS:
        if not args.tables:
            for p in (
                render_frame(arm, FIGURES / f"gallery_{arm.key}.png"),
                render_comparison(arm, FIGURES / f"gallery_{arm.key}_compare.png"),
            ):
                if p is not None:
                    size = p.stat().st_size
                    print(f"{_display(p)}: {size / 1e3:.0f} kB")
                    if size > MAX_PNG_BYTES:
                        raise SystemExit(f"{p} is {size} bytes, over {MAX_PNG_BYTES}")
        text = splice(text, render(arm), arm.key)
    PAGE.write_text(text)
    print(f"{_display(PAGE)}: {len(ARMS)} blocks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
