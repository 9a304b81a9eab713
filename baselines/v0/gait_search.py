"""Is in-place turning achievable under the paper's reward? A search over open-loop periodic gaits.

No reference policy at 100k env steps earns more than the 0 of standing still on turn-ccw or
turn-cw (results/v0/README.md). This script asks whether the task itself allows better: it searches
open-loop gaits, each cable commanded as a_i(t) = clip(c_i + A_i sin(2 pi f t + phi_i), -1, 1)
(one frequency f, per-cable offset, amplitude and phase: 1 + 3 x 6 numbers on 3 bars), with the
cross-entropy method on the task's own return, then scores the best gait on fresh episodes.

    .venv/bin/python baselines/v0/gait_search.py --task turn-cw [--iterations 10] [--population 32]

Prints the best gait's mean return, yaw rate in the asked direction and CoM drift on 10 held-out
episodes, beside standing still (nominal commands) and uniform random actions. A gait is a clock,
not a policy of the observation, so it is a feasibility bound of the task, not a leaderboard entry.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np

from tensegrity_bench.envs.tensegrity_env import EPISODE_STEPS, TensegrityEnv
from tensegrity_bench.evaluation.metrics import turning_metrics

FREQ_RANGE = (0.1, 2.0)  # Hz, the gait's frequency
TRAIN_SEEDS = (0, 1)  # episodes each candidate is scored on
TEST_SEEDS = tuple(range(100, 110))  # held-out episodes of the final score


def _gait(params: np.ndarray, n_act: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Unit-cube parameters -> (frequency, offsets, amplitudes, phases)."""
    p = np.clip(params, 0.0, 1.0)
    freq = FREQ_RANGE[0] + p[0] * (FREQ_RANGE[1] - FREQ_RANGE[0])
    offset, amp, phase = 2 * p[1 : 1 + n_act] - 1, p[1 + n_act : 1 + 2 * n_act], 2 * math.pi * p[1 + 2 * n_act :]
    return freq, offset, amp, phase


def rollout(env: TensegrityEnv, seed: int, actions: Callable[[float, int], np.ndarray]) -> dict[str, float]:
    """One episode under ``actions(t, step)``: return, yaw rate in the asked direction, CoM drift."""
    _, info = env.reset(seed=seed)
    start, yaw0 = info["com_xy"], info["yaw"]
    total, steps = 0.0, 0
    for steps in range(1, EPISODE_STEPS + 1):
        _, reward, terminated, _, info = env.step(actions(steps * env.robot.control_dt, steps))
        total += reward
        if terminated:
            break
    seconds = steps * env.robot.control_dt
    turning = turning_metrics(yaw0, info["yaw"], start, info["com_xy"], seconds, env.task.direction)
    return {"return": total, "yaw_rate_deg_s": turning["yaw_rate_deg_s"], "drift_m": turning["com_drift"]}


def score(env: TensegrityEnv, params: np.ndarray, seeds: tuple[int, ...]) -> list[dict[str, float]]:
    freq, offset, amp, phase = _gait(params, env.robot.n_act)

    def actions(t: float, _: int) -> np.ndarray:
        return np.clip(offset + amp * np.sin(2 * math.pi * freq * t + phase), -1.0, 1.0).astype(np.float32)

    return [rollout(env, s, actions) for s in seeds]


def cem(env: TensegrityEnv, iterations: int, population: int, elite: int, rng: np.random.Generator) -> np.ndarray:
    """Cross-entropy method over the unit cube; returns the mean of the last elite."""
    dim = 1 + 3 * env.robot.n_act
    mean, std = np.full(dim, 0.5), np.full(dim, 0.3)
    for it in range(iterations):
        candidates = np.clip(rng.normal(mean, std, size=(population, dim)), 0.0, 1.0)
        returns = np.array([np.mean([r["return"] for r in score(env, c, TRAIN_SEEDS)]) for c in candidates])
        best = candidates[np.argsort(returns)[-elite:]]
        mean, std = best.mean(axis=0), best.std(axis=0) + 0.02
        print(f"iteration {it + 1}: best {returns.max():.2f}, elite mean {np.sort(returns)[-elite:].mean():.2f}")
    return mean


def _summary(name: str, rows: list[dict[str, float]]) -> str:
    m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    rate, drift = m["yaw_rate_deg_s"], m["drift_m"]
    return f"{name:<22} return {m['return']:8.2f}   yaw rate {rate:6.2f} deg/s   drift {drift:.2f} m"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["turn-ccw", "turn-cw"], default="turn-cw")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--population", type=int, default=32)
    parser.add_argument("--elite", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if min(args.iterations, args.population, args.elite) < 1 or args.elite > args.population:
        parser.error("--iterations, --population, --elite must be >= 1, with --elite <= --population")
    env = TensegrityEnv(task=args.task, bars=3, version=0)
    best = cem(env, args.iterations, args.population, args.elite, np.random.default_rng(args.seed))
    freq, offset, amp, phase = _gait(best, env.robot.n_act)
    print(f"best gait: f = {freq:.2f} Hz, offsets {np.round(offset, 2)}, amplitudes {np.round(amp, 2)}, ", end="")
    print(f"phases {np.round(phase, 2)} rad")
    print(f"held-out episodes (seeds {TEST_SEEDS[0]}-{TEST_SEEDS[-1]}), {args.task}:")
    nominal = env.robot.action_for_lengths(env.robot.nominal_length)
    rng = np.random.default_rng(args.seed)
    print(_summary("standing still", [rollout(env, s, lambda t, k: nominal) for s in TEST_SEEDS]))
    random_actions = [rollout(env, s, lambda t, k: rng.uniform(-1, 1, env.robot.n_act)) for s in TEST_SEEDS]
    print(_summary("uniform random actions", random_actions))
    print(_summary("best gait", score(env, best, TEST_SEEDS)))


if __name__ == "__main__":
    main()
