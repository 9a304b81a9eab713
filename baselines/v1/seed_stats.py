"""Seed-level comparison of two algorithms of the v1 grid, per task and snapshot (the claims rows' numbers).

Reads the same snapshot results files as `grid_table.py` and, for every task and snapshot where both
algorithms have runs, prints each seed's score, the mean over seeds, how many of the seed pairs favour
the first algorithm, and the one-sided exact Mann-Whitney p that the first scores higher (scipy). A
tracking run's score is its approach over the 5 offsets' 100 episodes, a turning run's its mean yaw
rate (°/s, signed the asked way) on the task's own cell.

With few seeds the p is coarse: four seeds against five have 126 orderings, so a complete separation
gives p = 1/126 ≈ 0.008 and nothing finer exists.

Usage: .venv/bin/python baselines/v1/seed_stats.py [--a g-sac-2] [--b m-sac] [--budget 300] [--results DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from statistics import fmean
from typing import Any

from scipy.stats import mannwhitneyu

sys.path.insert(0, str(Path(__file__).resolve().parent))
from grid_table import ALGOS, NAME, ROOT, TABLES, TASKS, _files


@dataclass(frozen=True)
class Comparison:
    """Two algorithms' seed scores on one task at one snapshot."""

    task: str
    at: int  # thousands of steps
    a: dict[int, float]  # seed -> score
    b: dict[int, float]

    @property
    def pairs_favouring_a(self) -> int:
        return sum(x > y for x in self.a.values() for y in self.b.values())

    @property
    def p_one_sided(self) -> float:
        """Exact Mann-Whitney p that ``a`` scores higher than ``b`` (ties counted half, as scipy does)."""
        return float(mannwhitneyu(list(self.a.values()), list(self.b.values()), alternative="greater").pvalue)


def score(task: str, result: dict[str, Any]) -> float:
    """A run's score in one results file: tracking approach (pooled episodes) or the turning cell's mean yaw rate."""
    if task == "tracking":
        return fmean(e["approach"] for c in result["cells"] if c["task"] == task for e in c["per_episode"])
    (cell,) = (c for c in result["cells"] if c["task"] == task)
    return float(cell["metrics"]["yaw_rate_deg_s"]["mean"])


def comparisons(results: Path, a: str, b: str, budget: int) -> list[Comparison]:
    """Every (task, snapshot) of ``budget`` where both ``a`` and ``b`` have at least one scored seed."""
    scores: dict[tuple[str, str, int], dict[int, float]] = {}
    for path in _files(results, budget):
        m = NAME.fullmatch(path.name)
        if m is None or m["algo"] not in (a, b):
            continue
        scores.setdefault((m["task"], m["algo"], int(m["at"])), {})[int(m["seed"])] = score(
            m["task"], json.loads(path.read_text())
        )
    return [
        Comparison(task, at, scores[(task, a, at)], scores[(task, b, at)])
        for task in TASKS
        for at in TABLES[budget][1]
        if (task, a, at) in scores and (task, b, at) in scores
    ]


def report(found: list[Comparison], a: str, b: str) -> str:
    """One line per comparison: seeds, means, pairs favouring ``a`` and the one-sided p."""

    def seeds(values: dict[int, float]) -> str:
        return " / ".join(f"{values[s]:.3f}" for s in sorted(values)) + f" (seeds {','.join(map(str, sorted(values)))})"

    lines = []
    for c in found:
        pairs = len(c.a) * len(c.b)
        lines.append(
            f"{c.task} at {c.at}k: {ALGOS[a]} {fmean(c.a.values()):.3f} = {seeds(c.a)}; {ALGOS[b]} "
            f"{fmean(c.b.values()):.3f} = {seeds(c.b)}; {c.pairs_favouring_a} of {pairs} pairs favour "
            f"{ALGOS[a]}; one-sided Mann-Whitney p {c.p_one_sided:.3f}"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", default="g-sac-2", choices=ALGOS, help="the algorithm tested for scoring higher")
    parser.add_argument("--b", default="m-sac", choices=ALGOS, help="the algorithm it is compared with")
    parser.add_argument("--budget", type=int, default=300, choices=TABLES, help="the runs' budget, thousands of steps")
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="folder of the results files")
    args = parser.parse_args()
    if not args.results.is_dir():
        raise SystemExit(f"{args.results}: expected a folder of results files")
    found = comparisons(args.results, args.a, args.b, args.budget)
    if not found:
        raise SystemExit(
            f"{args.results}: no task and snapshot of the {args.budget}k runs has both {args.a} and {args.b}"
        )
    print(report(found, args.a, args.b))


if __name__ == "__main__":
    main()
