"""Benchmark the n-joint physical limit (arm_control.optimal.bound_n): solve time against n
and the horizon, each optimum replayed through MuJoCo.

Cases, all on a 10 ms zero-order-hold grid over the models' 1 ms Euler step, IPOPT to 1e-10:

- n = 1, models/arm.xml: r = sin t from theta0 = pi/20 at rest (the paper's), horizons
  1, 2, 5, 10 s;
- n = 2, models/two_link.xml: r = (sin 2t, 0.8 sin 3t) from (pi/20, 0) at rest, horizons
  0.5, 1, 2, 5, 10 s;
- n = 7, models/seven_link.xml: r_i = home_i + 0.2 sin(w_i t), w = 2 to 3 rad/s, from
  home + pi/20 on A2 and A4 at rest, horizons 0.1, 0.2, 0.5, 1 s (the solver's time limits
  this one: see the output).

Each case is solved with one shooting node per control interval and with one per physics
step (`nodes_per_interval` 1 and 10) where --full is given, else with the faster of the
two for its n as measured here (1 for n <= 2, 10 for n = 7); --full also solves the two
shortest horizons of each case with the NLP expanded into one SX graph (`expand`).
Each optimum's torques are replayed by `mj_step` and its IAE compared with the
optimum's. The peak torque the reference itself demands (inverse dynamics along r,
armature and damping included) is printed per joint beside umax (over the reference's
first 6 pi s). The machine is shared: the 1-minute load average is printed.
--compile never,always solves each problem interpreted and with its derivatives compiled
(`optimal.compiled`), the compiler's CPU time beside; --derivatives segments,casadi with
each segment's own derivatives and with casadi's (`bound_n.DERIVATIVES`).

    .venv/bin/python scripts/bench_bound_n.py [--full] [--quick] [--compile A,B] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import mujoco
import numpy as np

from arm_control.errors import ModelError
from arm_control.files import write_text
from arm_control.optimal import bound_n as bn
from arm_control.optimal import compiled
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

CONTROL_DT = 0.01
#: s, the span over which the reference's peak torque is taken: three periods of 2 pi s,
#: the common period of the two-link reference's sin 2t and sin 3t.
DEMAND_HORIZON = 6 * np.pi


@dataclass(frozen=True)
class Case:
    file: str
    reference: bn.JointSines
    q0: tuple[float, ...]
    horizons: tuple[float, ...]
    nodes: int


def cases(quick: bool) -> list[Case]:
    seven = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "seven_link.xml"))
    home = tuple(float(x) for x in seven.key("home").qpos)
    start7 = tuple(np.array(home) + np.array([0, np.pi / 20, 0, np.pi / 20, 0, 0, 0]))
    out = [
        Case("arm.xml", bn.JointSines((1.0,), (1.0,), (0.0,), (0.0,)), (np.pi / 20,),
             (1.0, 2.0, 5.0, 10.0), 1),
        Case("two_link.xml", bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0)),
             (np.pi / 20, 0.0), (0.5, 1.0, 2.0, 5.0, 10.0), 1),
        Case("seven_link.xml", bn.JointSines((0.2,) * 7, (2.0, 2.5, 3.0, 2.0, 3.0, 2.5, 3.0),
                                             (0.0,) * 7, home), start7, (0.1, 0.2, 0.5, 1.0), 10),
    ]  # fmt: skip
    if quick:
        out = [Case(c.file, c.reference, c.q0, c.horizons[:1], c.nodes) for c in out]
    return out


def peak_demand(model: mujoco.MjModel, ref: bn.JointSines, horizon: float) -> np.ndarray:
    """max |tau_i| over the reference's first `horizon` seconds: M(r) r'' + b(r, r') + D r'
    with the armature in M."""
    tree = rb.hinge_tree(model)
    q, v, a = (ca.SX.sym(s, tree.n) for s in "qva")
    tau = rb.inverse_dynamics(tree, q, v, a) + ca.DM(tree.armature) * a + ca.DM(tree.damping) * v
    t = np.arange(0.0, horizon, tree.timestep)
    r, rd, rdd = _derivatives(ref)(t)
    f = ca.Function("tau", [q, v, a], [tau]).map(len(t))
    return np.abs(np.asarray(f(r.T, rd.T, rdd.T))).max(axis=1)


def _derivatives(ref: bn.JointSines) -> Any:
    """The sines' (r, r', r'') at times t, each (len(t), n)."""
    amp, w, ph = (np.asarray(x)[None, :] for x in (ref.amplitude, ref.frequency, ref.phase))

    def at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = w * np.asarray(t)[:, None] + ph
        return ref(t), amp * w * np.cos(arg), -amp * w**2 * np.sin(arg)

    return at


def run(case: Case, horizon: float, nodes: int, expand: bool = False,
        start: str = "reference", solver: str = "ipopt", compile: str = "never",
        derivatives: str = "auto") -> dict:  # fmt: skip
    os.environ[compiled.MODE_ENV] = compile
    bn.DERIVATIVES = derivatives
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / case.file))
    guess = {}
    if start == "reference":  # what `bound_n.of_arms` starts from
        intervals = round(horizon / CONTROL_DT)
        u, x = bn.reference_start(model, _derivatives(case.reference), None, intervals,
                                  CONTROL_DT, nodes)  # fmt: skip
        guess = {"u_guess": u, "x_guess": x}
    cpu, children = time.process_time(), _children_cpu()
    res = bn.solve(model, case.reference, horizon=horizon, control_dt=CONTROL_DT, q0=case.q0,
                   nodes_per_interval=nodes, expand=expand, solver=solver, **guess)  # fmt: skip
    cpu, compile_cpu = time.process_time() - cpu, _children_cpu() - children
    try:
        replayed: float | None = float(
            bn.replay(model, case.reference, res.u, control_dt=CONTROL_DT, q0=case.q0).sum()
        )
        replay_error = None
    except ModelError as exc:  # e.g. the optimum drives a joint into its range
        replayed, replay_error = None, str(exc)
    return {
        "model": case.file, "n": len(case.q0), "horizon_s": horizon, "nodes_per_interval": nodes,
        "expand": expand, "start": start, "solver": solver, "compile": compile,
        "derivatives": bn.derivatives_of(len(case.q0)),
        "compiled": res.compiled, "compile_cpu_s": compile_cpu,
        "variables": res.sizes["variables"], "constraints": res.sizes["constraints"],
        "status": res.status, "iterations": res.iterations, "build_s": res.build_s,
        "solve_s": res.solve_s, "cpu_s": cpu, "iae": res.iae,
        "iae_per_joint": res.iae_per_joint.tolist(),
        "objective": res.objective, "replay_iae": replayed, "replay_failed": replay_error,
        "replay_rel_error": None if replayed is None else abs(replayed - res.iae) / res.iae,
        "saturated_fraction": float(np.mean(np.isclose(np.abs(res.u),
                                                       rb.hinge_tree(model).tau_max))),
    }  # fmt: skip


def _children_cpu() -> float:
    """CPU-s of this process's ended children (the compiling worker and its compiler)."""
    t = os.times()
    return t.children_user + t.children_system


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="both node layouts for every case")
    parser.add_argument("--quick", action="store_true", help="the shortest horizon only")
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--start", choices=("reference", "rollout", "both"), default="reference",
        help="the solver's start: the nodes on the reference (what the CLI does), the "
        "guessed torques rolled out, or both",
    )  # fmt: skip
    parser.add_argument(
        "--solvers",
        default="ipopt",
        metavar="A,B",
        help="the NLP solvers to run side by side on each problem: ipopt, fatrop",
    )
    parser.add_argument(
        "--compile",
        default="never",
        metavar="A,B",
        help="the limit's derivatives compiled or not, side by side on each problem: never, "
        "always, auto ($ARM_CONTROL_COMPILE; default never, the interpreted solve)",
    )
    parser.add_argument(
        "--derivatives",
        default="auto",
        metavar="A,B",
        help="how IPOPT's derivatives are formed, side by side on each problem: segments, "
        "casadi, auto (bound_n.DERIVATIVES; default auto)",
    )
    parser.add_argument(
        "--horizons",
        default=None,
        metavar="N:S,...",
        help="the horizon of each case by its number of joints, e.g. 1:10,2:10,7:0.5 "
        "(a case not named is skipped)",
    )
    args = parser.parse_args(argv)
    solvers = tuple(args.solvers.split(","))
    modes = tuple(args.compile.split(","))
    forms = tuple(args.derivatives.split(","))
    if not set(forms) <= {"segments", "casadi", "auto"}:
        parser.error(f"--derivatives takes segments, casadi and auto, got {args.derivatives!r}")
    if not set(modes) <= {"never", "always", "auto"}:
        parser.error(f"--compile takes never, always and auto, got {args.compile!r}")
    chosen = None
    if args.horizons:
        chosen = {int(k): float(v) for k, v in (x.split(":") for x in args.horizons.split(","))}
    rows, demand = [], {}
    for case in cases(args.quick):
        if chosen is not None:
            if len(case.q0) not in chosen:
                continue
            case = Case(case.file, case.reference, case.q0, (chosen[len(case.q0)],), case.nodes)
        model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / case.file))
        tree = rb.hinge_tree(model)
        peak = peak_demand(model, case.reference, DEMAND_HORIZON)
        demand[case.file] = {"peak_demand": peak.tolist(), "umax": tree.tau_max.tolist()}
        print(
            f"{case.file}: reference's peak torque per joint over {DEMAND_HORIZON:.1f} s "
            f"{np.round(peak, 2).tolist()} N m against umax {tree.tau_max.tolist()}"
        )
        layouts = (1, 10) if args.full else (case.nodes,)
        starts = ("reference", "rollout") if args.start == "both" else (args.start,)
        runs = [(h, c, False, st, so, m, d) for h in case.horizons for c in layouts
                for st in starts for so in solvers for d in forms for m in modes]  # fmt: skip
        if args.full:
            runs += [(h, case.nodes, True, starts[0], solvers[0], "never", forms[0])
                     for h in case.horizons[:2]]  # fmt: skip
        for horizon, nodes, expand, start, solver, mode, form in runs:
            r = run(case, horizon, nodes, expand, start, solver, mode, form)
            rows.append(r)
            replay = (f"replay rel. error {r['replay_rel_error']:.1e}" if r["replay_failed"] is None
                      else f"replay: {r['replay_failed']}")  # fmt: skip
            print(
                f"  {solver}: horizon {horizon:>5} s, nodes/interval {nodes:>2}, from the {start}"
                f"{', expanded' if expand else ''}, derivatives {r['derivatives']}"
                f"{', compiled' if r['compiled'] else ''}: {r['status']}, "
                f"{r['iterations']} it, build {r['build_s']:.2f} s "
                f"(compiling {r['compile_cpu_s']:.1f} CPU-s), "
                f"solve {r['solve_s']:.2f} s (CPU {r['cpu_s']:.2f} s), IAE {r['iae']:.17g}, "
                f"{replay}",
                flush=True,
            )
    load = os.getloadavg()[0]
    print(f"{os.cpu_count()} cores, load {load:.2f} at the end")
    if args.json:
        out = {"load_1min_at_end": load, "cores": os.cpu_count(), "control_dt": CONTROL_DT,
               "demand": demand, "rows": rows}  # fmt: skip
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
