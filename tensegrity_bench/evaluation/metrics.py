"""Per-episode metrics (paper Sec. V) and their aggregation: mean and a 95 % bootstrap interval.

Tracking: final distance to the waypoint, its RMS over episodes (the paper's dispersion of final
positions around the target), success within SUCCESS_RADIUS, mean lateral deviation from the
start-target line, and the final position in the target's frame (along, lateral; for Fig. 7).
Turning: mean yaw rate in the asked direction (deg/s) and CoM drift (m).
Trajectory: fraction of waypoints reached and mean path deviation (m). Every task: episodic return.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy import stats

SUCCESS_RADIUS = 0.3  # m, a tracking episode succeeds when it ends this close to the waypoint
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis)


def _rms(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


# metric name -> vectorised statistic over the per-episode values (default: the mean)
STATISTICS: dict[str, Callable[..., np.ndarray]] = {"rms_final_distance": _rms}
# per-episode value each aggregate metric is computed from (default: itself)
SOURCE = {"rms_final_distance": "final_distance"}


def tracking_metrics(path: np.ndarray, start: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """Metrics of one tracking episode from its CoM path [T, 2]."""
    direction = (target - start) / np.linalg.norm(target - start)
    rel = path - start
    signed = direction[0] * rel[:, 1] - direction[1] * rel[:, 0]  # left of the start-target line > 0
    final = float(np.linalg.norm(path[-1] - target))
    to_target = float(np.linalg.norm(target - start))
    return {
        "final_distance": final,
        "success": float(final < SUCCESS_RADIUS),
        "approach": 1.0 - final / to_target,  # share of the start-target distance closed: 1 at the target
        "lateral_deviation": float(np.abs(signed).mean()),
        "progress": float(direction @ rel[-1]),
        "final_along": float(direction @ rel[-1]) - to_target,  # final position in the target's frame
        "final_lateral": float(signed[-1]),
    }


def turning_metrics(
    yaw0: float, yaw1: float, start: np.ndarray, end: np.ndarray, seconds: float, sign: float
) -> dict[str, float]:
    """Metrics of one turning episode: signed yaw rate (deg/s, > 0 = the asked direction), CoM drift (m)."""
    return {
        "yaw_rate_deg_s": sign * math.degrees(yaw1 - yaw0) / seconds,
        "com_drift": float(np.linalg.norm(end - start)),
    }


def primitive_metrics(
    task: Any,
    path: np.ndarray,
    start: np.ndarray,
    target: np.ndarray | None,
    yaw0: float,
    yaw1: float,
    seconds: float,
) -> dict[str, float]:
    """One episode's metrics by its primitive: a Tracking task's (toward ``target``) or a Turning task's
    (in its direction); any other task has none beyond its return. A user task subclassing a primitive
    gets that primitive's metrics."""
    from tensegrity_bench.envs.tasks import Tracking, Turning

    if isinstance(task, Tracking):
        if target is None:
            raise ValueError("a tracking episode's metrics need its target")
        return tracking_metrics(path, start, target)
    if isinstance(task, Turning):
        return turning_metrics(yaw0, yaw1, start, path[-1], seconds, task.direction)
    return {}


def aggregate(values: dict[str, Sequence[float]], seed: int) -> dict[str, dict[str, float]]:
    """Mean (or the metric's statistic) with a 95 % percentile-bootstrap interval (scipy.stats.bootstrap)."""
    names = list(values) + [name for name, src in SOURCE.items() if src in values]
    out: dict[str, dict[str, float]] = {}
    for name in names:
        data = np.asarray(values[SOURCE.get(name, name)], dtype=float)
        stat = STATISTICS.get(name, _mean)
        point = float(stat(data))
        if len(data) < 2 or np.all(data == data[0]):
            low = high = point  # no spread to resample
        else:
            res = stats.bootstrap(
                (data,),
                stat,
                vectorized=True,
                n_resamples=BOOTSTRAP_RESAMPLES,
                confidence_level=CONFIDENCE,
                method="percentile",
                rng=np.random.default_rng(seed),
            )
            low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        out[name] = {"mean": point, "ci_low": low, "ci_high": high}
    return out
