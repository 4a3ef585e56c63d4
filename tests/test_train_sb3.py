"""scripts/train_sb3.py: a stable-baselines3 agent trained on the env learns, and is seeded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip(
    "stable_baselines3", reason="stable-baselines3 is a docs/test extra: pip install '.[rl]'"
)

import script_module

from arm_control.scenario import spec  # noqa: E402

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_sb3.py"


def _script():
    return script_module.load("train_sb3")


def _scenario():
    return spec.load().replace(run={"duration": 1.0})


def _params(model):
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


@pytest.mark.slow
def test_ppo_on_make_vec_improves_the_return_and_is_seeded():
    import arm_control.envs as envs

    t = _script()
    sc = _scenario()
    evaluation = envs.make(scenario=sc, decimation=20)
    untrained = t.make_model("ppo", t.make_envs(4, 0, scenario=sc), 0)
    before = t.episode_iae(untrained, evaluation)
    model, run = t.train("ppo", 6000, envs=4, seed=0, scenario=sc)
    after = t.episode_iae(model, evaluation)
    assert run["steps"] >= 6000
    assert after < 0.8 * before, (before, after)
    # Seeded: the same seed trains the same weights, another seed others.
    again, _ = t.train("ppo", 1000, envs=4, seed=1, scenario=sc)
    same, _ = t.train("ppo", 1000, envs=4, seed=1, scenario=sc)
    np.testing.assert_array_equal(_params(again), _params(same))
    assert not np.array_equal(_params(again), _params(model))


def test_a_bad_option_is_refused_in_one_line(capsys):
    t = _script()
    assert t.main(["--steps", "0"]) == 2
    assert t.main(["--family", "nominl"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "train_sb3: --steps and --envs must be >= 1 and --minutes > 0"
    assert err[1].startswith("train_sb3: family must be one of nominal, ")
