"""Env overhead benchmark: TensegrityEnv.step against bare ``mujoco.mj_step`` on the same model.

Both sides follow the *same trajectory*: after each reset the raw side steps an exact copy of the
env's ``MjData`` with the same length commands and the same 20 physics substeps, so contacts and
solver work are identical (checked: the final states are bit-equal). They run in lockstep blocks
of a few control steps, alternating which side goes first, so that machine drift and cache state
hit both alike; the ratio of the summed times is the figure. Both are single-threaded and
CPU-bound, so they are timed in process CPU time: on a shared virtual machine, wall time also
counts the time other guests took.

On a model with the motors' torque-speed limit (v1) the raw side is MuJoCo plus that limit (it is
physics: without it the trajectories part), and a third side times bare ``mj_step`` on a copy of
the same states without it, which gives the limit's share of a control step.
"""

from __future__ import annotations

import copy
import statistics
import time
import typing
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.envs.robot import TorqueSpeedLimit

BLOCK = 10  # control steps per timed block (~4 ms of physics at 3 bars)


@dataclass(frozen=True)
class EnvOverhead:
    """Throughput of both sides over the same trajectories, control steps per second."""

    env_id: str
    bars: int
    obs_mode: str
    raw_steps_per_s: float
    env_steps_per_s: float
    same_trajectory: bool
    unlimited_steps_per_s: float | None = None  # bare mj_step without the torque-speed limit (v1 models)

    @property
    def limit_share(self) -> float | None:
        """The torque-speed limit's share of the raw control step (None: the model has none)."""
        if self.unlimited_steps_per_s is None:
            return None
        return 1.0 - self.raw_steps_per_s / self.unlimited_steps_per_s

    @property
    def overhead(self) -> float:
        """Extra time per step of the env over bare MuJoCo, as a fraction (0.1 = 10 %)."""
        return self.raw_steps_per_s / self.env_steps_per_s - 1.0


def measure(
    env_id: str = "tbench/Tracking-v1", bars: int = 3, obs_mode: str = "flat", steps: int = 500, rounds: int = 9
) -> EnvOverhead:
    """``rounds`` episodes of ``steps`` control steps per side in lockstep blocks; the median round counts.

    The env is TensegrityEnv itself, without the wrappers ``gymnasium.make`` adds (time limit, order
    enforcement, checker): those are Gymnasium's code, a few microseconds a step.
    """
    env: typing.Any = gym.make(env_id, bars=bars, obs_mode=obs_mode, max_episode_steps=steps + 1).unwrapped
    robot = env.robot
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, robot.n_act)).astype(np.float32)
    lengths = np.stack([robot.command_lengths(a) for a in actions])
    model, substeps = robot.model, robot.substeps
    limit = TorqueSpeedLimit.of(model)
    clock = time.process_time_ns
    ratios, raw_rates, free_rates, same = [], [], [], True
    for r in range(rounds):
        env.reset(seed=r)
        data = copy.copy(robot.data)  # the env's exact state, warm start included
        t_raw = t_env = t_free = 0
        for start in range(0, steps, BLOCK):
            block = range(start, min(start + BLOCK, steps))
            if limit is not None:  # bare mj_step from a copy of the same state, the limit off
                free = copy.copy(data)
                limit.release(model)
                t0 = clock()
                for k in block:
                    free.ctrl[:] = lengths[k]
                    mujoco.mj_step(model, free, substeps)
                t_free += clock() - t0
            for side in (0, 1) if (start // BLOCK) % 2 == 0 else (1, 0):
                t0 = clock()
                if side == 1:
                    for k in block:
                        env.step(actions[k])
                    t_env += clock() - t0
                elif limit is None:
                    for k in block:
                        data.ctrl[:] = lengths[k]
                        mujoco.mj_step(model, data, substeps)
                    t_raw += clock() - t0
                else:
                    for k in block:
                        data.ctrl[:] = lengths[k]
                        limit.step(model, data, substeps)
                    t_raw += clock() - t0
        same = same and np.array_equal(data.qpos, robot.data.qpos)
        ratios.append(t_env / t_raw)
        raw_rates.append(steps / (t_raw * 1e-9))
        if limit is not None:
            free_rates.append(steps / (t_free * 1e-9))
    env.close()
    raw = statistics.median(raw_rates)
    free_rate = statistics.median(free_rates) if free_rates else None
    return EnvOverhead(env_id, bars, obs_mode, raw, raw / statistics.median(ratios), same, free_rate)
