"""The n-joint physical limit: solved, within the torque limits, and replayed through MuJoCo."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import mujoco
import numpy as np
import pytest
from random_arms import random_arm_xml

from arm_control.errors import ModelError, OptionError
from arm_control.optimal import bound_n as bn
from arm_control.optimal import solves
from arm_control.plant import rigid_body as rb
from arm_control.resources import MODELS_DIR

TWO_LINK = MODELS_DIR / "two_link.xml"
REFERENCE = bn.JointSines((1.0, 0.8), (2.0, 3.0), (0.0, 0.0), (0.0, 0.0))
Q0 = (np.pi / 20, 0.0)


def _check_against_mujoco(model, reference, res, control_dt, q0):
    tree = rb.hinge_tree(model)
    assert res.success, res.status
    assert np.all(res.u >= tree.tau_min) and np.all(res.u <= tree.tau_max)
    replayed = bn.replay(model, reference, res.u, control_dt=control_dt, q0=q0)
    # The transcription's rollout of the optimum's torques is MuJoCo's, to rounding.
    np.testing.assert_allclose(replayed.sum(), res.iae, rtol=1e-9)
    np.testing.assert_allclose(replayed, res.iae_per_joint, rtol=1e-9)
    # The objective sums the slacks, which sit above |e| by IPOPT's tolerance only.
    assert res.objective >= res.iae * (1 - 1e-12)
    np.testing.assert_allclose(res.objective, res.iae, rtol=1e-6)
    return replayed


def test_two_link_bound_replays_through_mujoco():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    res = bn.solve(model, REFERENCE, horizon=0.3, control_dt=0.01, q0=Q0)
    _check_against_mujoco(model, REFERENCE, res, 0.01, Q0)
    assert res.u.shape == (30, 2)
    # The limit is a limit: zero torque and a hand-made hold do worse.
    for u in (np.zeros((30, 2)), np.tile([11.77, 1.96], (30, 1))):
        assert bn.replay(model, REFERENCE, u, control_dt=0.01, q0=Q0).sum() > res.iae
    # It saturates: the transient needs all the shoulder has.
    assert np.isclose(res.u[:, 0].max(), 14.0)


@pytest.mark.parametrize(
    "seed", [1, 9, pytest.param(4, marks=pytest.mark.slow), pytest.param(6, marks=pytest.mark.slow)]
)
def test_random_arm_bound_replays_through_mujoco(seed):
    model = mujoco.MjModel.from_xml_string(random_arm_xml(seed))
    tree = rb.hinge_tree(model)
    h = tree.timestep
    n = tree.n
    rng = np.random.default_rng(seed)
    reference = bn.JointSines(
        tuple(rng.uniform(0.1, 0.5, n)), tuple(rng.uniform(0.5, 3, n)),
        tuple(rng.uniform(-1, 1, n)), tuple(rng.uniform(-0.5, 0.5, n)),
    )  # fmt: skip
    q0 = rng.uniform(-0.3, 0.3, n)
    control_dt = 4 * h
    res = bn.solve(model, reference, horizon=25 * control_dt, control_dt=control_dt, q0=q0)
    _check_against_mujoco(model, reference, res, control_dt, q0)


def test_solve_refuses_bad_input_naming_it():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    with pytest.raises(OptionError, match="reference has 1 joints, the arm 2"):
        bn.solve(model, bn.JointSines((1,), (1,), (0,), (0,)), horizon=1, control_dt=0.01, q0=Q0)
    with pytest.raises(OptionError, match="whole number of timesteps"):
        bn.solve(model, REFERENCE, horizon=1, control_dt=0.0015, q0=Q0)
    with pytest.raises(OptionError, match="whole number of control_dt"):
        bn.solve(model, REFERENCE, horizon=0.015, control_dt=0.01, q0=Q0)
    with pytest.raises(OptionError, match="q0 and v0 must have 2 values"):
        bn.solve(model, REFERENCE, horizon=0.1, control_dt=0.01, q0=(0.0,))
    with pytest.raises(OptionError, match="one value per joint"):
        bn.JointSines((1, 2), (1,), (0,), (0,))
    unlimited = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint name='free_torque' type='hinge' axis='0 1 0'/>"
        "<geom type='capsule' fromto='0 0 0 .5 0 0' size='.02' contype='0' conaffinity='0'/>"
        "</body></worldbody><actuator><motor joint='free_torque'/></actuator></mujoco>"
    )
    with pytest.raises(ModelError, match="free_torque have no torque limit"):
        bn.solve(unlimited, bn.JointSines((1,), (1,), (0,), (0,)), horizon=0.1,
                 control_dt=0.01, q0=(0.0,))  # fmt: skip


def test_ctrl_c_stops_a_solve_within_an_iteration():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    timer = threading.Timer(0.8, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            bn.solve(model, REFERENCE, horizon=5.0, control_dt=0.01, q0=Q0)
    finally:
        timer.cancel()
    # The solve alone takes several seconds here; it stops within an iteration of the signal.
    assert time.perf_counter() - t0 < 0.8 + 2.0


def test_expanded_nlp_reaches_the_same_optimum():
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    plain = bn.solve(model, REFERENCE, horizon=0.1, control_dt=0.01, q0=Q0)
    expanded = bn.solve(model, REFERENCE, horizon=0.1, control_dt=0.01, q0=Q0, expand=True)
    assert plain.success and expanded.success
    np.testing.assert_allclose(expanded.iae, plain.iae, rtol=1e-8)
    np.testing.assert_allclose(expanded.u, plain.u, atol=1e-5 * 14.0)


def test_a_replay_mujoco_resets_is_refused_not_counted():
    # MuJoCo resets a state past 1e10 and steps on from rest: the IAE after it was the
    # reset arm's, with no word.
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    with pytest.raises(ModelError, match=r"bad state at t = 0\.0000 s in the replay"):
        bn.replay(model, REFERENCE, np.zeros((3, 2)), control_dt=0.01, q0=Q0, v0=[0.0, 1e300])


def test_fatrop_solves_the_same_transcription_to_the_same_optimum():
    # The bench's other solver (scripts/bench_bound_n.py --solvers ipopt,fatrop): the stage
    # structure detected from the layout, the optimum IPOPT's to its tolerance.
    model = mujoco.MjModel.from_xml_path(str(TWO_LINK))
    ipopt = bn.solve(model, REFERENCE, horizon=0.1, control_dt=0.01, q0=Q0)
    fatrop = bn.solve(model, REFERENCE, horizon=0.1, control_dt=0.01, q0=Q0, solver="fatrop",
                      ipopt_options={"tol": 1e-8})  # fmt: skip
    assert ipopt.success and fatrop.success
    np.testing.assert_allclose(fatrop.iae, ipopt.iae, rtol=1e-5)


def test_a_rollout_that_leaves_its_optimum_is_not_a_limit(tmp_path):
    """An arm balanced upright and undamped amplifies IPOPT's gaps between the nodes: over
    30 s the torques, rolled out from the start, track worse than the optimum's own nodes,
    and that solve is no limit (over 10 s the rollout holds)."""
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "arm.xml"))
    model.dof_damping[:] = 0.0
    upright = bn.JointSines((0.1,), (1.0,), (0.0,), (np.pi,))
    held = bn.solve(model, upright, horizon=10.0, control_dt=0.01, q0=(np.pi + 0.05,))
    assert held.success and held.iae <= held.objective * (1 + bn.ROLLOUT_RTOL)
    cache = solves.Cache(tmp_path / "cache")
    lost = bn.solve(model, upright, horizon=30.0, control_dt=0.01, q0=(np.pi + 0.05,),
                    cache=cache)  # fmt: skip
    assert lost.status == bn.ROLLOUT_STATUS and not lost.success
    assert lost.iae > lost.objective * (1 + bn.ROLLOUT_RTOL)
    assert all(s["status"] == bn.ROLLOUT_STATUS for s in lost.starts)
    # A start cached as converged by a build without the check is checked when read back.
    entries = list((tmp_path / "cache" / "start").rglob("*.json"))
    assert len(entries) == 1
    entry = json.loads(entries[0].read_text())
    entries[0].write_text(json.dumps(entry | {"status": "Solve_Succeeded", "success": True}))
    again = bn.solve(model, upright, horizon=30.0, control_dt=0.01, q0=(np.pi + 0.05,),
                     cache=cache)  # fmt: skip
    assert again.starts[0]["cached"] and again.status == bn.ROLLOUT_STATUS
    assert not again.success and again.iae == lost.iae
