"""Train a stable-baselines3 agent (SAC or PPO) on arm_control/Tracking-v0 and score it.

    .venv/bin/pip install 'arm-control[rl]'     # stable-baselines3 (not a dependency)
    .venv/bin/python scripts/train_sb3.py [--algo ppo|sac] [--steps N] [--minutes M]
        [--envs E] [--decimation K] [--family NAME] [--scenario TOML] [--duration S]
        [--seed S] [--out DIR] [--no-plan]

The agent acts every K control ticks (default 20: 50 Hz at the default arm's 1 kHz) on E
environments (`stable_baselines3.common.env_util.make_vec_env`, seeded), each episode drawn
from the family (default nominal: the scenario's own episode), for N agent steps or M
minutes of wall time, whichever comes first. Then it runs the trained policy
(deterministic) on the scenario's own episode and prints its IAE beside the AFSMC's, the
afsmc_plan's (unless --no-plan) and the episode's physical limit, each also as a multiple
of the limit. The model is saved to DIR/model.zip (also on Ctrl-C, with what was trained
so far) and the figures to DIR/result.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ALGOS = ("ppo", "sac")


def make_envs(
    n: int, seed: int, *, scenario: Any = None, decimation: int = 20, family: str = "nominal"
) -> Any:
    """E seeded training environments in stable-baselines3's vector form (a DummyVecEnv of
    `arm_control.envs.make`, each with the TimeLimit of its episode)."""
    from stable_baselines3.common.env_util import make_vec_env

    import arm_control.envs as envs

    kwargs = {"scenario": scenario, "decimation": decimation, "family": family}
    return make_vec_env(lambda: envs.make(**kwargs), n_envs=n, seed=seed)


def make_model(algo: str, env: Any, seed: int) -> Any:
    """The agent, with stable-baselines3's defaults but for a shorter PPO rollout (one
    episode of the default arm at 50 Hz per environment) and a SAC that learns from its
    first thousand steps."""
    import stable_baselines3 as sb3

    if algo == "ppo":
        return sb3.PPO("MlpPolicy", env, n_steps=512, batch_size=128, seed=seed, verbose=0)
    return sb3.SAC("MlpPolicy", env, learning_starts=1000, seed=seed, verbose=0)


def episode_iae(model: Any, env: Any) -> float:
    """The IAE of the model's deterministic policy on one episode of `env` (seed 0), rad s."""
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return float(info["iae"])


class _WallClock:
    """A stable-baselines3 callback that stops training after `seconds` of wall time."""

    def __new__(cls, seconds: float) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class WallClock(BaseCallback):  # type: ignore[misc]
            def _on_training_start(self) -> None:
                self.start = time.perf_counter()

            def _on_step(self) -> bool:
                return time.perf_counter() - self.start < seconds

        return WallClock()


def train(
    algo: str,
    steps: int,
    *,
    seconds: float = float("inf"),
    envs: int = 4,
    seed: int = 0,
    scenario: Any = None,
    decimation: int = 20,
    family: str = "nominal",
    keep: list[Any] | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Train `algo` for `steps` agent steps (or `seconds` of wall time); returns the model
    and {steps, wall_s}. The model is put in `keep` once made, so that a caller still has
    it when Ctrl-C stops the training."""
    import torch

    # The environments' steps are most of the work; torch's threads only contend with them
    # (measured on 2 loaded cores: 2,048 PPO steps in 62 s with 2 threads, 10 s with 1).
    torch.set_num_threads(1)
    vec = make_envs(
        envs if algo == "ppo" else 1, seed, scenario=scenario, decimation=decimation,
        family=family,
    )  # fmt: skip
    model = make_model(algo, vec, seed)
    if keep is not None:
        keep.append(model)
    start = time.perf_counter()
    try:
        model.learn(total_timesteps=steps, callback=_WallClock(seconds))
    finally:
        vec.close()
    return model, {"steps": int(model.num_timesteps), "wall_s": time.perf_counter() - start}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=ALGOS, default="ppo")
    parser.add_argument("--steps", type=int, default=200_000, help="agent steps, at most")
    parser.add_argument("--minutes", type=float, default=10.0, help="wall time, at most")
    parser.add_argument("--envs", type=int, default=4, help="environments (PPO)")
    parser.add_argument("--decimation", type=int, default=20, help="control ticks a step")
    parser.add_argument("--family", default="nominal", help="the training episodes' family")
    parser.add_argument("--scenario", default=None, help="scenario TOML (the default arm)")
    parser.add_argument("--duration", type=float, default=None, help="episode length, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("train_sb3"))
    parser.add_argument("--no-plan", action="store_true", help="skip afsmc_plan's IAE")
    args = parser.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("train_sb3: needs stable-baselines3: pip install 'arm-control[rl]'", file=sys.stderr)
        return 2
    import arm_control.envs as envs
    from arm_control.errors import ArmControlError
    from arm_control.scenario import spec

    try:
        if args.steps < 1 or args.envs < 1 or not args.minutes > 0:
            raise ArmControlError("--steps and --envs must be >= 1 and --minutes > 0")
        sc = spec.load(args.scenario)
        if args.duration is not None:
            sc = sc.replace(run={"duration": args.duration})
        # Checked before any training: the options, the family, the arm.
        evaluation = envs.make(scenario=sc, decimation=args.decimation)
        envs.make(scenario=sc, decimation=args.decimation, family=args.family).close()
    except ArmControlError as exc:
        print(f"train_sb3: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print(
        f"training {args.algo} on {sc.name} ({sc.arm.n_joints} joints, {args.family} episodes, "
        f"{1 / (args.decimation * sc.run.control_dt):g} Hz) for {args.steps} steps or "
        f"{args.minutes:g} min",
        file=sys.stderr,
    )
    keep: list[Any] = []
    try:
        model, run = train(
            args.algo, args.steps, seconds=60 * args.minutes, envs=args.envs, seed=args.seed,
            scenario=sc, decimation=args.decimation, family=args.family, keep=keep,
        )  # fmt: skip
    except KeyboardInterrupt:
        if keep:
            keep[0].save(args.out / "model.zip")
            print(f"train_sb3: interrupted; the model so far is in {args.out / 'model.zip'}",
                  file=sys.stderr)  # fmt: skip
        return 130
    model.save(args.out / "model.zip")
    agent = episode_iae(model, evaluation)
    scale = evaluation.unwrapped
    figures: dict[str, Any] = {"agent": agent, "afsmc": scale.afsmc_iae()}
    if not args.no_plan:
        figures["afsmc_plan"] = scale.law_iae("afsmc_plan")
    figures["limit"] = limit = scale.physical_limit()
    result = {
        "algo": args.algo,
        "scenario": sc.name,
        "seed": args.seed,
        "decimation": args.decimation,
        "family": args.family,
        **run,
        "iae": figures,
        "over_limit": {k: v / limit for k, v in figures.items()},
    }
    (args.out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"trained {run['steps']} steps in {run['wall_s']:.0f} s")
    print("| who | IAE (rad s) | x limit |")
    print("|---|---:|---:|")
    for k, v in figures.items():
        print(f"| {k} | {v:.4f} | {v / limit:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
