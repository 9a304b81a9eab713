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

from tensegrity_bench.evaluation.results import ResultsError, read_results

__all__ = ["ResultsError", "to_frame"]


def _rows(path: Path, results: dict[str, Any]) -> Iterable[dict[str, Any]]:
    main = results.get("policy") or {}
    meta = main.get("metadata") or {}
    primitives = results.get("primitives") or {}
    cpu = ((results.get("provenance") or {}).get("machine") or {}).get("cpu", "")
    for cell in results["cells"]:
        played = primitives.get(cell.get("task")) or main
        level = cell.get("level")
        for metric, m in sorted((cell.get("metrics") or {}).items()):
            yield {
                "file": str(path),
                "suite": results.get("suite"),
                "suite_version": results.get("suite_version"),
                "quick": bool(results.get("quick")),
                "seed": results.get("seed"),
                "algo": meta.get("algo"),
                "policy": meta.get("name"),
                "policy_sha256": played.get("sha256"),
                "task": cell.get("task"),
                "bars": cell.get("bars"),
                "perturbation": cell.get("perturbation"),
                "level": "" if level is None else json.dumps(level),
                "offset_deg": cell.get("offset_deg"),
                "version": cell.get("version"),
                "episodes": cell.get("episodes"),
                "flagged": len(cell.get("flagged") or []),
                "metric": metric,
                "mean": m.get("mean"),
                "ci_low": m.get("ci_low"),
                "ci_high": m.get("ci_high"),
                "cpu": cpu,
            }


def to_frame(paths: Iterable[str | os.PathLike[str]]) -> Any:
    """A DataFrame of the given results files (one row per file x cell x metric)."""
    import pandas as pd

    rows: list[dict[str, Any]] = []
    for path in map(Path, paths):
        rows.extend(_rows(path, read_results(path)))
    columns = list(next(iter(rows)).keys()) if rows else ["file", "suite", "task", "metric", "mean"]
    return pd.DataFrame(rows, columns=columns)
