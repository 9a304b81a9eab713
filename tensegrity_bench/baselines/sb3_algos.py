"""PPO and TD3 through Stable-Baselines3 with the paper's shared settings, on the same envs.

Shared with the SAC runs: learning rate 3e-4, discount 0.99, batch 128, MLP 2 x 128 (ReLU) for
actor and critic, the same curve.csv / checkpoint / policy.pt layout (see rundir). TD3 also shares
the replay size, warm-up, Polyak rate and one update per step. PPO collects whole rollouts of
``n_steps``, so its budget rounds up to a multiple of 2048 env steps (100k -> 100,352).

Resume is exact: a checkpoint is taken only where SB3's loop is between a collected rollout and the
next (PPO: between rollouts; TD3: before the first step after an episode ended) and holds, beside
SB3's model (and TD3's replay buffer), the training env's state mid-episode
(:meth:`TensegrityEnv.get_state`, the time limit's and the episode monitor's counters), SB3's last
observation, the torch, numpy, Python and action-space random states and the curve's running
episode; a resumed run writes the same curve as an unbroken one.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from pydantic import NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt

from tensegrity_bench import __version__
from tensegrity_bench.baselines import device as devices
from tensegrity_bench.baselines import rundir
from tensegrity_bench.baselines.rundir import Bars, Fraction
from tensegrity_bench.baselines.sac import episode_seed
from tensegrity_bench.envs import make
from tensegrity_bench.policy import Policy, export_sb3


@dataclass
class SB3Config:
    """A PPO or TD3 run (written to config.json)."""

    algo: str = "ppo"  # "ppo" or "td3"
    task: str = "tracking"
    version: NonNegativeInt = 1  # task version, env tbench/<Task>-v<version> (config.json files before v1 lack it: 0)
    task_kwargs: dict[str, Any] = field(default_factory=dict)  # the task's keywords (v1: alive=False, weights)
    morphology: str | None = None  # an MJCF file (graph JSON beside it) to train on instead of the family's
    bars: Bars = 3
    steps: PositiveInt = 100_000
    seed: NonNegativeInt = 0
    hidden: PositiveInt = 128
    lr: PositiveFloat = 3e-4
    gamma: Fraction = 0.99
    batch_size: PositiveInt = 128
    buffer_size: PositiveInt = 1_000_000  # TD3
    warmup: NonNegativeInt = 256  # TD3 learning_starts
    tau: Fraction = 0.005  # TD3
    n_steps: PositiveInt = 2048  # PPO rollout length (SB3 default)
    eval_every: NonNegativeInt = 10_000
    checkpoint_minutes: NonNegativeFloat = 5.0
    snapshot_every: NonNegativeInt = 0  # env steps between policy snapshots (snapshots/policy-STEP.pt); 0: none
    threads: PositiveInt = 2
    device: str = "cpu"  # SB3's device: cpu or cuda[:N] (config.json files before it lack it: cpu)
    tbench_version: str = field(default=__version__)


def _tb_dir(tensorboard: Path | None) -> str | None:
    """SB3's ``tensorboard_log`` argument: the folder as text, or None for no TensorBoard."""
    return None if tensorboard is None else str(tensorboard)


def _make_model(config: SB3Config, env: gym.Env, tensorboard: Path | None = None) -> Any:
    from stable_baselines3 import PPO, TD3

    net = [config.hidden, config.hidden]
    common: dict[str, Any] = {
        "learning_rate": config.lr,
        "gamma": config.gamma,
        "batch_size": config.batch_size,
        "seed": config.seed,
        "tensorboard_log": _tb_dir(tensorboard),
        "device": config.device,
    }
    if config.algo == "ppo":
        return PPO("MlpPolicy", env, n_steps=config.n_steps, policy_kwargs={"net_arch": net}, verbose=0, **common)
    return TD3(
        "MlpPolicy",
        env,
        buffer_size=min(config.buffer_size, config.steps),
        learning_starts=config.warmup,
        tau=config.tau,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": net},
        verbose=0,
        **common,
    )


def train_sb3(
    config: SB3Config, run: Path, resume: bool = False, on_progress: Any = None, tensorboard: Path | None = None
) -> Path:
    """Train with SB3, writing the same curve and checkpoints as the SAC runs; returns policy.pt.

    ``tensorboard``: a folder for SB3's own TensorBoard logger (``DIR/<run name>_1``).
    """
    from stable_baselines3 import PPO, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(config.threads)
    where = {"bars": config.bars, "morphology": config.morphology}
    env = Monitor(make(config.task, config.version, **where, **config.task_kwargs))
    eval_env = make(config.task, config.version, **where, **config.task_kwargs)
    cls: Any = PPO if config.algo == "ppo" else TD3
    ckpt = run / "checkpoint"
    running: dict[str, Any] = {"ep_return": 0.0, "ep_len": 0, "recent": []}
    if resume:
        model = cls.load(
            ckpt / "model.zip", env=env, tensorboard_log=_tb_dir(tensorboard), force_reset=False, device=config.device
        )
        if config.algo == "td3":
            model.load_replay_buffer(ckpt / "replay.pkl")
        state = torch.load(ckpt / "state.pt", weights_only=False, map_location="cpu")
        done_steps, wall_offset, episode = state["step"], state["wall_time_s"], state["episode"]
        running = _restore_loop(model, env, state["loop"], config.device)
    else:
        model = _make_model(config, env, tensorboard)
        done_steps, wall_offset, episode = 0, 0.0, 0
    curve = rundir.Curve(run, resume_step=done_steps if resume else None)
    digest = env.unwrapped.morphology.digest  # type: ignore[attr-defined]
    start = time.perf_counter()

    class Recorder(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ep_return, self.ep_len, self.episode = running["ep_return"], running["ep_len"], episode
            self.recent: list[float] = list(running["recent"])
            self.mark, self.mark_step, self.last_ckpt = start, done_steps, start
            self.episode_ended = False

        def _on_step(self) -> bool:
            step = int(self.model.num_timesteps)
            self.ep_return += float(self.locals["rewards"][0])
            self.ep_len += 1
            if self.locals["dones"][0]:
                self.episode += 1
                now = time.perf_counter()
                sps = (step - self.mark_step) / max(now - self.mark, 1e-9)
                self.mark, self.mark_step = now, step
                self.recent = [*self.recent[-9:], self.ep_return]
                curve.append(
                    step=step,
                    wall_time_s=round(wall_offset + now - start, 3),
                    episodic_return=round(self.ep_return, 4),
                    episode_length=self.ep_len,
                    sps=round(sps, 1),
                )
                if on_progress is not None:
                    on_progress(step, sps, float(np.mean(self.recent)))
                self.ep_return, self.ep_len = 0.0, 0
                self.episode_ended = True
            if rundir.snapshot_due(config, step):
                path = rundir.snapshot_path(run, step)
                export_sb3(self.model, path, config.task, config.bars, f"{run.name}@{step}", config.version, digest)
            if step % config.eval_every == 0:
                curve.append(
                    step=step,
                    wall_time_s=round(wall_offset + time.perf_counter() - start, 3),
                    eval_return=round(_eval(self.model, eval_env, episode_seed(config.seed, step, 1)), 4),
                )
            return True

        def _on_rollout_start(self) -> None:
            # Checkpoints only between a rollout's update and the next rollout (TD3 collects one
            # step per rollout: there, only after an episode ended, to keep them few). A resumed run
            # then continues SB3's loop where it was: same curve, same last step.
            step = int(self.model.num_timesteps)
            if step > done_steps and (config.algo == "ppo" or self.episode_ended):
                self.episode_ended = False
                now = time.perf_counter()
                if now - self.last_ckpt > 60 * config.checkpoint_minutes:
                    loop = _loop_state(self.model, env, self, config.device)
                    _checkpoint(run, self.model, config, step, self.episode, wall_offset + now - start, loop)
                    self.last_ckpt = now

    recorder = Recorder()
    model.learn(
        total_timesteps=config.steps - done_steps,
        callback=recorder,
        reset_num_timesteps=not resume,
        tb_log_name=run.name,
    )
    wall = wall_offset + time.perf_counter() - start
    loop = _loop_state(model, env, recorder, config.device)
    _checkpoint(run, model, config, int(model.num_timesteps), recorder.episode, wall, loop)
    env.close()
    eval_env.close()
    policy = export_sb3(model, run / "policy.pt", config.task, config.bars, run.name, config.version, digest)
    from tensegrity_bench.onnx_policy import from_policy_file

    from_policy_file(Policy(policy), run / "policy.onnx")
    return policy


def _eval(model: Any, env: gym.Env, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def check_resumable(run: Path) -> None:
    """Refuse (one line) a checkpoint written before exact resume: it lacks SB3's loop state."""
    state = torch.load(run / "checkpoint" / "state.pt", weights_only=False, map_location="cpu")
    if "loop" not in state:
        raise rundir.RunDirError(
            f"--resume {run}: the checkpoint predates exact PPO/TD3 resume (no loop state); train it again with --out"
        )


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit:
    while not isinstance(env, gym.wrappers.TimeLimit):
        env = env.env  # type: ignore[attr-defined]
    return env


def _loop_state(model: Any, env: Any, recorder: Any, device: str) -> dict[str, Any]:
    """What SB3's loop holds outside its model file (see module docstring)."""
    return {
        "env": env.unwrapped.get_state(),  # type: ignore[attr-defined]
        "elapsed_steps": _time_limit(env)._elapsed_steps,
        "monitor_rewards": list(env.rewards),
        "last_obs": model._last_obs,
        "last_episode_starts": model._last_episode_starts,
        "torch_rng": torch.get_rng_state(),
        "cuda_rng": devices.rng_state(device),
        "numpy_rng": np.random.get_state(),
        "python_rng": random.getstate(),
        "action_space_rng": model.action_space.np_random.bit_generator.state,
        "running": {"ep_return": recorder.ep_return, "ep_len": recorder.ep_len, "recent": list(recorder.recent)},
    }


def _restore_loop(model: Any, env: Any, loop: dict[str, Any], device: str) -> dict[str, Any]:
    """Put SB3's loop back where :func:`_loop_state` found it; returns the curve's running episode."""
    env.reset()  # the wrappers' "reset first" flags; the state below replaces the episode it drew
    env.unwrapped.set_state(loop["env"])  # type: ignore[attr-defined]
    _time_limit(env)._elapsed_steps = loop["elapsed_steps"]
    env.rewards = list(loop["monitor_rewards"])
    model._last_obs, model._last_episode_starts = loop["last_obs"], loop["last_episode_starts"]
    torch.set_rng_state(loop["torch_rng"])
    devices.set_rng_state(device, loop.get("cuda_rng", []))
    np.random.set_state(loop["numpy_rng"])
    random.setstate(loop["python_rng"])
    model.action_space.np_random.bit_generator.state = loop["action_space_rng"]
    return dict(loop["running"])


def _checkpoint(
    run: Path, model: Any, config: SB3Config, step: int, episode: int, wall_time_s: float, loop: dict[str, Any]
) -> None:
    staging = rundir.new_staging(run)
    model.save(staging / "model.zip")
    if config.algo == "td3":
        model.save_replay_buffer(staging / "replay.pkl")
    torch.save({"step": step, "episode": episode, "wall_time_s": wall_time_s, "loop": loop}, staging / "state.pt")
    rundir.commit_checkpoint(run, staging)
