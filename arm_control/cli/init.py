"""`arm-control init DIR`: the shipped arm and a commented scenario, copied to edit.

The files come from wherever the package finds its shipped data (`resources`): the
repository in a checkout, `arm_control/_data/` in an installed wheel.
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import dataclass
from pathlib import Path

from arm_control import files, resources
from arm_control.errors import OptionError

#: The name of the scenario file in DIR.
SCENARIO_NAME = "scenario.toml"


@dataclass(frozen=True)
class InitOptions:
    """What `init` was asked for."""

    folder: Path
    force: bool = False


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", metavar="DIR", help="the folder to create (or an empty one)")
    p.add_argument(
        "--force", action="store_true", help="replace the three files in an existing DIR"
    )


def sources() -> dict[str, Path]:
    """File name in DIR -> the shipped file it is copied from."""
    out = {name: resources.MODELS_DIR / name for name in resources.MODEL_FILES}
    out[SCENARIO_NAME] = resources.MINIMAL_SCENARIO
    return out


def init(opts: InitOptions) -> list[Path]:
    """Copy the shipped model and the minimal scenario into `opts.folder`.

    Raises:
        OptionError: DIR is a file, or holds one of the files (unless `force`), or cannot
            be written.
    """
    folder = opts.folder
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"{folder}: exists and is not a folder")
    todo = sources()
    present = [name for name in todo if (folder / name).exists()]
    if present and not opts.force:
        raise OptionError(
            f"{folder}: already holds {', '.join(present)}; pass --force to replace them"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        for name, src in todo.items():
            written.append(Path(shutil.copyfile(src, folder / name)))
    except OSError as exc:
        raise OptionError(f"{folder}: cannot write there ({exc.strerror})") from None
    return written


def main(args: argparse.Namespace) -> int:
    # A name no file system takes (a component over 255 bytes) is named as such, before
    # anything is made.
    files.check_name(Path(args.folder), str(args.folder))
    written = init(InitOptions(Path(args.folder), force=args.force))
    for path in written:
        print(f"wrote {path}")
    folder = Path(args.folder)
    scenario, weights = folder / SCENARIO_NAME, folder / "weights.safetensors"
    print(
        f"next: edit {folder / 'arm.xml'} (mass, ctrlrange), then\n"
        f"  arm-control identify --scenario {scenario} --out {weights}\n"
        f"  arm-control simulate --scenario {scenario} --weights {weights}"
    )
    return 0
