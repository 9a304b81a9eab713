"""Compare two results files cell by cell on each cell's headline metric (the claims table's counts).

Usage: .venv/bin/python baselines/v1/compare_cells.py A.json B.json [--cells]

The headline metric is the one the figures draw: ``approach`` for tracking cells and
``yaw_rate_deg_s`` (signed in the asked direction) for turning cells. For the cells both files
hold, the script prints how many have A's mean above B's and in which the two 95 % intervals are
apart, each named with both intervals; ``--cells`` prints every cell.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

HEADLINE = {"tracking": "approach", "turn-ccw": "yaw_rate_deg_s", "turn-cw": "yaw_rate_deg_s"}


def headline(path: Path) -> dict[str, tuple[float, float, float]]:
    """Cell key -> (mean, ci_low, ci_high) of the cell's headline metric."""
    try:
        cells: list[dict[str, Any]] = json.loads(path.read_text())["cells"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SystemExit(f"{path}: expected a tbench results file with 'cells' ({type(err).__name__})") from None
    out = {}
    for cell in cells:
        metric = HEADLINE.get(cell["task"])
        if metric is not None and metric in cell["metrics"]:
            m = cell["metrics"][metric]
            out[cell["key"]] = (m["mean"], m["ci_low"], m["ci_high"])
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
