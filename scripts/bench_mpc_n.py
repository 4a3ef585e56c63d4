"""Benchmark the MPC on n joints against each run's own physical limit: its IAE over the
limit's, its solve time per tick, on the identified network and on the arm's true rigid body.

For each shipped n-hinge scenario (two_link.toml over `--duration` s; seven_link.toml over
`--seven` s, the solver's time limiting it), with the scenario's own [controller.mpc]:

- the limit of that run (`bound_n.of_scenario`: its start, reference and arm);
- the MPC on the identified network (`network_model`, what `--controller mpc` runs);
- the MPC on the arm's true rigid body (`RigidModel`): the same horizon, grid and
  substeps, so what it loses against the limit is the MPC's design, and what the network's
  MPC loses beyond it is the network's.

Per run: IAE, IAE / limit, and per solve (one every [controller.mpc] rate) the wall and CPU
time (median, 90th percentile, worst) and IPOPT's iterations. The machine is shared: CPU
times are the process's, and the 1-minute load average is printed.

With `--solvers`, instead: the MPC on the network with each of its solvers (`[controller.mpc]
solver`, `MPC_SOLVERS`: IPOPT's two Hessians and the Gauss-Newton SQP at its default
`optimal.mpc.SQP_STEPS`) on the same run, two_link over `--duration` s and
seven_link over `--seven` s: IAE, and CPU and wall ms per solve (median, 95th percentile),
with the 1-minute load average before and after each run; written into the JSON's
"solvers" (the file's other rows kept).

    .venv/bin/python scripts/bench_mpc_n.py [--duration S] [--seven S] [--json FILE]
    .venv/bin/python scripts/bench_mpc_n.py --solvers [--duration S] [--seven S] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from typing import Any

import numpy as np

from arm_control import api
from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.metrics import of_trace, of_trace_per_joint
from arm_control.control.gains import MPC_SOLVERS
from arm_control.experiments import factory
from arm_control.files import write_text
from arm_control.optimal import bound_n as bn
from arm_control.optimal.mpc import MPC, RigidModel
from arm_control.resources import SCENARIOS_DIR
from arm_control.scenario.arm import make_plant


def _solves(law: MPC) -> dict[str, Any]:
    wall, cpu = np.array(law.solve_times), np.array(law.solve_cpu_times)
    it = np.array(law.iterations)
    return {
        "solves": len(wall),
        "failures": law.failures,
        "wall_s_median": float(np.median(wall)),
        "wall_s_p90": float(np.percentile(wall, 90)),
        "wall_s_max": float(wall.max()),
        "cpu_s_median": float(np.median(cpu)),
        "cpu_s_p90": float(np.percentile(cpu, 90)),
        "cpu_s_max": float(cpu.max()),
        "iterations_mean": float(it.mean()),
        "iterations_max": int(it.max()),
    }


def run(name: str, duration: float) -> dict[str, Any]:
    sc = api.load_scenario(str(SCENARIOS_DIR / f"{name}.toml"), duration=duration)
    limit = bn.of_scenario(sc)
    out: dict[str, Any] = {
        "scenario": name,
        "n": sc.arm.n_joints,
        "duration_s": duration,
        "mpc_gains": {k: getattr(sc.controller.mpc, k) for k in ("horizon", "rate", "substeps")},
        "limit": {
            "status": limit.result.status,
            "iae": limit.result.iae,
            "iae_per_joint": limit.result.iae_per_joint.tolist(),
            "iterations": limit.result.iterations,
            "solve_s": limit.result.solve_s,
        },
    }
    print(f"{name} over {duration} s: limit {limit.result.iae:.5g} rad s "
          f"({limit.result.iterations} it, {limit.result.solve_s:.1f} s)", flush=True)  # fmt: skip
    models = factory.Models.load(sc, ["mpc"])
    laws = {
        "network": factory.build("mpc", sc, models),
        "rigid body": MPC(
            RigidModel(make_plant(sc).model), sc.reference, sc.controller.mpc, sc.controller.smc
        ),  # fmt: skip
    }
    for label, law in laws.items():
        assert isinstance(law, MPC)
        tr = simulate(sc, law)
        iae = of_trace(tr)["iae"]
        assert iae is not None
        row = {
            "status": tr.status,
            "iae": iae,
            "iae_per_joint": [j["iae"] for j in of_trace_per_joint(tr)],
            "iae_over_limit": iae / limit.result.iae,
            **_solves(law),
        }
        out[label] = row
        print(
            f"  mpc on the {label}: IAE {iae:.5g} = {row['iae_over_limit']:.4f} x the limit; "
            f"per solve CPU {row['cpu_s_median'] * 1e3:.1f} ms median, "
            f"{row['cpu_s_p90'] * 1e3:.1f} ms p90, {row['cpu_s_max'] * 1e3:.0f} ms worst "
            f"(wall {row['wall_s_median'] * 1e3:.1f} ms median); "
            f"{row['iterations_mean']:.1f} iterations, {row['failures']} failed",
            flush=True,
        )
    return out


def solvers(name: str, duration: float) -> list[dict[str, Any]]:
    """The network's MPC on `name` over `duration` s with each of MPC_SOLVERS."""
    out = []
    for solver in MPC_SOLVERS:
        sc = api.load_scenario(str(SCENARIOS_DIR / f"{name}.toml"), duration=duration)
        mpc = dataclasses.replace(sc.controller.mpc, solver=solver)
        sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, mpc=mpc))
        law = factory.build("mpc", sc, factory.Models.load(sc, ["mpc"]))
        assert isinstance(law, MPC)
        load_before = os.getloadavg()[0]
        tr = simulate(sc, law)
        iae = of_trace(tr)["iae"]
        cpu, wall = np.array(law.solve_cpu_times) * 1e3, np.array(law.solve_times) * 1e3
        row = {
            "scenario": name,
            "n": sc.arm.n_joints,
            "duration_s": duration,
            "solver": solver,
            "sqp_steps": law.sqp_steps if solver == "sqp" else None,
            "status": tr.status,
            "iae": iae,
            "solves": law.solves,
            "failures": law.failures,
            "cpu_ms_median": float(np.median(cpu)),
            "cpu_ms_p95": float(np.percentile(cpu, 95)),
            "wall_ms_median": float(np.median(wall)),
            "wall_ms_p95": float(np.percentile(wall, 95)),
            "iterations_mean": float(np.mean(law.iterations)),
            "load_1min_before": load_before,
            "load_1min_after": os.getloadavg()[0],
        }
        out.append(row)
        print(
            f"{name} (n = {row['n']}) over {duration} s, {solver}: {tr.status}, IAE {iae:.6g}; "
            f"CPU per solve {row['cpu_ms_median']:.1f} ms median, {row['cpu_ms_p95']:.1f} p95 "
            f"(wall {row['wall_ms_median']:.1f}, {row['wall_ms_p95']:.1f}); "
            f"{row['iterations_mean']:.1f} iterations, {law.failures} of {law.solves} failed; "
            f"load {load_before:.2f} -> {row['load_1min_after']:.2f}",
            flush=True,
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="two_link's run, s")
    parser.add_argument("--seven", type=float, default=0.5, help="seven_link's run, s (0: skip)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--solvers", action="store_true", help="compare the MPC's solvers")
    args = parser.parse_args(argv)
    if args.solvers:
        table = solvers("two_link", args.duration)
        if args.seven > 0:
            table += solvers("seven_link", args.seven)
        if args.json:
            try:
                with open(args.json) as fh:
                    kept = json.load(fh)
            except FileNotFoundError:
                kept = {}
            write_text(args.json, json.dumps(kept | {"solvers": table}, indent=2) + "\n")
        return 0
    rows = [run("two_link", args.duration)]
    if args.seven > 0:
        rows.append(run("seven_link", args.seven))
    load = os.getloadavg()[0]
    print(f"{os.cpu_count()} cores, load {load:.2f} at the end")
    if args.json:
        out = {"load_1min_at_end": load, "cores": os.cpu_count(), "rows": rows}
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
