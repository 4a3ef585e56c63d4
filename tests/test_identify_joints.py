"""Identification on n joints: the network of 2 n inputs, the excitation of every joint, the
truth from MuJoCo, DE from rollouts, the (B, n) estimator and the weights of an n-joint arm,
on random arms that nobody tuned (tests/arms.py)."""

from __future__ import annotations

import dataclasses
import math
import re

import mujoco
import numpy as np
import pytest
import torch
from arms import random_arm
from numpy.testing import assert_allclose, assert_array_equal

from arm_control import __version__
from arm_control.control import ops
from arm_control.errors import WeightsError
from arm_control.identification import excitation, network, weights
from arm_control.identification import fit as identify
from arm_control.identification.excitation import ExcitationOptions, Region
from arm_control.identification.fit import IdentifyOptions
from arm_control.identification.network import Architecture, Network, Normalisation
from arm_control.plant.mujoco_arm import MujocoArm
from arm_control.resources import MODELS_DIR, SHIPPED_WEIGHTS
from arm_control.scenario import spec as scenario

# A single hinge of its own (the single-hinge plant wants a horizontal axis under gravity).
OTHER_HINGE = """
<mujoco model="elsewhere">
  <option gravity="0 0 -9.81" timestep="0.0005"/>
  <worldbody>
    <body name="rod">
      <joint name="pivot_q" type="hinge" axis="0 -1 0" damping="0.3"/>
      <inertial pos="0.2 0 0" mass="0.8" diaginertia="0.02 0.02 0.02"/>
    </body>
  </worldbody>
  <actuator><motor name="drive" joint="pivot_q" gear="2" ctrlrange="-3 3"/></actuator>
</mujoco>
"""
SMALL = ExcitationOptions(rollouts=40, duration=0.04, hold=0.01, stride=5)
# Random arms (seed, hinges, layout), each with its own names, masses, gears, ctrlranges,
# damping, armature, friction loss, ranges, timestep and welded tools.
ARMS = ((1, 2, "planar"), (2, 4, "chain3d"), (3, 6, "tree"))


def random_plant(tmp_path, seed: int, n: int, layout: str) -> MujocoArm:  # type: ignore[no-untyped-def]
    return MujocoArm(random_arm(seed, n, layout).write(tmp_path))


def region_of(h: MujocoArm) -> Region:
    n = h.n_joints
    wide = Region(np.full(n, -1.0), np.full(n, 1.0), np.full(n, 2.0), 2.5 * h.umax)
    return excitation.within_ranges(wide, h)


def random_norm(rng: np.random.Generator, n: int) -> Normalisation:
    return Normalisation(
        theta_mean=list(rng.uniform(-0.5, 0.5, n)),
        theta_std=list(rng.uniform(0.3, 1.5, n)),
        omega_mean=list(rng.uniform(-0.5, 0.5, n)),
        omega_std=list(rng.uniform(0.5, 3, n)),
        v_scale=list(rng.uniform(2, 40, n)),
        acc_mean=list(rng.uniform(-20, 20, n)),
        acc_std=list(rng.uniform(5, 50, n)),
    )


def random_params(rng: np.random.Generator, arch: Architecture, count: int) -> np.ndarray:
    p = rng.uniform(-2, 2, (count, arch.size))
    rho = arch.hidden * (arch.inputs + 1)
    p[:, rho : rho + arch.joints] = rng.uniform(-1.0, 0.5, (count, arch.joints))
    return p


def states(rng: np.random.Generator, count: int, n: int) -> tuple[np.ndarray, ...]:
    return (
        rng.uniform(-1.5, 1.5, (count, n)),
        rng.uniform(-3, 3, (count, n)),
        rng.uniform(-30, 30, (count, n)),
    )


def test_the_layout_on_n_joints_has_the_documented_size_and_order():
    arch = Architecture(hidden=5, joints=3)
    # W1 (5 x 6), b1 (5), rho (3) | alpha (3 x 6), beta (3 x 3 x 6)
    assert arch.n_nonlinear == 5 * 7 + 3 and arch.n_linear == 3 * 4 * 6
    assert arch.size == arch.n_nonlinear + arch.n_linear
    p = np.arange(arch.size, dtype=float)
    b = arch.split(p)
    assert_array_equal(arch.join(b), p)
    assert b["W1"].shape == (5, 6) and b["rho"][0] == 5 * 7
    alpha, beta = arch.heads(b)
    assert alpha.shape == (3, 6) and beta.shape == (3, 3, 6)
    assert beta[1, 2, 0] == arch.n_nonlinear + 3 * 6 + (1 * 3 + 2) * 6
    # One joint is the single-hinge layout of every weights file before n joints.
    one = Architecture(hidden=5)
    assert one.shapes() == {"W1": (5, 2), "b1": (5,), "rho": (1,), "alpha": (6,), "beta": (6,)}
    with pytest.raises(ValueError, match="joints"):
        Architecture(joints=8)


@pytest.mark.parametrize("n", [2, 3])
def test_hybrid_heads_recover_a_generating_network_with_its_input_matrix(n):
    rng = np.random.default_rng(n)
    arch = Architecture(hidden=4, joints=n)
    truth = random_params(rng, arch, 1)
    b = arch.split(truth[0])
    alpha, beta = arch.heads(b)
    beta[np.arange(n), np.arange(n), -1] = 5.0  # keep every g far above its floor
    truth = arch.join(b)[None, :]
    x = torch.from_numpy(rng.uniform(-2, 2, (500, 2 * n)))
    v = torch.from_numpy(rng.uniform(-2, 2, (500, n)))
    p = torch.from_numpy(truth)
    f, g, u = network.forward(p, x, v, arch, -math.inf)
    G = network.input_matrix_n(p, x, arch, -math.inf)
    assert_allclose(torch.diagonal(G, dim1=2, dim2=3).numpy(), g.numpy(), rtol=1e-15)
    y = (f + torch.einsum("pnij,pnj->pni", G, u))[0]
    full, J = network.hybrid_fit(p[:, : arch.n_nonlinear], x, v, y, arch, -math.inf, 0.0)
    assert_allclose(full.numpy(), truth, atol=1e-7)
    assert float(J[0]) < 1e-20
    # J of the recovered network is mean_square_error's, and that of a perturbed one too.
    other = full.clone()
    other[0, -1] += 0.1
    J_other = network.mean_square_error(other, x, v, y, arch, -math.inf)
    # The last entry is the constant of G_(n-1)(n-1): joint n - 1 errs by 0.1 u_(n-1).
    e = torch.zeros_like(y)
    e[:, n - 1] = 0.1 * u[0, :, n - 1]
    assert_allclose(float(J_other[0]), float(torch.mean(e**2)), rtol=1e-12)


def test_predict_and_the_estimator_agree_on_b_by_n_states():
    rng = np.random.default_rng(4)
    n = 3
    arch = Architecture(hidden=7, g_min=0.3, joints=n)
    net = Network(arch, random_norm(rng, n), random_params(rng, arch, 1)[0])
    q, qd, v = states(rng, 200, n)
    ref = net.predict(q, qd, v)
    assert ref["f_hat"].shape == ref["g_hat"].shape == ref["phi_hat"].shape == (200, n)
    assert ref["input_matrix"].shape == (200, n, n)
    G = ref["input_matrix"]
    u = v + ref["phi_hat"]
    assert_allclose(ref["acc_hat"], ref["f_hat"] + np.einsum("kij,kj->ki", G, u), rtol=1e-12)
    est = net.estimator()
    for o in (ops.ARRAY, ops.NUMPY):
        f, g = est.fg(q, qd, o)
        assert f.shape == g.shape == (200, n)
        assert_allclose(f, ref["f_hat"], rtol=1e-12, atol=1e-9)
        assert_allclose(g, ref["g_hat"], rtol=1e-12, atol=1e-12)
        assert np.all(g >= arch.g_min)
        assert_allclose(est.input_matrix(q, qd, o), G, rtol=1e-12, atol=1e-9)
        assert_allclose(est.phi(q, qd, v, o), ref["phi_hat"], atol=1e-12)
        # An arm's bits do not depend on its batch.
        f1, g1 = est.fg(q[17:18], qd[17:18], o)
        assert_array_equal(f1[0], f[17])
        assert_array_equal(g1[0], g[17])
    assert_allclose(est.levels, np.exp(arch.split(net.params)["rho"]) * net.norm.vector("v_scale"))
    with pytest.raises(ValueError, match=r"shape \(B, 3\)"):
        est.fg(q[:, :2], qd[:, :2], ops.ARRAY)
    with pytest.raises(ValueError, match="3 joints"):
        est.fg(np.array([0.1]), np.array([0.2]), ops.ARRAY)


def test_one_joint_on_b_by_1_arrays_is_the_one_joint_form_bit_for_bit():
    rng = np.random.default_rng(5)
    arch = Architecture(hidden=6)
    net = Network(
        arch, Normalisation(0.1, 0.7, -0.4, 1.3, 15.0, -10.0, 22.0), random_params(rng, arch, 1)[0]
    )
    est = net.estimator()
    q, qd, v = states(rng, 50, 1)
    f, g = est.fg(q, qd, ops.ARRAY)
    p = est.phi(q, qd, v, ops.ARRAY)
    # The (B, n) form against the one-joint form's loop over the units, on (B,) arrays.
    ff, gf = est.fg(q[:, 0], qd[:, 0], ops.ARRAY)
    assert_array_equal(f[:, 0], ff)
    assert_array_equal(g[:, 0], gf)
    assert_array_equal(p[:, 0], est.phi(q[:, 0], qd[:, 0], v[:, 0], ops.ARRAY))
    # numpy's flavour gives the (B,) form's bits on (B, 1).
    fn, gn = est.fg(q[:, 0], qd[:, 0], ops.NUMPY)
    f2, g2 = est.fg(q, qd, ops.NUMPY)
    assert_array_equal(f2[:, 0], fn)
    assert_array_equal(g2[:, 0], gn)


def test_the_shipped_single_hinge_weights_give_the_same_numbers():
    # f, g and phi of models/paper_weights.safetensors at three states, as the network
    # gave them before n joints (float path, bit for bit).
    est = weights.load_estimator(SHIPPED_WEIGHTS, scenario.load(None))
    pinned = [
        (0.4108850619643629, 2.3808073935825593, -29.62939027294331),
        (-0.6906398587083891, 0.4999202815408559, 13.269947167010521),
        (-1.3770794281914158, -2.758690674572396, 10.596267794674773),
    ]
    want = [
        (-39.161792419429474, 2.3439110972218056, 18.63056271862283),
        (-18.862372669667092, 2.3439369361357283, -2.2711196126900397),
        (22.312192488504834, 2.3440152465254154, 0.0),
    ]
    for (th, om, v), w in zip(pinned, want, strict=True):
        one = [np.full((1, 1), x) for x in (th, om, v)]
        got = (*est.fg(one[0], one[1], ops.ARRAY), est.phi(*one, ops.ARRAY))
        assert tuple(float(x[0, 0]) for x in got) == w
    q = np.array([[s[0]] for s in pinned])
    qd = np.array([[s[1]] for s in pinned])
    f, g = est.fg(q, qd, ops.ARRAY)
    assert_array_equal(f[:, 0], [w[0] for w in want])
    assert_array_equal(g[:, 0], [w[1] for w in want])


@pytest.mark.parametrize("arm", ARMS)
def test_the_truth_from_mujoco_gives_the_rollouts_acceleration(tmp_path, arm):
    # Friction loss is a constraint in MuJoCo, whose force depends on the torque: without
    # it the arm is exactly qdd = f(q, qd) + M^-1(q) u, which this checks.
    spec = random_arm(*arm)
    h = MujocoArm(
        spec.write(tmp_path, xml=re.sub(r'frictionloss="[^"]*"', 'frictionloss="0"', spec.xml))
    )
    data = excitation.collect_from(h, region_of(h), SMALL)
    ho = data.heldout
    f, G = data.truth(ho)
    # qdd = f + M^-1 u row by row: the truth and the pairing of each state with its
    # acceleration, to rounding.
    acc = f + np.einsum("kij,kj->ki", G, ho.u)
    assert_allclose(acc, ho.acc, rtol=1e-10, atol=1e-10 * float(np.abs(ho.acc).max()))
    # M^-1 from mj_solveM is the inverse of the full mass matrix at that state.
    m = h.model
    d = mujoco.MjData(m)
    d.qpos[h.qpos_adrs] = ho.theta[3]
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    inv = np.linalg.inv(M)[np.ix_(h.dofs, h.dofs)]
    assert_allclose(G[3], inv, rtol=1e-9, atol=1e-12)
    assert_allclose(
        excitation.true_fg(h, ho.theta[:5], ho.omega[:5])[1], np.diagonal(G[:5], axis1=1, axis2=2)
    )


@pytest.mark.parametrize("arm", ARMS)
def test_each_joint_is_excited_within_its_own_umax_and_saturates(tmp_path, arm):
    h = random_plant(tmp_path, *arm)
    n = h.n_joints
    reg = region_of(h)
    a = excitation.collect_from(h, reg, SMALL)
    tr = a.train
    assert tr.theta.shape == tr.v.shape == tr.acc.shape == (len(tr), n)
    assert tr.rollout.shape == (len(tr),)
    assert np.all(np.abs(tr.v) <= reg.v_max)
    assert_allclose(tr.u, np.clip(tr.v, -h.umax, h.umax), rtol=1e-12, atol=1e-9)
    saturated = (np.abs(tr.v) > h.umax).mean(axis=0)
    assert np.all((saturated > 0.2) & (saturated < 0.9))
    # Each joint draws its own commands.
    assert np.all(np.abs(np.corrcoef(tr.v.T) - np.eye(n)) < 0.3)
    b = excitation.collect_from(h, reg, SMALL)
    for name in ("theta", "omega", "v", "u", "acc", "rollout"):
        assert_array_equal(getattr(a.train, name), getattr(b.train, name))
        assert_array_equal(getattr(a.heldout, name), getattr(b.heldout, name))
    assert a.joint_names == h.joint_names and a.n_joints == n


def test_the_region_stays_inside_the_hinges_ranges():
    h = MujocoArm(MODELS_DIR / "seven_link_scene.xml")
    lo, hi = excitation.joint_ranges(h)
    wide = Region(np.full(7, -5.0), np.full(7, 5.0), np.full(7, 1.0), h.umax)
    reg = excitation.within_ranges(wide, h)
    assert np.all(reg.theta_lo >= lo) and np.all(reg.theta_hi <= hi)
    assert np.all(reg.theta_lo < reg.theta_hi)


def test_identify_on_n_joints_is_deterministic_and_reports_every_joint(tmp_path):
    h = random_plant(tmp_path, 4, 3, "tree")
    data = excitation.collect_from(h, region_of(h), SMALL)
    opts = IdentifyOptions(generations=8, population=6, hidden=5)
    a = identify.identify(None, opts, data=data)
    b = identify.identify(None, opts, data=data)
    assert_array_equal(a.network.params, b.network.params)
    assert a.network.arch.joints == 3 and a.network.params.shape == (opts.arch_for(3).size,)
    assert a.result.fun < a.result.trace[0].best
    per = a.metrics["metrics_per_joint"]
    for key in (*identify.METRIC_KEYS, "level", "nmse_train", "coupling_share"):
        assert len(per[key]) == 3 and all(np.isfinite(per[key]))
    assert a.metrics["nmse_heldout"] == pytest.approx(np.mean(per["nmse_heldout"]))
    assert a.metrics["f_rel_rmse"] == max(per["f_rel_rmse"])
    assert a.metrics["joints"] == list(h.joint_names)
    # J is the mean over the joints of each joint's normalised mean square error.
    tr = a.data.train
    p = a.network.predict(tr.theta, tr.omega, tr.v)
    nmse = np.mean((tr.acc - p["acc_hat"]) ** 2, axis=0) / np.var(tr.acc, axis=0)
    assert a.result.fun == pytest.approx(float(np.mean(nmse)), rel=1e-9)
    c = identify.identify(
        None, IdentifyOptions(generations=8, population=6, hidden=5, seed=1), data=data
    )
    assert not np.array_equal(a.network.params, c.network.params)


def test_an_n_joint_weights_file_round_trips_and_another_arm_is_refused(tmp_path):
    model = random_arm(5, 4, "chain3d").write(tmp_path, "random_arm.xml")
    h = MujocoArm(model)
    data = excitation.collect_from(h, region_of(h), SMALL)
    ident = identify.identify(
        None, IdentifyOptions(generations=3, population=5, hidden=3), data=data
    )
    meta = identify.run_metadata(
        ident, weights.model_identity(model, h.joint_names, h.umax), {"scenario": "test"}
    )
    path = tmp_path / "w.safetensors"
    weights.save(path, ident.network, meta)
    back, stored = weights.read(path)
    assert_array_equal(back.params, ident.network.params)
    assert back.arch == ident.network.arch and back.norm == ident.network.norm
    assert stored["architecture"]["joints"] == 4 and stored["joints"] == list(h.joint_names)
    assert stored["mjcf"]["n_joints"] == 4 and stored["package_version"] == __version__
    assert len(stored["metrics"]["metrics_per_joint"]["g_rel_rmse"]) == 4
    q = np.zeros((2, 4))
    assert_array_equal(back.estimator().fg(q, q)[0], ident.network.estimator().fg(q, q)[0])
    # The single-hinge scenario refuses it, naming both arms, with --force-weights too.
    paper = scenario.load(None)
    for force in (False, True):
        with pytest.raises(WeightsError, match=r"random_arm.xml \(n = 4 hinges \(") as err:
            weights.load(path, paper, force=force)
        msg = str(err.value)
        assert "\n" not in msg and "scene.xml" in msg and "n = 1 hinge (" in msg
        assert all(name in msg for name in h.joint_names)


def test_the_shipped_weights_are_found_by_the_arm(tmp_path):
    paper = scenario.load(None)
    assert weights.default_path(paper) == SHIPPED_WEIGHTS
    # An arm without shipped weights gets the paper's file, which a load then refuses.
    other = tmp_path / "other.xml"
    other.write_text(OTHER_HINGE)
    sc = paper.replace(plant={"model": str(other)})
    assert weights.default_path(sc) == SHIPPED_WEIGHTS
    with pytest.raises(WeightsError, match="another arm"):
        weights.load(weights.default_path(sc), sc)


def test_the_cli_identifies_a_random_n_joint_scenario_and_its_weights_load(tmp_path, capsys):
    from arms import random_scenario

    from arm_control.cli import main as cli

    toml = random_scenario(random_arm(8, 3, "planar"), tmp_path)
    out, report = tmp_path / "w.safetensors", tmp_path / "r.json"
    args = ["identify", "--scenario", str(toml), "--generations", "3", "--population", "5"]
    args += ["--hidden", "3", "--rollouts", "30", "--quiet", "--out", str(out)]
    assert cli.main([*args, "--json", str(report)]) == 0
    sc = scenario.load(toml)
    est = weights.load_estimator(out, sc)
    f, g = est.fg(np.zeros((2, 3)), np.zeros((2, 3)))
    assert f.shape == g.shape == (2, 3) and np.all(g > 0)
    meta = weights.metadata(out)
    assert meta["joints"] == list(sc.arm.joints) and meta["architecture"]["joints"] == 3
    # [plant] umax is per joint: a scenario with other limits is refused by name.
    other = sc.replace(plant={"umax": list(0.5 * sc.arm.umax_per_joint)})
    with pytest.raises(WeightsError, match="umax per joint"):
        weights.load(out, other)
    assert cli.main([*args, "--rollouts", "1"]) == 2
    assert "--rollouts must be an integer >= 2" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("toml", "weights_file", "n"),
    [("two_link.toml", "two_link_weights.safetensors", 2),
     ("seven_link.toml", "seven_link_weights.safetensors", 7)],
)  # fmt: skip
def test_the_shipped_n_joint_weights_are_found_for_their_scenarios(toml, weights_file, n):
    from arm_control.resources import SCENARIOS_DIR

    sc = scenario.load(SCENARIOS_DIR / toml)
    path = weights.default_path(sc)
    assert path == MODELS_DIR / weights_file
    est = weights.load_estimator(path, sc)
    assert est.joints == n
    meta = weights.metadata(path)
    assert meta["scenario"] == sc.name and meta["joints"] == list(sc.arm.joints)
    assert_allclose(est.levels, sc.arm.umax_per_joint, rtol=0.25)
    # On the single hinge's scenario they are refused, naming both arms.
    with pytest.raises(WeightsError, match=rf"n = {n} hinges.*not on .*scene.xml.*n = 1 hinge"):
        weights.load(path, scenario.load(None))


def path_region(h: MujocoArm) -> Region:
    """region_of(h) with a path: a slow circle through the box, T = 50 states."""
    reg = region_of(h)
    t = np.linspace(0.0, 2 * np.pi, 50)[:, None]
    mid = 0.5 * (reg.theta_lo + reg.theta_hi)
    half = 0.25 * (reg.theta_hi - reg.theta_lo)
    return reg.on_path(mid + half * np.sin(t + np.arange(h.n_joints)), half * np.cos(t))


def test_path_rollouts_start_on_the_path_and_leave_the_box_rollouts_as_they_were(tmp_path):
    h = random_plant(tmp_path, 6, 3, "chain3d")
    reg = path_region(h)
    box = excitation.collect_from(h, reg, SMALL)
    opts = dataclasses.replace(SMALL, path_rollouts=30, path_spread=0.2)
    both = excitation.collect_from(h, reg, opts)
    # The box's rollouts, their split and their samples are those of a run without the path's.
    assert both.box_rollouts == SMALL.rollouts
    for name in ("train", "heldout"):
        a, b = getattr(box, name), both.from_box(getattr(both, name))
        for field in dataclasses.fields(a):
            assert_array_equal(getattr(a, field.name), getattr(b, field.name))
    # The path's 30 rollouts follow, each starting within the spread of a path state.
    ho = both.heldout
    extra = np.unique(np.concatenate([both.train.rollout, ho.rollout]))
    assert_array_equal(extra[extra >= SMALL.rollouts], np.arange(40, 70))
    starts = [k for k in np.unique(ho.rollout) if k >= SMALL.rollouts]
    assert len(starts) == round(SMALL.heldout * 30)
    lo, hi = excitation.joint_ranges(h)
    for k in starts:
        first = np.flatnonzero(ho.rollout == k)[0]
        th, om = ho.theta[first], ho.omega[first]
        dth = np.abs(reg.path_theta - th)
        dom = np.abs(reg.path_omega - om)
        near = np.all(dth <= 0.2 * SMALL.theta_margin + 1e-12, axis=1) & np.all(
            dom <= 0.2 * SMALL.omega_margin + 1e-12, axis=1
        )
        # A start clipped into a hinge's range may lie off the spread only at that bound.
        clipped = np.isclose(th, lo + 0.05) | np.isclose(th, hi - 0.05)
        assert near.any() or clipped.any()
    # The same seed gives the same data, path rollouts included.
    again = excitation.collect_from(h, reg, opts)
    assert_array_equal(again.train.theta, both.train.theta)
    assert_array_equal(again.heldout.acc, both.heldout.acc)


def test_path_rollouts_need_a_path_and_are_counted_in_the_memory_estimate(tmp_path):
    h = random_plant(tmp_path, 7, 2, "planar")
    opts = dataclasses.replace(SMALL, path_rollouts=10)
    with pytest.raises(excitation.ExcitationError, match="has no path"):
        excitation.collect_from(h, region_of(h), opts)
    with pytest.raises(ValueError, match="path_rollouts"):
        ExcitationOptions(path_rollouts=-1)
    with pytest.raises(excitation.ExcitationError, match="a path is"):
        region_of(h).on_path(np.zeros((5, 3)), np.zeros((5, 3)))
    data = excitation.collect_from(h, path_region(h), opts)
    ident = IdentifyOptions(excitation=opts)
    need = identify.memory_need(ident, 2, h.timestep)[1]
    counted = identify.memory_need(ident, 2, h.timestep, (len(data.train), len(data.heldout)))
    assert f"({len(data.train) + len(data.heldout)} samples)" in need
    assert counted[1] == need


def test_the_errors_along_the_path_are_the_models_at_the_paths_states(tmp_path):
    h = random_plant(tmp_path, 8, 2, "planar")
    reg = path_region(h)
    data = excitation.collect_from(h, reg, dataclasses.replace(SMALL, path_rollouts=20))
    ident = identify.identify(
        None, IdentifyOptions(generations=4, population=6, hidden=4), data=data
    )
    per = ident.metrics["metrics_per_joint"]
    f, G = excitation.true_model(h, reg.path_theta, reg.path_omega)
    p = ident.network.predict(reg.path_theta, reg.path_omega, np.zeros_like(reg.path_theta))
    rel = np.sqrt(np.mean((p["f_hat"] - f) ** 2, axis=0) / np.mean(f**2, axis=0))
    assert_allclose(per["f_rel_rmse_path"], rel, rtol=1e-12)
    rows = np.sqrt(np.mean(np.sum((p["input_matrix"] - G) ** 2, axis=2), axis=0))
    assert_allclose(per["G_rel_rmse_path"], rows / np.sqrt(np.mean(np.sum(G**2, 2), 0)))
    assert ident.metrics["G_rel_rmse_path"] == max(per["G_rel_rmse_path"])
    # The held-out figures are the box's rollouts' alone.
    ho = data.from_box(data.heldout)
    assert np.all(ho.rollout < SMALL.rollouts) and len(ho) < len(data.heldout)
    fb, _ = data.truth(ho)
    pb = ident.network.predict(ho.theta, ho.omega, ho.v)
    box = np.sqrt(np.mean((pb["f_hat"] - fb) ** 2, axis=0) / np.mean(fb**2, axis=0))
    assert_allclose(per["f_rel_rmse"], box, rtol=1e-12)
