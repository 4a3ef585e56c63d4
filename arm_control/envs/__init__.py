"""Gymnasium environments (the optional extra `arm-control[gym]`).

`import arm_control.envs` registers `arm_control/Tracking-v0`:

    import gymnasium as gym
    import arm_control.envs  # noqa: F401  (registers the id)
    env = gym.make("arm_control/Tracking-v0", scenario="my_arm/scenario.toml")
"""

from __future__ import annotations

try:
    from gymnasium.envs.registration import register, registry
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("arm_control.envs needs gymnasium: pip install 'arm-control[gym]'") from exc

from arm_control.envs.tracking import InvalidAction, TrackingEnv

__all__ = ["ENV_ID", "InvalidAction", "TrackingEnv"]

#: The registered, versioned id.
ENV_ID = "arm_control/Tracking-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="arm_control.envs.tracking:TrackingEnv")
