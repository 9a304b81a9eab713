"""A preallocated replay buffer of flat transitions, saved and restored whole for ``--resume``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch


class ReplayBuffer:
    """Ring buffer of (obs, action, reward, next_obs, terminated), float32, uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0

    @classmethod
    def for_env(cls, capacity: int, env: Any) -> ReplayBuffer:
        """A buffer sized for a flat env's observations and actions."""
        return cls(capacity, int(np.prod(env.observation_space.shape)), int(env.action_space.shape[0]))

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray, terminated: bool) -> None:
        i = self.pos
        self.obs[i], self.actions[i], self.rewards[i] = obs, action, reward
        self.next_obs[i], self.terminated[i] = next_obs, float(terminated)
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        """A uniform batch with replacement (integers, never a permutation of the whole buffer)."""
        idx = rng.integers(0, self.size, size=batch)
        return tuple(
            torch.from_numpy(a[idx]) for a in (self.obs, self.actions, self.rewards, self.next_obs, self.terminated)
        )

    def save(self, path: Path) -> None:
        """Write the filled part to ``path`` (.npz)."""
        n = self.size
        np.savez(
            path,
            obs=self.obs[:n],
            next_obs=self.next_obs[:n],
            actions=self.actions[:n],
            rewards=self.rewards[:n],
            terminated=self.terminated[:n],
            pos=self.pos,
        )

    def load(self, path: Path) -> None:
        """Restore what :meth:`save` wrote."""
        with np.load(path) as data:
            n = len(data["rewards"])
            if n > self.capacity or data["obs"].shape[1] != self.obs.shape[1]:
                raise ValueError(f"{path} does not fit this buffer ({n} x {data['obs'].shape[1]})")
            for name in ("obs", "next_obs", "actions", "rewards", "terminated"):
                getattr(self, name)[:n] = data[name]
            # A buffer saved full continues its ring; one loaded into a larger buffer (a run given a
            # larger budget) continues after its last row, as if it had had that capacity throughout.
            self.size, self.pos = n, int(data["pos"]) if n == self.capacity else n
