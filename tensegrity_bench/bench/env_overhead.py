"""Env overhead benchmark: TensegrityEnv.step against bare ``mujoco.mj_step`` on the same model.

Both sides run the same number of control steps with the same 20 physics substeps and the same
pre-drawn actions, in the same process, alternating rounds so that machine drift hits both; the
figure that matters is the ratio. Both are single-threaded and CPU-bound, so they are timed in
process CPU time: on a shared virtual machine, wall time also counts the time other guests took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np


@dataclass(frozen=True)
class EnvOverhead:
    """Best-of-rounds throughput of both sides, control steps per second."""

    env_id: str
    bars: int
    obs_mode: str
    raw_steps_per_s: float
    env_steps_per_s: float

    @property
    def overhead(self) -> float:
        """Extra time per step of the env over bare MuJoCo, as a fraction (0.1 = 10 %)."""
        return self.raw_steps_per_s / self.env_steps_per_s - 1.0


def measure(
    env_id: str = "tbench/Tracking-v0", bars: int = 3, obs_mode: str = "flat", steps: int = 2000, rounds: int = 3
) -> EnvOverhead:
    """Time ``steps`` control steps per side, ``rounds`` times alternating; keep each side's best."""
    env = gym.make(env_id, bars=bars, obs_mode=obs_mode, max_episode_steps=steps + 1).unwrapped
    robot = env.robot
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, robot.n_act)).astype(np.float32)
    lengths = np.stack([robot.command_lengths(a) for a in actions])
    model, data, substeps = robot.model, mujoco.MjData(robot.model), robot.substeps
    best_raw = best_env = 0.0
    for _ in range(rounds):
        env.reset(seed=0)
        data.qpos[:], data.qvel[:], data.act[:] = robot.data.qpos, robot.data.qvel, robot.data.act
        start = time.process_time()
        for k in range(steps):
            data.ctrl[:] = lengths[k]
            mujoco.mj_step(model, data, substeps)
        best_raw = max(best_raw, steps / (time.process_time() - start))
        env.reset(seed=0)
        start = time.process_time()
        for k in range(steps):
            env.step(actions[k])
        best_env = max(best_env, steps / (time.process_time() - start))
    env.close()
    return EnvOverhead(env_id, bars, obs_mode, best_raw, best_env)
