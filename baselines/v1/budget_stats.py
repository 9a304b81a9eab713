"""What five times the budget changes, on more starts than the suite's: the 1.5M runs' snapshots, pooled over seeds.

Reads every `results/nominal-TASK-only-RUN-at-STEPk.json` of the 1.5M runs and its re-scores from other
base seeds, `...-at-STEPk-seedN.json` (`SEED=N bash baselines/v1/snapshot_results.sh RUN`: the same
policies played from new starts). For each run it pools the evaluation seeds that every snapshot has,
so each snapshot is scored on the same episodes, and prints per snapshot the score (tracking:
approach; turning: yaw rate in °/s, signed the asked way) with its 95 % interval, and the paired
change since the first snapshot; then, per task, the paired difference between two algorithms' runs
at each snapshot. Intervals are stratified bootstraps over episodes (resampled within each cell and
evaluation seed), so they say how sure the snapshot's score is on the suite's cells, not how another
training seed would do: each 1.5M run is one training seed.

With --partial a run still training is reported too, on the snapshots scored so far (the change is
then since the first of them): a look at a long run before it lands. Score its snapshots with
`tbench eval` into a folder of their own, beside copies of the results they are compared with, and
point --results at it, so that no results file of an unfinished run lands in results/.

Usage: .venv/bin/python baselines/v1/budget_stats.py [--a g-sac-2] [--b m-sac] [--results DIR] [--partial]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from grid_table import ALGOS, ROOT, TABLES, TASKS

from tensegrity_bench.leaderboard import score_of

BUDGET = 1500
SNAPSHOTS = TABLES[BUDGET][1]
NAME = re.compile(
    r"nominal-(?P<task>[a-z-]+)-only-(?P<algo>[a-z0-9-]+?)-(?P=task)-3bar-s(?P<seed>\d+)-"
    rf"{BUDGET}k-at-(?P<at>\d+)k(?:-seed(?P<eval>\d+))?\.json"
)
RESAMPLES = 5000
# (cell key, evaluation seed, the episodes' seeds) -> that stratum's per-episode scores, in episode order:
# two scorings hold a stratum in common only where they played the same starts
Episodes = dict[tuple[str, int, tuple[int, ...]], np.ndarray]


def episodes(result: dict[str, Any], task: str, eval_seed: int) -> Episodes:
    """One results file's per-episode scores of ``task``'s cells, signed so that higher is better."""
    metric, sign = score_of(task)
    return {
        (c["key"], eval_seed, tuple(e["seed"] for e in c["per_episode"])): sign
        * np.array([e[metric] for e in c["per_episode"]], dtype=float)
        for c in result["cells"]
        if c["task"] == task
    }


def runs(results: Path, partial: bool = False) -> dict[tuple[str, str, int], dict[int, Episodes]]:
    """(task, algo, training seed) -> snapshot (thousands of steps) -> the pooled episodes of the
    evaluation seeds that all of the run's snapshots were scored with. Only runs with every snapshot
    scored, unless ``partial``: then also runs still training, with the snapshots they have."""
    found: dict[tuple[str, str, int], dict[int, dict[int, Path]]] = {}
    for path in sorted(results.glob(f"nominal-*-only-*-{BUDGET}k-at-*k*.json")):
        m = NAME.fullmatch(path.name)
        if m is None or m["algo"] not in ALGOS or m["task"] not in TASKS:
            raise SystemExit(f"{path}: expected nominal-TASK-only-ALGO-TASK-3bar-sSEED-{BUDGET}k-at-STEPk[-seedN].json")
        run = found.setdefault((m["task"], m["algo"], int(m["seed"])), {})
        run.setdefault(int(m["at"]), {})[int(m["eval"] or 0)] = path
    pooled = {}
    for (task, algo, seed), snaps in found.items():
        if not set(snaps) <= set(SNAPSHOTS):
            raise SystemExit(
                f"{results}: {task} {algo} seed {seed} has snapshots {sorted(snaps)}k, expected some of {SNAPSHOTS}"
            )
        if set(snaps) != set(SNAPSHOTS) and not partial:
            continue  # a run still training: its snapshots so far are not all scored
        shared = sorted(set.intersection(*(set(by_seed) for by_seed in snaps.values())))
        pooled[(task, algo, seed)] = {
            at: {
                key: scores
                for s in shared
                for key, scores in episodes(json.loads(snaps[at][s].read_text()), task, s).items()
            }
            for at in sorted(snaps)
        }
    return pooled


def mean_ci(strata: Episodes, seed: int = 0) -> tuple[float, float, float]:
    """Mean over every episode and its 95 % percentile interval, resampling episodes within each stratum."""
    rng = np.random.default_rng(seed)
    values = list(strata.values())
    n = sum(len(v) for v in values)
    point = sum(float(v.sum()) for v in values) / n
    reps = sum(v[rng.integers(0, len(v), size=(RESAMPLES, len(v)))].sum(axis=1) for v in values) / n
    low, high = np.percentile(reps, [2.5, 97.5])
    return point, float(low), float(high)


def paired(a: Episodes, b: Episodes) -> Episodes:
    """Per-episode differences a - b on the strata both scorings hold, so on the same starts."""
    return {k: a[k] - b[k] for k in a if k in b}


def _ci(x: tuple[float, float, float], signed: bool = False) -> str:
    f = "{:+.3f}" if signed else "{:.3f}"
    return f"{f.format(x[0])} [{f.format(x[1])}, {f.format(x[2])}]".replace("-", "\u2212")


def report(found: dict[tuple[str, str, int], dict[int, Episodes]], a: str, b: str) -> str:
    """Per run: score and paired change since the first snapshot; per task: ``a`` - ``b`` at each snapshot."""
    lines = []
    for task in TASKS:
        here = sorted(k for k in found if k[0] == task)
        for key in here:
            snaps = found[key]
            start = min(snaps)
            first = snaps[start]
            seeds = sorted({s for _, s, _ in first})
            training = (
                "" if len(snaps) == len(SNAPSHOTS) else f"; still training, {len(snaps)} of {len(SNAPSHOTS)} snapshots"
            )
            lines.append(
                f"{task}, {ALGOS[key[1]]} seed {key[2]}: {sum(map(len, first.values()))} episodes a snapshot "
                f"(evaluation seeds {', '.join(map(str, seeds))}{training})"
            )
            for at in snaps:
                since = "" if at == start else f"; since {start}k {_ci(mean_ci(paired(snaps[at], first)), True)}"
                lines.append(f"  {at:>5}k {_ci(mean_ci(snaps[at]))}{since}")
        runs_a = [k for k in here if k[1] == a]
        runs_b = [k for k in here if k[1] == b]
        for ka in runs_a:
            for kb in runs_b:
                both = [at for at in found[ka] if at in found[kb]]
                diffs = [paired(found[ka][at], found[kb][at]) for at in both]
                if not both or not all(diffs):
                    continue  # scored on different evaluation seeds: no common starts
                lines.append(f"{task}, {ALGOS[a]} seed {ka[2]} \u2212 {ALGOS[b]} seed {kb[2]}, same starts:")
                lines.extend(f"  {at:>5}k {_ci(mean_ci(d), True)}" for at, d in zip(both, diffs, strict=True))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", default="g-sac-2", choices=ALGOS, help="the algorithm whose runs come first")
    parser.add_argument("--b", default="m-sac", choices=ALGOS, help="the algorithm it is compared with")
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="folder of the results files")
    parser.add_argument("--partial", action="store_true", help="also runs still training, on their snapshots so far")
    args = parser.parse_args()
    if not args.results.is_dir():
        raise SystemExit(f"{args.results}: expected a folder of results files")
    found = runs(args.results, args.partial)
    if not found:
        what = "a snapshot" if args.partial else f"all of its snapshots {SNAPSHOTS}"
        raise SystemExit(f"{args.results}: no {BUDGET}k run has {what} scored")
    print(report(found, args.a, args.b))


if __name__ == "__main__":
    main()
