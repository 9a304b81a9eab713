"""Where the time of composed trajectories goes: per primitive, the share of steps it ran and at rest.

    .venv/bin/python baselines/v0/trajectory_phases.py results/v0/trajectory-g-sac-2-3bar-s0.json [...]
    .venv/bin/python baselines/v0/trajectory_phases.py --ccw-only results/v0/trajectory-g-sac-2-3bar-s0.json

Re-runs the episodes of a trajectory-suite results file (`tbench eval --suite trajectory`) with its
policy files and seed, in this process, and checks that every episode's waypoints reached equals the
file's. "At rest" counts the steps after which the CoM has moved less than 2 cm over the last 5 s.
``--ccw-only`` is a what-if, not the suite: the planner turns counter-clockwise wherever it would
turn clockwise (the long way round), so the clockwise policy is never used.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

from tensegrity_bench.evaluation import trajectory
from tensegrity_bench.evaluation.episode import Episode, Hooks
from tensegrity_bench.evaluation.evaluate import evaluate
from tensegrity_bench.evaluation.results import read_results
from tensegrity_bench.evaluation.suites import TASKS as PRIMITIVES
from tensegrity_bench.evaluation.suites import get_suite, suite_of
from tensegrity_bench.policy import Policy

REST_WINDOW = 250  # steps (5 s at 50 Hz)
REST_BELOW = 0.02  # m
SUITE_PLAN = trajectory.plan


def _ccw_only_plan(com_xy: np.ndarray, yaw: float, waypoint: np.ndarray, turning: str | None) -> str:
    primitive = SUITE_PLAN(com_xy, yaw, waypoint, turning)
    return "turn-ccw" if primitive == "turn-cw" else primitive


def phases(results_path: Path, ccw_only: bool = False) -> dict[str, float | bool]:
    """Shares of all steps per primitive (``P``) and at rest (``P at rest``), waypoints and a match flag."""
    recorded = read_results(results_path)
    if suite_of(recorded) != "trajectory-v0":
        raise ValueError(f"{results_path}: expected a trajectory-suite results file, got suite {recorded.suite!r}")
    ran, rest = collections.Counter(), collections.Counter()

    def count(episode: Episode, primitive: str) -> None:  # primitive: whose policy chose the action
        ran[primitive] += 1
        path = episode.path
        if len(path) > REST_WINDOW and np.linalg.norm(path[-1] - path[-REST_WINDOW]) < REST_BELOW:
            rest[primitive] += 1

    policies = {task: Policy(entry.path) for task, entry in recorded.primitives.items()}
    hooks = Hooks(on_step=count, planner=_ccw_only_plan if ccw_only else None)
    again = evaluate(get_suite("trajectory-v0"), policies, seed=recorded.seed, workers=0, hooks=hooks)
    reached = [
        (a["waypoints_reached"], b["waypoints_reached"])
        for cell_a, cell_b in zip(again.cells, recorded.cells, strict=True)
        for a, b in zip(cell_a.per_episode, cell_b.per_episode, strict=True)
    ]
    total = sum(ran.values())
    out: dict[str, float | bool] = {
        "waypoints_reached": float(np.mean([a for a, _ in reached])),
        "matches_file": all(a == b for a, b in reached),
    }
    for primitive in PRIMITIVES:
        out[primitive] = ran[primitive] / total
        out[f"{primitive} at rest"] = rest[primitive] / total
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="trajectory-suite results files")
    parser.add_argument("--ccw-only", action="store_true", help="what-if: turn counter-clockwise only")
    args = parser.parse_args()
    print("| results | waypoints reached | reproduced | " + " | ".join(f"{p} (at rest)" for p in PRIMITIVES) + " |")
    for path in args.results:
        try:
            row = phases(path, args.ccw_only)
        except (OSError, ValueError, KeyError) as err:
            sys.exit(f"error: {err}")
        shares = " | ".join(f"{row[p]:.2f} ({row[f'{p} at rest']:.2f})" for p in PRIMITIVES)
        reproduced = "what-if" if args.ccw_only else "yes" if row["matches_file"] else "NO"
        print(f"| {path.name} | {row['waypoints_reached']:.3f} | {reproduced} | {shares} |")


if __name__ == "__main__":
    main()
