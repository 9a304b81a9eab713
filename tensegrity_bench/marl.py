"""PettingZoo view of a task env: one agent per active cable, shared team reward.

Agent ``motor_a_b`` observes its own two end caps (position relative to the robot's centroid and
velocity, 12 values), its current length command (1, m) and the task vector (2): 15 float32s.
Its action is its cable's entry of the single-agent action, in [-1, 1]. All agents get the
single-agent reward and end together.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from tensegrity_bench.envs import TASKS, make
from tensegrity_bench.envs.tasks import TASK_DIM

LOCAL_OBS_DIM = 12 + 1 + TASK_DIM


class TensegrityParallelEnv(ParallelEnv):
    """A tbench task as a cooperative PettingZoo ParallelEnv (see module docstring)."""

    metadata = {"name": "tbench_parallel_v0", "render_modes": ["rgb_array"]}  # noqa: RUF012 (pettingzoo's API)

    def __init__(self, task: str = "tracking", bars: int = 3, render_mode: str | None = None) -> None:
        TASKS.get_or_raise(task)
        self._env = make(task, bars=bars, obs_mode="flat", render_mode=render_mode)
        self.render_mode = render_mode
        inner: Any = self._env.unwrapped
        self._robot = inner.robot
        graph = inner.morphology.graph
        self.possible_agents = list(graph["actuators"])
        self._ends = np.array([[graph["edges"][e]["src"], graph["edges"][e]["dst"]] for e in graph["active_edges"]])
        self._command = self._robot.nominal_length.copy()
        self.agents: list[str] = []

    @functools.cache  # noqa: B019 (one space per agent, for the env's lifetime)
    def observation_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, shape=(LOCAL_OBS_DIM,), dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _local(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        n = self._robot.n_caps
        pos, vel, task = flat[: 3 * n].reshape(n, 3), flat[3 * n : 6 * n].reshape(n, 3), flat[6 * n :]
        out = {}
        for k, agent in enumerate(self.possible_agents):
            a, b = self._ends[k]
            parts = [pos[a], pos[b], vel[a], vel[b], [self._command[k]], task]
            out[agent] = np.concatenate(parts).astype(np.float32)
        return out

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        flat, info = self._env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        self._command = self._robot.nominal_length.copy()
        return self._local(flat), {agent: dict(info) for agent in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        joint = np.array([np.asarray(actions[agent], dtype=np.float32).reshape(-1)[0] for agent in self.agents])
        flat, reward, terminated, truncated, info = self._env.step(joint)
        self._command = info["cmd_length"]
        obs = self._local(flat)
        agents = list(self.agents)
        if terminated or truncated:
            self.agents = []
        return (
            obs,
            {a: float(reward) for a in agents},
            {a: bool(terminated) for a in agents},
            {a: bool(truncated) for a in agents},
            {a: dict(info) for a in agents},
        )

    def render(self) -> np.ndarray | None:
        return self._env.render()  # type: ignore[return-value]  # rgb_array mode: one frame

    def close(self) -> None:
        self._env.close()


def parallel_env(task: str = "tracking", bars: int = 3, render_mode: str | None = None) -> TensegrityParallelEnv:
    """The PettingZoo ParallelEnv for ``task`` on an N-bar prism."""
    return TensegrityParallelEnv(task=task, bars=bars, render_mode=render_mode)
