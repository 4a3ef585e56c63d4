"""The Gymnasium environment: registered, checked by gymnasium, the project's loop around an
agent, and a return that equals -IAE, on the shipped arm and on one nobody tuned for."""

from __future__ import annotations

import math

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import arm_control.envs  # noqa: E402
from arm_control.closed_loop import metrics  # noqa: E402
from arm_control.closed_loop.core import simulate  # noqa: E402
from arm_control.envs.tracking import LawPolicy, TrackingEnv  # noqa: E402
from arm_control.experiments import factory  # noqa: E402
from arm_control.scenario import spec  # noqa: E402


def _short(path=None, duration=1.0):
    return spec.load(path).replace(run={"duration": duration})


def _episode(env, policy):
    obs, _ = env.reset(seed=0)
    total, done, info = 0.0, False, {}
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        total += r
        done = term or trunc
    return total, info


def test_registered_and_passes_gymnasiums_checker():
    assert arm_control.envs.ENV_ID in gym.registry
    env = gym.make(arm_control.envs.ENV_ID, scenario=_short(duration=0.05))
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=True)


def test_the_afsmc_as_a_policy_returns_minus_its_iae():
    env = gym.make(arm_control.envs.ENV_ID, scenario=_short())
    ret, info = _episode(env, LawPolicy("afsmc", env.unwrapped))
    assert info["iae"] == pytest.approx(-ret, rel=1e-12)
    iae = env.unwrapped.afsmc_iae()
    # The agent's loop is the project's loop: the same run, to the summation order.
    assert -ret == pytest.approx(iae, rel=1e-12)


def test_an_arm_nobody_tuned_for(tmp_path, capsys):
    # gear 2 and ctrlrange 4: the action is in ctrl units, +-4, the torque +-8 N m.
    from arm_control.cli import main as cli

    assert cli.main(["init", str(tmp_path / "a")]) == 0
    xml = tmp_path / "a" / "arm.xml"
    xml.write_text(
        xml.read_text()
        .replace('gear="1" ctrlrange="-11 11"', 'gear="2" ctrlrange="-4 4"')
        .replace('mass="2"', 'mass="1.3"')
    )
    sc = _short(tmp_path / "a" / "scenario.toml")
    env = TrackingEnv(sc)
    # The action is normalised: 1 is the joint's umax, 4 x 2 = 8 N m.
    assert env.action_space.high[0] == 1.0 and env.action_space.low[0] == -1.0
    assert env.umax[0] == 8.0
    ret, _ = _episode(env, LawPolicy("pd", env))
    trace = simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])))
    assert -ret == pytest.approx(metrics.of_trace(trace)["iae"], rel=1e-12)
    # A random policy, seeded: finite, negative, the same twice.
    env.action_space.seed(3)
    first, _ = _episode(env, lambda obs: env.action_space.sample())
    env.action_space.seed(3)
    again, _ = _episode(env, lambda obs: env.action_space.sample())
    assert math.isfinite(first) and first < 0 and first == again
    capsys.readouterr()


def test_step_before_reset_and_after_the_end_are_refused():
    env = TrackingEnv(_short(duration=0.002))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1))
    env.reset()
    env.step(np.zeros(1))
    *_, truncated, _ = env.step(np.zeros(1))
    assert truncated
    with pytest.raises(RuntimeError, match="over"):
        env.step(np.zeros(1))


@pytest.mark.slow
def test_the_physical_limit_is_below_the_afsmc():
    env = TrackingEnv(_short(duration=3.0))
    limit = env.physical_limit()
    assert 0 < limit < env.afsmc_iae()


# -- the action's checks (issue 24, #27) ---------------------------------------------------


@pytest.mark.parametrize(
    ("action", "what"),
    [
        (np.array([5.0, -99.0]), "shape (2,), not (1,)"),
        (np.zeros((3, 4)), "shape (3, 4), not (1,)"),
        (np.array([]), "shape (0,), not (1,)"),
        (0.5, "shape (), not (1,)"),
        ("3", "got str '3'"),
        (True, "got bool True"),
        (np.array([True]), "dtype bool"),
        (1 + 5j, "dtype complex128"),
        (np.array([1 + 5j]), "dtype complex128"),
        (np.array(["3"]), "dtype <U1"),
        ([None], "dtype object"),
        ([[1.0], [2.0, 3.0]], "got list"),
        (np.array([np.nan]), "got nan, not a finite number"),
        (np.array([-np.inf]), "got -inf, not a finite number"),
    ],
)
def test_an_action_outside_the_action_space_is_refused_in_one_line(action, what):
    from arm_control.envs.tracking import InvalidAction

    env = TrackingEnv(_short(duration=0.01))
    env.reset()
    with pytest.raises(InvalidAction) as info:
        env.step(action)
    message = str(info.value)
    assert "\n" not in message and message.startswith("the action must be in the action space")
    assert what in message
    # Gymnasium's own class, and the package's.
    assert isinstance(info.value, gym.error.InvalidAction)
    # Refused before anything ran: the episode goes on from where it was.
    _, _, term, trunc, info2 = env.step(np.zeros(1))
    assert not term and not trunc and info2["t"] == pytest.approx(env.dt)


def test_actions_in_the_space_are_taken_and_outside_values_clipped_to_it():
    # torque = action x umax (11 N m), ctrl = torque / gear (1).
    env = TrackingEnv(_short(duration=0.01))
    d = None
    for action, ctrl in (
        ([0.5], 5.5),
        (np.array([3], dtype=np.int64), 11.0),
        (np.array([0.25], dtype=np.float32), 2.75),
        (np.array([99.0]), 11.0),
        (np.array([-1e300]), -11.0),
    ):
        env.reset()
        env.step(action)
        d = env.unwrapped._plant.data
        assert d.ctrl[0] == ctrl
    assert d is not None


def test_a_step_after_the_arm_diverged_says_the_episode_is_over():
    # 1e4 N m flings the arm past the 100 rad rule: terminated, then refused.
    env = TrackingEnv(_short(duration=2.0).replace(plant={"umax": 1e4}))
    env.reset()
    term = trunc = False
    while not (term or trunc):
        *_, term, trunc, info = env.step(env.action_space.high)
    assert term and not trunc and "100 rad" in info["reason"]
    with pytest.raises(RuntimeError, match=r"^the episode is over; call reset\(\)$"):
        env.step(np.zeros(1))
    env.reset()
    env.step(np.zeros(1))  # a new episode runs


def test_rgb_array_renders_the_arm_and_an_unknown_mode_names_the_modes():
    from arm_control.errors import OptionError

    with pytest.raises(OptionError, match=r"one of None, 'rgb_array', 'human', got 'bogus'"):
        TrackingEnv(_short(duration=0.1), render_mode="bogus")
    assert TrackingEnv(_short(duration=0.1)).render() is None
    env = TrackingEnv(_short(duration=0.3), render_mode="rgb_array")
    env.reset()
    first = env.render()
    assert first.dtype == np.uint8 and first.shape == (360, 480, 3)
    assert first.std() > 10  # a scene, not a blank frame
    for _ in range(250):
        env.step(env.action_space.high)
    later = env.render()
    assert later.shape == first.shape and np.abs(later.astype(int) - first).mean() > 0.5
    from gymnasium.utils.env_checker import check_env

    check_env(env)


def _actions(seed, ticks):
    return np.random.default_rng(seed).uniform(-1.1, 1.1, size=(ticks, 1))


def _run(env, actions):
    obs, _ = env.reset()
    rows = [obs]
    for a in actions:
        obs, _, term, trunc, _ = env.step(a)
        rows.append(obs)
        if term or trunc:
            break
    return np.array(rows)


def test_four_envs_in_four_threads_step_as_each_alone():
    # MuJoCo's control callback is one for the process: envs stepped through it in
    # threads ran each other's agents (10 of 60 episodes failed).
    import threading

    sc = _short(duration=0.2)
    ticks = sc.ticks
    alone = [_run(TrackingEnv(sc), _actions(s, ticks)) for s in range(4)]
    results: dict[int, list] = {s: [] for s in range(4)}
    errors: list[BaseException] = []

    def worker(s):
        env = TrackingEnv(sc)
        try:
            for _ in range(5):
                results[s].append(_run(env, _actions(s, ticks)))
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[0]
    for s in range(4):
        assert len(results[s]) == 5
        for run in results[s]:
            np.testing.assert_array_equal(run, alone[s])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_steps_the_envs_as_each_alone(mode):
    sc = _short(duration=0.05)
    ticks = sc.ticks
    alone = [_run(TrackingEnv(sc), _actions(s, ticks)) for s in range(2)]
    envs = gym.make_vec(arm_control.envs.ENV_ID, num_envs=2, vectorization_mode=mode, scenario=sc)
    try:
        obs, _ = envs.reset(seed=0)
        np.testing.assert_array_equal(obs, np.stack([a[0] for a in alone]))
        acts = np.stack([_actions(s, ticks) for s in range(2)], axis=1)  # (ticks, 2, 1)
        for k in range(ticks - 1):
            obs, rew, term, trunc, _ = envs.step(acts[k])
            assert not term.any() and not trunc.any()
            np.testing.assert_array_equal(obs, np.stack([a[k + 1] for a in alone]))
    finally:
        envs.close()


# -- any action (hypothesis) ------------------------------------------------------------------

import os  # noqa: E402

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

#: The profile of the property tests (registered in conftest.py, HYPOTHESIS_PROFILE).
PROFILE = settings.get_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
_SHAPES = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3)
ANY_ACTION = st.one_of(
    hnp.arrays(
        st.sampled_from(["f8", "f4", "f2", "i8", "i1", "u4", "b1", "c16", "U2", "O"]),
        _SHAPES,
        elements=None,
    ),
    hnp.arrays(np.float64, st.just((1,))),  # any float: nan, inf, huge, tiny
    st.floats(allow_nan=True),
    st.integers(),
    st.booleans(),
    st.complex_numbers(),
    st.text(max_size=3),
    st.none(),
    st.lists(st.one_of(st.floats(), st.integers(), st.text(max_size=2)), max_size=3),
    st.lists(st.lists(st.floats(), max_size=2), max_size=2),
)


@settings(PROFILE, max_examples=PROFILE.max_examples * 8)
@given(action=ANY_ACTION)
def test_any_action_is_taken_within_the_space_or_refused_in_one_line(action):
    from arm_control.envs.tracking import InvalidAction

    env = _PROPERTY_ENV
    env.reset()
    try:
        obs, reward, term, trunc, info = env.step(action)
    except InvalidAction as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("the action must be in the action")
        return
    # Taken: the ctrl set is in the space, the tick ran, and the torque is within umax.
    ctrl = env._plant.data.ctrl[env._plant.actuator_id]
    assert abs(ctrl * env._plant.gear) <= env.umax[0]
    assert env.observation_space.contains(obs)
    assert np.isfinite(obs).all() and math.isfinite(reward) and not term
    assert abs(env._plant.data.qfrc_actuator[env._plant.dof]) <= env.scenario.arm.umax
    assert info["t"] == pytest.approx(env.dt)


_PROPERTY_ENV = TrackingEnv(spec.load().replace(run={"duration": 0.01}))


def test_a_step_while_a_run_holds_the_control_callback_is_refused():
    # The callback would be called by the env's mj_step with another run's law.
    from arm_control.closed_loop.engines import control_callback

    env = TrackingEnv(_short(duration=0.01))
    env.reset()
    with control_callback(lambda m, d: None), pytest.raises(RuntimeError, match="callback"):
        env.step(np.zeros(1))
    env.step(np.zeros(1))  # once it is gone, the episode goes on


@pytest.mark.parametrize(
    "changes",
    [
        {"run": {"duration": 0.3, "control_dt": 0.002}},  # two physics steps a tick
        {"run": {"duration": 0.3}, "disturbance": {"kind": "sine", "amplitude": 1.0}},
        {
            "run": {"duration": 0.3, "control_dt": 0.003},
            "disturbance": {"kind": "sine", "amplitude": 1.0},
            "payload": {"mass_scale": 2.0, "time": 0.15},
        },  # fmt: skip
    ],
    ids=["n_sub-2", "disturbance", "n_sub-3-disturbance-payload"],
)
def test_the_env_steps_the_physics_as_the_loop_does(changes):
    # Without MuJoCo's control callback: the hold over the physics steps, each step's
    # disturbance and the payload as `engines.MujocoSingle` applies them.
    sc = spec.load().replace(**changes)
    env = TrackingEnv(sc)
    ret, info = _episode(env, LawPolicy("pd", env))
    trace = simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])))
    assert -ret == pytest.approx(metrics.of_trace(trace)["iae"], rel=1e-12)


# -- n hinges, the scaled spaces, the episodes, decimation, info (issues 29 and 30) ----------

import warnings  # noqa: E402

from arms import random_arm, random_scenario  # noqa: E402

from arm_control.closed_loop.arms import Arms  # noqa: E402
from arm_control.envs.tracking import FAMILIES, OBSERVATION  # noqa: E402
from arm_control.errors import OptionError  # noqa: E402

_SCENARIOS = __import__("pathlib").Path(__file__).resolve().parents[1] / "scripts" / "scenarios"
TWO = _SCENARIOS / "two_link.toml"
SEVEN = _SCENARIOS / "seven_link.toml"


def _arm_scenario(which, tmp_path, duration=0.2):
    if which in (None, TWO, SEVEN):
        return _short(which, duration)
    arm = random_arm(which)
    return _short(random_scenario(arm, tmp_path, duration=duration))


ARMS = [None, TWO, SEVEN, 3, 11]
ARM_IDS = ["one", "two_link", "seven_link", "random-3", "random-11"]


@pytest.mark.parametrize("which", ARMS, ids=ARM_IDS)
def test_n_hinges_a_law_as_a_policy_returns_minus_its_iae(which, tmp_path):
    # The one-hinge env refused these arms ("ResolvedArm.umax (one number) runs on a
    # single-hinge arm").
    sc = _arm_scenario(which, tmp_path)
    env = TrackingEnv(sc)
    n = sc.arm.n_joints
    assert env.action_space.shape == (n,) and env.action_space.dtype == np.float32
    assert env.observation_space.shape == (len(OBSERVATION) * n,)
    ret, info = _episode(env, LawPolicy("pd", env))
    trace = simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])))
    assert trace.status == "ok"
    assert -ret == pytest.approx(metrics.of_trace(trace)["iae"], rel=1e-12)
    assert info["iae"] == pytest.approx(-ret, rel=1e-12)
    assert info["error"].shape == info["torque"].shape == info["saturated"].shape == (n,)


@pytest.mark.parametrize("which", [None, TWO, SEVEN], ids=["one", "two_link", "seven_link"])
def test_check_env_passes_without_warnings_on_one_two_and_seven_joints(which, monkeypatch):
    from gymnasium.utils.env_checker import check_env

    # Every render mode is made and rendered by the checker: "human" on the fake viewer.
    _FakeViewer().install(monkeypatch)
    env = gym.make(arm_control.envs.ENV_ID, scenario=_short(which, 0.05), render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    # The drawn families too.
    env = gym.make(arm_control.envs.ENV_ID, scenario=_short(which, 0.05), family="randomised")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_the_torque_is_the_action_times_each_joints_umax(tmp_path):
    # A random arm whose [plant] umax is 0.8 of its MJCF's: 1 is that umax, not the
    # ctrlrange, and beyond 1 is clipped to it.
    sc = _arm_scenario(5, tmp_path)
    env = TrackingEnv(sc)
    n = env.n
    np.testing.assert_array_equal(env.umax, np.asarray(sc.arm.umax_per_joint, float))
    a = np.linspace(-0.9, 0.9, n).astype(np.float32)
    env.reset()
    *_, info = env.step(a)
    np.testing.assert_allclose(info["torque"], a.astype(float) * env.umax, rtol=1e-12)
    assert not info["saturated"].any()
    big = np.where(np.arange(n) % 2 == 0, 3.0, -1.0)
    *_, info = env.step(big)
    np.testing.assert_allclose(info["torque"], np.sign(big) * env.umax, rtol=1e-12)
    np.testing.assert_array_equal(info["saturated"], np.ones(n, bool))


def test_the_observation_stays_in_its_box_as_the_arm_diverges():
    env = TrackingEnv(_short(TWO, 2.0).replace(plant={"umax": [1e4, 1e4]}))
    obs, _ = env.reset()
    term = trunc = False
    while not (term or trunc):
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        obs, _, term, trunc, info = env.step(np.ones(2, np.float32))
    assert term and env.observation_space.contains(obs)
    # The blocks are the documented quantities over their scales, clipped.
    env.reset()
    obs, *_ = env.step(np.zeros(2))
    theta, omega, acc, xd, xd_dot, xd_ddot = env.measurement
    blocks = obs.reshape(len(OBSERVATION), 2)
    for row, (name, _, scale) in zip(blocks, OBSERVATION, strict=True):
        value = {"error": theta - xd, "error_dot": omega - xd_dot, "theta": theta,
                 "omega": omega, "acc": acc, "theta_d": xd, "theta_d_dot": xd_dot,
                 "theta_d_ddot": xd_ddot}[name]  # fmt: skip
        np.testing.assert_allclose(row, np.clip(value / scale, -1, 1), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("which", [None, TWO], ids=["one", "two_link"])
def test_reset_seed_draws_an_episode_of_the_family_the_same_each_time(which):
    sc = _short(which, 0.1)
    env = TrackingEnv(sc, family="randomised")
    first, _ = env.reset(seed=4)
    params = env.episode_params
    other, _ = env.reset(seed=5)
    assert env.episode_params != params and not np.array_equal(first, other)
    again, _ = env.reset(seed=4)
    np.testing.assert_array_equal(again, first)
    assert env.episode_params == params
    # Unseeded resets follow np_random: the same sequence after the same seed.
    env.reset(seed=9)
    seq = [env.reset()[0] for _ in range(2)]
    env.reset(seed=9)
    np.testing.assert_array_equal(np.array(seq), np.array([env.reset()[0] for _ in range(2)]))
    # nominal (the default) is the scenario's own episode, whatever the seed.
    nominal = TrackingEnv(sc)
    a, _ = nominal.reset(seed=1)
    b, _ = nominal.reset(seed=2)
    np.testing.assert_array_equal(a, b)
    own = Arms.of(sc)
    np.testing.assert_array_equal(nominal.episode.theta0, own.theta0)
    assert nominal.episode_params is None


@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "nominal"])
@pytest.mark.parametrize("which", [None, TWO], ids=["one", "two_link"])
def test_a_drawn_episode_is_the_comparisons_episode(family, which):
    # The env's episode of seed s is episode 0 of `episodes.draw(variant, 1, s, family)`,
    # run as `simulate` runs that arm (the payload and the noise included).
    from arm_control.experiments import episodes, ladder

    base = _short(which, 0.6).replace(payload={"time": 0.3})
    env = TrackingEnv(base, family=family)
    sc = base if family == "randomised" else ladder.variant(base, family)
    eps = episodes.draw(sc, 1, 17, family)
    policy = LawPolicy("pd", env)
    obs, _ = env.reset(seed=17)
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        total += r
        done = term or trunc
    arms = eps.arms(sc)
    trace = simulate(sc, factory.build("pd", sc, factory.Models.load(sc, ["pd"])), arm=arms)
    assert -total == pytest.approx(metrics.of_trace(trace)["iae"], rel=1e-12)
    assert env.episode_params == {"seed": 17, **eps.params(0)}


def test_an_unknown_family_or_decimation_is_refused_in_one_line():
    with pytest.raises(OptionError, match=r"^family must be one of nominal, .*, got 'nominl'$"):
        TrackingEnv(_short(duration=0.01), family="nominl")
    for bad in (0, 2.0, True, -3):
        with pytest.raises(OptionError, match=r"^decimation must be an integer"):
            TrackingEnv(_short(duration=0.01), decimation=bad)


def test_decimation_holds_the_action_over_k_ticks_and_still_sums_to_minus_iae():
    sc = _short(TWO, 0.105)
    k = 20
    slow, fast = TrackingEnv(sc, decimation=k), TrackingEnv(sc)
    assert slow.episode_steps == 6 and fast.episode_steps == sc.ticks == 105
    actions = np.random.default_rng(0).uniform(-1, 1, (6, 2))
    slow.reset()
    fast.reset()
    total_slow = total_fast = 0.0
    for i, a in enumerate(actions):
        obs, r, term, trunc, info = slow.step(a)
        total_slow += r
        for _ in range(k):
            obs_f, r_f, term_f, trunc_f, info_f = fast.step(a)
            total_fast += r_f
            if trunc_f:
                break
        np.testing.assert_array_equal(obs, obs_f)
        assert (term, trunc) == (term_f, trunc_f) == (False, i == 5)
    assert total_slow == pytest.approx(total_fast, rel=1e-12)
    assert -total_slow == pytest.approx(info["iae"], rel=1e-12)


def test_max_episode_steps_is_registered_and_make_sets_the_episodes_own():
    assert gym.spec(arm_control.envs.ENV_ID).max_episode_steps == spec.load().ticks == 10_000
    env = gym.make(arm_control.envs.ENV_ID)
    assert env.spec.max_episode_steps == 10_000
    sc = _short(TWO, 0.5)
    env = arm_control.envs.make(scenario=sc, decimation=20)
    assert env.spec.max_episode_steps == 25 == env.unwrapped.episode_steps
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        *_, term, trunc, _ = env.step(env.action_space.sample() * 0)
        steps += 1
        assert not term
    assert steps == 25


def test_info_gives_the_error_the_applied_torque_and_the_saturation():
    env = TrackingEnv(_short(TWO, 0.05))
    obs, info = env.reset()
    assert set(info) == {"iae", "t", "error", "torque", "saturated"}
    np.testing.assert_array_equal(info["error"], env.measurement[0] - env.measurement[3])
    a = np.array([0.5, -1.5])
    obs, r, _, _, info = env.step(a)
    theta, *_, xd = env.measurement[:4]
    np.testing.assert_array_equal(info["error"], theta - xd)
    d = env._plant.data
    np.testing.assert_array_equal(info["torque"], d.qfrc_actuator[env._plant.dofs])
    np.testing.assert_allclose(info["torque"], [0.5 * 14.0, -3.0], rtol=1e-12)
    np.testing.assert_array_equal(info["saturated"], [False, True])
    assert info["iae"] == pytest.approx(-r) and info["t"] == pytest.approx(env.dt)


def test_human_mode_is_refused_in_one_line_without_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(OptionError, match=r'^render_mode="human" needs a display') as info:
        TrackingEnv(_short(duration=0.01), render_mode="human")
    assert "\n" not in str(info.value)


class _FakeViewer:
    """MuJoCo's passive viewer replaced by a recorder of what it was shown: there is no
    display here, and the real one is never called without one (it ends the process)."""

    def __init__(self):
        import contextlib

        shown = self.shown = []

        class Handle:
            user_scn = type("Scene", (), {"ngeom": 0})()

            def __init__(self, model, data):
                self.data = data

            def lock(self):
                return contextlib.nullcontext()

            def sync(self):
                shown.append(self.data.qpos.copy())

            def close(self):
                shown.append("closed")

        self.handle = Handle

    def install(self, monkeypatch):
        import mujoco.viewer

        monkeypatch.setenv("DISPLAY", ":99")
        # A display that opens: the probe of a real one (a child opening GLFW) is the
        # viewer's own test's business.
        monkeypatch.setattr("arm_control.outputs.viewer.check_display", lambda: None)
        monkeypatch.setattr(mujoco.viewer, "launch_passive", self.handle)
        monkeypatch.setattr("arm_control.outputs.video.add_ghost", lambda *a: None)
        return self.shown


def test_human_mode_brings_the_live_viewer_to_each_tick(monkeypatch):
    import time

    shown = _FakeViewer().install(monkeypatch)
    env = TrackingEnv(_short(TWO, 0.1), render_mode="human")
    env.reset()
    start = time.perf_counter()
    for _ in range(100):
        env.step(np.zeros(2))
    assert time.perf_counter() - start >= 0.09  # in real time: 0.1 s of the arm
    assert 2 <= len(shown) <= 10  # at 30 frames a second at most
    time.sleep(0.04)
    env.render()
    np.testing.assert_array_equal(shown[-1][env._plant.qpos_adrs], env.measurement[0])
    env.close()
    assert shown[-1] == "closed"
    env.close()  # twice is allowed


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_on_two_links_with_drawn_episodes(mode):
    sc = _short(TWO, 0.05)
    envs = gym.make_vec(
        arm_control.envs.ENV_ID, num_envs=2, vectorization_mode=mode, scenario=sc,
        family="randomised", decimation=5,
    )  # fmt: skip
    try:
        obs, info = envs.reset(seed=3)
        assert obs.shape == (2, 16) and obs.dtype == np.float32
        alone = [TrackingEnv(sc, family="randomised", decimation=5) for _ in range(2)]
        np.testing.assert_array_equal(
            obs, np.stack([e.reset(seed=3 + i)[0] for i, e in enumerate(alone)])
        )
        for _ in range(3):
            a = np.full((2, 2), 0.3, np.float32)
            obs, rew, term, trunc, info = envs.step(a)
            want = [e.step(a[i]) for i, e in enumerate(alone)]
            np.testing.assert_array_equal(obs, np.stack([w[0] for w in want]))
            np.testing.assert_array_equal(rew, [w[1] for w in want])
            assert info["torque"].shape == (2, 2)
    finally:
        envs.close()


@pytest.mark.parametrize("tick", [0, 5])
def test_a_state_mujoco_resets_ends_the_episode_at_that_tick(tick):
    # A velocity past mjMAXVAL: MuJoCo warns and resets the arm (its clock too) by itself.
    env = TrackingEnv(_short(TWO, 0.05))
    env.reset()
    for _ in range(tick):
        env.step(np.zeros(2))
    env._plant.data.qvel[:] = 1e11
    obs, _, term, trunc, info = env.step(np.zeros(2))
    assert term and not trunc and info["reason"] == "MuJoCo flagged a bad state and reset it"
    assert info["t"] == pytest.approx((tick + 1) * env.dt)
    assert env.observation_space.contains(obs)
