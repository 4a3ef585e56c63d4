"""Sweeps on Ray: the records of a local run whatever the order and workers, resume, faults."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

from arm_control.cli import common
from arm_control.cli import main as cli
from arm_control.errors import OptionError
from arm_control.experiments import distributed, sweep

SMALL = ["--n", "6", "--chunk", "2", "--duration", "0.2", "--controller", "pd,oracle"]
RECORDS = 12  # 6 episodes x 2 controllers


@pytest.fixture(scope="module")
def ray_session(tmp_path_factory):
    """One local Ray instance for the module (each start costs 5 to 20 s on 2 cores), which
    `distributed.run` finds connected, uses and leaves open. Its workers start in a scratch
    folder, so that nothing they write by a relative path lands in the checkout."""
    ray = pytest.importorskip("ray")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("ray"))
        distributed.connect("local", num_cpus=2)
    yield ray
    ray.shutdown()


def _sweep(capsys, path: Path, *extra: str) -> tuple[int, str, str]:
    code = cli.main(["sweep", *SMALL, "--quiet", "--out", str(path), *extra])
    out, err = capsys.readouterr()
    return code, out, err


def _lines(path: Path) -> tuple[str, list[str]]:
    """The header line, and the record lines sorted by (controller, episode): what must be
    equal bit for bit between a local and a Ray run (the line order may differ)."""
    head, *rows = path.read_text().splitlines()
    key = [(json.loads(r)["controller"], json.loads(r)["episode"]) for r in rows]
    assert len(set(key)) == len(key), "a record is there twice"
    return head, [r for _, r in sorted(zip(key, rows, strict=True))]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The small sweep run here, without Ray: the results every Ray run must give."""
    path = tmp_path_factory.mktemp("local") / "local.jsonl"
    assert cli.main(["sweep", *SMALL, "--quiet", "--out", str(path)]) == 0
    return path


@pytest.mark.slow
def test_ray_records_equal_the_local_ones_whatever_the_order_and_workers(
    ray_session, local_run, tmp_path, capsys, monkeypatch
):
    real = distributed.compute
    out = tmp_path / "two.jsonl"

    def first_last(spec, models, j, name, threads, version):
        # The first unit waits until every other is in the file, so that it ends last.
        if (j, name) == (0, "pd"):
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                if out.exists() and len(out.read_text().splitlines()) >= 1 + RECORDS - 2:
                    break
                time.sleep(0.05)
        return real(spec, models, j, name, threads, version)

    # Two workers at once, through the command line, the first chunk finishing last.
    monkeypatch.setattr(distributed, "compute", first_last)
    code, text, _ = _sweep(capsys, out, "--ray", "local")
    assert code == 0 and "12 episodes run" in text
    rows = out.read_text().splitlines()[1:]
    assert [json.loads(r)["episode"] for r in rows[-2:]] == [0, 1]  # chunk 0 of pd, last
    assert _lines(out) == _lines(local_run)
    monkeypatch.setattr(distributed, "compute", real)

    # One task at a time (each asks for both CPUs, and steps its batch on two threads).
    one = tmp_path / "one.jsonl"
    sc = common.load_scenario(None, 0.2)
    spec = sweep.SweepSpec(scenario=sc, controllers=("pd", "oracle"), n=6, seed=0, chunk=2)
    models = sweep.load_models(spec)
    sw = sweep.Sweep(spec, one)
    sw.start(resume=False, force=False, models_note=models.note)
    seen = []
    distributed.run(sw, "local", threads_per_task=2, on_chunk=lambda r: seen.append(r))
    every = [(j, c) for j in range(3) for c in ("pd", "oracle")]
    assert sorted((r.chunk, r.controller) for r in seen) == sorted(every)
    assert all(r.arm_steps == 2 * 200 for r in seen)
    assert _lines(one) == _lines(local_run)
    assert ray_session.is_initialized()  # a connection it found is left open


@pytest.mark.slow
def test_ctrl_c_stops_a_local_instance_of_its_own_and_resume_finishes(local_run, tmp_path, capsys):
    """The command as a user runs it, in a process of its own (this one may hold the
    module's Ray): `--ray local` starts Ray, here on one CPU; a real SIGINT while it
    waits for chunks exits 130 with the finished chunks in the file and Ray shut down."""
    code = (
        "import sys, time, ray\n"
        "from arm_control.cli.main import main\n"
        "from arm_control.experiments import distributed\n"
        "distributed.local_cpus = lambda: 1\n"
        "real = distributed.compute\n"
        "def slow(*args):\n"
        "    time.sleep(0.5)  # chunks slow enough to be interrupted between\n"
        "    return real(*args)\n"
        "distributed.compute = slow\n"
        "rc = main(sys.argv[1:])\n"
        "print('still connected:', ray.is_initialized())\n"
        "sys.exit(rc)\n"
    )
    out = tmp_path / "own.jsonl"
    argv = ["sweep", *SMALL, "--quiet", "--out", str(out), "--ray", "local"]
    p = subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120  # Ray's start takes 5 to 30 s here
        while time.monotonic() < deadline and p.poll() is None:
            if out.exists() and len(out.read_text().splitlines()) >= 1 + 2:
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, stderr
    assert "resume with" in stderr and "still connected: False" in stdout
    kept = len(out.read_text().splitlines()) - 1
    assert 2 <= kept < RECORDS and kept % 2 == 0  # whole chunks
    code, text, _ = _sweep(capsys, out, "--resume")
    assert code == 0 and f"{RECORDS - kept} episodes run" in text
    assert _lines(out) == _lines(local_run)


@pytest.mark.slow
def test_a_local_start_resumes_on_ray(ray_session, local_run, tmp_path, capsys, interrupt_at):
    out = tmp_path / "run.jsonl"
    cut = interrupt_at(sweep, "run_chunk", 3)
    code, _, err = _sweep(capsys, out)
    assert code == 130 and "4 of 12 episodes" in err
    cut.restore()
    code, text, _ = _sweep(capsys, out, "--resume", "--ray", "local")
    assert code == 0 and "8 episodes run" in text
    assert _lines(out) == _lines(local_run)


@pytest.mark.slow
def test_a_ray_start_stopped_by_ctrl_c_resumes_here(
    ray_session, local_run, tmp_path, capsys, interrupt_at
):
    out = tmp_path / "run.jsonl"
    # Ctrl-C in the driver while it waits, with two chunks in the file.
    cut = interrupt_at(sweep.Sweep, "add", 3)
    code, _, err = _sweep(capsys, out, "--ray", "local")
    assert code == 130 and "4 of 12 episodes" in err and "--resume" in err
    assert len(out.read_text().splitlines()) == 1 + 4
    cut.restore()
    code, text, _ = _sweep(capsys, out, "--resume")
    assert code == 0 and "8 episodes run" in text
    assert _lines(out) == _lines(local_run)


@pytest.mark.slow
def test_a_chunk_whose_worker_dies_is_rerun(ray_session, local_run, tmp_path, capsys, monkeypatch):
    real = distributed.compute
    marker = tmp_path / "died"

    def dies_once(spec, models, j, name, threads, version):
        if (j, name) == (1, "oracle") and not marker.exists():
            marker.touch()
            os._exit(1)  # the worker process is gone, as if its node were
        return real(spec, models, j, name, threads, version)

    monkeypatch.setattr(distributed, "compute", dies_once)
    out = tmp_path / "run.jsonl"
    code, text, _ = _sweep(capsys, out, "--ray", "local")
    assert marker.exists()
    assert code == 0 and "12 episodes run" in text
    assert _lines(out) == _lines(local_run)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("error", "code", "attempts", "needle"),
    [
        # The machine's trouble: rerun, and the sweep completes.
        (OSError(28, "No space left on device"), 0, 2, None),
        # The input's: not rerun, the sweep stops, one line (after the resume hint).
        (OptionError("the chunk says no"), 2, 1, "arm-control sweep: error: the chunk says no"),
    ],
)
def test_a_chunk_error_is_rerun_only_when_it_is_the_machines(
    ray_session, tmp_path, capsys, monkeypatch, error, code, attempts, needle
):
    real = distributed.compute
    tries = tmp_path / "tries"
    tries.mkdir()

    def fails_once(spec, models, j, name, threads, version):
        if (j, name) == (2, "pd"):
            (tries / str(len(list(tries.iterdir())))).touch()
            if len(list(tries.iterdir())) == 1:
                raise error
        return real(spec, models, j, name, threads, version)

    monkeypatch.setattr(distributed, "compute", fails_once)
    got, _, err = _sweep(capsys, tmp_path / "run.jsonl", "--ray", "local")
    assert got == code
    assert len(list(tries.iterdir())) == attempts
    if needle:
        assert err.strip().splitlines()[-1] == needle


@pytest.mark.parametrize(
    ("address", "needles"),
    [
        ("nowhere", ["--ray 'nowhere' is not an address", "ray://host:port"]),
        ("ray://127.0.0.1:1", ["--ray ray://127.0.0.1:1: nothing answers at 127.0.0.1:1"]),
        ("127.0.0.1:1", ["nothing answers at 127.0.0.1:1", "ray start --head"]),
    ],
)
def test_a_bad_address_is_a_one_line_error(tmp_path, capsys, address, needles):
    pytest.importorskip("ray")
    out = tmp_path / "run.jsonl"
    code, _, err = _sweep(capsys, out, "--ray", address)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("arm-control sweep: error:"), err
    for needle in needles:
        assert needle in err
    assert not out.exists()  # refused before the results file is made


def test_a_finished_sweep_resumed_on_ray_starts_nothing(local_run, tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray")
    out = tmp_path / "done.jsonl"
    out.write_bytes(local_run.read_bytes())

    def never(*args, **kw):
        raise AssertionError("Ray was started or given tasks for a finished sweep")

    monkeypatch.setattr(distributed, "_connect", never)
    monkeypatch.setattr(distributed, "_run_tasks", never)
    code, text, _ = _sweep(capsys, out, "--resume", "--ray", "local")
    assert code == 0 and "nothing to run" in text
    assert out.read_bytes() == local_run.read_bytes()


def test_without_ray_the_option_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    code, _, err = _sweep(capsys, tmp_path / "run.jsonl", "--ray", "local")
    assert code == 2
    assert err == f"arm-control sweep: error: {distributed.NEEDS_RAY}\n"


def test_bad_options_of_run_are_refused(tmp_path):
    sw = sweep.Sweep(
        sweep.SweepSpec(common.load_scenario(None, 0.1), ("pd",), n=1, seed=0), tmp_path / "s"
    )
    for kw, needle in (
        ({"threads_per_task": 0}, "threads_per_task"),
        ({"threads_per_task": 1.5}, "threads_per_task"),
        ({"num_cpus": 0}, "num_cpus"),
    ):
        with pytest.raises(OptionError, match=needle):
            distributed.run(sw, "local", **kw)
    with pytest.raises(OptionError, match="num_cpus sizes a local instance"):
        distributed.run(sw, "auto", num_cpus=2)


def test_the_callers_sigterm_handler_outlives_ray_init(monkeypatch):
    """ray.init puts in a SIGTERM handler of its own; the CLI's (exit 143, what finished
    kept, the resume command printed) must stay."""

    def init(**kw):
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(signum))

    def mine(signum, frame):
        pass

    monkeypatch.setitem(sys.modules, "ray", types.SimpleNamespace(init=init))
    previous = signal.signal(signal.SIGTERM, mine)
    try:
        distributed.connect("local", num_cpus=1)
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_importing_distributed_does_not_import_ray():
    code = "import sys, arm_control.experiments.distributed; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# Ray's start waits in C++ for its raylet (seconds at a time, measured up to 10 s at load
# 5) where no signal reaches. The stand-in below waits the same way: the main thread blocks
# the signals and sleeps, so a signal is taken by another thread and its Python handler
# would run only when the wait ends, as after Ray's C++ call.
_STUCK_START = """
import signal, sys, time
from pathlib import Path
import ray
from arm_control.experiments import distributed
STARTED = Path(sys.argv.pop())
distributed._descendants = lambda: set()  # no Ray process is started here
def stuck_init(*args, **kwargs):
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    STARTED.touch()
    time.sleep(60)
    raise SystemExit("the stuck start was never ended")
ray.init = stuck_init
from arm_control.cli.main import main
sys.argv[0] = "arm-control"
main()
"""


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stuck_in_rays_start_still_ends_the_program_within_2_s(tmp_path, sig):
    pytest.importorskip("ray")
    out, started = tmp_path / "run.jsonl", tmp_path / "started"
    argv = ["sweep", *SMALL, "--quiet", "--out", str(out), "--ray", "local", str(started)]
    p = subprocess.Popen(
        [sys.executable, "-c", _STUCK_START, *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        waited = time.monotonic()
        while not started.exists() and p.poll() is None and time.monotonic() - waited < 120:
            time.sleep(0.05)
        assert started.exists(), p.communicate()[1]
        sent = time.monotonic()
        p.send_signal(sig)
        _, stderr = p.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        p.kill()
    assert p.returncode == 128 + sig, stderr
    assert took < 2.0, (took, stderr)
    assert "never ended" not in stderr and "Traceback" not in stderr, stderr
    word = "terminated (SIGTERM)" if sig == signal.SIGTERM else "interrupted"
    assert stderr.rstrip().endswith(f"arm-control sweep: {word}; what finished is written")
    assert "resume with:" in stderr and "--resume" in stderr
    head = json.loads(out.read_text().splitlines()[0])  # the header is kept, to resume from
    assert head["n"] == 6, head
