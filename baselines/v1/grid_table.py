"""The table of the v1 reference grid's finished runs in results/README.md, made from its results files.

Reads every `results/nominal-TASK-only-ALGO-TASK-3bar-sSEED-300k-at-STEPk.json` (written by
`bash baselines/v1/snapshot_results.sh RUN`) and prints one markdown table: a row group per run, a
column per snapshot. Tracking runs show the approach, success and final distance over the 5 offsets'
100 episodes; turning runs the yaw rate with its 95 % interval, the episodes that turn the asked way
and the CoM drift. The page holds this output between its `grid-table` markers (`--write` puts it
there), and a test checks that the two agree.

Usage: .venv/bin/python baselines/v1/grid_table.py [--results DIR] [--write]
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from statistics import fmean
from typing import Any

from tensegrity_bench.atomic import atomic_path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "results" / "README.md"
START, END = "<!-- grid-table:", "<!-- /grid-table -->"
ALGOS = {"g-sac-2": "G-SAC-2", "m-sac": "M-SAC", "td3": "TD3", "ppo": "PPO", "g-sac-1": "G-SAC-1", "g-sac-3": "G-SAC-3"}
TASKS = ("tracking", "turn-ccw", "turn-cw")
SNAPSHOTS = (100, 200, 300)
NAME = re.compile(
    r"nominal-(?P<task>[a-z-]+)-only-(?P<algo>[a-z0-9-]+?)-(?P=task)-3bar-s(?P<seed>\d+)-300k-at-(?P<at>\d+)k\.json"
)


def _number(x: float, digits: int) -> str:
    return f"{x:.{digits}f}".replace("-", "\u2212")


Rows = list[tuple[str, dict[int, str]]]  # (label, value per snapshot in thousands of steps)
# what the first run of a task spells out, and the short form of the runs below it
SHORT = {task: f"nominal {task} cell" for task in TASKS} | {"tracking": "nominal tracking cells"}
LONG = {
    "tracking": "nominal tracking cells (5 offsets \u00d7 20 episodes)",
    "turn-ccw": "nominal turn-ccw cell (20 episodes, 10-s window)",
    "turn-cw": "nominal turn-cw cell (20 episodes, 10-s window)",
    "success": "success (within 0.05 m of the target)",
}


def _tracking_rows(files: dict[int, dict[str, Any]]) -> Rows:
    def pooled(d: dict[str, Any], metric: str, digits: int) -> str:
        episodes = [e for c in d["cells"] if c["task"] == "tracking" for e in c["per_episode"]]
        return _number(fmean(e[metric] for e in episodes), digits)

    return [
        (label, {at: pooled(d, metric, digits) for at, d in files.items()})
        for label, metric, digits in [
            ("approach", "approach", 3),
            ("success", "success", 3),
            ("final distance (m, from 3 m)", "final_distance", 2),
        ]
    ]


def _turning_rows(task: str, files: dict[int, dict[str, Any]]) -> Rows:
    def cell(d: dict[str, Any]) -> dict[str, Any]:
        (only,) = (c for c in d["cells"] if c["task"] == task)
        return only

    def yaw(d: dict[str, Any]) -> str:
        m = cell(d)["metrics"]["yaw_rate_deg_s"]
        return f"{_number(m['mean'], 2)} [{_number(m['ci_low'], 2)}, {_number(m['ci_high'], 2)}]"

    def asked_way(d: dict[str, Any]) -> str:  # a turning cell's yaw rate is signed the asked way
        episodes = cell(d)["per_episode"]
        return f"{sum(e['yaw_rate_deg_s'] > 0 for e in episodes)} of {len(episodes)}"

    return [
        ("yaw rate (°/s, 95 % CI)", {at: yaw(d) for at, d in files.items()}),
        ("episodes turning the asked way", {at: asked_way(d) for at, d in files.items()}),
        ("CoM drift (m)", {at: _number(cell(d)["metrics"]["com_drift"]["mean"], 2) for at, d in files.items()}),
    ]


def grid_table(results: Path = ROOT / "results") -> str:
    """The markdown table of every grid run with snapshot results in ``results``."""
    if not results.is_dir():
        raise SystemExit(f"{results}: expected a folder of results files")
    runs: dict[tuple[str, str, int], dict[int, dict[str, Any]]] = {}
    for path in results.glob("nominal-*-only-*-300k-at-*k.json"):
        m = NAME.fullmatch(path.name)
        if m is None or m["algo"] not in ALGOS or m["task"] not in TASKS:
            raise SystemExit(f"{path}: expected nominal-TASK-only-ALGO-TASK-3bar-sSEED-300k-at-STEPk.json")
        runs.setdefault((m["task"], m["algo"], int(m["seed"])), {})[int(m["at"])] = json.loads(path.read_text())
    if not runs:
        raise SystemExit(f"{results}: expected nominal-TASK-only-...-300k-at-STEPk.json files in it, found none")
    lines = ["| run | scored on | " + " | ".join(f"{at}k" for at in SNAPSHOTS) + " |", "|---|---|---|---|---|"]
    spelled: set[str] = set()
    for task, algo, seed in sorted(runs, key=lambda k: (TASKS.index(k[0]), list(ALGOS).index(k[1]), k[2])):
        files = runs[(task, algo, seed)]
        rows = _tracking_rows(files) if task == "tracking" else _turning_rows(task, files)
        long = task not in spelled
        spelled.add(task)
        for i, (label, values) in enumerate(rows):
            if long:
                label = LONG.get(label, label)
            first = [f"{ALGOS[algo]} {task}, seed {seed}", f"{(LONG if long else SHORT)[task]}: {label}"]
            cells = first if i == 0 else ["", label]
            cells += [values.get(at, "") for at in SNAPSHOTS]
            lines.append(("| " + " | ".join(cells) + " |").replace("|  |", "| |"))
    return "\n".join(lines) + "\n"


def _span(page: str, where: Path) -> tuple[int, int]:
    """Where the table lies in the page: from the end of the opening marker to the closing one."""
    opening = page.find(START)
    closing = page.find(END, opening) if opening >= 0 else -1
    if closing < 0:
        raise SystemExit(f"{where}: expected the markers {START} ... --> and {END}")
    return page.index("-->", opening) + len("-->"), closing


def held_table(page: str, where: Path = PAGE) -> str:
    """The table the page (the text of ``where``) holds between its markers."""
    start, end = _span(page, where)
    return page[start:end].strip() + "\n"


def write_table(table: str, page_path: Path = PAGE) -> None:
    """Put ``table`` between the page's markers, a blank line either side (an atomic write)."""
    page = page_path.read_text()
    start, end = _span(page, page_path)
    with atomic_path(page_path) as tmp:
        tmp.write_text(page[:start] + "\n\n" + table + "\n" + page[end:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="folder of the results files")
    parser.add_argument("--write", action="store_true", help=f"put the table into {PAGE.relative_to(ROOT)}")
    args = parser.parse_args()
    table = grid_table(args.results)
    if args.write:
        write_table(table)
        print(f"wrote the grid table into {PAGE.relative_to(ROOT)}")
    else:
        print(table, end="")


if __name__ == "__main__":
    main()
