"""Benchmark the forms of the rigid-body dynamics (`rigid_body.ALGORITHMS`): composite
rigid bodies plus an L D L^T solve ("crba") against the articulated-body algorithm in world
coordinates ("aba") and in each hinge's frame ("aba_local"), on the expressions' sizes and
on the limit's solve (`bound_n.DYNAMICS` set to each form in turn).

Sizes, for n = 2 (models/two_link.xml), 3 (the random arm of tests/random_arms.py seed 9)
and 7 (models/seven_link.xml):

- step: the SX instruction count of one Euler step (q, v, tau) -> (q', v');
- step_hessian: that of the Hessian of |(q', v')|^2 over (q, v, tau);
- interval_hessian: that of the Hessian of the Lagrangian lambda . (x_next, e) of one
  shooting segment as the limit shoots it (`bound_n.interval_function`: ten Euler steps
  for n <= 3, one for n = 7, as scripts/bench_bound_n.py lays them out), over (x, u),
  which is what IPOPT evaluates; with its evaluation time (the least of 7 runs of the
  Function mapped over 100 points, per point, the forms taken in turn).

Solves (`bound_n.solve` through scripts/bench_bound_n.py's cases, from the reference, IPOPT
to 1e-10): seven links over 0.1 and 0.2 s (ten shooting nodes per interval) and two links
over 1 s (one); each problem solved by every form in turn, --repeat times, interleaved in
this one process, so that the shared machine's load falls on each alike. The 1-minute load
average (`uptime`'s) is recorded before and after each figure.

    .venv/bin/python scripts/bench_dynamics.py [--repeat 2] [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import bench_bound_n as bench
import casadi as ca
import mujoco
import numpy as np

from arm_control.files import write_text
from arm_control.optimal import bound_n as bn
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from random_arms import random_arm_xml  # noqa: E402

#: (label, the model, physics steps per shooting segment)
SIZE_CASES = (("two_link.xml", 10), ("random-9", 10), ("seven_link.xml", 1))
#: (model, horizon s, shooting nodes per interval) of the solves.
SOLVE_CASES = (("seven_link.xml", 0.1, 10), ("seven_link.xml", 0.2, 10), ("two_link.xml", 1.0, 1))


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _model(label: str) -> mujoco.MjModel:
    if label.startswith("random-"):
        return mujoco.MjModel.from_xml_string(random_arm_xml(int(label.split("-")[1])))
    return mujoco.MjModel.from_xml_path(str(MODELS_DIR / label))


@contextlib.contextmanager
def dynamics(algorithm: str) -> Iterator[None]:
    """The limit's dynamics (`bound_n.DYNAMICS`, read by `bound_n.interval_function` and
    the limit's cache key) in the given form while the block runs."""
    original = bn.DYNAMICS
    bn.DYNAMICS = algorithm
    try:
        yield
    finally:
        bn.DYNAMICS = original


def _eval_us(functions: list[ca.Function], repeat: int, points: int = 100) -> list[float]:
    """Each Function mapped over the same `points` random inputs, the Functions taken in
    turn `repeat` times (so that the load falls on each alike): the least time per point
    of each, us."""
    rng = np.random.default_rng(0)
    f0 = functions[0]
    args = [rng.normal(size=(f0.size1_in(i), points)) for i in range(f0.n_in())]
    batched = [f.map(points) for f in functions]
    best = [float("inf")] * len(functions)
    for _ in range(repeat):
        for k, g in enumerate(batched):
            t0 = time.perf_counter()
            g(*args)
            best[k] = min(best[k], (time.perf_counter() - t0) / points)
    return [b * 1e6 for b in best]


def sizes(label: str, steps: int, repeat: int) -> list[dict[str, Any]]:
    """The expression sizes of one model in each form (see the module docstring), the
    Lagrangian Hessians' evaluations interleaved."""
    tree = rb.hinge_tree(_model(label))
    n = tree.n
    rows, hessians = [], []
    for algorithm in rb.ALGORITHMS:
        load0, t0 = _load(), time.process_time()
        q, v, tau = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("tau", n)
        qn, vn = rb.euler_step(tree, q, v, tau, algorithm=algorithm)
        step = ca.Function("step", [q, v, tau], [qn, vn])
        z = ca.vertcat(q, v, tau)
        step_h = ca.Function("h", [q, v, tau], [ca.hessian(ca.sumsqr(ca.vertcat(qn, vn)), z)[0]])
        f = bn.interval_function(tree, steps, algorithm=algorithm)
        x, u, p = (ca.SX.sym(s, f.size1_in(i)) for i, s in enumerate("xup"))
        xn, e = f(x, u, p)
        lam = ca.SX.sym("lam", xn.numel() + e.numel())
        lagrangian = ca.dot(lam, ca.vertcat(xn, e))
        hess = ca.Function("hl", [x, u, p, lam], [ca.hessian(lagrangian, ca.vertcat(x, u))[0]])
        hessians.append(hess)
        rows.append({
            "model": label, "n": n, "algorithm": algorithm, "steps_per_segment": steps,
            "step": step.n_instructions(), "step_hessian": step_h.n_instructions(),
            "interval_hessian": hess.n_instructions(),
            "build_cpu_s": time.process_time() - t0, "load_before": load0,
        })  # fmt: skip
    load0 = _load()
    for row, us in zip(rows, _eval_us(hessians, repeat), strict=True):
        row |= {"interval_hessian_eval_us": us, "eval_load_before": load0, "load_after": _load()}
    return rows


def _case(file: str, horizon: float, nodes: int) -> bench.Case:
    found = next(c for c in bench.cases(False) if c.file == file)
    return bench.Case(found.file, found.reference, found.q0, (horizon,), nodes)


def solve(file: str, horizon: float, nodes: int, algorithm: str) -> dict[str, Any]:
    """One limit solved with the dynamics in one form (scripts/bench_bound_n.py's `run`)."""
    load0 = _load()
    with dynamics(algorithm):
        row = bench.run(_case(file, horizon, nodes), horizon, nodes)
    return {"algorithm": algorithm, "load_before": load0, "load_after": _load(), **row}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="rounds of each solve")
    parser.add_argument("--quick", action="store_true", help="sizes and the two-link solve")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    size_rows = []
    for label, steps in SIZE_CASES:
        for r in sizes(label, steps, repeat=7):
            size_rows.append(r)
            print(f"{label} (n = {r['n']}) {r['algorithm']}: step {r['step']}, step Hessian "
                  f"{r['step_hessian']}, segment Lagrangian Hessian {r['interval_hessian']} "
                  f"({r['interval_hessian_eval_us']:.1f} us), load {r['load_after']}",
                  flush=True)  # fmt: skip
    solve_cases = SOLVE_CASES[-1:] if args.quick else SOLVE_CASES
    solve_rows = []
    for file, horizon, nodes in solve_cases:
        for round_ in range(args.repeat):
            for algorithm in rb.ALGORITHMS:
                r = solve(file, horizon, nodes, algorithm) | {"round": round_}
                solve_rows.append(r)
                print(f"{file} over {horizon} s, {algorithm}: {r['status']}, "
                      f"{r['iterations']} it, build {r['build_s']:.2f} s, CPU {r['cpu_s']:.2f} s, "
                      f"IAE {r['iae']:.10g}, load {r['load_before']} -> {r['load_after']}",
                      flush=True)  # fmt: skip
    if args.json:
        out = {"cores": os.cpu_count(), "control_dt": bench.CONTROL_DT, "sizes": size_rows,
               "solves": solve_rows}  # fmt: skip
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
