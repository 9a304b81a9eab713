"""Leaderboards: one CSV per suite, rows appended by ``tbench submit``, ranked by ``tbench leaderboard``.

Schema (one row per cell x metric of a submission):
    submission, algo, policy_sha256, train_steps, seed, task, bars, perturbation, level, metric,
    mean, ci_low, ci_high, episodes, suite, suite_version, tbench_version, date,
    cpu, isa, os, python, packages, policy_runtime
The last six are the provenance of the results file: which machine and libraries made it (scores
are bit-exact only on the same ones) and which runtime computed the policy's actions
(``torchscript``, ``onnxruntime`` or ``native``: the same policy's scores agree statistically
across runtimes, not bit for bit); "unknown" for results files made before either was recorded.
Boards written before those columns existed are read as they are and gain the columns, empty for
their old rows, at the next submit.

A submission is validated against the current suite before anything is written: the results file
must parse, name this suite at this version, hold every cell with the suite's episode count and
only finite numbers, and not repeat a policy already on the board. The CSV is read and checked in
full, then rewritten to a temporary file and renamed over the old one, under a file lock: two
concurrent submits both land and a crash never leaves a torn file.

Ranking: each cell's score metric (:func:`score_of`) is divided by the best absolute value any submission
reached on that cell, so cells of different units weigh alike (1 = the best on the board); per
``algo`` the interquartile mean (IQM) over seeds x cells ranks, with a 95 % stratified-bootstrap
interval (seeds resampled within each cell), as rliable computes it.
"""

from __future__ import annotations

import datetime as dt
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock
from scipy import stats

from tensegrity_bench import __version__
from tensegrity_bench.algos import canonical
from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.envs.tasks import task_tag
from tensegrity_bench.evaluation.results import CellResult, Results, ResultsError, Summary, read_results
from tensegrity_bench.evaluation.suites import Suite, get_suite, suite_of
from tensegrity_bench.evaluation.trajectory import TRAJECTORIES
from tensegrity_bench.provenance import cpu_label, sha256_of

COLUMNS = (
    "submission",
    "algo",
    "policy_sha256",
    "train_steps",
    "seed",
    "task",
    "bars",
    "perturbation",
    "level",
    "metric",
    "mean",
    "ci_low",
    "ci_high",
    "episodes",
    "suite",
    "suite_version",
    "tbench_version",
    "date",
    "cpu",
    "isa",
    "os",
    "python",
    "packages",
    "policy_runtime",
)
PROVENANCE_COLUMNS = COLUMNS[-6:]
# the columns of boards written before the provenance columns, and before the runtime's
EARLIER_COLUMNS = (COLUMNS[: -len(PROVENANCE_COLUMNS)], COLUMNS[:-1])
OPTIONAL_COLUMNS = ("train_steps", "seed", "level", *PROVENANCE_COLUMNS)  # may be empty; every other one may not
# The per-cell score of a composed trajectory (higher is better after the sign); a task's own score
# is its registry tag ``score`` (tensegrity_bench.envs.tasks.register_task), else its return.
TRAJECTORY_SCORE = ("waypoints_reached", 1.0)


def score_of(task: str) -> tuple[str, float]:
    """(metric, sign) a cell of ``task`` (or of a trajectory) is ranked by."""
    if task in TRAJECTORIES:
        return TRAJECTORY_SCORE
    return tuple(task_tag(task, "score", ("return", 1.0)))  # type: ignore[return-value]


BOOTSTRAP_RESAMPLES = 2000


class LeaderboardError(ValueError):
    """A submission or leaderboard file that cannot be used (one-line message); nothing was written."""


def board_path(root: Path, suite: str) -> Path:
    """``leaderboards/<suite>.csv`` with dashes as underscores (cross-morphology -> cross_morphology.csv).

    The v0 suites' boards (``nominal-v0``) live in ``leaderboards/v0/`` under the suite's own name.
    """
    if suite.endswith("-v0"):
        return root / "v0" / f"{suite.removesuffix('-v0').replace('-', '_')}.csv"
    return root / f"{suite.replace('-', '_')}.csv"


def load_results(path: Path) -> Results:
    """Read a results file (:func:`read_results`) for a board, or raise LeaderboardError."""
    try:
        return read_results(path)
    except ResultsError as err:
        raise LeaderboardError(str(err)) from None


def _verify_policy_files(results: Results, source: str) -> None:
    """Each policy file the results name, where it is at hand, must still have the recorded SHA-256."""
    for record in [results.policy, *results.primitives.values()]:
        path = Path(record.path)
        actual = sha256_of(path) if record.path and path.is_file() else None
        if actual is not None and actual != record.sha256:
            stated = record.sha256[:12]
            raise LeaderboardError(
                f"{source}: {path} has sha256 {actual[:12]}..., the results say {stated}..."
                " (the file changed after it was scored, or the results were edited)"
            )


def _submission_sha(results: Results) -> str:
    shas = sorted({p.sha256 for p in results.primitives.values()} | {results.policy.sha256})
    return shas[0] if len(shas) == 1 else "+".join(shas)


def _close(a: float, b: float, tol: float) -> bool:
    return abs(a - b) <= tol * (1.0 + abs(a))


def verified_metrics(cell: CellResult, index: int, seed: int, source: str) -> dict[str, Summary]:
    """The cell's summary recomputed from its per-episode values, refused where the file's disagrees.

    Every mean must equal the recomputed one (to 1e-9) and every interval the recomputed bootstrap
    (same seed, to 1e-6): a hand-edited summary is refused. Then each flagged episode (a non-finite
    action, a simulation failure) counts as a failure in the cell's score metric: no credit above 0.
    """
    from tensegrity_bench.evaluation.metrics import SOURCE, aggregate

    episodes = cell.per_episode
    if not episodes:
        raise LeaderboardError(f"{source}: cell {cell.key!r} has no per-episode values to check it by")
    names = [m for m in cell.metrics if SOURCE.get(m, m) in episodes[0]]
    values: dict[str, Sequence[float]] = {
        SOURCE.get(m, m): [float(e[SOURCE.get(m, m)]) for e in episodes] for m in names
    }
    again = aggregate(values, seed + index)
    for metric in names:
        stated, got = cell.metrics[metric], again[metric]
        if not stated.finite():
            raise LeaderboardError(f"{source}: cell {cell.key!r} metric {metric!r} is not finite")
        assert stated.mean is not None and stated.ci_low is not None and stated.ci_high is not None
        ok = (
            _close(stated.mean, got["mean"], 1e-9)
            and _close(stated.ci_low, got["ci_low"], 1e-6)
            and _close(stated.ci_high, got["ci_high"], 1e-6)
        )
        if not ok:
            raise LeaderboardError(
                f"{source}: cell {cell.key!r} {metric} summary {stated.mean!r} disagrees with its "
                f"episodes ({got['mean']!r}); results are recomputed from the per-episode values"
            )
    flagged = {f["seed"] for f in cell.flagged}
    score, _ = score_of(cell.task)
    if flagged and score in values:
        failed = [min(v, 0.0) if e["seed"] in flagged else v for v, e in zip(values[score], episodes, strict=True)]
        again[score] = aggregate({score: failed}, seed + index)[score]
    return {k: Summary(**v) for k, v in again.items()}


def rows_for(
    results: Results, suite: Suite, name: str, train_steps: int | None, seed: int | None, source: str
) -> list[dict[str, str]]:
    """Validate ``results`` against ``suite`` and turn it into leaderboard rows."""
    if suite_of(results) != suite.name:
        raise LeaderboardError(f"{source} is for suite {suite_of(results)!r}, not {suite.name!r}")
    if results.suite_version != suite.version:
        raise LeaderboardError(
            f"{source} is suite version {results.suite_version}, the board is version {suite.version}"
        )
    by_key = {c.key: c for c in results.cells}
    expected = {c.key: c for c in suite.cells}
    if suite.name.removesuffix("-v0") == "hardware":  # one trial per file: any cell of the suite, and nothing else
        if not results.hardware or not by_key or not set(by_key) <= set(expected):
            raise LeaderboardError(f"{source} is not a `tbench hw eval` result of a hardware cell")
        if results.twin:
            raise LeaderboardError(f"{source} is a digital-twin run (`hw eval --twin`); the board takes robot trials")
        expected = {k: v for k, v in expected.items() if k in by_key}
    missing = sorted(set(expected) - set(by_key))
    if missing:
        raise LeaderboardError(f"{source} lacks {len(missing)} cell(s) of the suite, e.g. {missing[0]!r}")
    _verify_policy_files(results, source)
    sha = _submission_sha(results)
    algo = canonical(results.policy.algo or "unknown")
    made = provenance_columns(results)
    date = dt.date.today().isoformat()
    rows = []
    index_of = {c.key: k for k, c in enumerate(results.cells)}
    for key, cell in expected.items():
        got = by_key[key]
        if got.episodes != cell.episodes:
            raise LeaderboardError(f"{source}: cell {key!r} has {got.episodes} episodes, the suite {cell.episodes}")
        summary = got.metrics
        if not results.hardware:  # a hardware trial is one episode: nothing to recompute
            summary = verified_metrics(got, index_of[key], results.seed, source)
        for metric, m in sorted(summary.items()):
            if not m.finite():
                raise LeaderboardError(f"{source}: cell {key!r} metric {metric!r} is not finite")
            values = m.floats()
            rows.append(
                {
                    "submission": name,
                    "algo": algo,
                    "policy_sha256": sha,
                    "train_steps": "" if train_steps is None else str(train_steps),
                    "seed": "" if seed is None else str(seed),
                    "task": cell.trajectory or cell.task,
                    "bars": str(cell.bars),
                    "perturbation": cell.perturbation,
                    "level": ""
                    if cell.level is None
                    else json.dumps(cell.level if not isinstance(cell.level, tuple) else list(cell.level)),
                    "metric": metric if cell.offset_deg is None else f"{metric}@{cell.offset_deg:+g}deg",
                    "mean": repr(float(values[0])),
                    "ci_low": repr(float(values[1])),
                    "ci_high": repr(float(values[2])),
                    "episodes": str(cell.episodes),
                    "suite": suite.name,
                    "suite_version": str(suite.version),
                    "tbench_version": __version__,
                    "date": date,
                    **made,
                }
            )
    return rows


def load(suite: str, root: str | os.PathLike[str] = "leaderboards") -> Any:
    """A suite's board as a pandas DataFrame (checked as ``tbench submit`` checks it; numbers as numbers).

    ``root`` is the boards' folder; the v0 suites' boards are found by their names (``nominal-v0``).
    """
    import pandas as pd

    path = board_path(Path(root), suite)
    if not path.exists():
        raise LeaderboardError(f"no leaderboard for {suite!r} at {path}")
    frame = pd.DataFrame(read_board(path), columns=list(COLUMNS))
    for column in ("mean", "ci_low", "ci_high"):
        frame[column] = frame[column].astype(float)
    for column in ("bars", "episodes", "suite_version"):
        frame[column] = frame[column].astype(int)
    return frame


def provenance_columns(results: Results) -> dict[str, str]:
    """The board's provenance columns of a results file ("unknown" where the file records none)."""
    made = results.provenance
    machine = made.get("machine") or {}
    packages = made.get("packages") or {}
    return {
        "cpu": cpu_label(machine),
        "isa": " ".join(machine.get("isa") or []) or "unknown",
        "os": str(made.get("os") or "unknown"),
        "python": str(made.get("python") or "unknown"),
        "packages": ";".join(f"{k}={v}" for k, v in sorted(packages.items()) if v) or "unknown",
        "policy_runtime": str(made.get("policy_runtime") or "unknown"),
    }


def read_board(path: Path) -> list[dict[str, str]]:
    """Every row of a leaderboard CSV as text, checked; a corrupt file raises LeaderboardError."""
    if not path.exists():
        return []
    import pandas as pd

    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=True)
    except pd.errors.EmptyDataError:
        frame = pd.DataFrame()
    except pd.errors.ParserError as err:  # "Error tokenizing data. C error: Expected 23 fields in line 5, saw 24"
        raise LeaderboardError(
            f"{path} is corrupt ({str(err).strip().splitlines()[-1].split('error: ')[-1]})"
        ) from None
    columns = tuple(frame.columns)
    if columns != COLUMNS and columns not in EARLIER_COLUMNS:
        raise LeaderboardError(f"{path} does not have the leaderboard columns; fix or move it before submitting")
    required = [c for c in frame.columns if c not in OPTIONAL_COLUMNS]
    empty = (frame[required] == "").any(axis=1)  # a line cut short, or a hand edit that blanked a field
    numbers = frame[["mean", "ci_low", "ci_high"]].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    bad = empty.to_numpy() | ~np.isfinite(numbers).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        blank = [c for c in required if frame.at[row, c] == ""]
        why = f"{blank[0]} is empty" if blank else "mean/ci not numbers"
        raise LeaderboardError(f"{path} line {row + 2} is corrupt ({why})")
    return frame.reindex(columns=list(COLUMNS), fill_value="").to_dict("records")


def submit(results_path: Path, root: Path, name: str, train_steps: int | None = None, seed: int | None = None) -> Path:
    """Validate and append a results file to its suite's leaderboard (atomic, under a lock)."""
    results = load_results(results_path)
    try:
        suite = get_suite(suite_of(results))
    except ValueError as err:
        raise LeaderboardError(str(err)) from None
    new_rows = rows_for(results, suite, name, train_steps, seed, str(results_path))
    root.mkdir(parents=True, exist_ok=True)
    path = board_path(root, suite.name)
    with FileLock(str(path) + ".lock", timeout=60):
        rows = read_board(path)
        if any(r["policy_sha256"] == new_rows[0]["policy_sha256"] for r in rows):
            raise LeaderboardError(f"this policy ({new_rows[0]['policy_sha256'][:12]}...) is already on {path.name}")
        if any(r["submission"] == name for r in rows):
            raise LeaderboardError(f"a submission named {name!r} is already on {path.name}; choose another --name")
        algo = new_rows[0]["algo"]
        if seed is not None and any(canonical(r["algo"]) == algo and r["seed"] == str(seed) for r in rows):
            raise LeaderboardError(f"{algo} seed {seed} is already on {path.name}: one row set per (algo, seed)")
        _write(path, rows + new_rows)
    return path


def _write(path: Path, rows: Sequence[dict[str, str]]) -> None:
    import pandas as pd

    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        pd.DataFrame(list(rows), columns=list(COLUMNS)).to_csv(fh, index=False, lineterminator="\r\n")
        fh.flush()
        os.fsync(fh.fileno())


def iqm_with_ci(scores: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """IQM of a [runs, cells] score matrix and its 95 % stratified-bootstrap interval.

    Each bootstrap replicate resamples the runs independently within every cell (rliable's
    stratified bootstrap), then takes the IQM over all entries.
    """
    scores = np.asarray(scores, dtype=float)
    point = float(stats.trim_mean(scores.ravel(), 0.25))
    runs, cells = scores.shape
    if runs < 2:
        return point, point, point
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, runs, size=(BOOTSTRAP_RESAMPLES, runs, cells))
    resampled = np.take_along_axis(np.broadcast_to(scores, (BOOTSTRAP_RESAMPLES, runs, cells)), idx, axis=1)
    reps = stats.trim_mean(resampled.reshape(BOOTSTRAP_RESAMPLES, -1), 0.25, axis=1)
    low, high = np.percentile(reps, [2.5, 97.5])
    return point, float(low), float(high)


def ranking(rows: Sequence[dict[str, str]] | Any) -> list[dict[str, Any]]:
    """Per algo: IQM over seeds x cells of each cell's best-normalized score, best first.

    ``rows`` are a board's rows (:func:`read_board`) or its DataFrame (:func:`load`). A run is one
    submission; its score in a cell is the mean of the task's own metric, signed so that higher is
    better, divided by the largest magnitude any run reached in that cell.
    """
    import pandas as pd

    board = pd.DataFrame(rows, columns=list(COLUMNS)).astype({"mean": float})
    if board.empty:
        return []
    board["algo"] = board["algo"].map(canonical)  # rows written before names were canonical
    metric_sign = board["task"].map(score_of)
    board = board[board["metric"].str.split("@").str[0] == metric_sign.str[0]]
    board = board.assign(
        score=board["mean"] * metric_sign.str[1],
        cell=board[["task", "bars", "perturbation", "level", "metric"]].astype(str).agg("/".join, axis=1),
    )
    runs = board.drop_duplicates(["algo", "submission", "cell"], keep="last")  # a cell scored twice: the last
    scores = runs.pivot(index=["algo", "submission"], columns="cell", values="score")
    scores = scores.reindex(runs[["algo", "submission"]].drop_duplicates().itertuples(index=False, name=None))
    best = scores.abs().max()
    normalized = scores / best.where(best > 0, 1.0)  # a cell where every run scored 0 stays 0
    out = []
    for algo in pd.unique(runs["algo"]):
        mine = normalized.loc[[algo]].dropna(axis=1)  # the cells every run of this algo has
        iqm, low, high = iqm_with_ci(mine.to_numpy())
        out.append(
            {
                "algo": algo,
                "runs": len(mine),
                "cells": mine.shape[1],
                "iqm": iqm,
                "ci_low": low,
                "ci_high": high,
                "submissions": sorted(mine.index.get_level_values("submission")),
            }
        )
    return sorted(out, key=lambda r: -r["iqm"])
