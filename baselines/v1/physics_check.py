"""Does physics v1 behave like the authors' model? Three checks of docs/versions.md, v1 beside v0.

    .venv/bin/python baselines/v1/physics_check.py [--episodes 20] [--out results/physics_check.json]

1. Uniform random actions (a new one every control step), 3 bars, 10-s episodes from the env's
   reset: mean |yaw rate| (deg/s) and CoM drift (m) per 10 s. Authors' model: ~0.5 deg/s, <= 0.13 m.
2. Step response of one active cable (``motor_0_2``) from the settled home pose at nominal
   commands to its minimum command 0.1 m: its length after 0, 1 and 2 s and its fastest reel-in.
   Authors' model: 0.42 -> 0.20 m in 2 s, <= 0.38 m/s.
3. Settled CoM height and shape at the stiffness suite's passive-stiffness levels (rest lengths
   unchanged, nominal commands held 5 s): the robot must keep its shape (authors' model holds it
   from 300 to 1200 N/m; v0 collapses at 1200).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import tensegrity_bench  # noqa: F401  (registers the env ids)
from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.envs.perturbations import PERTURBATIONS
from tensegrity_bench.envs.robot import Robot
from tensegrity_bench.generator.cache import load_morphology

STEP_MOTOR = 0  # motor_0_2, the first actuator
SETTLE_S = 5.0  # s at nominal commands before a measurement


def random_actions(env_id: str, episodes: int) -> dict[str, float]:
    """Mean |yaw rate| and CoM drift of uniform random actions over 10-s episodes."""
    env = gym.make(env_id, bars=3, max_episode_steps=10**6)
    rates, drifts = [], []
    for seed in range(episodes):
        _, info = env.reset(seed=seed)
        env.action_space.seed(seed)
        yaw0, start = info["yaw"], info["com_xy"]
        for _ in range(500):
            _, _, terminated, _, info = env.step(env.action_space.sample())
            if terminated and "failure" in info:
                raise RuntimeError(f"{env_id} seed {seed}: {info['failure']}")
        rates.append(abs(math.degrees(info["yaw"] - yaw0)) / 10.0)
        drifts.append(float(np.linalg.norm(info["com_xy"] - start)))
    env.close()
    return {
        "yaw_rate_abs_deg_s": float(np.mean(rates)),
        "com_drift_m": float(np.mean(drifts)),
        "com_drift_max_m": float(np.max(drifts)),
    }


def _settled(physics: str) -> Robot:
    robot = Robot(load_morphology(3, physics=physics))
    mujoco.mj_resetDataKeyframe(robot.model, robot.data, robot.model.key("home").id)
    mujoco.mj_step1(robot.model, robot.data)
    for _ in range(round(SETTLE_S / robot.control_dt)):
        robot.step(robot.nominal_length)
    return robot


def step_response(physics: str) -> dict[str, float]:
    """One cable commanded from nominal to its minimum: length at 0, 1, 2 s and the fastest reel-in."""
    robot = _settled(physics)
    command = robot.nominal_length.copy()
    command[STEP_MOTOR] = robot.length_min[STEP_MOTOR]
    lengths, speed = [float(robot.data.actuator_length[STEP_MOTOR])], 0.0
    for _ in range(round(2.0 / robot.control_dt)):
        robot.step(command)
        lengths.append(float(robot.data.actuator_length[STEP_MOTOR]))
        speed = max(speed, -float(robot.data.actuator_velocity[STEP_MOTOR]))
    per_s = round(1.0 / robot.control_dt)
    return {
        "length_0s_m": lengths[0],
        "length_1s_m": lengths[per_s],
        "length_2s_m": lengths[2 * per_s],
        "max_reel_in_m_s": speed,
    }


def stiffness_levels(physics: str) -> list[dict[str, float]]:
    """Settled CoM height and largest relative change of any cap-to-cap distance per stiffness level."""
    out = []
    for level in PERTURBATIONS["stiffness"].levels:
        robot = Robot(load_morphology(3, physics=physics))
        passive = robot.model.tendon_stiffness > 0
        mujoco.mj_resetDataKeyframe(robot.model, robot.data, robot.model.key("home").id)
        mujoco.mj_forward(robot.model, robot.data)
        home = robot.caps().copy()
        robot.model.tendon_stiffness[passive] = level
        mujoco.mj_step1(robot.model, robot.data)
        for _ in range(round(SETTLE_S / robot.control_dt)):
            robot.step(robot.nominal_length)
        caps = robot.caps()
        before = np.linalg.norm(home[:, None] - home[None], axis=-1)
        after = np.linalg.norm(caps[:, None] - caps[None], axis=-1)
        off = ~np.eye(len(caps), dtype=bool)
        out.append(
            {
                "stiffness_N_m": float(level),
                "com_height_m": float(robot.data.subtree_com[0, 2]),
                "shape_change": float(np.max(np.abs(after[off] - before[off]) / before[off])),
                "servos_saturated": int(np.sum(-robot.data.actuator_force >= 0.99 * robot.spec.servo_force_max)),
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="random-action episodes per version")
    parser.add_argument("--out", type=Path, default=Path("results/physics_check.json"))
    args = parser.parse_args()
    report: dict[str, Any] = {}
    for version, physics in (("v1", "v1"), ("v0", "v0")):
        report[version] = {
            "random_actions": random_actions(f"tbench/Tracking-{version}", args.episodes),
            "step_response": step_response(physics),
            "stiffness": stiffness_levels(physics),
        }
    report["anchors"] = {
        "random_actions": "authors' model: ~0.5 deg/s, <= 0.13 m per 10 s",
        "step_response": "authors' model: 0.42 -> 0.20 m in 2 s, <= 0.38 m/s",
        "stiffness": "authors' model holds its shape from 300 to 1200 N/m",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps(report, indent=1) + "\n")
    for version in ("v1", "v0"):
        r = report[version]
        ra, sr = r["random_actions"], r["step_response"]
        print(
            f"{version}: random actions {ra['yaw_rate_abs_deg_s']:.2f} deg/s, drift {ra['com_drift_m']:.3f} m "
            f"(max {ra['com_drift_max_m']:.3f}) per 10 s; step {sr['length_0s_m']:.3f} -> {sr['length_1s_m']:.3f} "
            f"-> {sr['length_2s_m']:.3f} m at 0/1/2 s, fastest reel-in {sr['max_reel_in_m_s']:.2f} m/s"
        )
        for s in r["stiffness"]:
            print(
                f"    {s['stiffness_N_m']:6.0f} N/m: CoM height {s['com_height_m']:.3f} m, "
                f"shape change {100 * s['shape_change']:.1f} %, saturated servos {s['servos_saturated']}"
            )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
