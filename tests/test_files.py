"""The output policy (`arm_control.files`): no output destroys an input of its run, and one
file under two names is one output (issue 24, class A)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_contract import check_error, child_env, snapshot

from arm_control import files
from arm_control.cli import main as cli
from arm_control.resources import MODELS_DIR

SHIPPED_WEIGHTS = MODELS_DIR / "paper_weights.safetensors"
#: A short comparison; the folder options come after.
COMPARE = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
           "--duration", "0.1", "--quiet", "--no-rrd"]  # fmt: skip
#: A tetrahedron, as an OBJ mesh asset.
TETRA_OBJ = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _init(capsys, folder: Path) -> None:
    assert _main(capsys, "init", str(folder))[0] == 0
    shutil.copyfile(SHIPPED_WEIGHTS, folder / "weights.safetensors")


# ---------------------------------------------------------------------------------------
# Defect 1: an output folder that holds an input of its run is refused, --force or not.


def test_compare_force_into_the_folder_of_its_inputs_is_refused_and_deletes_nothing(
    tmp_path, capsys
):
    """The issue's case: init a, weights in a, compare ... --out-dir a --force."""
    a = tmp_path / "a"
    _init(capsys, a)
    before = snapshot(a)
    for force in ([], ["--force"]):
        code, _, err = _main(
            capsys, *COMPARE, "--controllers", "pd,afsmc", "--scenario", str(a / "scenario.toml"),
            "--weights", str(a / "weights.safetensors"), "--out-dir", str(a), *force,
        )  # fmt: skip
        line = check_error(code, err, "compare")
        # Without --force the folder is refused as results (as before); with it, as inputs.
        assert code == 2 and "--out-dir" in line, line
        assert not force or "holds the scenario file" in line, line
        assert snapshot(a) == before
    assert sorted(p.name for p in a.iterdir()) == sorted(before)


def _scenario_on(tmp_path: Path, model: Path) -> Path:
    """A scenario elsewhere whose arm is `model`."""
    text = (tmp_path / "a" / "scenario.toml").read_text()
    s = tmp_path / "elsewhere" / "s.toml"
    s.parent.mkdir(exist_ok=True)
    s.write_text(text.replace('model = "scene.xml"', f'model = "{model}"'))
    return s


@pytest.mark.parametrize(
    "case", ["mjcf", "include", "mesh", "weights", "cache", "cache-inside", "partial",
             "above"],
)  # fmt: skip
def test_every_input_in_an_output_folder_is_refused_before_anything_is_removed(
    tmp_path, capsys, case
):
    a = tmp_path / "a"
    _init(capsys, a)
    out = a
    extra: list[str] = []
    scenario = _scenario_on(tmp_path, a / "scene.xml")
    needle = "MJCF file"
    if case == "include":
        # The scene elsewhere, the arm it includes in the output folder.
        scene = tmp_path / "elsewhere" / "scene.xml"
        scene.write_text((a / "scene.xml").read_text().replace("arm.xml", str(a / "arm.xml")))
        scenario = _scenario_on(tmp_path, scene)
        needle = "file an MJCF includes"
    elif case == "mesh":
        # The arm elsewhere, a mesh its scene names in the output folder.
        arm = tmp_path / "elsewhere"
        for name in ("arm.xml", "scene.xml"):
            shutil.copyfile(a / name, arm / name)
        (a / "tet.obj").write_text(TETRA_OBJ)
        scene = (arm / "scene.xml").read_text()
        (arm / "scene.xml").write_text(
            scene.replace("<asset>", f'<asset>\n    <mesh name="tet" file="{a / "tet.obj"}"/>')
        )
        scenario = _scenario_on(tmp_path, arm / "scene.xml")
        needle = "file an MJCF names"
        out = a
    elif case == "weights":
        scenario = _scenario_on(tmp_path, tmp_path / "elsewhere" / "scene.xml")
        for name in ("arm.xml", "scene.xml"):
            shutil.copyfile(a / name, tmp_path / "elsewhere" / name)
        for name in ("arm.xml", "scene.xml", "scenario.toml"):
            (a / name).unlink()
        extra = ["--controllers", "pd,afsmc", "--weights", str(a / "weights.safetensors")]
        needle = "weights file"
    elif case in ("cache", "cache-inside"):
        scenario = a / "scenario.toml"
        cache = tmp_path / "cache"
        (cache / "bound").mkdir(parents=True)
        (cache / "bound" / "k.json").write_text("{}")
        out = cache if case == "cache" else cache / "bound"
        extra = ["--episodes", "1", "--cache", str(cache)]
        needle = "cache folder"
        a = cache
    elif case == "partial":
        # compare --force removes <out>.partial: an input there is refused first.
        partial = tmp_path / "o.partial"
        shutil.copytree(a, partial)
        scenario = partial / "scenario.toml"
        out = tmp_path / "o"
        needle = "scenario file"
        a = partial
    elif case == "above":
        # The output folder is above the input's folder.
        scenario = a / "scenario.toml"
        out = tmp_path
        needle = "scenario file"
    before = snapshot(a)
    code, _, err = _main(
        capsys, *COMPARE, "--scenario", str(scenario), "--out-dir", str(out), "--force", *extra
    )
    line = check_error(code, err, "compare")
    assert code == 2 and needle in line, line
    assert snapshot(a) == before


@pytest.mark.parametrize(
    "command, option, name",
    [
        (["simulate", "--controller", "pd", "--duration", "0.1"], "--json", "s.json"),
        (["simulate", "--controller", "pd", "--duration", "0.1"], "--plot", "s.png"),
        (["simulate", "--controller", "pd", "--duration", "0.1"], "--rrd", "s.rrd"),
        (["bound", "--duration", "0.1"], "--json", "s.json"),
        (["sweep", "--n", "2", "--controller", "pd", "--duration", "0.1", "--quiet",
          "--force"], "--out", "s.jsonl"),
        (["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
          "--duration", "0.1", "--quiet", "--no-rrd", "--out-dir", "o", "--force"], "--json",
         "s.json"),
    ],
    ids=["simulate-json", "simulate-plot", "simulate-rrd", "bound-json", "sweep-out",
         "compare-json"],
)  # fmt: skip
def test_an_output_file_that_is_the_scenario_it_reads_is_refused(
    tmp_path, capsys, monkeypatch, command, option, name
):
    """A scenario file may have any name; an output on it would overwrite it (with
    --force, sweep used to delete it)."""
    monkeypatch.chdir(tmp_path)
    _init(capsys, tmp_path / "a")
    scenario = tmp_path / "a" / name
    shutil.copyfile(tmp_path / "a" / "scenario.toml", scenario)
    before = scenario.read_bytes()
    code, _, err = _main(capsys, *command, "--scenario", str(scenario), option, str(scenario))
    line = check_error(code, err, command[0])
    assert code == 2 and option in line and "scenario file" in line, line
    assert scenario.read_bytes() == before
    # A second name of the same file (a hard link) is the same file.
    other = tmp_path / "a" / ("other" + scenario.suffix)
    os.link(scenario, other)
    code, _, err = _main(capsys, *command, "--scenario", str(scenario), option, str(other))
    assert code == 2 and "scenario file" in check_error(code, err, command[0])
    assert scenario.read_bytes() == before


def test_the_outputs_of_a_run_no_longer_count_once_it_ends(tmp_path, capsys):
    """In one process, the next run may read what the last one wrote."""
    a = tmp_path / "a"
    _init(capsys, a)
    out = tmp_path / "o"
    assert _main(capsys, *COMPARE, "--scenario", str(a / "scenario.toml"),
                 "--out-dir", str(out))[0] == 0  # fmt: skip
    assert not files._OUTPUTS
    shutil.copyfile(a / "scenario.toml", out / "s.toml")
    shutil.copyfile(a / "scene.xml", out / "scene.xml")
    shutil.copyfile(a / "arm.xml", out / "arm.xml")
    assert _main(capsys, *COMPARE, "--scenario", str(out / "s.toml"),
                 "--out-dir", str(tmp_path / "p"))[0] == 0  # fmt: skip


# ---------------------------------------------------------------------------------------
# Defect 4: one file under two names (hard links) is one output: its lock is on the file.

SWEEP = ["sweep", "--n", "4", "--chunk", "2", "--duration", "0.05", "--controller", "pd",
         "--quiet"]  # fmt: skip
_HOLD = (
    "import sys, time; from arm_control import files; files.lock(sys.argv[1]); "
    "print('held', flush=True); time.sleep(60)"
)


def _holder(path: Path) -> subprocess.Popen:
    """Another process that holds `path`, as a running command would."""
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE, text=True,
        env=child_env(),
    )  # fmt: skip
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.parametrize("extra", [["--resume"], ["--force"]])
def test_a_sweep_on_a_second_name_of_a_held_results_file_is_refused(
    tmp_path, capsys, monkeypatch, extra
):
    monkeypatch.chdir(tmp_path)
    assert _main(capsys, *SWEEP, "--out", "r.jsonl")[0] == 0
    os.link("r.jsonl", "s.jsonl")
    proc = _holder(tmp_path / "r.jsonl")
    try:
        before = snapshot(tmp_path)
        start = time.monotonic()
        code, _, err = _main(capsys, *SWEEP, "--out", "s.jsonl", *extra)
        line = check_error(code, err, "sweep")
        assert code == 2 and "in use by another run" in line and "hard link" in line, line
        assert f"PID {proc.pid}" in line, line
        assert time.monotonic() - start < 10
        assert snapshot(tmp_path) == before
    finally:
        proc.kill()
        proc.wait()
    # Once the holder is gone, the second name is free.
    assert _main(capsys, *SWEEP, "--out", "s.jsonl", "--resume")[0] == 0


@pytest.mark.slow
def test_two_real_resumes_on_hard_linked_names_never_both_run(tmp_path):
    """The issue's case: two sweep --resume runs on two names of one results file both ran
    and left duplicate records that the next resume refused."""
    env = child_env()
    run = [sys.executable, "-m", "arm_control", *SWEEP, "--n", "2048", "--chunk", "512",
           "--duration", "0.5"]  # fmt: skip
    # The header of the sweep alone: each resume has every chunk to run (seconds).
    r = subprocess.run([*run, "--n", "1", "--out", str(tmp_path / "one.jsonl")], env=env,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    import json

    header = json.loads((tmp_path / "one.jsonl").read_text().splitlines()[0]) | {"n": 2048}
    (tmp_path / "r.jsonl").write_text(json.dumps(header) + "\n")
    os.link(tmp_path / "r.jsonl", tmp_path / "s.jsonl")
    procs = []
    for name in ("r.jsonl", "s.jsonl"):
        procs.append(subprocess.Popen(
            [*run, "--out", str(tmp_path / name), "--resume"], env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        ))  # fmt: skip
    codes = [(p.wait(timeout=600), p.stderr.read() if p.stderr else "") for p in procs]
    # One ran; the other was refused, unless it started after the first had ended.
    assert all(c == 0 or (c == 2 and "in use by another run" in e) for c, e in codes), codes
    # Either way the file is whole, each record once: a further resume has nothing to run.
    r = subprocess.run([*run, "--out", str(tmp_path / "s.jsonl"), "--resume"], env=env,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0 and "nothing to run" in r.stdout, r.stderr
    lines = (tmp_path / "r.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 2048


def test_two_names_of_one_file_in_one_run_are_one_output(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _main(capsys, *SWEEP, "--out", "r.jsonl", "--json", "r.json")[0] == 0
    os.link("r.jsonl", "s.json")
    code, _, err = _main(capsys, *SWEEP, "--out", "r.jsonl", "--json", "s.json", "--resume")
    line = check_error(code, err, "sweep")
    assert code == 2 and "the same file as --out" in line, line


def test_a_link_planted_at_a_lock_files_name_is_not_written_through(tmp_path, capsys):
    """The PID goes into the lock file; through a link it would replace another file."""
    mine = tmp_path / "mine.txt"
    mine.write_text("keep me\n")
    (tmp_path / ".r.jsonl.lock").symlink_to(mine)
    code, _, err = _main(capsys, *SWEEP, "--out", str(tmp_path / "r.jsonl"))
    line = check_error(code, err, "sweep")
    assert code == 2 and "lock file" in line, line
    assert mine.read_text() == "keep me\n"


def test_a_compare_folder_under_a_second_name_is_held_too(tmp_path, capsys, monkeypatch):
    """A link to a results folder is another name of it: its lock is on the folder."""
    monkeypatch.chdir(tmp_path)
    assert _main(capsys, *COMPARE, "--out-dir", "out")[0] == 0
    Path("link").symlink_to("out")
    proc = _holder(tmp_path / "out")
    try:
        before = snapshot(tmp_path)
        code, _, err = _main(capsys, *COMPARE, "--out-dir", "link", "--force")
        line = check_error(code, err, "compare")
        assert code == 2 and "in use by another run" in line and f"PID {proc.pid}" in line, line
        assert snapshot(tmp_path) == before
    finally:
        proc.kill()
        proc.wait()


def test_a_fresh_results_file_replaces_a_dangling_link_not_its_target(tmp_path, capsys):
    """An appended results file, like every atomically written one, replaces a link at its
    name: it is never made wherever the link points."""
    (tmp_path / "outside").mkdir()
    (tmp_path / "s.jsonl").symlink_to(tmp_path / "outside" / "x.jsonl")
    assert _main(capsys, *SWEEP, "--out", str(tmp_path / "s.jsonl"))[0] == 0
    assert list((tmp_path / "outside").iterdir()) == []
    out = tmp_path / "s.jsonl"
    assert out.is_file() and not out.is_symlink()
