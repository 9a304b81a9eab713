"""Compare two results files cell by cell on each cell's headline metric (the claims table's counts).

Usage: .venv/bin/python baselines/v1/compare_cells.py A.json B.json [--cells]

The headline metric is the cell's board score (``leaderboard.score_of``, the task registry's
``score`` tag, signed so that higher is better): ``approach`` for tracking cells and
``yaw_rate_deg_s`` (signed in the asked direction) for turning cells. For the cells both files
hold, the script prints how many have A's mean above B's and in which the two 95 % intervals are
apart, each named with both intervals; ``--cells`` prints every cell.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tensegrity_bench.evaluation.results import ResultsError, read_results
from tensegrity_bench.leaderboard import score_of


def headline(path: Path) -> dict[str, tuple[float, float, float]]:
    """Cell key -> (mean, ci_low, ci_high) of the cell's board score metric, signed (higher is better)."""
    try:
        results = read_results(path)
    except ResultsError as err:
        raise SystemExit(f"expected a tbench results file: {err}") from None
    out = {}
    for cell in results.cells:
        metric, sign = score_of(cell.task)
        if metric in cell.metrics:
            mean, low, high = cell.metrics[metric].floats()
            out[cell.key] = (mean, low, high) if sign > 0 else (-mean, -high, -low)
    return out


def compare(a: dict[str, tuple[float, float, float]], b: dict[str, tuple[float, float, float]]) -> dict[str, Any]:
    """Counts over the shared cells: A's mean above B's, and the cells whose intervals are apart."""
    shared = [k for k in a if k in b]
    above = [k for k in shared if a[k][0] > b[k][0]]
    a_apart = [k for k in shared if a[k][1] > b[k][2]]
    b_apart = [k for k in shared if b[k][1] > a[k][2]]
    return {"shared": shared, "above": above, "a_apart": a_apart, "b_apart": b_apart}


def _interval(v: tuple[float, float, float]) -> str:
    return f"{v[0]:.2f} [{v[1]:.2f}, {v[2]:.2f}]"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--cells", action="store_true", help="print every shared cell")
    args = parser.parse_args(argv)
    a, b = headline(args.a), headline(args.b)
    c = compare(a, b)
    if not c["shared"]:
        print(f"{args.a.name} and {args.b.name} share no cell", file=sys.stderr)
        return 2
    if args.cells:
        for k in c["shared"]:
            print(f"{k:48s} {_interval(a[k]):>24s} {_interval(b[k]):>24s}")
    print(f"A = {args.a.name}, B = {args.b.name}: {len(c['shared'])} shared cells")
    print(f"A's mean above B's in {len(c['above'])}")
    for side, name in (("a_apart", "A"), ("b_apart", "B")):
        print(f"intervals apart, {name} above: {len(c[side])}")
        for k in c[side]:
            print(f"  {k}: A {_interval(a[k])}, B {_interval(b[k])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
