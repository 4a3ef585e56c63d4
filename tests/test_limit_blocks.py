"""docs/limit.md's measured blocks: the limit's cost per iteration against n and the two forms
of the dynamics (CRBA plus solve, ABA), each the rendering of its bench's JSON."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import mujoco
import pytest
import script_module

from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

ROOT = Path(__file__).resolve().parent.parent


def _update_readme():
    return script_module.load("update_readme")


UPD = _update_readme()


@pytest.mark.parametrize(
    ("markers", "path", "render"),
    [
        (UPD.ITERATIONS, UPD.ITERATIONS_RESULTS, UPD.render_iterations),
        (UPD.DYNAMICS, UPD.DYNAMICS_RESULTS, UPD.render_dynamics),
        (UPD.COMPILED, UPD.COMPILED_RESULTS, UPD.render_compiled),
    ],
    ids=["iterations", "dynamics", "compiled"],
)
def test_the_limit_page_blocks_are_the_rendering_of_their_json(markers, path, render):
    page = UPD.holder(markers)
    assert page == ROOT / "docs" / "limit.md"
    assert UPD.block_of(page.read_text(), markers) == render(json.loads(path.read_text())), (
        f"the {markers[0]} block is stale: run scripts/update_readme.py --from-json"
    )


def _row(n, horizon, cpu, iterations, **extra):
    return {"n": n, "horizon_s": horizon, "nodes_per_interval": 1, "variables": 10,
            "iterations": iterations, "cpu_s": cpu, "start": "reference", "expand": False,
            **extra}  # fmt: skip


def test_the_cost_per_iteration_is_cpu_over_iterations_and_intervals():
    bench = {
        "control_dt": 0.01,
        "load_1min_at_end": 3.0,
        "rows": [
            _row(1, 1.0, 2.0, 40),  # 50 ms an iteration, 0.5 ms per interval
            _row(2, 1.0, 4.0, 40),  # twice n = 1's per interval: n^1.0
            _row(2, 1.0, 99.0, 40, expand=True),  # not the default path: left out
            _row(2, 1.0, 99.0, 40, solver="fatrop"),  # another solver: left out
        ],
    }
    text = UPD.render_iterations(bench)
    assert "| 1 | 1 | 100 | 1 | 10 | 40 | 2.00 | 50.0 | 0.500 |" in text
    assert "| 2 | 1 | 100 | 1 | 10 | 40 | 4.00 | 100.0 | 1.000 |" in text
    assert "99.00" not in text
    assert "n = 1 to 2: n^1.0" in text


def _solve(algorithm, iae, cpu):
    return {"model": "two_link.xml", "horizon_s": 1.0, "algorithm": algorithm, "round": 0,
            "build_s": 0.1, "cpu_s": cpu, "iterations": 30, "iae": iae, "load_before": 1.0,
            "load_after": 1.0}  # fmt: skip


def _size(algorithm, k):
    return {"model": "two_link.xml", "n": 2, "algorithm": algorithm, "step": k,
            "step_hessian": 10 * k, "interval_hessian": 100 * k,
            "interval_hessian_eval_us": float(k), "load_before": 1.0,
            "load_after": 1.0}  # fmt: skip


def test_the_dynamics_verdict_names_the_ratio_and_another_optimum():
    sizes = [_size("crba", 100), _size("aba", 150)]
    solves = [_solve("crba", 0.3, 2.0), _solve("aba", 0.3 + 1e-9, 3.0)]
    same = UPD.render_dynamics({"sizes": sizes, "solves": solves})
    assert "| two_link.xml | 2 | 100 / 150 | 1,000 / 1,500 | 10,000 / 15,000 |" in same
    assert "ABA's least CPU-s 1.50 times CRBA's, the same optimum to 1e-6" in same
    solves = [_solve("crba", 0.3, 2.0), _solve("aba", 0.31, 1.0)]
    other = UPD.render_dynamics({"sizes": sizes, "solves": solves})
    assert "ABA's least CPU-s 0.50 times CRBA's, ANOTHER optimum" in other
    # A third form gets its own column and verdict.
    sizes.append(_size("aba_local", 50))
    solves.append(_solve("aba_local", 0.3, 0.5))
    three = UPD.render_dynamics({"sizes": sizes, "solves": solves})
    assert "| two_link.xml | 2 | 100 / 150 / 50 | 1,000 / 1,500 / 500 |" in three
    assert "ABA local's least CPU-s 0.25 times CRBA's, the same optimum to 1e-6" in three


def test_the_committed_dynamics_bench_is_what_the_code_gives_and_keeps_its_optimum():
    bench = json.loads(UPD.DYNAMICS_RESULTS.read_text())
    # The sizes are deterministic: the two-link arm's are today's.
    tree = rb.hinge_tree(mujoco.MjModel.from_xml_path(str(MODELS_DIR / "two_link.xml")))
    for row in (r for r in bench["sizes"] if r["model"] == "two_link.xml"):
        step = rb.step_function(tree, algorithm=row["algorithm"])
        assert step.n_instructions() == row["step"], row["algorithm"]
        q, v, tau = (ca.SX.sym(s, tree.n) for s in ("q", "v", "tau"))
        qn, vn = rb.euler_step(tree, q, v, tau, algorithm=row["algorithm"])
        h = ca.hessian(ca.sumsqr(ca.vertcat(qn, vn)), ca.vertcat(q, v, tau))[0]
        assert ca.Function("h", [q, v, tau], [h]).n_instructions() == row["step_hessian"]
    # Every solve converged, and both forms reached the same optimum (1e-6 relative).
    problems: dict[tuple[str, float], list[dict]] = {}
    for r in bench["solves"]:
        assert r["status"] == "Solve_Succeeded", r
        problems.setdefault((r["model"], r["horizon_s"]), []).append(r)
    assert {a for rows in problems.values() for a in (r["algorithm"] for r in rows)} == set(
        rb.ALGORITHMS
    )
    for rows in problems.values():
        iae = [r["iae"] for r in rows]
        assert max(iae) - min(iae) <= 1e-6 * min(iae)


def _compiled_row(compiled, cpu, compile_cpu, iae, derivatives="segments"):
    return {"model": "two_link.xml", "n": 2, "horizon_s": 10.0, "compile": "always" if compiled
            else "never", "compiled": compiled, "iterations": 44, "cpu_s": cpu,
            "compile_cpu_s": compile_cpu, "iae": iae, "derivatives": derivatives,
            "objective": 0.31}  # fmt: skip


def test_the_compiled_table_adds_the_compilers_cpu_and_says_whether_the_bits_agree():
    rows = [_compiled_row(True, 2.0, 4.0, 0.3), _compiled_row(False, 6.0, 0.0, 0.3),
            _compiled_row(False, 8.0, 0.0, 0.3 * (1 + 1e-12), "casadi"),
            _compiled_row(True, 4.0, 6.0, 0.3 * (1 + 3e-12), "casadi")]  # fmt: skip
    text = UPD.render_compiled({"rows": rows})
    assert "| segments | compiled | 44 | 2.0 | 4.0 | 6.0 | 0.3 | 0.31 |" in text
    assert "| casadi | interpreted | 44 | 8.0 | 0.0 | 8.0 |" in text
    assert "segments compiled 0.75 times the CPU (with the compiling), the same bits" in text
    assert "segments interpreted 0.75 times the CPU" in text
    assert "casadi compiled 1.25 times the CPU (with the compiling), IAE +2.0e-12" in text
    assert "no rows" in UPD.render_compiled({})
