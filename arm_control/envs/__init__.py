"""Gymnasium environments (the optional extra `arm-control[gym]`).

`import arm_control.envs` registers `arm_control/Tracking-v0`, whose registered
`max_episode_steps` is the default scenario's episode (10 s at 1 kHz: 10,000 steps):

    import gymnasium as gym
    import arm_control.envs  # noqa: F401  (registers the id)
    env = gym.make("arm_control/Tracking-v0")
    env = arm_control.envs.make(scenario="my_arm/scenario.toml", decimation=20)

`make` is `gym.make` with `max_episode_steps` set to the given episode's own steps (its
ticks over the decimation), which `gym.make` cannot know for another scenario.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium as gym
    from gymnasium.envs.registration import register, registry
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("arm_control.envs needs gymnasium: pip install 'arm-control[gym]'") from exc

from arm_control.envs.tracking import InvalidAction, TrackingEnv, steps_of

__all__ = ["ENV_ID", "InvalidAction", "TrackingEnv", "make", "max_episode_steps"]

#: The registered, versioned id.
ENV_ID = "arm_control/Tracking-v0"


def max_episode_steps(scenario: Any = None, decimation: int = 1) -> int:
    """The steps of an episode of `scenario` (a path, a `Scenario` or None for the
    default) at `decimation` control ticks a step."""
    from arm_control.scenario import spec
    from arm_control.scenario.spec import Scenario

    sc = scenario if isinstance(scenario, Scenario) else spec.load(scenario)
    return steps_of(sc, decimation)


def make(**kwargs: Any) -> gym.Env[Any, Any]:
    """`gymnasium.make(ENV_ID, **kwargs)` with the TimeLimit of the episode it makes.

    Raises:
        OptionError, ScenarioError: as `TrackingEnv` does.
    """
    steps = max_episode_steps(kwargs.get("scenario"), kwargs.get("decimation", 1))
    return gym.make(ENV_ID, max_episode_steps=steps, **kwargs)


if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="arm_control.envs.tracking:TrackingEnv",
        max_episode_steps=max_episode_steps(),
    )
