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
    assert env.action_space.high[0] == 4.0 and env.action_space.low[0] == -4.0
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
    env = TrackingEnv(_short(duration=0.01))
    d = None
    for action, ctrl in (
        ([0.5], 0.5),
        (np.array([3], dtype=np.int64), 3.0),
        (np.array([2.0], dtype=np.float32), 2.0),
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

    with pytest.raises(OptionError, match=r"one of None, 'rgb_array', got 'human'"):
        TrackingEnv(_short(duration=0.1), render_mode="human")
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
    return np.random.default_rng(seed).uniform(-11, 11, size=(ticks, 1))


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
    assert env.action_space.contains(np.array([ctrl]))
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
