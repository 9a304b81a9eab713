"""Physics check against the learning-speed anchor of ../shared/PERFORMANCE.md.

An unmodified Stable-Baselines3 SAC (MLP 128x128, batch 128) on the 3-bar prism, rewarded for
moving away from its start (50 per metre of outward progress, minus the task's control cost),
should roll within about 100k env steps (10-s return ~45 at 25k, ~72 at 50k). A task env that
learns far slower deserves a look at its physics, scaling or reward.

    .venv/bin/python baselines/v0/anchor_check.py --steps 50000

Prints, every 12,500 steps, the deterministic 10-s return and the distance rolled of 3 episodes.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

import tensegrity_bench  # noqa: F401  (registers the envs)

OUTWARD_WEIGHT = 50.0  # per metre, as the paper's lambda_1


class Outward(gym.Wrapper):
    """Reward = OUTWARD_WEIGHT x (growth of the CoM's distance from the start) - control cost."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        self._distance = 0.0
        return obs, info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        obs, _, terminated, truncated, info = self.env.step(action)
        distance = float(np.linalg.norm(info["com_xy"] - info["start_xy"]))
        reward = OUTWARD_WEIGHT * (distance - self._distance) - info["reward_ctrl"]
        self._distance = distance
        return obs, reward, terminated, truncated, info


def _make() -> gym.Env:
    return Outward(gym.make("tbench/Tracking-v0", bars=3))


def _deterministic(model: SAC, env: gym.Env, episodes: int = 3) -> list[tuple[float, float]]:
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=1000 + k)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(model.predict(obs, deterministic=True)[0])
            total += reward
            done = terminated or truncated
        out.append((total, float(np.linalg.norm(info["com_xy"] - info["start_xy"]))))
    return out


class _Report(BaseCallback):
    def __init__(self, env: gym.Env, every: int) -> None:
        super().__init__()
        self.env, self.every, self.start = env, every, time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            runs = _deterministic(self.model, self.env)
            returns = " ".join(f"{r:6.1f}" for r, _ in runs)
            rolled = " ".join(f"{d:4.2f}" for _, d in runs)
            wall = time.perf_counter() - self.start
            print(f"{self.num_timesteps:7d} steps {wall:6.0f} s  return {returns}  rolled (m) {rolled}", flush=True)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = SAC(
        "MlpPolicy",
        _make(),
        learning_rate=3e-4,
        batch_size=128,
        buffer_size=1_000_000,
        learning_starts=256,
        policy_kwargs={"net_arch": [128, 128]},
        seed=args.seed,
        device="cpu",
    )
    model.learn(args.steps, callback=_Report(_make(), every=12_500))


if __name__ == "__main__":
    main()
