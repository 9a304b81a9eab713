"""Gymnasium registration of the tbench tasks: ``tbench/<Task>-v<N>``, registered in one place.

v1 (the authors' released code, the default) and v0 (the paper's printed rewards, kept so its
results reproduce); see the version history in :mod:`tensegrity_bench.envs.tensegrity_env`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec

from tensegrity_bench.envs import tasks_v1 as _tasks_v1  # noqa: F401  (registers the v1 tasks)
from tensegrity_bench.envs.tasks import TASKS, Task, register_task, task_versions
from tensegrity_bench.envs.versions import EPISODE_STEPS, LATEST_VERSION

# id -> (task, version, time limit in control steps)
ENV_SPECS: dict[str, tuple[str, int, int]] = {
    "tbench/Tracking-v1": ("tracking", 1, 1000),  # 20 s (authors' code)
    "tbench/TurnCCW-v1": ("turn-ccw", 1, 5000),  # 100 s, the authors' turning training episodes
    "tbench/TurnCW-v1": ("turn-cw", 1, 5000),
    "tbench/Tracking-v0": ("tracking", 0, EPISODE_STEPS),
    "tbench/TurnCCW-v0": ("turn-ccw", 0, EPISODE_STEPS),
    "tbench/TurnCW-v0": ("turn-cw", 0, EPISODE_STEPS),
}
ENV_IDS = {env_id: task for env_id, (task, _, _) in ENV_SPECS.items()}  # id -> task name
TASK_IDS = {(task, version): env_id for env_id, (task, version, _) in ENV_SPECS.items()}  # (task, version) -> id
ENTRY_POINT = "tensegrity_bench.envs.tensegrity_env:TensegrityEnv"

__all__ = [
    "ENV_IDS",
    "ENV_SPECS",
    "LATEST_VERSION",
    "TASKS",
    "TASK_IDS",
    "Task",
    "TensegrityEnv",
    "env_id",
    "episode_steps",
    "make",
    "register_envs",
    "register_task",
]


def __getattr__(name: str) -> Any:
    """``TensegrityEnv`` on first use: importing the ids does not import MuJoCo."""
    if name == "TensegrityEnv":
        from tensegrity_bench.envs.tensegrity_env import TensegrityEnv

        return TensegrityEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register_envs() -> None:
    """Register every tbench env id with Gymnasium (idempotent)."""
    for env_id, (task, version, steps) in ENV_SPECS.items():
        if env_id not in gym.registry:
            kwargs = {"task": task, "version": version}
            gym.register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=steps, kwargs=kwargs)


def episode_steps(task: str, version: int) -> int:
    """The time limit of ``task`` at ``version`` (control steps): its id's, else v0's 500."""
    env = TASK_IDS.get((task, version))
    return ENV_SPECS[env][2] if env else EPISODE_STEPS


def env_id(task: str, version: int | None = None) -> str:
    """The Gymnasium id of a task version (``tbench/Tracking-v1``); a user task's ``tbench/<task>-vN``."""
    if version is None:
        version = task_versions(task)[-1] if task in TASKS else LATEST_VERSION
    return TASK_IDS.get((task, version), f"tbench/{task}-v{version}")


def make(task: str, version: int | None = None, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` by task name and version (default: the task's latest), for any registered task.

    A built-in task goes through its id (``tbench/Tracking-v1`` ...); a user task (``register_task``)
    through an unregistered spec ``tbench/<task>-vN`` with v0's time limit and the same wrappers.

    Raises:
        ValueError: no task of that name or version is registered.
    """
    TASKS.get_or_raise(task)
    versions = task_versions(task)
    version = versions[-1] if version is None else version
    if version not in versions:
        raise ValueError(f"task {task!r} has no version {version}; known: {', '.join(map(str, versions))}")
    if (task, version) in TASK_IDS:
        return gym.make(TASK_IDS[(task, version)], **kwargs)
    spec = EnvSpec(
        id=env_id(task, version),
        entry_point=ENTRY_POINT,
        max_episode_steps=EPISODE_STEPS,
        kwargs={"task": task, "version": version},
    )
    return gym.make(spec, **kwargs)


register_envs()
