"""Issue 24, classes C and D: every exit on time and in one line, whatever the signal or
the surroundings (a wrong MUJOCO_GL, a bad stdout, a deleted working folder, odd names)."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_contract import SIGNAL_CODES, Child, check_error, child_env

from arm_control.cli import main as cli

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------------------------------
# 9. A signal while the command's modules are imported


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_9_a_signal_during_import_mujoco_is_one_line_never_a_traceback(tmp_path, sig):
    # `import mujoco` runs from about 0.3 s to 0.7 s after start (more under load); a signal
    # inside it used to give "ImportError: initialization failed" with a traceback, 3 times
    # in 7. Seeded delays spread over the whole start-up.
    rng = random.Random(f"import-{int(sig)}")
    for i in range(10):
        delay = 0.15 + 0.1 * (i + rng.random())
        child = Child(["simulate", "--controller", "pd", "--duration", "0.5"], tmp_path)
        try:
            child.proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            child.signal(sig)
        code = child.finish()
        assert "Traceback" not in child.stderr, (delay, child.stderr)
        assert code in (0, *SIGNAL_CODES[sig]), (delay, code, child.stderr)
        if code == SIGNAL_CODES[sig][0]:
            line = child.stderr.strip().splitlines()[-1]
            assert line.startswith("arm-control"), line
            assert ("interrupted;" if sig == signal.SIGINT else "terminated (SIGTERM);") in line


# ---------------------------------------------------------------------------------------
# 15. A MUJOCO_GL that MuJoCo refuses at its import


def _bogus_gl(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = child_env() | {"MUJOCO_GL": "bogus"}
    return subprocess.run(
        [sys.executable, "-m", "arm_control", *argv],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.mark.slow
def test_15_a_bogus_mujoco_gl_leaves_every_help_and_init_working(tmp_path):
    for command in cli.COMMANDS:
        out = _bogus_gl([command, "--help"], tmp_path)
        assert out.returncode == 0 and out.stderr == "", (command, out.stderr)
        assert "usage: arm-control" in out.stdout
    out = _bogus_gl(["init", "arm"], tmp_path)
    assert out.returncode == 0 and out.stderr == "", out.stderr
    assert (tmp_path / "arm" / "arm.xml").is_file()
    # What does not render runs as usual.
    out = _bogus_gl(["simulate", "--controller", "pd", "--duration", "0.05"], tmp_path)
    assert out.returncode == 0, out.stderr


@pytest.mark.slow
def test_15b_a_bogus_mujoco_gl_refuses_what_renders_in_one_line(tmp_path):
    out = _bogus_gl(["simulate", "--duration", "0.05", "--video", "v.mp4"], tmp_path)
    line = check_error(out.returncode, out.stderr, "simulate")
    assert out.returncode == 2 and "MUJOCO_GL='bogus' is not a rendering backend" in line
    assert "egl" in line and not (tmp_path / "v.mp4").exists()


# ---------------------------------------------------------------------------------------
# 16. A stdout that cannot be written


def _with_stdout(redirect: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """`python -m arm_control argv` with stdout redirected by the shell (`>/dev/full`, `>&-`)."""
    line = f'exec "$@" {redirect}'
    return subprocess.run(
        ["sh", "-c", line, "sh", sys.executable, "-m", "arm_control", *argv],
        cwd=cwd, env=child_env(), stderr=subprocess.PIPE, text=True, timeout=120,
    )  # fmt: skip


SIMULATE_SHORT = ["simulate", "--controller", "pd", "--duration", "0.05"]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
@pytest.mark.parametrize("json_dash", [True, False], ids=["json-dash", "tables"])
def test_16_a_full_stdout_is_one_line_and_the_files_are_written(tmp_path, json_dash):
    argv = [*SIMULATE_SHORT, "--plot", "p.png"] + (["--json", "-"] if json_dash else [])
    out = _with_stdout(">/dev/full", argv, tmp_path)
    if json_dash:  # every other line goes to stderr then; the error is the last one
        assert "Traceback" not in out.stderr and out.stderr.count("error:") == 1, out.stderr
        line = out.stderr.strip().splitlines()[-1]
    else:
        line = check_error(out.returncode, out.stderr, "simulate")
    assert out.returncode == 1 and "cannot write to stdout (No space left on device)" in line
    assert (tmp_path / "p.png").is_file()


@pytest.mark.slow
def test_16b_a_closed_stdout_refuses_json_dash_and_otherwise_runs(tmp_path):
    out = _with_stdout(">&-", [*SIMULATE_SHORT, "--json", "-"], tmp_path)
    line = check_error(out.returncode, out.stderr, "simulate")
    assert out.returncode == 2 and "--json -: stdout is closed" in line
    out = _with_stdout(">&-", [*SIMULATE_SHORT, "--json", "j.json"], tmp_path)
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    assert "warning: stdout is closed" in out.stderr
    assert (tmp_path / "j.json").is_file()


# ---------------------------------------------------------------------------------------
# 18. A working folder deleted under the shell


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--controller", "pd", "--duration", "0.05", "--json", "j.json"],
        ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound", "--quiet"],
        ["sweep", "--n", "2", "--duration", "0.05", "--controller", "pd", "--out", "s.jsonl"],
        ["identify", "--generations", "2", "--population", "4", "--out", "/tmp/never.st"],
        ["init", "arm"],
    ],
    ids=lambda a: a[0],
)
def test_18_a_deleted_working_folder_is_said_in_one_line(tmp_path, capsys, monkeypatch, argv):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    monkeypatch.setenv("PWD", str(gone))
    gone.rmdir()
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, argv[0])
    assert code == 2 and f"the working folder {gone} no longer exists" in line


# ---------------------------------------------------------------------------------------
# 22. A default cache or config folder that cannot be written


def test_22_an_unwritable_default_cache_runs_without_it_and_warns_once(
    tmp_path, capsys, monkeypatch
):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    monkeypatch.delenv("ARM_CONTROL_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(a_file))
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--duration", "0.5",
            "--episodes", "2", "--quiet", "--no-rrd", "--out-dir", str(tmp_path / "c")]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 0, err
    warned = [ln for ln in err.splitlines() if "cache" in ln]
    assert len(warned) == 1 and warned[0].startswith("arm-control compare: warning:"), err
    assert f"{a_file} is not a folder" in warned[0] and "--cache" not in err.split("(name")[0]
    assert (tmp_path / "c" / "report.md").is_file()
    # A cache the user named is still refused when it cannot be written.
    argv[-1] = str(tmp_path / "d")
    code, _, err = _main(capsys, *argv, "--cache", str(a_file / "sub"))
    assert code == 2 and "--cache" in check_error(code, err, "compare")


@pytest.mark.slow
def test_22b_an_unwritable_matplotlib_folder_adds_nothing_to_stderr(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    env = {k: v for k, v in child_env().items() if not k.startswith(("XDG_", "MPL"))}
    env["HOME"] = str(a_file)
    out = subprocess.run(
        [sys.executable, "-m", "arm_control", *SIMULATE_SHORT, "--plot", "p.png"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0 and out.stderr == "", out.stderr
    assert (tmp_path / "p.png").is_file()


# ---------------------------------------------------------------------------------------
# 20. Names: as long as the file system takes, and no longer


def test_20_init_with_a_name_past_255_bytes_is_one_line(tmp_path, capsys):
    code, _, err = _main(capsys, "init", str(tmp_path / ("a" * 256)))
    line = check_error(code, err, "init")
    assert code == 2 and "longer than 255 bytes (256)" in line and "unexpected" not in line


@pytest.mark.parametrize(
    "argv, name",
    [
        (["simulate", "--controller", "pd", "--duration", "0.05", "--json"], "j" * 250 + ".json"),
        (["simulate", "--controller", "pd", "--duration", "0.05", "--plot"], "p" * 251 + ".png"),
        (
            ["sweep", "--n", "2", "--duration", "0.05", "--controller", "pd", "--quiet", "--out"],
            "s" * 249 + ".jsonl",
        ),  # fmt: skip
        (
            ["identify", "--generations", "2", "--population", "4", "--quiet", "--out"],
            "w" * 243 + ".safetensors",
        ),  # fmt: skip
    ],
    ids=["json", "plot", "sweep-out", "identify-out"],
)
def test_20b_a_legal_name_of_255_bytes_is_written(tmp_path, capsys, argv, name):
    assert len(name) == 255
    code, _, err = _main(capsys, *argv, str(tmp_path / name))
    assert code == 0, err
    assert (tmp_path / name).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [name], "a temporary or lock file left"


def test_20c_a_folder_output_too_long_for_its_partial_is_refused_up_front(tmp_path, capsys):
    out = tmp_path / ("c" * 250)
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
            "--duration", "0.1", "--quiet", "--out-dir", str(out)]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "compare")
    assert code == 2 and "no room for <name>.partial" in line
    assert list(tmp_path.iterdir()) == []
    # One that leaves room (247 bytes) is written.
    out = tmp_path / ("c" * 247)
    code, _, err = _main(capsys, *argv[:-1], str(out))
    assert code == 0, err
    assert (out / "report.md").is_file()


# ---------------------------------------------------------------------------------------
# 21. Wording: exact numbers, hints that apply, user-facing names, escaped user text


def test_21_a_run_too_large_names_exact_counts_and_no_arms_for_one(capsys):
    code, _, err = _main(capsys, "simulate", "--controller", "pd", "--duration", "1000000")
    line = check_error(code, err, "simulate")
    assert code == 2 and "13000000000 values" in line and "400000000 values" in line
    assert "e+" not in line and "arms" not in line and "1 arm)" in line


def test_21b_a_sweep_too_large_suggests_fewer_arms(tmp_path, capsys):
    argv = ["sweep", "--n", "100000", "--duration", "1000", "--controller", "pd",
            "--out", str(tmp_path / "s.jsonl")]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "sweep")
    assert code == 2 and "fewer arms" in line and "e+" not in line


def test_21c_no_internal_class_name_reaches_a_message(capsys):
    code, _, err = _main(capsys, "identify", "--hidden", "0", "--generations", "2")
    line = check_error(code, err, "identify")
    assert code == 2 and "hidden must be an integer >= 1, got 0" in line
    assert "Architecture" not in line
    from arm_control.errors import ModelError
    from arm_control.scenario.spec import load

    two = load(Path(__file__).parents[1] / "scripts" / "scenarios" / "two_link.toml")
    for attr in ("umax", "gear", "mjcf_umax", "nominal"):
        with pytest.raises(ModelError) as info:
            getattr(two.arm, attr)
        assert "ResolvedArm" not in str(info.value) and "single-hinge" in str(info.value)


@pytest.mark.parametrize(
    "name", ["a\nb", "red\x1b[31m", "tab\there"], ids=["newline", "esc", "tab"]
)
def test_21d_a_scenario_name_with_a_control_character_is_refused_escaped(tmp_path, capsys, name):
    import json as json_mod

    path = tmp_path / "s.toml"
    path.write_text(f"name = {json_mod.dumps(name)}\n")
    code, _, err = _main(capsys, "simulate", "--scenario", str(path), "--duration", "0.1")
    line = check_error(code, err, "simulate")
    assert code == 2 and "control character" in line
    assert "\x1b" not in err and "\t" not in err and repr(name)[1:-1] in line


def test_21e_an_error_holding_an_escape_is_printed_escaped(tmp_path, capsys):
    path = tmp_path / "no\x1b[2Jsuch.toml"
    code, _, err = _main(capsys, "simulate", "--scenario", str(path))
    check_error(code, err, "simulate")
    assert code == 2 and "\x1b" not in err and "no\\x1b[2Jsuch.toml" in err


# ---------------------------------------------------------------------------------------
# 17. --viewer with a display that is named but cannot be opened


@pytest.mark.parametrize(
    "env", [{"DISPLAY": ":99"}, {"WAYLAND_DISPLAY": "wayland-99"}], ids=["x11", "wayland"]
)
def test_17_a_display_that_cannot_be_opened_is_refused_in_one_line(
    tmp_path, capsys, monkeypatch, env
):
    if Path("/tmp/.X11-unix/X99").exists():
        pytest.skip("a display :99 exists here")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # no Wayland socket there
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    out = tmp_path / "r.json"
    code, _, err = _main(capsys, "simulate", "--viewer", "--duration", "0.1", "--json", str(out))
    line = check_error(code, err, "simulate")
    assert code == 2 and "--viewer cannot open the display" in line, line
    assert not out.exists()


# ---------------------------------------------------------------------------------------
# 11. Ctrl-C while the outputs are written: the JSON says what was not written


def test_11_ctrl_c_while_the_plot_is_drawn_marks_the_json_and_names_the_rest(
    tmp_path, capsys, monkeypatch
):
    from arm_control.outputs import plots

    def cut(*args: object, **kw: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_run", cut)
    j, p, r = tmp_path / "j.json", tmp_path / "p.png", tmp_path / "r.rrd"
    argv = ["simulate", "--controller", "pd", "--duration", "0.2", "--json", str(j),
            "--plot", str(p), "--rrd", str(r)]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 130 and "Traceback" not in err
    data = json.loads(j.read_text())
    assert data["status"] == "interrupted" and data["steps"] == 200
    assert data["not_written"] == [f"--plot {p}", f"--rrd {r}"]
    assert not p.exists() and not r.exists()
    assert f"not written after the interrupt: --plot {p}, --rrd {r}" in err
    assert err.strip().splitlines()[-1].startswith("arm-control simulate: interrupted;")


def test_11b_a_whole_run_lists_nothing_as_not_written(tmp_path, capsys):
    j = tmp_path / "j.json"
    code, _, err = _main(capsys, "simulate", "--controller", "pd", "--duration", "0.1",
                         "--json", str(j), "--rrd", str(tmp_path / "r.rrd"))  # fmt: skip
    assert code == 0, err
    data = json.loads(j.read_text())
    assert data["status"] == "ok" and data["not_written"] == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_11c_a_signal_during_a_long_run_ends_it_within_2_s_with_its_json(tmp_path, sig):
    # The defect: SIGINT at 3 s of a 120 s run gave exit 130, a JSON saying "ok" and no
    # recording, and a 500 s run with every output took 3.6-3.9 s to exit after SIGTERM.
    argv = ["simulate", "--controller", "pd", "--duration", "500", "--json", "j.json",
            "--rrd", "r.rrd", "--plot", "p.png"]  # fmt: skip
    child = Child(argv, tmp_path)
    child.wait_for(["scenario "])
    time.sleep(1.0)
    sent = child.signal(sig)
    code = child.finish()
    took = time.monotonic() - sent
    assert code == SIGNAL_CODES[sig][0], child.stderr
    assert "Traceback" not in child.stderr
    assert took < 2.0, f"{took:.2f} s from the signal to the exit"
    data = json.loads((tmp_path / "j.json").read_text())
    assert data["status"] == "interrupted" and 0 < data["steps"] < 500_000
    assert data["not_written"] == ["--rrd r.rrd", "--plot p.png"] or data["not_written"] == [
        "--plot p.png", "--rrd r.rrd"]  # fmt: skip


# ---------------------------------------------------------------------------------------
# 12. --viewer: a Ctrl-C at any moment still writes the run


class _FakeViewer:
    """mujoco.viewer.launch_passive's handle, without a window: `sync` raises
    KeyboardInterrupt at its n-th call (a Ctrl-C while that frame is drawn)."""

    def __init__(self, model, n_cut: int, cut_close: bool = False):  # type: ignore[no-untyped-def]
        import mujoco

        self.user_scn = mujoco.MjvScene(model, maxgeom=100)
        self.cam = mujoco.MjvCamera()  # aimed by the viewer as the real handle's is
        self.calls, self.n_cut, self.cut_close = 0, n_cut, cut_close

    def is_running(self) -> bool:
        return True

    def lock(self):  # type: ignore[no-untyped-def]
        return contextlib.nullcontext()

    def sync(self) -> None:
        self.calls += 1
        if self.calls == self.n_cut:
            raise KeyboardInterrupt

    def close(self) -> None:
        if self.cut_close:
            self.cut_close = False
            os.kill(os.getpid(), signal.SIGINT)


@pytest.mark.parametrize(
    "where",
    ["opening", "first-frame", "mid-run", "closing"],
)
def test_12_ctrl_c_in_the_viewer_writes_the_run_whenever_it_comes(
    tmp_path, capsys, monkeypatch, where
):
    import mujoco.viewer

    from arm_control.outputs import viewer

    monkeypatch.setattr(viewer, "check_display", lambda: None)
    monkeypatch.setattr(viewer, "FPS", 1000)  # a frame per tick, no real-time wait

    def launch(model, data):  # type: ignore[no-untyped-def]
        if where == "opening":
            raise KeyboardInterrupt
        n_cut = {"first-frame": 1, "mid-run": 20, "closing": 0}[where]
        return _FakeViewer(model, n_cut, cut_close=where == "closing")

    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch)
    monkeypatch.setattr(viewer.time, "sleep", lambda s: None)
    j = tmp_path / "j.json"
    argv = ["simulate", "--controller", "pd", "--duration", "0.1", "--viewer", "--json", str(j)]
    code, _, err = _main(capsys, *argv)
    assert "Traceback" not in err
    data = json.loads(j.read_text())
    if where == "closing":  # after the last tick: the whole run
        assert data["status"] == "ok" and data["steps"] == 100, err
    else:
        assert code == 130, err
        assert data["status"] == "interrupted" and data["steps"] < 100


# ---------------------------------------------------------------------------------------
# 14. compare's <out>.partial holds what finished, and the last line names it and --resume

CMP_EPISODES = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
                "--duration", "0.3", "--episodes", "3", "--quiet"]  # fmt: skip


@pytest.mark.parametrize("cut", ["rrd", "figures"])
def test_14_a_cut_while_the_folder_is_written_leaves_a_whole_resumable_partial(
    tmp_path, capsys, monkeypatch, cut
):
    from arm_control.outputs import plots, recording

    out = tmp_path / "cmp"
    real_figures = plots.write_compare_figures

    def figures_then_cut(runs, folder, result, fmt):  # type: ignore[no-untyped-def]
        written = real_figures(runs, folder, result, fmt)
        if cut == "rrd":
            return written
        written[-1].unlink()  # the last figure was being drawn
        raise KeyboardInterrupt

    def rrd_cut(*args: object, **kw: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "write_compare_figures", figures_then_cut)
    if cut == "rrd":
        monkeypatch.setattr(recording, "write_rrd", rrd_cut)
    code, _, err = _main(capsys, *CMP_EPISODES, "--out-dir", str(out))
    assert code == 130 and "Traceback" not in err and not out.exists()
    last = err.strip().splitlines()[-1]
    assert f"what finished is in {out}.partial; continue it with --resume" in last, last
    partial = out.with_name("cmp.partial")
    names = {p.name for p in partial.iterdir()}
    assert {"episodes.jsonl", "metrics.json", "report.md"} <= names, names
    assert json.loads((partial / "metrics.json").read_text())["interrupted"] is True
    shown = [n for n in names if n.endswith(".png")]
    assert all(n in (partial / "report.md").read_text() for n in shown)
    assert shown or cut == "figures", "the figures finished before the cut were lost"
    monkeypatch.undo()
    code, _, err = _main(capsys, *CMP_EPISODES, "--out-dir", str(out), "--resume")
    assert code == 0, err
    assert (out / "report.md").is_file() and not partial.exists()


def test_14b_a_cut_run_names_its_partial_and_how_to_complete_it(tmp_path, capsys, monkeypatch):
    from arm_control.experiments import ladder

    real = ladder.simulate

    def ctrl_c_run(sc, law, **kw):  # type: ignore[no-untyped-def]
        def stop(fraction: float) -> None:
            raise KeyboardInterrupt

        return real(sc, law, progress=stop, **kw)

    monkeypatch.setattr(ladder, "simulate", ctrl_c_run)
    out = tmp_path / "cmp"
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
            "--duration", "0.3", "--quiet", "--out-dir", str(out)]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    assert code == 130
    last = err.strip().splitlines()[-1]
    assert f"what finished is in {out}.partial; run again to complete it" in last, last
    names = {p.name for p in out.with_name("cmp.partial").iterdir()}
    assert {"metrics.json", "report.md"} <= names, names


def test_11d_ctrl_c_while_the_bound_is_drawn_marks_its_json(tmp_path, capsys, monkeypatch):
    from arm_control.outputs import plots

    def cut(*args: object, **kw: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_bound", cut)
    j, p = tmp_path / "b.json", tmp_path / "b.png"
    code, _, err = _main(capsys, "bound", "--duration", "0.5", "--json", str(j), "--plot", str(p))
    assert code == 130 and "Traceback" not in err
    data = json.loads(j.read_text())
    assert data["status"] == "interrupted" and data["iae"] is not None  # solved, not drawn
    assert data["not_written"] == [f"--plot {p}"] and not p.exists()


@pytest.mark.slow
def test_13_an_interrupted_identify_with_a_plot_exits_within_2_s(tmp_path):
    # The defect: identify --generations 3000 --plot took 3.2-3.3 s to exit after SIGINT,
    # drawing the plot of the interrupted search (matplotlib's import alone takes seconds).
    argv = ["identify", "--generations", "3000", "--plot", "p.png", "--json", "j.json",
            "--out", "w.safetensors"]  # fmt: skip
    child = Child(argv, tmp_path)
    child.wait_for(["scenario "])
    time.sleep(1.0)  # into the search (about 50 s in all)
    sent = child.signal(signal.SIGINT)
    code = child.finish()
    took = time.monotonic() - sent
    assert code == 130 and "Traceback" not in child.stderr, child.stderr
    assert took < 2.0, f"{took:.2f} s from the signal to the exit"
    assert (tmp_path / "j.json").is_file(), child.stderr
    data = json.loads((tmp_path / "j.json").read_text())
    assert data["not_written"] == ["--plot p.png"] and not (tmp_path / "p.png").exists()
    assert (tmp_path / "w.safetensors").is_file()


# ---------------------------------------------------------------------------------------
# 19. A disk that fills mid-run: the error names the output


def test_19_weights_on_a_full_disk_name_the_output(tmp_path, capsys, monkeypatch):
    from safetensors import SafetensorError

    from arm_control.identification import weights

    def full(*args: object, **kw: object) -> None:
        raise SafetensorError("Error while serializing: I/O error: No space left on device "
                              "(os error 28)")  # fmt: skip

    monkeypatch.setattr(weights, "save_file", full)
    out = tmp_path / "w.safetensors"
    argv = ["identify", "--generations", "2", "--population", "4", "--quiet", "--out", str(out)]
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "identify")
    assert code == 2 and f"{out}: cannot write (No space left on device)" in line, line
    assert list(tmp_path.iterdir()) == []


def test_19b_a_compare_folder_on_a_full_disk_names_the_output_not_its_staging(
    tmp_path, capsys, monkeypatch
):
    import errno

    real = Path.write_text

    def write_text(self, *args, **kw):  # type: ignore[no-untyped-def]
        if self.name.startswith(".report.md."):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *args, **kw)

    monkeypatch.setattr(Path, "write_text", write_text)
    out = tmp_path / "cmp"
    argv = ["compare", "--scenarios", "nominal", "--controllers", "pd", "--no-bound",
            "--duration", "0.2", "--quiet", "--out-dir", str(out)]  # fmt: skip
    code, _, err = _main(capsys, *argv)
    line = check_error(code, err, "compare")
    assert code == 2 and f"{out / 'report.md'}: cannot write (No space left on device)" in line
    assert ".stage" not in line and f"the files written are in {out}.partial" in line


# ---------------------------------------------------------------------------------------
# 10. Every file an MJCF names is checked before MuJoCo reads it

ARM_XML = (Path(__file__).parents[1] / "models" / "arm.xml").read_text()


def _arm_with_asset(tmp_path: Path, element: str) -> str:
    """The shipped arm with one asset element added, and a scenario on it."""
    text = ARM_XML.replace("<worldbody>", f"<asset>{element}</asset>\n  <worldbody>", 1)
    (tmp_path / "arm.xml").write_text(text)
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nmodel = "arm.xml"\n')
    return str(scenario)


ASSETS = {
    "mesh": '<mesh name="m" file="m.stl"/>',
    "texture": '<texture name="t" type="2d" file="m.png"/>',
    "hfield": '<hfield name="h" file="m.png" size="1 1 1 1"/>',
    "meshdir": None,  # a mesh under the compiler's meshdir
}


@pytest.mark.parametrize("kind", ["fifo", "device", "huge"])
@pytest.mark.parametrize("element", list(ASSETS))
def test_10_an_asset_that_is_not_a_regular_file_or_too_large_is_refused_at_once(
    tmp_path, capsys, kind, element
):
    from arm_control.plant.mujoco_arm import MAX_ASSET_BYTES

    folder = tmp_path
    if element == "meshdir":
        xml = '<mesh name="m" file="m.stl"/>'
        folder = tmp_path / "meshes"
        folder.mkdir()
        scenario = _arm_with_asset(tmp_path, xml)
        arm = tmp_path / "arm.xml"
        arm.write_text(arm.read_text().replace("<asset>", '<compiler meshdir="meshes"/><asset>'))
        name = "m.stl"
    else:
        scenario = _arm_with_asset(tmp_path, ASSETS[element])
        name = "m.stl" if element == "mesh" else "m.png"
    target = folder / name
    if kind == "fifo":
        os.mkfifo(target)
        needle = "is a named pipe"
    elif kind == "device":
        target.symlink_to("/dev/zero")
        needle = "is a device"
    else:
        with open(target, "wb") as f:
            f.truncate(MAX_ASSET_BYTES + 1)  # sparse: no disk used
        needle = f"more than the {MAX_ASSET_BYTES} bytes"
    start = time.monotonic()
    code, _, err = _main(capsys, "simulate", "--scenario", scenario, "--duration", "0.05")
    line = check_error(code, err, "simulate")
    # A link is named by what it leads to (the MJCF's files are resolved).
    assert code == 2 and needle in line and (name in line or "/dev/zero" in line), line
    assert time.monotonic() - start < 30  # a FIFO used to hang for good
