"""The MPC's other solvers (`[controller.mpc] solver`): IPOPT with the cost's Hessian alone
("gauss_newton") reaches the exact Hessian's IAE; the Gauss-Newton SQP ("sqp") takes at most
its budget of steps from each warm start and comes within 2 % of it. Both are
deterministic and stop on a signal, and a bad name is refused in one line."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time

import numpy as np
import pytest
from arms import random_arm, random_scenario
from numpy.testing import assert_array_equal

from arm_control import api
from arm_control.closed_loop.core import simulate
from arm_control.closed_loop.metrics import of_trace
from arm_control.control import ops
from arm_control.control.gains import MPCGains
from arm_control.errors import ScenarioError
from arm_control.identification.network import untrained_estimator
from arm_control.optimal.mpc import MPC, network_model

SHORT = MPCGains(horizon=0.2, rate=0.02, substeps=2)


@pytest.fixture(scope="module")
def random_three(tmp_path_factory):
    """A random 3-link arm (3D chain) and an untrained network of its state."""
    arm = random_arm(12, n=3, layout="chain3d")
    folder = tmp_path_factory.mktemp("arm")
    sc = api.load_scenario(str(random_scenario(arm, folder, duration=0.2)))
    return arm, sc, untrained_estimator(sc, seed=3)


def _run(random_three, solver: str):
    arm, sc, est = random_three
    law = MPC(network_model(est, arm.umax), sc.reference, dataclasses.replace(SHORT, solver=solver))
    return law, simulate(sc, law)


def test_gauss_newton_reaches_the_exact_hessians_iae_deterministically(random_three):
    exact, tr_exact = _run(random_three, "ipopt")
    gn, tr_gn = _run(random_three, "gauss_newton")
    assert gn.solver == "gauss_newton" and exact.solver == "ipopt"
    assert tr_gn.status == tr_exact.status == "ok"
    assert gn.failures == exact.failures == 0
    # The same problem to IPOPT's tolerance: the IAE within 0.1 % of the exact Hessian's.
    iae_gn, iae_exact = of_trace(tr_gn)["iae"], of_trace(tr_exact)["iae"]
    assert abs(iae_gn - iae_exact) <= 1e-3 * iae_exact, (iae_gn, iae_exact)
    assert np.all(np.abs(tr_gn.v) <= np.asarray(gn.u_max) + 1e-12)
    # Deterministic: a second run gives the same commands to the bit.
    _, again = _run(random_three, "gauss_newton")
    assert_array_equal(again.v, tr_gn.v)


def _sqp(random_three, steps: int):
    arm, sc, est = random_three
    gains = dataclasses.replace(SHORT, solver="sqp")
    law = MPC(network_model(est, arm.umax), sc.reference, gains, sqp_steps=steps)
    return law, simulate(sc, law)


@pytest.mark.parametrize("steps", [1, 2])
def test_the_sqp_takes_at_most_its_budget_of_steps_from_a_warm_start(random_three, steps):
    """The real-time iteration: each warm-started solve takes at most `sqp_steps` SQP
    steps and applies the last (not a failure); the first, cold, solve runs on. Every
    command within its bound, and a second run gives the same commands to the bit."""
    sqp, tr = _sqp(random_three, steps)
    assert tr.status == "ok" and sqp.failures == 0 and sqp.solves == 10
    assert max(sqp.iterations[1:]) == steps < sqp.iterations[0]
    assert np.all(np.abs(tr.v) <= np.asarray(sqp.u_max) + 1e-12)
    _, again = _sqp(random_three, steps)
    assert_array_equal(again.v, tr.v)


def test_the_sqp_left_to_converge_reaches_ipopts_iae(random_three):
    """With a budget no solve reaches, every SQP solve converges, and the run is IPOPT's:
    the same problem, so the IAE within 0.1 % of the exact Hessian's (measured 1.5e-4)."""
    sqp, tr_sqp = _sqp(random_three, 50)
    _, tr_exact = _run(random_three, "ipopt")
    assert sqp.failures == 0 and max(sqp.iterations) < 50
    iae_sqp, iae_exact = of_trace(tr_sqp)["iae"], of_trace(tr_exact)["iae"]
    assert abs(iae_sqp - iae_exact) <= 1e-3 * iae_exact, (iae_sqp, iae_exact)


@pytest.mark.parametrize("solver", ["gauss_newton", "sqp"])
def test_a_signal_stops_a_solve_of_each_other_solver_within_2_s(random_three, solver):
    arm, sc, est = random_three
    # A long horizon, cold every time: each solve takes many iterations, so that the
    # signal lands inside the solver, which must stop at its next iteration.
    gains = MPCGains(horizon=1.0, rate=0.02, substeps=4, warm_start=False, solver=solver)
    law = MPC(network_model(est, arm.umax), sc.reference, gains)
    law.reset((1, 3), 0.02, ops.ARRAY)
    q = np.full(3, 0.5)
    sent: list[float] = []

    def send() -> None:
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(0.3, send)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            for k in range(1000):
                law.solve(0.02 * k, q, np.zeros(3))
    finally:
        timer.cancel()
    assert sent and time.monotonic() - sent[0] < 2.0


def test_a_signal_inside_the_nlps_build_is_acted_on_once_it_returned(random_three, monkeypatch):
    """A Ctrl-C while casadi builds the MPC's solver is acted on once the build returned,
    never inside it: casadi polls Python's signals inside nlpsol, where the KeyboardInterrupt
    either escaped from the middle of the build (here, on the old code) or was swallowed, and
    the law was built as if no signal had come (a Ctrl-C in afsmc_plan's start was lost so,
    1 time in 30)."""
    import casadi as ca

    arm, sc, est = random_three
    real = ca.nlpsol
    landed: list[bool] = []

    def nlpsol_with_a_signal_inside(*args, **kwargs):
        # The signal comes from another thread while the build runs in C++.
        timer = threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        try:
            out = real(*args, **kwargs)
        finally:
            timer.join()
        landed.append(True)  # the build returned: the signal struck inside it
        return out

    monkeypatch.setattr(ca, "nlpsol", nlpsol_with_a_signal_inside)
    # A long horizon over MX: the build takes well over the 20 ms before the signal.
    gains = MPCGains(horizon=3.0, rate=0.01, substeps=4)
    with pytest.raises(KeyboardInterrupt):
        MPC(network_model(est, arm.umax), sc.reference, gains, symbolic="MX")
    assert landed == [True]


def test_an_unknown_solver_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[controller.mpc]\nsolver = "rti"\n')
    names = r"\[controller.mpc\].*solver.*ipopt, gauss_newton, sqp"
    with pytest.raises(ScenarioError, match=names):
        api.load_scenario(str(path))
