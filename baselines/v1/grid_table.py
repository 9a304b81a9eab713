"""The tables of the v1 reference grid's finished runs in results/README.md, made from its results files.

Reads every `results/nominal-TASK-only-ALGO-TASK-3bar-sSEED-BUDGETk-at-STEPk.json` (written by
`bash baselines/v1/snapshot_results.sh RUN`) and prints one markdown table per budget: the grid's
300k runs (snapshots 100k, 200k, 300k) and the 1.5M runs (every 300k). A row group per run, a
column per snapshot. Tracking runs show the approach, success and final distance over the 5 offsets'
100 episodes; turning runs the yaw rate with its 95 % interval, the episodes that turn the asked way
and the CoM drift. The page holds each table between its markers (`grid-table`, `budget-table`;
`--write` puts them there), and a test checks that they agree.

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
# budget (thousands of steps) -> the page's marker name and the snapshots a table shows
TABLES = {300: ("grid-table", (100, 200, 300)), 1500: ("budget-table", (300, 600, 900, 1200, 1500))}
ALGOS = {"g-sac-2": "G-SAC-2", "m-sac": "M-SAC", "td3": "TD3", "ppo": "PPO", "g-sac-1": "G-SAC-1", "g-sac-3": "G-SAC-3"}
TASKS = ("tracking", "turn-ccw", "turn-cw")
NAME = re.compile(
    r"nominal-(?P<task>[a-z-]+)-only-(?P<algo>[a-z0-9-]+?)-(?P=task)-3bar-s(?P<seed>\d+)-(?P<budget>\d+)k-at-(?P<at>\d+)k\.json"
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


def _files(results: Path, budget: int) -> list[Path]:
    """The snapshot results files of ``budget``'s runs in ``results`` (their names checked by grid_table)."""
    return sorted(results.glob(f"nominal-*-only-*-{budget}k-at-*k.json"))


def grid_table(results: Path = ROOT / "results", budget: int = 300) -> str:
    """The markdown table of every grid run of ``budget`` (thousands of steps) with snapshot results in ``results``."""
    if not results.is_dir():
        raise SystemExit(f"{results}: expected a folder of results files")
    if budget not in TABLES:
        raise SystemExit(f"budget {budget}k: expected one of {', '.join(f'{b}k' for b in TABLES)}")
    snapshots = TABLES[budget][1]
    runs: dict[tuple[str, str, int], dict[int, dict[str, Any]]] = {}
    for path in _files(results, budget):
        m = NAME.fullmatch(path.name)
        if m is None or m["algo"] not in ALGOS or m["task"] not in TASKS or int(m["budget"]) != budget:
            raise SystemExit(f"{path}: expected nominal-TASK-only-ALGO-TASK-3bar-sSEED-{budget}k-at-STEPk.json")
        runs.setdefault((m["task"], m["algo"], int(m["seed"])), {})[int(m["at"])] = json.loads(path.read_text())
    if not runs:
        raise SystemExit(f"{results}: expected nominal-TASK-only-...-{budget}k-at-STEPk.json files in it, found none")
    lines = ["| run | scored on | " + " | ".join(f"{at}k" for at in snapshots) + " |"]
    lines.append("|---|---|" + "---|" * len(snapshots))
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
            cells += [values.get(at, "") for at in snapshots]
            lines.append(("| " + " | ".join(cells) + " |").replace("|  |", "| |"))
    return "\n".join(lines) + "\n"


def _span(page: str, where: Path, budget: int) -> tuple[int, int]:
    """Where a budget's table lies in the page: from the end of its opening marker to the closing one."""
    name = TABLES[budget][0]
    start, end = f"<!-- {name}:", f"<!-- /{name} -->"
    opening = page.find(start)
    closing = page.find(end, opening) if opening >= 0 else -1
    if closing < 0:
        raise SystemExit(f"{where}: expected the markers {start} ... --> and {end}")
    return page.index("-->", opening) + len("-->"), closing


def held_table(page: str, where: Path = PAGE, budget: int = 300) -> str:
    """The table of ``budget`` the page (the text of ``where``) holds between its markers."""
    start, end = _span(page, where, budget)
    return page[start:end].strip() + "\n"


def write_tables(tables: dict[int, str], page_path: Path = PAGE) -> None:
    """Put each budget's table between its markers, a blank line either side (one atomic write)."""
    page = page_path.read_text()
    for budget, table in tables.items():
        start, end = _span(page, page_path, budget)
        page = page[:start] + "\n\n" + table + "\n" + page[end:]
    with atomic_path(page_path) as tmp:
        tmp.write_text(page)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results", help="folder of the results files")
    parser.add_argument("--write", action="store_true", help=f"put the tables into {PAGE.relative_to(ROOT)}")
    args = parser.parse_args()
    budgets = [b for b in TABLES if _files(args.results, b)]
    tables = {b: grid_table(args.results, b) for b in budgets or [300]}  # none: grid_table says what is missing
    if args.write:
        write_tables(tables)
        print(f"wrote the {' and '.join(TABLES[b][0] for b in tables)} into {PAGE.relative_to(ROOT)}")
    else:
        print("\n".join(tables.values()), end="")


if __name__ == "__main__":
    main()
