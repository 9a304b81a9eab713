"""Results files as pandas DataFrames, for analysis: one row per cell and metric.

>>> from tensegrity_bench.results import to_frame
>>> df = to_frame(["results/nominal-a.json", "results/nominal-b.json"])
>>> df.groupby(["algo", "task", "metric"])["mean"].mean()

Columns: ``file``, ``suite``, ``suite_version``, ``quick``, ``seed`` (the evaluation's base seed),
``algo``, ``policy`` (its name), ``policy_sha256`` (of the policy that played the cell's task),
``task``, ``bars``, ``perturbation``, ``level`` (JSON text; "" for none), ``offset_deg``,
``version`` (the cell's task version), ``episodes``, ``flagged`` (episodes flagged), ``metric``,
``mean``, ``ci_low``, ``ci_high``, ``cpu`` (the machine that made the file). Reads with the same
one-line errors as ``tbench plot`` (:class:`tensegrity_bench.evaluation.results.ResultsError`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from tensegrity_bench.evaluation.results import Results, ResultsError, read_results

__all__ = ["ResultsError", "to_frame"]


def _rows(path: Path, results: Results) -> Iterable[dict[str, Any]]:
    meta = results.policy.metadata
    for cell in results.cells:
        level = cell.level
        for metric, m in sorted(cell.metrics.items()):
            yield {
                "file": str(path),
                "suite": results.suite,
                "suite_version": results.suite_version,
                "quick": results.quick,
                "seed": results.seed,
                "algo": meta.get("algo"),
                "policy": meta.get("name"),
                "policy_sha256": results.played(cell.task).sha256,
                "task": cell.task,
                "bars": cell.bars,
                "perturbation": cell.perturbation,
                "level": "" if level is None else json.dumps(level),
                "offset_deg": cell.offset_deg,
                "version": cell.version,
                "episodes": cell.episodes,
                "flagged": len(cell.flagged),
                "metric": metric,
                "mean": m.mean,
                "ci_low": m.ci_low,
                "ci_high": m.ci_high,
                "cpu": results.cpu,
            }


def to_frame(paths: Iterable[str | os.PathLike[str]]) -> Any:
    """A DataFrame of the given results files (one row per file x cell x metric)."""
    import pandas as pd

    rows: list[dict[str, Any]] = []
    for path in map(Path, paths):
        rows.extend(_rows(path, read_results(path)))
    columns = list(next(iter(rows)).keys()) if rows else ["file", "suite", "task", "metric", "mean"]
    return pd.DataFrame(rows, columns=columns)
