"""Does the v1 prism yaw one way on its own? A policy-free probe behind results/README.md.

Every v1 turning run so far turns CW slower than CCW, and every tracking run approaches the
right-hand (-30 deg) waypoint least. This plays random piecewise-constant commands (uniform in
[-1, 1], held for 0.5 s) on Turn-v1 without the alive bonus and stop (so no episode ends early) and
reports the mean yaw rate over episodes with its 95 % bootstrap interval: a robot that steers as
easily both ways would show an interval around 0.

Usage: .venv/bin/python baselines/v1/yaw_bias.py [--bars N | --morphology FILE] [--episodes 40] [--seconds 30]
(FILE: an MJCF from `tbench generate --out`, its .graph.json beside it.)
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

import tensegrity_bench  # noqa: F401  (registers the envs)

HOLD_STEPS = 25  # 0.5 s at the 0.02 s control step


def yaw_rates(bars: int | None, episodes: int, seconds: float, morphology: str | None = None) -> np.ndarray:
    """Mean yaw rate (deg/s, CCW positive) of each random-command episode."""
    env = gym.make("tbench/TurnCCW-v1", bars=bars, morphology=morphology, alive=False)
    base: Any = env.unwrapped  # a TensegrityEnv
    dt = base.robot.control_dt
    steps = round(seconds / dt)
    rates = np.empty(episodes)
    for ep in range(episodes):
        _, info = env.reset(seed=1000 + ep)
        yaw0, rng = info["yaw"], np.random.default_rng(ep)
        for t in range(steps):
            if t % HOLD_STEPS == 0:
                action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
            _, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        rates[ep] = math.degrees(info["yaw"] - yaw0) / ((t + 1) * dt)
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    robot = parser.add_mutually_exclusive_group()
    robot.add_argument("--bars", type=int, default=3, help="the committed N-bar prism (default 3)")
    robot.add_argument("--morphology", help="an MJCF file instead of --bars")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    if args.bars < 3 or args.episodes < 2 or args.seconds < 1:
        parser.error("expected --bars >= 3, --episodes >= 2 and --seconds >= 1")
    bars = None if args.morphology else args.bars
    try:
        rates = yaw_rates(bars, args.episodes, args.seconds, args.morphology)
    except ValueError as err:  # a missing or foreign morphology file (MorphologyError), an unknown N
        parser.error(str(err))
    name = args.morphology or f"{args.bars} bars"
    low, high = stats.bootstrap((rates,), np.mean, rng=0).confidence_interval
    print(
        f"{name}, {args.episodes} episodes of {args.seconds:g} s of random commands: "
        f"mean yaw rate {rates.mean():.3f} deg/s (CCW +), 95 % CI [{low:.3f}, {high:.3f}], "
        f"{int((rates > 0).sum())} of {args.episodes} episodes CCW"
    )


if __name__ == "__main__":
    main()
