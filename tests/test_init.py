"""`arm-control init`: a copy of the shipped arm and a commented scenario that run as they are,
and a scenario whose umax differs from its model's ctrlrange says so on its header line."""

from __future__ import annotations

import os
import re
import tomllib

import pytest

from arm_control import resources
from arm_control.cli import common
from arm_control.cli import init as init_cli
from arm_control.cli import main as cli
from arm_control.scenario import spec


def _run(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_init_copies_the_model_and_a_scenario_that_runs(tmp_path, capsys):
    folder = tmp_path / "my_arm"
    code, out, _ = _run(capsys, "init", str(folder))
    assert code == 0
    assert sorted(p.name for p in folder.iterdir()) == ["arm.xml", "scenario.toml", "scene.xml"]
    assert (folder / "arm.xml").read_bytes() == (resources.MODELS_DIR / "arm.xml").read_bytes()
    sc = spec.load(folder / "scenario.toml")
    assert sc.model_path == (folder / "scene.xml").resolve()  # the copy, not the shipped one
    assert sc.arm.umax_source == "mjcf"
    code, out, _ = _run(
        capsys, "simulate", "--scenario", str(folder / "scenario.toml"), "--controller", "pd",
        "--duration", "0.2",
    )  # fmt: skip
    assert code == 0 and "warning" not in out


def test_every_key_of_the_minimal_scenario_has_a_comment():
    text = resources.MINIMAL_SCENARIO.read_text()
    keys = 0
    for line in text.splitlines():
        if re.match(r"^\s*[A-Za-z_]+\s*=", line):
            keys += 1
            assert "#" in line, f"no comment: {line}"
    data = tomllib.loads(text)
    # Every key TOML reads is on one of those lines (no key hides on an uncommented line).
    assert keys == sum(len(v) if isinstance(v, dict) else 1 for v in data.values())


def test_init_refuses_to_overwrite_without_force(tmp_path, capsys):
    folder = tmp_path / "a"
    assert _run(capsys, "init", str(folder))[0] == 0
    code, _, err = _run(capsys, "init", str(folder))
    assert code == 2 and "already holds arm.xml" in err and "--force" in err
    assert err.count("\n") == 1
    assert _run(capsys, "init", str(folder), "--force")[0] == 0
    (tmp_path / "f").write_text("x")
    code, _, err = _run(capsys, "init", str(tmp_path / "f"))
    assert code == 2 and "not a folder" in err


def test_the_sources_are_the_shipped_files():
    for name, src in init_cli.sources().items():
        assert src.is_file(), (name, src)


@pytest.mark.parametrize(("ctrlrange", "umax", "warned"), [(11, 11.0, False), (20, 11.0, True)])
def test_a_umax_that_overrides_the_ctrlrange_warns_on_the_header(
    tmp_path, capsys, ctrlrange, umax, warned
):
    folder = tmp_path / "arm"
    _run(capsys, "init", str(folder))
    xml = folder / "arm.xml"
    xml.write_text(
        xml.read_text().replace('ctrlrange="-11 11"', f'ctrlrange="-{ctrlrange} {ctrlrange}"')
    )
    toml = folder / "scenario.toml"
    toml.write_text(
        toml.read_text().replace('model = "scene.xml"', f'model = "scene.xml"\numax = {umax}')
    )
    line = common.header(spec.load(toml))
    assert (
        "warning: [plant] umax 11 N m overrides the model's ctrlrange x gear 20 N m" in line
    ) == warned
    assert line.count("\n") == 0


# Issue 24, defects 2 and 3: init touches nothing outside DIR, and writes all three files
# or none.


def _outside(tmp_path):
    out = tmp_path / "outside"
    out.mkdir(exist_ok=True)
    return out


@pytest.mark.parametrize("name", sorted(init_cli.sources()))
def test_init_never_writes_through_a_link_to_a_missing_file(tmp_path, capsys, name):
    d = tmp_path / "d"
    d.mkdir()
    target = _outside(tmp_path) / "x.xml"
    (d / name).symlink_to(target)
    code, _, err = _run(capsys, "init", str(d))
    assert code == 2 and f"already holds {name}" in err and err.count("\n") == 1
    assert not target.exists() and not target.is_symlink()
    # --force replaces the link itself with the file; its target is never made.
    assert _run(capsys, "init", str(d), "--force")[0] == 0
    assert not target.exists()
    assert not (d / name).is_symlink() and (d / name).is_file()
    assert (d / name).read_bytes() == init_cli.sources()[name].read_bytes()


@pytest.mark.parametrize("name", sorted(init_cli.sources()))
def test_init_force_replaces_a_link_not_the_file_it_names(tmp_path, capsys, name):
    d = tmp_path / "d"
    assert _run(capsys, "init", str(d))[0] == 0
    target = _outside(tmp_path) / "mine.txt"
    target.write_text("the user's own file\n")
    (d / name).unlink()
    (d / name).symlink_to(target)
    assert _run(capsys, "init", str(d), "--force")[0] == 0
    assert target.read_text() == "the user's own file\n"
    assert (d / name).is_file() and not (d / name).is_symlink()


def test_init_into_a_link_to_a_missing_folder_is_refused(tmp_path, capsys):
    d = tmp_path / "d"
    d.symlink_to(tmp_path / "missing")
    code, _, err = _run(capsys, "init", str(d))
    assert code == 2 and "does not exist" in err and err.count("\n") == 1
    assert not (tmp_path / "missing").exists() and d.is_symlink()


def _full_disk_on(monkeypatch, call: int):
    """shutil.copyfile writes half of its file and fails with ENOSPC at the call-th copy."""
    import errno
    import shutil

    real = shutil.copyfile
    calls = []

    def copyfile(src, dst, *args, **kw):  # type: ignore[no-untyped-def]
        calls.append(dst)
        if len(calls) == call:
            data = open(src, "rb").read()  # noqa: SIM115
            with open(dst, "wb") as f:
                f.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(src, dst, *args, **kw)

    monkeypatch.setattr(shutil, "copyfile", copyfile)
    return calls


@pytest.mark.parametrize("call", [1, 2, 3])
@pytest.mark.parametrize("where", ["new", "new-parents", "empty", "force"])
def test_init_on_a_full_disk_writes_nothing_and_a_rerun_works(
    tmp_path, capsys, monkeypatch, where, call
):
    d = tmp_path / ("a/b/d" if where == "new-parents" else "d")
    if where == "empty":
        d.mkdir()
    before: dict[str, bytes] = {}
    if where == "force":
        assert _run(capsys, "init", str(d))[0] == 0
        for p in d.iterdir():
            p.write_bytes(p.read_bytes() + b"\n# edited by the user\n")
            before[p.name] = p.read_bytes()
    calls = _full_disk_on(monkeypatch, call)
    argv = ["init", str(d)] + (["--force"] if where == "force" else [])
    code, _, err = _run(capsys, *argv)
    assert len(calls) == call
    assert code == 2 and "No space left on device" in err and err.count("\n") == 1
    # DIR as it was: absent (and no folder made above it), empty, or the user's files.
    if where in ("new", "new-parents"):
        assert sorted(p.name for p in tmp_path.iterdir()) == []
    else:
        assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    monkeypatch.undo()
    assert _run(capsys, *argv)[0] == 0
    assert sorted(p.name for p in d.iterdir()) == sorted(init_cli.sources())
    for name, src in init_cli.sources().items():
        assert (d / name).read_bytes() == src.read_bytes()


def test_init_interrupted_while_copying_writes_nothing(tmp_path, capsys, monkeypatch):
    import shutil

    real = shutil.copyfile
    calls = []

    def copyfile(src, dst, *args, **kw):  # type: ignore[no-untyped-def]
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(src, dst, *args, **kw)

    monkeypatch.setattr(shutil, "copyfile", copyfile)
    d = tmp_path / "d"
    d.mkdir()
    assert _run(capsys, "init", str(d))[0] == 130
    assert list(d.iterdir()) == []
