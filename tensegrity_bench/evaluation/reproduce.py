"""Re-run a results file and say, cell by cell, whether the new numbers agree with the committed ones.

Results reproduce *statistically* across machines: the physics is exact, but a policy's forward
pass rounds differently on another CPU's matmul kernels, and the dynamics are chaotic, so episodes
part after a while. They reproduce *bit for bit* only on the same machine and library versions
(the file's ``provenance``). For every cell and metric the check reports whether the new mean lies
inside the committed 95 % interval and Welch's two-sample t-test on the per-episode values (a small
p says the two runs differ by more than episode noise), and whether every episode came out equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from tensegrity_bench.evaluation.evaluate import evaluate
from tensegrity_bench.evaluation.results import Results, ResultsError, read_results
from tensegrity_bench.evaluation.suites import get_suite, quick, suite_of
from tensegrity_bench.policy import Policy, PolicyError
from tensegrity_bench.provenance import provenance

NOT_METRICS = {"seed", "steps", "path", "waypoints"}  # per-episode keys that are not scores


@dataclass(frozen=True)
class MetricCheck:
    """One cell's metric: committed against re-run."""

    cell: str
    metric: str
    committed_mean: float
    ci_low: float
    ci_high: float
    new_mean: float
    p_value: float | None  # Welch's t-test on the episodes; None when neither run has any spread
    identical: bool  # every episode's value equal, bit for bit

    @property
    def inside(self) -> bool:
        """The new mean lies inside the committed 95 % interval."""
        return self.ci_low <= self.new_mean <= self.ci_high


@dataclass(frozen=True)
class Reproduction:
    """Every metric check of one results file, and whether bit-identity could be expected."""

    path: str
    checks: tuple[MetricCheck, ...]
    same_machine: bool  # the same CPU model, ISA flags and library versions as the committed run
    cpu_id_compared: bool  # both records carry the CPU's family/model (records before 2026-12-24 do not)
    committed_provenance: dict[str, Any] | None
    new_results: Results

    @property
    def identical(self) -> bool:
        return all(c.identical for c in self.checks)


def _same_machine(old: dict[str, Any] | None, new: dict[str, Any]) -> tuple[bool, bool]:
    """Whether two provenances name one machine and library versions, and whether their CPU ids were compared.

    A record made before ``machine()`` kept the CPU's family and model is compared on its name, cores and
    ISA flags alone, so two generations sold under one name read as the same machine.
    """
    if old is None:  # files made before provenance was recorded
        return False, False
    old_machine, new_machine = dict(old.get("machine") or {}), dict(new.get("machine") or {})
    compared = bool(old_machine.get("cpu_id") and new_machine.get("cpu_id"))
    if not compared:
        old_machine.pop("cpu_id", None)
        new_machine.pop("cpu_id", None)
    same = old_machine == new_machine and all(old.get(k) == new.get(k) for k in ("packages", "python"))
    return same, compared


def _welch(a: np.ndarray, b: np.ndarray) -> float | None:
    if len(a) < 2 or len(b) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return None
    p = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
    return p if math.isfinite(p) else None


def reproduce(path: Path, workers: int | None = None) -> Reproduction:
    """Re-run ``path``'s suite cells with its policy files and seed, and compare.

    Raises:
        ResultsError: the file cannot be re-run (unknown suite, a cell the suite lacks, no per-episode values).
        PolicyError: a policy file is missing or is not the one the file names (SHA-256).
    """
    results = read_results(path)
    try:
        suite = get_suite(suite_of(results))
    except (ValueError, KeyError) as err:
        raise ResultsError(f"{path}: {err}") from None
    if results.hardware:
        raise ResultsError(f"{path} is a hardware trial; re-run it on the robot with `tbench hw eval`")
    if results.quick:
        suite = quick(suite)
    by_key = {c.key: c for c in suite.cells}
    cells = []
    for recorded in results.cells:  # the recorded episode seeds are replayed, however they were derived
        if recorded.key not in by_key or not recorded.per_episode:
            raise ResultsError(f"{path}: cell {recorded.key!r} is not one of suite {suite.name!r} with episodes")
        cell = replace(by_key[recorded.key], episodes=recorded.episodes, steps=recorded.steps)
        source = (recorded.morphology or {}).get("source", "")
        if source and not source.startswith(("morphologies/", "generated")):  # a user's file (--morphology)
            cell = replace(cell, morphology=source)
        cells.append(cell)
    policies: dict[str, Policy] = {}
    native = (results.provenance or {}).get("policy_runtime") == "native"  # the runtime the file was made with
    for task, entry in results.primitives.items():
        policy = Policy(entry.path, native=native)
        if policy.sha256 != entry.sha256:
            raise PolicyError(f"{entry.path} is not the policy {path} was made with (SHA-256 differs)")
        policies[task] = policy
    chosen = replace(suite, cells=tuple(cells))
    seeds = {c.key: [int(e["seed"]) for e in c.per_episode] for c in results.cells}
    new = evaluate(chosen, policies, seed=results.seed, workers=workers, quick=results.quick, episode_seeds=seeds)
    checks = []
    for old_cell, new_cell in zip(results.cells, new.cells, strict=True):
        old_eps, new_eps = old_cell.per_episode, new_cell.per_episode
        for metric, summary in old_cell.metrics.items():
            if metric not in old_eps[0] or metric in NOT_METRICS:
                continue
            a = np.array([e[metric] for e in old_eps], dtype=float)
            b = np.array([e[metric] for e in new_eps], dtype=float)
            checks.append(
                MetricCheck(
                    old_cell.key,
                    metric,
                    *summary.floats(),
                    new_cell.metrics[metric].floats()[0],
                    _welch(a, b),
                    bool(np.array_equal(a, b)),
                )
            )
    old_prov = results.provenance or None
    same, compared = _same_machine(old_prov, provenance())
    return Reproduction(str(path), tuple(checks), same, compared, old_prov, new)
