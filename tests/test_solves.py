"""The solves across episodes: own bounds, the content-keyed cache, the pool and its stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from arm_control.experiments import ladder
from arm_control.experiments import statistics as st
from arm_control.optimal import solves
from arm_control.scenario import spec


def _short(name: str, duration: float = 0.6):
    return ladder.variant(spec.load().replace(run={"duration": duration}), name)


def test_own_bounds_are_cached_by_content_and_shared_where_the_problem_is(tmp_path):
    cache = solves.Cache(tmp_path / "c")
    nominal = st.own_bounds(_short("nominal"), 3, seed=1, grid_dt=0.02, cache=cache)
    assert cache.misses == 3 and cache.hits == 0
    assert all(b["status"] == "ok" and b["iae"] > 0 for b in nominal)
    assert [b["episode"] for b in nominal] == [0, 1, 2]
    # Noise draws the same theta0 and leaves the plant alone: the same three problems.
    noise = st.own_bounds(_short("noise"), 3, seed=1, grid_dt=0.02, cache=cache)
    assert cache.hits == 3
    assert [b["iae"] for b in noise] == [b["iae"] for b in nominal]
    # A larger N solves only the new episodes; the old ones come back bit for bit.
    more = st.own_bounds(_short("nominal"), 4, seed=1, grid_dt=0.02, cache=cache)
    assert cache.misses == 4 and more[:3] == nominal
    # Another arm is another problem.
    mis = st.own_bounds(_short("mismatch"), 3, seed=1, grid_dt=0.02, cache=cache)
    assert cache.misses == 7 and mis[0]["iae"] != nominal[0]["iae"]


def test_a_pool_gives_what_one_process_gives(tmp_path):
    sc = _short("disturbance")
    one = st.own_bounds(sc, 3, seed=2, grid_dt=0.02, workers=1)
    try:
        two = st.own_bounds(sc, 3, seed=2, grid_dt=0.02, workers=2)
        # The workers are kept for the next call: the same processes answer it.
        again = st.own_bounds(_short("mismatch"), 2, seed=2, grid_dt=0.02, workers=2)
        assert all(b["status"] == "ok" for b in again)
    finally:
        solves.shutdown()
    for a, b in zip(one, two, strict=True):
        assert a["iae"] == b["iae"] and a["key"] == b["key"] and a["t_reach"] == b["t_reach"]


def test_an_unreadable_cache_entry_is_solved_again(tmp_path):
    cache = solves.Cache(tmp_path)
    cache.put("bound", "ab" * 32, {"iae": 1.0})
    assert cache.get("bound", "ab" * 32) == {"iae": 1.0}
    (tmp_path / "bound" / "ab" / ("ab" * 32 + ".json")).write_text("{torn")
    assert cache.get("bound", "ab" * 32) is None
    assert solves.Cache(None).get("bound", "ab" * 32) is None


_STOPPED = """
import signal, sys, time
from pathlib import Path
from arm_control.optimal import solves


def nap(path):
    Path(path).write_text("up")
    time.sleep(60)


def _term(signum, frame):
    raise KeyboardInterrupt  # SIGTERM as the command line turns it


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _term)
    folder = sys.argv[1]
    try:
        solves.run_tasks(nap, [(f"{folder}/{i}",) for i in range(3)], workers=2,
                         on_result=lambda i, r: None)
    except KeyboardInterrupt:
        sys.exit(130)
"""


def _pool_with_both_workers_in_a_task(tmp_path) -> tuple[subprocess.Popen, list[int]]:
    """The _STOPPED script running, both its workers inside a task: it and their PIDs."""
    script = tmp_path / "pool.py"
    script.write_text(_STOPPED)
    up = tmp_path / "up"
    up.mkdir()
    proc = subprocess.Popen([sys.executable, str(script), str(up)])
    deadline = time.monotonic() + 120
    while len(list(up.iterdir())) < 2:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    children = _children(proc.pid)
    assert len(children) >= 2
    return proc, children


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_pool_and_its_workers_within_two_seconds(sig, tmp_path):
    proc, children = _pool_with_both_workers_in_a_task(tmp_path)
    t0 = time.perf_counter()
    proc.send_signal(sig)
    assert proc.wait(timeout=10) == 130
    assert time.perf_counter() - t0 < 2.0
    time.sleep(0.2)
    assert not [p for p in children if _alive(p)]


def test_the_workers_of_a_parent_killed_outright_end_within_two_seconds(tmp_path):
    # SIGKILL (or SIGTERM to a script that handles none) runs no cleanup in the parent:
    # the workers see it gone and end themselves, instead of solving on for nobody.
    proc, children = _pool_with_both_workers_in_a_task(tmp_path)
    proc.kill()
    proc.wait(timeout=10)
    t0 = time.monotonic()
    while [p for p in children if _alive(p)] and time.monotonic() - t0 < 5.0:
        time.sleep(0.05)
    assert not [p for p in children if _alive(p)]
    assert time.monotonic() - t0 < 2.0


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is gone for our purpose; ps says Z.
    state = subprocess.run(["ps", "-o", "stat=", "-p", str(pid)], capture_output=True, text=True)
    return bool(state.stdout.strip()) and not state.stdout.strip().startswith("Z")


@pytest.mark.slow
def test_bounds_on_ray_are_those_of_the_pool(tmp_path):
    pytest.importorskip("ray")
    import ray

    from arm_control.experiments import distributed

    sc = _short("mismatch")
    here = st.own_bounds(sc, 2, seed=5, grid_dt=0.02, workers=2)
    distributed.connect("local", num_cpus=2)
    try:
        there = st.own_bounds(sc, 2, seed=5, grid_dt=0.02, ray=True)
    finally:
        ray.shutdown()
    assert [b["iae"] for b in there] == [b["iae"] for b in here]
    assert [b["key"] for b in there] == [b["key"] for b in here]


def test_a_killed_pool_has_ended_its_manager_thread_before_the_exit():
    # concurrent.futures writes to the manager thread's wake-up pipe at the interpreter's
    # exit, while that thread closes it once it sees its workers dead: on Python 3.11 the
    # race printed "OSError: [Errno 9] Bad file descriptor" under a command's one-line
    # error (`bound --grid-dt` on two links, in a CI run). kill() now waits for the thread.
    executor = solves._POOL.get(1)
    assert executor.submit(abs, -3).result() == 3
    manager = executor._executor_manager_thread  # type: ignore[attr-defined]
    assert manager is not None and manager.is_alive()
    solves.kill()
    assert not manager.is_alive()
    assert solves._POOL.executor is None


@pytest.mark.parametrize("build", ["limit", "mpc"])
def test_casadis_blas_is_on_one_thread_once_a_solver_is_built(build):
    """The solvers are built with casadi's OpenBLAS on one thread (`one_blas_thread`): on
    two threads the single hinge's limit took twice the CPU for the same optimum. Run in a
    fresh process, so that neither the variable nor an earlier build sets it first."""
    code = f"""
import ctypes, pathlib, casadi
lib = ctypes.CDLL(str(pathlib.Path(casadi.__file__).parent / "libcasadi-tp-openblas.so.0"))
lib.openblas_set_num_threads(2)
before = lib.openblas_get_num_threads()
if {build!r} == "limit":
    from arm_control.optimal import bound
    bound.solve(bound.BoundProblem(duration=0.1), max_iter=1)
else:
    from arm_control.control.gains import MPCGains
    from arm_control.optimal.mpc import MPC, arm_model
    from arm_control.plant.params import ArmParams
    from arm_control.signals.reference import ReferenceSpec
    MPC(arm_model(ArmParams()), ReferenceSpec(), MPCGains(horizon=0.2))
print(before, lib.openblas_get_num_threads())
"""
    if not sys.platform.startswith("linux"):
        pytest.skip("casadi's OpenBLAS is looked at by its Linux file name")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120, check=True)  # fmt: skip
    before, after = map(int, out.stdout.split())
    if before != 2:
        pytest.skip("this machine's OpenBLAS runs one thread whatever it is told")
    assert after == 1
