"""Gymnasium registration of the tbench tasks: ``tbench/<Task>-v<N>``, registered in one place."""

from __future__ import annotations

import gymnasium as gym

from tensegrity_bench.envs.tasks import TASKS, Task, register_task
from tensegrity_bench.envs.tensegrity_env import EPISODE_STEPS, TensegrityEnv

ENV_IDS = {"tbench/Tracking-v0": "tracking", "tbench/TurnCCW-v0": "turn-ccw", "tbench/TurnCW-v0": "turn-cw"}

__all__ = ["ENV_IDS", "TASKS", "Task", "TensegrityEnv", "register_envs", "register_task"]


def register_envs() -> None:
    """Register every tbench env id with Gymnasium (idempotent; also the plugin entry point)."""
    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="tensegrity_bench.envs.tensegrity_env:TensegrityEnv",
                max_episode_steps=EPISODE_STEPS,
                kwargs={"task": task},
            )


register_envs()
