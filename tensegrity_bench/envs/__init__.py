"""Gymnasium registration of the tbench tasks: ``tbench/<Task>-v<N>``, registered in one place."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from tensegrity_bench.envs.tasks import TASKS, Task, register_task
from tensegrity_bench.envs.tensegrity_env import EPISODE_STEPS, TensegrityEnv

ENV_IDS = {"tbench/Tracking-v0": "tracking", "tbench/TurnCCW-v0": "turn-ccw", "tbench/TurnCW-v0": "turn-cw"}
TASK_IDS = {task: env_id for env_id, task in ENV_IDS.items()}
ENTRY_POINT = "tensegrity_bench.envs.tensegrity_env:TensegrityEnv"

__all__ = ["ENV_IDS", "TASKS", "TASK_IDS", "Task", "TensegrityEnv", "make", "register_envs", "register_task"]


def register_envs() -> None:
    """Register every tbench env id with Gymnasium (idempotent)."""
    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=EPISODE_STEPS, kwargs={"task": task})


def make(task: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` by task name, for any registered task.

    A built-in task goes through its id (``tbench/Tracking-v0`` ...); a user task (``register_task``)
    through an unregistered spec ``tbench/<task>-v0`` with the same time limit and wrappers.

    Raises:
        ValueError: no task of that name is registered.
    """
    if task in TASK_IDS:
        return gym.make(TASK_IDS[task], **kwargs)
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(sorted(TASKS))}")
    spec = EnvSpec(
        id=f"tbench/{task}-v0", entry_point=ENTRY_POINT, max_episode_steps=EPISODE_STEPS, kwargs={"task": task}
    )
    return gym.make(spec, **kwargs)


register_envs()
