"""`arm-control bench`: every speed figure of the project, measured in one run on one machine.

Each figure is the median of at least five repeats after a warm-up, so that the ratios hold
on a noisy machine. The results go in the README with the machine they ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from arm_control.closed_loop import core as loop
from arm_control.errors import OptionError
from arm_control.experiments import factory as controllers
from arm_control.plant.mujoco_arm import MujocoArm, make_plant
from arm_control.scenario import spec as scenario


def median_time(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> float:
    """The median wall time of `fn()`, s, over `repeats` calls after `warmup` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _raw_stepper(sc: scenario.Scenario, steps: int) -> Callable[[], None]:
    """A plain Python loop that sets ctrl and calls mj_step on the default model."""
    arm = MujocoArm(sc.model_path, umax=sc.plant.umax, timestep=sc.plant.timestep)
    m, d = arm.model, arm.data
    step = mujoco.mj_step
    ctrl = d.ctrl

    def run() -> None:
        mujoco.mj_resetData(m, d)
        for k in range(steps):
            ctrl[0] = 5.0 + 1e-4 * k
            step(m, d)

    return run


def loop_and_raw(
    sc: scenario.Scenario, repeats: int, controller: str = "afsmc"
) -> dict[str, float]:
    """The full `simulate` path (law + .rrd) against raw mj_step, timed in alternation.

    Each repeat times a raw mj_step loop of the same length right before the full path, so
    that their ratio holds even when the machine's speed drifts between repeats.

    Returns:
        mj_step_us, loop_us_per_step, loop_overhead_ratio (the median of the per-repeat
        ratios) and realtime_factor.
    """
    from arm_control.outputs import recording

    steps = int(round(sc.run.duration / sc.plant.timestep))
    raw = _raw_stepper(sc, steps)
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bench.rrd"

        def full() -> None:
            plant = make_plant(sc)
            law = controllers.build(controller, sc, plant)
            trace = loop.simulate(sc, law, plant=plant)
            recording.write_rrd(rrd, trace)

        raw()
        full()
        raws, fulls = [], []
        for _ in range(repeats):
            raws.append(median_time(raw, 1, warmup=0))
            fulls.append(median_time(full, 1, warmup=0))
    ratios = [f / r for f, r in zip(fulls, raws, strict=True)]
    wall = statistics.median(fulls)
    return {
        "mj_step_us": statistics.median(raws) / steps * 1e6,
        "loop_us_per_step": wall / steps * 1e6,
        "loop_overhead_ratio": statistics.median(ratios),
        "realtime_factor": sc.run.duration / wall,
    }


class TorchEstimator:
    """The identified network evaluated by torch at every call: what the loop avoids."""

    def __init__(self, network: Any):
        self.network = network

    def fg(self, theta: Any, omega: Any) -> tuple[Any, Any]:
        p = self.network.predict(theta, omega, 0.0)
        return float(p["f_hat"][0]), float(p["g_hat"][0])

    def phi(self, theta: Any, omega: Any, v: Any) -> Any:
        return float(self.network.predict(theta, omega, v)["phi_hat"][0])


def controller_step_us(sc: scenario.Scenario, repeats: int, calls: int = 2000) -> dict[str, float]:
    """One call of the afsmc law: the float path the loop runs, numpy with B = 1, and torch."""
    from arm_control.control.laws import AFSMC
    from arm_control.identification import weights

    plant = make_plant(sc)
    net = weights.load(controllers.SHIPPED_WEIGHTS, sc)
    rng = np.random.default_rng(0)
    th, om = rng.uniform(-1, 1, calls), rng.uniform(-2, 2, calls)
    acc, xd = rng.uniform(-5, 5, calls), rng.uniform(-1, 1, calls)
    out = {}
    for key, est, scalar, n in (
        ("controller_step_us", net.estimator(), True, calls),
        ("controller_step_us_numpy_b1", net.estimator(), False, calls),
        ("controller_step_us_torch", TorchEstimator(net), True, calls // 10),
    ):
        law = AFSMC(sc.controller.afsmc, est)
        args: list[Any]
        if scalar:
            args = [
                (float(th[k]), float(om[k]), float(acc[k]), float(xd[k]), 0.5, -0.2)
                for k in range(n)
            ]
        else:
            args = [
                tuple(np.array([x]) for x in (th[k], om[k], acc[k], xd[k], 0.5, -0.2))
                for k in range(n)
            ]

        def run(law: AFSMC = law, args: list[Any] = args, scalar: bool = scalar) -> None:
            law.reset(1, sc.run.control_dt, scalar=scalar)
            step = law.step
            for a in args:
                step(*a)

        out[key] = median_time(run, repeats) / n * 1e6
    del plant
    return out


def measure(repeats: int = 5, *, sweep_arms: int = 256, quick: bool = False) -> dict[str, Any]:
    """Every figure of the benchmark, in one dict."""
    if repeats < 5 and not quick:
        raise OptionError(f"--repeats must be >= 5 for a benchmark, got {repeats}")
    sc = scenario.load()
    if quick:
        sc = sc.replace(run={"duration": 1.0})
    r: dict[str, Any] = {"machine": machine(), "repeats": repeats}
    r.update(loop_and_raw(sc, repeats))
    r.update(controller_step_us(sc, repeats))
    r.update(de_generation(sc, repeats))
    r["sweep_us_per_arm_step"] = sweep_us(sc, repeats, sweep_arms, quick)
    return r


def de_generation(sc: scenario.Scenario, repeats: int) -> dict[str, float]:
    """One generation of our DE and of scipy's on the default identification objective."""
    from arm_control.identification import fit as identify

    t = identify.time_generation(sc, repeats=repeats)
    return {
        "de_generation_ms": t["ours_ms"],
        "scipy_de_generation_ms": t["scipy_ms"],
        "de_speedup_vs_scipy": t["scipy_ms"] / t["ours_ms"],
    }


def sweep_us(sc: scenario.Scenario, repeats: int, arms: int, quick: bool) -> float:
    """us per arm-step of the batched afsmc sweep over `arms` arms."""
    from arm_control.closed_loop import batched

    duration = 0.5 if quick else 2.0
    times = [batched.time_sweep(arms, "afsmc", duration=duration, seed=k) for k in range(repeats)]
    return statistics.median(times)


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


ROWS = (
    ("mj_step_us", "raw mj_step from Python (us)", "", None),
    ("loop_us_per_step", "simulate, afsmc + recording (us a step)", "", None),
    ("loop_overhead_ratio", "loop / mj_step", "<= 5 (target 3)", lambda v: v <= 5),
    ("realtime_factor", "real-time factor of simulate", ">= 50", lambda v: v >= 50),
    ("controller_step_us", "afsmc law, float path (us a call)", "<= 20", lambda v: v <= 20),
    ("controller_step_us_numpy_b1", "afsmc law, numpy B = 1 (us a call)", "", None),
    ("controller_step_us_torch", "afsmc law, torch forward (us a call)", "", None),
    ("de_generation_ms", "one DE generation, ours (ms)", "", None),
    ("scipy_de_generation_ms", "one DE generation, scipy (ms)", "", None),
    ("de_speedup_vs_scipy", "scipy / ours", ">= 1", lambda v: v >= 1),
    (
        "sweep_us_per_arm_step",
        "sweep, 256 arms, afsmc (us an arm-step)",
        "<= 10",
        lambda v: v <= 10,
    ),
)


def markdown(r: dict[str, Any]) -> str:
    lines = ["| figure | value | floor | met |", "|---|---|---|---|"]
    for key, label, floor, ok in ROWS:
        v = r[key]
        met = "" if ok is None else ("yes" if ok(v) else "**no**")
        lines.append(f"| {label} (`{key}`) | {v:.4g} | {floor} | {met} |")
    m = r["machine"]
    lines.append("")
    lines.append(
        f"Measured on {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
        f"MuJoCo {m['mujoco']}, median of {r['repeats']} repeats."
    )
    return "\n".join(lines)


def configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument("--repeats", type=int, default=5, metavar="N", help="repeats per figure (>= 5)")
    p.add_argument("--quick", action="store_true", help="short runs, for a smoke test only")


def main(args: argparse.Namespace) -> int:
    r = measure(args.repeats, quick=args.quick)
    print(markdown(r))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
