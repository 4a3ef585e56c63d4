"""The laws on (B, n) numbers: n = 1 bit for bit the (B,) run, n > 1 per joint, the
rigid-body model against MuJoCo's own dynamics, the coupled variant and the n-hinge oracle."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from arm_control.control import ops
from arm_control.control.afsmc import AFSMC, AFSMCGains
from arm_control.control.estimators import ModelEstimator, RigidBodyEstimator, WithoutPhi
from arm_control.control.pd import PD, PDGains
from arm_control.control.smc import (
    SMC,
    Oracle,
    RigidOracle,
    SMCGains,
    coupled_sliding_gain,
    sliding_gain,
    smc_target,
)
from arm_control.plant.params import ArmParams, drift
from tests.random_arms import random_arm_xml
from tests.test_control import SPECIALISED, _any_law, _inputs

P = ArmParams()
TELEMETRY = ("s", "v_fa", "f_hat", "g_hat")
STATE = ("predicted", "saturated", "v_prev", "e_m")


def _batch_inputs(ticks, B, seed):
    rows = [_inputs(ticks, seed + b) for b in range(B)]
    return [
        tuple(np.array([rows[b][k][i] for b in range(B)]) for i in range(6)) for k in range(ticks)
    ]


@pytest.mark.parametrize("flavour", [ops.ARRAY, ops.NUMPY], ids=lambda o: o.name)
@pytest.mark.parametrize("make", SPECIALISED)
def test_a_single_hinge_on_b_by_1_arrays_is_the_b_run_bit_for_bit(make, flavour):
    B = 3
    flat, column = _any_law(make), _any_law(make)
    flat.reset(B, 1e-3, flavour)
    column.reset((B, 1), 1e-3, flavour)
    for args in _batch_inputs(120, B, seed=11):
        vf = flat.step(*args)
        vc = column.step(*(a[:, None] for a in args))
        assert vc.shape == (B, 1)
        assert_array_equal(vc[:, 0], vf)
        for name in TELEMETRY + STATE:
            if hasattr(flat, name):
                got = np.broadcast_to(getattr(column, name), (B, 1))[:, 0]
                assert_array_equal(got, np.broadcast_to(getattr(flat, name), (B,)), err_msg=name)


def test_the_batch_oracle_of_different_arms_on_b_by_1_arrays_is_the_b_run():
    ms, ds = np.array([0.8, 1.1, 1.25]), np.array([1.3, 0.9, 0.7])
    flat = Oracle(SMCGains(), P.scaled(ms, ds), disturbance_bound=np.array([0.5, 1.0, 2.0]))
    column = Oracle(SMCGains(), P.scaled(ms, ds), disturbance_bound=np.array([0.5, 1.0, 2.0]))
    flat.reset(3, 1e-3, ops.ARRAY)
    column.reset((3, 1), 1e-3, ops.ARRAY)
    for args in _batch_inputs(80, 3, seed=2):
        assert_array_equal(column.step(*(a[:, None] for a in args))[:, 0], flat.step(*args))


# --- The rigid-body model ------------------------------------------------------------


def _model(seed):
    return mujoco.MjModel.from_xml_string(random_arm_xml(seed))


def _states(m, B, rng):
    return rng.uniform(-1.0, 1.0, (B, m.nv)), rng.uniform(-2.0, 2.0, (B, m.nv))


@pytest.mark.parametrize("seed", [1, 4, 9])
def test_the_rigid_body_estimator_is_mujocos_free_acceleration_and_inverse_mass(seed):
    m = _model(seed)
    n = m.nv
    est = RigidBodyEstimator([m], np.arange(n), m.jnt_qposadr[:n])
    rng = np.random.default_rng(seed)
    q, qd = _states(m, 4, rng)
    f, g = est.fg(q, qd, ops.ARRAY)
    G = est.input_matrix(q, qd)
    assert f.shape == g.shape == (4, n) and G.shape == (4, n, n)
    d = mujoco.MjData(m)
    for b in range(4):
        d.qpos[:], d.qvel[:], d.ctrl[:] = q[b], qd[b], 0.0
        mujoco.mj_forward(m, d)
        # With no command and no constraint active, qacc is the free acceleration.
        if d.nefc == 0:
            assert_allclose(f[b], d.qacc, rtol=1e-10, atol=1e-9)
        M = np.zeros((n, n))
        mujoco.mj_fullM(m, d, M)
        assert_allclose(G[b] @ M, np.eye(n), atol=1e-9)
        assert_array_equal(g[b], np.diag(G[b]))


def test_the_rigid_body_estimator_of_the_single_hinge_is_eq_30():
    from arm_control.plant.mujoco_arm import MujocoArm
    from arm_control.resources import MODELS_DIR

    arm = MujocoArm(MODELS_DIR / "arm.xml")
    adr = np.array([0])
    est = RigidBodyEstimator([arm.model], adr, adr)
    th, om = np.array([[0.3], [-1.1]]), np.array([[0.5], [2.0]])
    f, g = est.fg(th, om, ops.ARRAY)
    assert_allclose(f, drift(arm.nominal, th, om, np.cos), rtol=1e-12)
    assert_allclose(g, 1.0 / arm.nominal.inertia, rtol=1e-12)


def test_each_arm_of_a_rigid_body_batch_has_its_own_model():
    m = _model(4)
    heavy = mujoco.MjModel.from_xml_string(random_arm_xml(4))
    heavy.body_mass[1:] *= 2.0
    heavy.body_inertia[1:] *= 2.0
    mujoco.mj_setConst(heavy, mujoco.MjData(heavy))
    n = m.nv
    both = RigidBodyEstimator([m, heavy], np.arange(n), m.jnt_qposadr[:n])
    rng = np.random.default_rng(0)
    q, qd = _states(m, 2, rng)
    G = both.input_matrix(q, qd)
    for b, mb in enumerate((m, heavy)):
        alone = RigidBodyEstimator([mb], np.arange(n), m.jnt_qposadr[:n])
        assert_array_equal(G[b], alone.input_matrix(q[b : b + 1], qd[b : b + 1])[0])
    assert not np.allclose(G[1], G[0], rtol=1e-3)


# --- The laws on n hinges ------------------------------------------------------------


def _laws(m, coupled=False):
    n = m.nv
    est = RigidBodyEstimator([m], np.arange(n), m.jnt_qposadr[:n], umax=np.full(n, 2.0))
    return {
        "pd": PD(PDGains()),
        "smc": SMC(SMCGains(), WithoutPhi(est), coupled=coupled),
        "afsmc": AFSMC(AFSMCGains(), est, coupled=coupled),
        "afsmc_faithful": AFSMC(AFSMCGains().paper_faithful(), est, coupled=coupled),
    }


def _run(law, n, ticks, seed, rows=slice(None)):
    """The law on the rows `rows` of three arms' inputs (the same inputs whatever rows)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        args = [rng.uniform(-1, 1, (3, n))[rows] for _ in range(6)]
        if k == 0:
            law.reset(args[0].shape, 1e-3, ops.ARRAY)
        args[2] = args[2] * 10.0
        out.append(law.step(*args))
    return np.array(out)


@pytest.mark.parametrize("coupled", [False, True])
@pytest.mark.parametrize("name", ["pd", "smc", "afsmc", "afsmc_faithful"])
def test_a_batch_of_n_hinge_arms_is_each_arm_alone(name, coupled):
    m = _model(9)
    n = m.nv
    assert n >= 2
    whole = _run(_laws(m, coupled)[name], n, 60, seed=5)
    assert whole.shape == (60, 3, n)
    for b in range(3):
        alone = _run(_laws(m, coupled)[name], n, 60, seed=5, rows=slice(b, b + 1))
        assert_allclose(alone[:, 0], whole[:, b], rtol=0, atol=1e-9)


def test_the_decentralised_law_gives_each_joint_its_own_surface():
    m = _model(9)
    n = m.nv
    law = _laws(m)["afsmc"]
    law.reset((2, n), 1e-3, ops.ARRAY)
    q = np.full((2, n), 0.2)
    qd = np.zeros((2, n))
    xd = np.zeros((2, n))
    xd[:, 0] = 0.1  # only joint 0 has an error
    law.step(q, qd, np.zeros((2, n)), xd, np.zeros((2, n)), np.zeros((2, n)))
    assert_allclose(law.s, 8.0 * (q - xd))
    assert law.v_fa.shape == (2, n)


def test_the_coupled_target_inverts_the_input_matrix():
    # With the exact model the coupled command gives each joint the acceleration the
    # surface asks for: f + G w = -c e_dot + xd_ddot - K erf(s / eps).
    m = _model(4)
    n = m.nv
    est = RigidBodyEstimator([m], np.arange(n), m.jnt_qposadr[:n])
    rng = np.random.default_rng(1)
    q, qd = _states(m, 3, rng)
    f, g = est.fg(q, qd, ops.ARRAY)
    G = est.input_matrix(q, qd)
    e_dot, s, xdd = rng.normal(size=(3, n)), rng.normal(size=(3, n)), rng.normal(size=(3, n))
    gains = SMCGains()
    w = smc_target(e_dot, s, xdd, f, g, gains, 0.0, ops.ARRAY, None, G)
    wanted = -gains.c * e_dot + xdd - gains.K * ops.ARRAY.erf(s / gains.eps)
    assert_allclose(f + (G @ w[..., None])[..., 0], wanted, rtol=1e-9, atol=1e-9)


def test_the_coupled_sliding_gain_of_one_hinge_is_k_plus_d_over_i():
    G = np.array([[[1.0 / P.inertia]], [[0.5 / P.inertia]]])
    got = coupled_sliding_gain(3.0, np.array([[2.0], [1.0]]), G)
    inertia = P.inertia / np.array([1.0, 0.5])
    assert_allclose(got[:, 0], sliding_gain(3.0, np.array([2.0, 1.0]), inertia))


def test_the_n_hinge_oracle_meets_its_disturbance_bound_and_follows_a_payload():
    m = _model(9)
    n = m.nv
    adr = m.jnt_qposadr[:n]

    def truth(scales):
        models = []
        for row in np.atleast_2d(scales):
            mb = mujoco.MjModel.from_xml_string(random_arm_xml(9))
            mb.body_mass[1:] *= row[-1]
            mb.body_inertia[1:] *= row[-1]
            mujoco.mj_setConst(mb, mujoco.MjData(mb))
            models.append(mb)
        return RigidBodyEstimator(models, np.arange(n), adr, umax=np.full(n, 50.0))

    oracle = RigidOracle(SMCGains(), truth, np.ones((1, n)), disturbance_bound=np.full(n, 1.0))
    oracle.reset((1, n), 1e-3, ops.ARRAY)
    rng = np.random.default_rng(3)
    args = [rng.uniform(-0.5, 0.5, (1, n)) for _ in range(6)]
    v0 = oracle.step(*args)
    G = oracle.estimator.input_matrix(args[0], args[1])
    # The gain it used: K + |G| D at the tick's state; against a plain SMC of that gain.
    plain = SMC(SMCGains(), oracle.estimator, coupled=True)
    plain.K = coupled_sliding_gain(3.0, np.full(n, 1.0), G)
    plain.reset((1, n), 1e-3, ops.ARRAY)
    assert_array_equal(plain.step(*args), v0)
    oracle.on_plant_change(np.full((1, n), 2.0))
    assert not np.allclose(oracle.step(*args), v0)


def test_without_phi_keeps_the_input_matrix():
    m = _model(4)
    n = m.nv
    est = RigidBodyEstimator([m], np.arange(n), m.jnt_qposadr[:n], umax=np.ones(n))
    q, qd = _states(m, 2, np.random.default_rng(0))
    assert_array_equal(WithoutPhi(est).input_matrix(q, qd), est.input_matrix(q, qd))
    assert_array_equal(WithoutPhi(est).phi(q, qd, 5.0 + q, ops.ARRAY), 0.0 * q)
    assert np.all(est.phi(q, qd, 5.0 + q, ops.ARRAY) < 0)


def test_the_model_estimator_broadcasts_a_batch_over_one_joint():
    params = P.scaled(np.array([1.0, 2.0]))
    est = ModelEstimator(params, knows_saturation=True)
    th = np.array([[0.1], [0.2]])
    f, g = est.fg(th, th, ops.ARRAY)
    assert f.shape == g.shape == (2, 1)
    f1, g1 = est.fg(th[:, 0], th[:, 0], ops.ARRAY)
    assert_array_equal(f[:, 0], f1)
    assert_array_equal(g[:, 0], g1)


@pytest.mark.parametrize("law", ["smc", "afsmc"])
@pytest.mark.parametrize("flavour", [ops.ARRAY, ops.NUMPY], ids=lambda o: o.name)
def test_a_coupled_law_asks_for_its_input_matrix_on_its_own_flavour(law, flavour):
    # The network's G on a batch's numpy flavour, as its f_hat and g_hat are: the coupled
    # laws used to ask for it without a flavour, and got libm's bits in a numpy batch.
    m = _model(4)
    n = m.nv
    asked: list[object] = []

    class Seen(RigidBodyEstimator):
        def input_matrix(self, theta, omega, o=ops.ARRAY):  # type: ignore[no-untyped-def]
            asked.append(o)
            return super().input_matrix(theta, omega, o)

    est = Seen([m, m], np.arange(n), m.jnt_qposadr[:n], umax=np.ones(n))
    made = (
        SMC(SMCGains(), est, coupled=True)
        if law == "smc"
        else AFSMC(AFSMCGains(), est, coupled=True)
    )
    made.reset((2, n), 1e-3, flavour)
    rng = np.random.default_rng(1)
    made.step(*[rng.uniform(-0.5, 0.5, (2, n)) for _ in range(6)])
    assert asked and all(o is flavour for o in asked)
