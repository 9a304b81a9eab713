"""The results record of ``tbench eval`` and ``tbench hw eval``: typed, written atomically, read back
with one-line errors.

:class:`Results` holds one evaluation (suite, seed, provenance, the policies that played) and its
:class:`CellResult` list (one per suite cell: metric summaries with bootstrap intervals, flagged
episodes, per-episode values; a hardware trial's CoM path). ``to_json`` / ``from_json`` are the file
layout (``RESULTS_FORMAT``); every reader (leaderboards, plots, reports, ``tbench reproduce``,
:func:`tensegrity_bench.results.to_frame`) takes the record, never the raw JSON.

Kept apart from :mod:`tensegrity_bench.evaluation.evaluate` so that readers do not import the
simulator and torch.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter, ValidationError

from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.validation import problem

RESULTS_FORMAT = 1  # bump when the JSON layout changes


class ResultsError(ValueError):
    """A results file that is missing, cut short or not one of ours (one-line message)."""


@dataclass(frozen=True)
class Summary:
    """A metric over a cell's episodes: mean and 95 % bootstrap interval (None: not finite)."""

    mean: float | None
    ci_low: float | None
    ci_high: float | None

    def floats(self) -> tuple[float, float, float]:
        """(mean, ci_low, ci_high) as floats, NaN for a value stored as null."""
        return tuple(math.nan if v is None else float(v) for v in (self.mean, self.ci_low, self.ci_high))  # type: ignore[return-value]

    def finite(self) -> bool:
        """Whether all three are finite numbers."""
        return all(isinstance(v, (int, float)) and math.isfinite(v) for v in (self.mean, self.ci_low, self.ci_high))


@dataclass(frozen=True)
class PolicyRecord:
    """A policy file that played: where it was, its SHA-256 and its metadata."""

    path: str
    sha256: str
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, policy: Any) -> PolicyRecord:
        """The record of a loaded :class:`tensegrity_bench.policy.Policy`."""
        return cls(str(policy.path), policy.sha256, asdict(policy.meta))

    @property
    def algo(self) -> str:
        """The metadata's algorithm name ("" if none)."""
        return str(self.metadata.get("algo") or "")


@dataclass
class CellResult:
    """One suite cell's results (see module docstring)."""

    key: str
    task: str
    bars: int
    perturbation: str
    episodes: int
    steps: int
    metrics: dict[str, Summary]
    level: Any = None
    offset_deg: float | None = None
    version: int | None = None  # the cell's task version
    morphology: dict[str, str] | None = None  # {"source": file or "generated", "sha256": digest}
    flagged: list[dict[str, Any]] = field(default_factory=list)  # [{"seed": s, "flags": [...]}]
    per_episode: list[dict[str, Any]] = field(default_factory=list)  # seed, steps, metrics, paths
    path: list[list[float]] | None = None  # hardware: the CoM path, m
    yaw_start: float | None = None  # hardware: rad
    yaw_end: float | None = None

    @classmethod
    def for_cell(cls, cell: Any, summaries: dict[str, dict[str, float]], **rest: Any) -> CellResult:
        """The results of a suite :class:`~tensegrity_bench.evaluation.suites.Cell`, its metric summaries as
        :func:`~tensegrity_bench.evaluation.metrics.aggregate` gives them; ``rest``: the other fields."""
        return cls(
            key=cell.key,
            task=cell.trajectory or cell.task,
            bars=cell.bars,
            perturbation=cell.perturbation,
            level=list(cell.level) if isinstance(cell.level, tuple) else cell.level,
            offset_deg=cell.offset_deg,
            version=cell.version,
            episodes=cell.episodes,
            steps=cell.steps,
            metrics={k: Summary(**v) for k, v in summaries.items()},
            **rest,
        )

    def to_json(self) -> dict[str, Any]:
        """The cell's JSON object (the hardware-only fields only where set)."""
        out: dict[str, Any] = {
            "key": self.key,
            "task": self.task,
            "bars": self.bars,
            "perturbation": self.perturbation,
            "level": self.level,
            "offset_deg": self.offset_deg,
            "version": self.version,
            "morphology": self.morphology,
            "episodes": self.episodes,
            "steps": self.steps,
            "metrics": {k: asdict(v) for k, v in self.metrics.items()},
            "flagged": self.flagged,
        }
        if self.per_episode:
            out["per_episode"] = self.per_episode
        for name in ("path", "yaw_start", "yaw_end"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out


@dataclass
class Results:
    """One evaluation's results (see module docstring)."""

    suite: str
    suite_version: int
    policy: PolicyRecord  # the main policy (tracking's where several played)
    cells: list[CellResult]
    seed: int = 0
    quick: bool = False
    primitives: dict[str, PolicyRecord] = field(default_factory=dict)  # task -> the policy that played it
    format: int = RESULTS_FORMAT
    tbench_version: str = ""
    created: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)
    hardware: bool = False
    twin: bool = False  # a hardware trial that reached no robot (a twin answered)
    timing: dict[str, float] | None = None  # hardware: steps, jitter percentiles, missed deadlines

    def played(self, task: str) -> PolicyRecord:
        """The policy that played ``task``."""
        return self.primitives.get(task) or self.policy

    def cell(self, key: str) -> CellResult | None:
        """The cell of ``key``, or None."""
        return next((c for c in self.cells if c.key == key), None)

    @property
    def cpu(self) -> str:
        """The CPU of the machine that made the file ("" if not recorded)."""
        return str((self.provenance.get("machine") or {}).get("cpu") or "")

    def to_json(self) -> dict[str, Any]:
        """The file's JSON object."""
        out: dict[str, Any] = {"format": self.format, "suite": self.suite, "suite_version": self.suite_version}
        if self.hardware:
            out.update(hardware=True, twin=self.twin)
        out.update(
            quick=self.quick,
            seed=self.seed,
            tbench_version=self.tbench_version,
            created=self.created,
            provenance=self.provenance,
            policy=asdict(self.policy),
        )
        if self.primitives:
            out["primitives"] = {k: asdict(v) for k, v in self.primitives.items()}
        if self.timing is not None:
            out["timing"] = self.timing
        out["cells"] = [c.to_json() for c in self.cells]
        return out

    @classmethod
    def from_json(cls, data: Any, source: str = "results") -> Results:
        """The record of a parsed results JSON.

        Raises:
            ResultsError: not a tbench results object; the message names the first bad field.
        """
        if not isinstance(data, dict) or not isinstance(data.get("cells"), list):
            raise ResultsError(f"{source} is not a tbench results file (no cells)")
        try:
            return _ADAPTER.validate_python(data)
        except ValidationError as err:
            raise ResultsError(f"{source} is not a valid results file: {problem(err)}") from None


_ADAPTER = TypeAdapter(Results)


def _finite(obj: Any) -> Any:
    """JSON has no NaN: write non-finite floats as null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def read_results(path: Path) -> Results:
    """Read a results file that :func:`write_results` wrote.

    Raises:
        ResultsError: the file is missing, is not complete JSON, or is not a results record.
    """
    if not path.is_file():
        raise ResultsError(f"results file {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ResultsError(f"{path} is not a complete results JSON ({getattr(err, 'msg', err)})") from None
    return Results.from_json(data, str(path))


def write_results(results: Results, path: Path) -> None:
    """Write the results JSON atomically (a crash leaves the old file or none, never half a file)."""
    text = json.dumps(_finite(results.to_json()), indent=1, allow_nan=False) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
