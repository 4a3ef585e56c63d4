"""`arm-control init DIR`: the shipped arm and a commented scenario, copied to edit.

The files come from wherever the package finds its shipped data (`resources`): the
repository in a checkout, `arm_control/_data/` in an installed wheel.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import tempfile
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
    """Copy the shipped model and the minimal scenario into `opts.folder`, all three files
    or none.

    Nothing outside DIR is touched: a name in DIR that is a symbolic link counts as taken
    (without --force) and is replaced as a link, never written through (with --force). The
    files are written to temporary names first (a folder of their own beside DIR when DIR
    does not exist yet), then renamed into place with Ctrl-C held back, so a full disk, an
    error or an interrupt leaves DIR as it was.

    Raises:
        OptionError: DIR is a file, or holds one of the files (unless `force`), or one of
            them is a folder or another file that is not regular, or DIR cannot be written.
    """
    folder = opts.folder
    if folder.exists() and not folder.is_dir():
        raise OptionError(f"{folder}: exists and is not a folder")
    if folder.is_symlink() and not folder.exists():
        raise OptionError(
            f"{folder}: is a link to {os.readlink(folder)}, which does not exist; "
            "init writes nowhere else"
        )
    todo = sources()
    # is_symlink too: a link to a missing file does not "exist", yet writing to it would
    # create its target, outside DIR.
    present = [name for name in todo if (folder / name).exists() or (folder / name).is_symlink()]
    if present and not opts.force:
        raise OptionError(
            f"{folder}: already holds {', '.join(present)}; pass --force to replace them"
        )
    for name in present:
        target = folder / name
        if not target.is_symlink() and not target.is_file():
            kind = "a folder" if target.is_dir() else "not a regular file"
            raise OptionError(f"{target}: is {kind}; init replaces only files; remove it first")
    try:
        if folder.is_dir():
            return _write_in(folder, todo)
        return _write_new(folder, todo)
    except OSError as exc:
        raise OptionError(f"{folder}: cannot write there ({exc.strerror or exc})") from None


def _copies(
    stage: Path, todo: dict[str, Path], prefix: str = "", suffix: str = ""
) -> dict[str, Path]:
    """Copy each shipped file into `stage`, as prefix + name + suffix; name -> the copy."""
    umask = os.umask(0)
    os.umask(umask)
    made: dict[str, Path] = {}
    for name, src in todo.items():
        tmp = stage / f"{prefix}{name}{suffix}"
        made[name] = tmp
        shutil.copyfile(src, tmp)
        os.chmod(tmp, 0o666 & ~umask)
    return made


def _write_in(folder: Path, todo: dict[str, Path]) -> list[Path]:
    """An existing DIR: the copies under hidden temporary names in it, then three renames."""
    tag = f".init-{os.getpid()}.tmp"
    made: dict[str, Path] = {}
    try:
        made = _copies(folder, todo, prefix=".", suffix=tag)
        with files.signals_held():
            # A rename replaces a link itself, never the file it points to.
            for name, tmp in made.items():
                os.replace(tmp, folder / name)
    finally:
        for tmp in made.values():
            tmp.unlink(missing_ok=True)
        for name in todo:  # a copy cut short before it was counted
            (folder / f".{name}{tag}").unlink(missing_ok=True)
    return [folder / name for name in todo]


def _write_new(folder: Path, todo: dict[str, Path]) -> list[Path]:
    """A new DIR: a staging folder beside it, renamed to DIR once it holds all three."""
    parent = Path(os.path.abspath(folder)).parent
    made_parents = []
    p = parent
    while not p.exists():
        made_parents.append(p)
        p = p.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(dir=parent, prefix=f".{folder.name}.", suffix=".stage"))
        try:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(stage, 0o777 & ~umask)
            _copies(stage, todo)
            os.rename(stage, folder)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
    except BaseException:
        for made in made_parents:  # nearest first: each is empty once its child is gone
            with contextlib.suppress(OSError):
                made.rmdir()
        raise
    return [folder / name for name in todo]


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
