"""Split a policy's episodic return into the reward's terms (task progress, yaw, drift, control cost).

    .venv/bin/python baselines/v0/reward_terms.py baselines/v0/runs/g-sac-2-turn-ccw-3bar-s0/policy.pt [...]
    .venv/bin/python baselines/v0/reward_terms.py random:turn-ccw     # uniform random actions, 3 bars
    .venv/bin/python baselines/v0/reward_terms.py --task turn-ccw runs/g-sac-2-turn-ccw-deg-3bar-s0/policy.pt

Runs 5 deterministic episodes (seeds 100-104) of each policy on its own task (or ``--task``) and
its 3-bar prism and prints the mean of each term per episode: for turning, reward_task = yaw term
d (psi_T - psi_0) (rad) + drift potential change; reward_ctrl is the paper's control cost; the
return is reward_task - reward_ctrl summed over the episode.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from tensegrity_bench.envs.tasks import Turning
from tensegrity_bench.envs.tensegrity_env import EPISODE_STEPS, TensegrityEnv
from tensegrity_bench.policy import Policy

EPISODES = 5


def _batch(obs: object) -> object:
    return {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]  # type: ignore[union-attr]


def terms(path: str, task: str | None = None) -> dict[str, float]:
    """Mean per-episode reward terms of a policy file on ``task`` (default: its own; ``random:TASK``: uniform)."""
    if path.startswith("random:"):
        policy, task = None, task or path.removeprefix("random:")
        env = TensegrityEnv(task=task, bars=3, version=0)
    else:
        policy = Policy(path)
        env = TensegrityEnv(
            task=task or policy.meta.task, bars=policy.meta.bars, obs_mode=policy.meta.obs_mode, version=0
        )
        policy.bind(env)
    rng = np.random.default_rng(0)
    sign = env.task.direction if isinstance(env.task, Turning) else 0.0  # 0 for tracking: no yaw term
    rows = []
    for seed in range(100, 100 + EPISODES):
        obs, info = env.reset(seed=seed)
        yaw0, task_sum, ctrl_sum = info["yaw"], 0.0, 0.0
        for _ in range(EPISODE_STEPS):  # the registered 10-s episode
            if policy is None:
                action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
            else:
                action = policy.act(_batch(obs))[0]
            obs, _, terminated, _, info = env.step(action)
            task_sum += info["reward_task"]
            ctrl_sum += info["reward_ctrl"]
            if terminated:
                break
        yaw_term = sign * (info["yaw"] - yaw0)
        drift = float(np.linalg.norm(info["com_xy"] - info["start_xy"]))
        rows.append((task_sum - ctrl_sum, task_sum, yaw_term, task_sum - yaw_term, ctrl_sum, drift))
    mean = np.mean(rows, axis=0)
    names = ("return", "reward_task", "yaw_term_rad", "task_without_yaw", "reward_ctrl", "com_drift_m")
    return dict(zip(names, (float(x) for x in mean), strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("policies", nargs="+")
    parser.add_argument("--task", help="score on this task instead of each policy's own (e.g. a probe's policy)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for path in args.policies:
        try:
            row = terms(path, args.task)
        except ValueError as err:  # PolicyError, unknown task: one line, nothing else printed for it
            parser.error(str(err))
        print(path, " ".join(f"{k} {v:.2f}" for k, v in row.items()), flush=True)


if __name__ == "__main__":
    main()
