"""The results JSON of ``tbench eval``: written atomically, read back with one-line errors.

Kept apart from :mod:`tensegrity_bench.evaluation.evaluate` so that readers (leaderboards, plots,
reports) do not import the simulator and torch.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tensegrity_bench.atomic import atomic_path

RESULTS_FORMAT = 1  # bump when the JSON layout changes


def _finite(obj: Any) -> Any:
    """JSON has no NaN: write non-finite floats as null."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


class ResultsError(ValueError):
    """A results file that is missing, cut short or not one of ours (one-line message)."""


def read_results(path: Path) -> dict[str, Any]:
    """Parse a results JSON that :func:`write_results` (or ``tbench hw eval``) wrote.

    Raises:
        ResultsError: the file is missing, is not complete JSON, or has no ``cells``.
    """
    if not path.is_file():
        raise ResultsError(f"results file {path} does not exist")
    try:
        results = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ResultsError(f"{path} is not a complete results JSON ({getattr(err, 'msg', err)})") from None
    if not isinstance(results, dict) or not isinstance(results.get("cells"), list):
        raise ResultsError(f"{path} is not a tbench results file (no cells)")
    return results


def write_results(results: dict[str, Any], path: Path) -> None:
    """Write the results JSON atomically (a crash leaves the old file or none, never half a file)."""
    text = json.dumps(_finite(results), indent=1, allow_nan=False) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
