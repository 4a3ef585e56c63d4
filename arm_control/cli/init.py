"""`arm-control init DIR`: the shipped arm and a commented scenario, copied to edit; or,
with `--from MODEL.xml`, your own arm converted from the file you have (`scenario.convert`).

The shipped files come from wherever the package finds its shipped data (`resources`):
the repository in a checkout, `arm_control/_data/` in an installed wheel.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from arm_control import resources
from arm_control.errors import OptionError

#: The name of the scenario file in DIR.
SCENARIO_NAME = "scenario.toml"


@dataclass(frozen=True)
class InitOptions:
    """What `init` was asked for."""

    folder: Path
    force: bool = False
    #: The MJCF to convert (--from); None copies the shipped arm.
    source: Path | None = None


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", metavar="DIR", help="the folder to create (or an empty one)")
    p.add_argument(
        "--force", action="store_true", help="replace the files init writes in an existing DIR"
    )
    p.add_argument(
        "--from",
        dest="source",
        metavar="MODEL.xml",
        help="convert your own arm (position servos, meshes, a gripper) into DIR instead",
    )


def sources() -> dict[str, Path]:
    """File name in DIR -> the shipped file it is copied from."""
    out = {name: resources.MODELS_DIR / name for name in resources.MODEL_FILES}
    out[SCENARIO_NAME] = resources.MINIMAL_SCENARIO
    return out


def planned(opts: InitOptions) -> tuple[dict[str, bytes], tuple[str, ...]]:
    """The files init writes (path in DIR -> contents) and the notes it prints: the shipped
    arm and scenario, or the arm converted from `opts.source`.

    Raises:
        ModelError: the model cannot be converted (one line saying what to change).
    """
    if opts.source is None:
        return {name: src.read_bytes() for name, src in sources().items()}, ()
    from arm_control.scenario import convert  # MuJoCo, only when there is a model to convert

    made = convert.convert(opts.source, name=opts.folder.name or None)
    return made.files, made.notes


def init(opts: InitOptions, todo: dict[str, bytes] | None = None) -> list[Path]:
    """Write the files of `planned(opts)` (or `todo`) into `opts.folder`.

    Raises:
        OptionError: DIR is a file, or holds one of the files (unless `force`), or cannot
            be written.
    """
    folder = opts.folder
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"{folder}: exists and is not a folder")
    if todo is None:
        todo = planned(opts)[0]
    present = [name for name in todo if (folder / name).exists()]
    if present and not opts.force:
        raise OptionError(
            f"{folder}: already holds {', '.join(present)}; pass --force to replace them"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        for name, data in todo.items():
            target = folder / name
            target.parent.mkdir(parents=True, exist_ok=True)  # assets/ of a converted arm
            target.write_bytes(data)
            written.append(target)
    except OSError as exc:
        raise OptionError(f"{folder}: cannot write there ({exc.strerror})") from None
    return written


def main(args: argparse.Namespace) -> int:
    source = Path(args.source) if args.source else None
    opts = InitOptions(Path(args.folder), force=args.force, source=source)
    todo, notes = planned(opts)
    written = init(opts, todo)
    assets = [p for p in written if p.parent.name == "assets" and p.parent != opts.folder]
    for path in written:
        if path not in assets:
            print(f"wrote {path}")
    if assets:
        print(f"wrote {assets[0].parent}/ ({len(assets)} mesh and texture files)")
    for note in notes:
        print(f"note: {note}")
    folder = Path(args.folder)
    scenario, weights = folder / SCENARIO_NAME, folder / "weights.safetensors"
    edit = f"{scenario} (reference, umax)" if source else f"{folder / 'arm.xml'} (mass, ctrlrange)"
    print(
        f"next: edit {edit}, then\n"
        f"  arm-control identify --scenario {scenario} --out {weights}\n"
        f"  arm-control simulate --scenario {scenario} --weights {weights}"
    )
    return 0
