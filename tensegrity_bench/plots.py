"""Figures of the paper from run directories and results files (matplotlib, Agg, deterministic PNG)."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

SMOOTH = 10  # episodes in the moving average of a learning curve


def _save(fig: Any, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, metadata={"Software": None})
    plt.close(fig)
    return out


def _curve(run: Path) -> tuple[dict[str, Any], np.ndarray, np.ndarray, np.ndarray]:
    config = json.loads((run / "config.json").read_text())
    steps, wall, ret = [], [], []
    with (run / "curve.csv").open(newline="") as fh:
        for row in csv.DictReader(fh):
            if row["episodic_return"]:
                steps.append(int(row["step"]))
                wall.append(float(row["wall_time_s"]))
                ret.append(float(row["episodic_return"]))
    r, s, w = np.asarray(ret), np.asarray(steps), np.asarray(wall)
    if len(r) >= SMOOTH:  # trailing moving average, plotted at the episode that completes it
        r, s, w = np.convolve(r, np.ones(SMOOTH) / SMOOTH, mode="valid"), s[SMOOTH - 1 :], w[SMOOTH - 1 :]
    return config, s, w, r


def seed_band(curves: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], points: int = 200) -> dict[str, np.ndarray]:
    """Mean and min-max band over seeds of (steps, wall, return) curves, on the steps all of them cover.

    Each curve is interpolated linearly onto a common grid of env steps; ``wall`` is the seeds' mean
    wall-clock at each grid step.
    """
    first = max(float(s[0]) for s, _, _ in curves)
    last = min(float(s[-1]) for s, _, _ in curves)
    if last < first:
        raise ValueError("the runs' curves share no range of env steps")
    grid = np.linspace(first, last, points)
    returns = np.array([np.interp(grid, s, r) for s, _, r in curves])
    walls = np.array([np.interp(grid, s, w) for s, w, _ in curves])
    return {
        "steps": grid,
        "wall": walls.mean(axis=0),
        "mean": returns.mean(axis=0),
        "low": returns.min(axis=0),
        "high": returns.max(axis=0),
    }


def learning_curves(runs: Sequence[Path], out: Path) -> Path:
    """Paper Fig. 4: episodic return against env steps and against wall-clock.

    Runs of one algo on one task (seeds) are drawn as their mean with the min-max band over seeds;
    a single run as its own line.
    """
    groups: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for run in runs:
        config, steps, wall, ret = _curve(run)
        if len(steps) == 0:
            raise ValueError(f"{run} has no finished episode yet")
        label = f"g-sac-{config['layers']}" if config["algo"] == "g-sac" else config["algo"]
        groups.setdefault((config["task"], label), []).append((steps, wall, ret))
    tasks = sorted({task for task, _ in groups})
    fig, axes = plt.subplots(len(tasks), 2, figsize=(9, 3 * len(tasks)), squeeze=False)
    colors: dict[str, Any] = {}
    for (task, label), curves in groups.items():
        color = colors.setdefault(label, f"C{len(colors)}")
        row = tasks.index(task)
        if len(curves) == 1:
            steps, wall, ret = curves[0]
            axes[row, 0].plot(steps, ret, color=color, label=label, alpha=0.8)
            axes[row, 1].plot(wall / 60, ret, color=color, label=label, alpha=0.8)
            continue
        band = seed_band(curves)
        name = f"{label} ({len(curves)} seeds)"
        for ax, x in ((axes[row, 0], band["steps"]), (axes[row, 1], band["wall"] / 60)):
            ax.plot(x, band["mean"], color=color, label=name)
            ax.fill_between(x, band["low"], band["high"], color=color, alpha=0.2, linewidth=0)
    for row, task in enumerate(tasks):
        axes[row, 0].set(xlabel="env steps", ylabel=f"{task} return ({SMOOTH}-episode mean)")
        axes[row, 1].set(xlabel="wall-clock [min]")
        axes[row, 0].legend(fontsize=8)
    return _save(fig, out)


def _cells(results: dict[str, Any]) -> list[dict[str, Any]]:
    return results["cells"]


def _label(results: dict[str, Any]) -> str:
    """A policy's legend label: its algo (the tracking policy's, for multi-primitive results)."""
    meta = results["policy"]["metadata"]
    return str(meta.get("algo") or meta.get("name"))


def tracking_and_turning(results: Sequence[dict[str, Any]], out: Path) -> Path:
    """Paper Fig. 5: tracking dispersion per waypoint offset, yaw rates of both turns, per policy."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    for k, res in enumerate(results):
        name = _label(res)
        tracking = [c for c in _cells(res) if c["task"] == "tracking" and c["offset_deg"] is not None]
        offsets = [c["offset_deg"] for c in tracking]
        m = [c["metrics"]["rms_final_distance"] for c in tracking]
        a.errorbar(
            np.asarray(offsets) + 1.5 * k,
            [x["mean"] for x in m],
            yerr=[[x["mean"] - x["ci_low"] for x in m], [x["ci_high"] - x["mean"] for x in m]],
            fmt="o-",
            capsize=3,
            label=name,
        )
        turns = [c for c in _cells(res) if c["task"] in ("turn-ccw", "turn-cw")]
        b.bar(
            np.arange(len(turns)) + 0.35 * k,
            [c["metrics"]["yaw_rate_deg_s"]["mean"] for c in turns],
            width=0.35,
            label=name,
        )
        b.set_xticks(np.arange(len(turns)) + 0.175 * (len(results) - 1), [c["task"] for c in turns])
    a.set(xlabel="waypoint offset [deg]", ylabel="RMS final distance to target [m]")
    b.set(ylabel="yaw rate in the asked direction [deg/s]")
    a.legend(fontsize=8)
    b.legend(fontsize=8)
    return _save(fig, out)


def cross_morphology(results: dict[str, Any], out: Path) -> Path:
    """Paper Fig. 7: final positions in the target's frame (target at the origin) for 3, 4, 5 bars."""
    cells = [c for c in _cells(results) if c["task"] == "tracking"]
    fig, axes = plt.subplots(1, len(cells), figsize=(3.2 * len(cells), 3.2), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        along = [e["final_along"] for e in cell["per_episode"]]
        lateral = [e["final_lateral"] for e in cell["per_episode"]]
        ax.scatter(lateral, along, s=10, alpha=0.6)
        ax.scatter([0], [0], marker="*", s=120, color="orange", label="target")
        rms = cell["metrics"]["rms_final_distance"]["mean"]
        ax.set(title=f"{cell['bars']} bars: RMS {rms:.2f} m", xlabel="lateral [m]", ylabel="along [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, out)


def robustness(results: Sequence[dict[str, Any]], out: Path) -> Path:
    """Paper Fig. 8: tracking approach and turning yaw rate per perturbation level, one colour per policy."""
    families = sorted({c["perturbation"] for res in results for c in _cells(res)})
    fig, axes = plt.subplots(2, len(families), figsize=(3.2 * len(families), 6), squeeze=False)
    rows = ((("tracking",), "approach"), (("turn-ccw", "turn-cw"), "yaw_rate_deg_s"))
    for k, res in enumerate(results):
        for col, family in enumerate(families):
            cells = [c for c in _cells(res) if c["perturbation"] == family]
            levels = sorted({json.dumps(c["level"]) for c in cells}, key=lambda s: json.loads(s))
            x = np.arange(len(levels)) + 0.1 * k
            for row, (tasks, metric) in enumerate(rows):
                for style, task in zip(("o-", "s--"), tasks, strict=False):
                    by_level = {json.dumps(c["level"]): c["metrics"][metric] for c in cells if c["task"] == task}
                    means = [by_level[lv]["mean"] for lv in levels]
                    low = [by_level[lv]["mean"] - by_level[lv]["ci_low"] for lv in levels]
                    high = [by_level[lv]["ci_high"] - by_level[lv]["mean"] for lv in levels]
                    label = f"{_label(res)} {task}"
                    axes[row, col].errorbar(
                        x, means, yerr=[low, high], fmt=style, color=f"C{k}", capsize=3, label=label
                    )
                axes[row, col].set_xticks(x - 0.1 * k, [str(json.loads(lv)) for lv in levels], rotation=45, fontsize=7)
                axes[row, col].set(ylabel=metric if col == 0 else None)
            axes[0, col].set_title(family)
    for row in range(2):
        axes[row, 0].legend(fontsize=7)
    return _save(fig, out)


def trajectories(results: dict[str, Any], out: Path) -> Path:
    """Paper Fig. 6: CoM paths of the composed infinity, spiral and flower runs over their waypoints."""
    cells = _cells(results)
    fig, axes = plt.subplots(1, len(cells), figsize=(3.4 * len(cells), 3.4), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        for k, ep in enumerate(cell["per_episode"]):
            path = np.asarray(ep["path"])
            ax.plot(path[:, 0], path[:, 1], color="#d62020", alpha=0.7, label="CoM" if k == 0 else None)
        waypoints = np.vstack([[0.0, 0.0], cell["per_episode"][0]["waypoints"]])  # from the start
        ax.plot(waypoints[:, 0], waypoints[:, 1], "o--", color="orange", label="waypoints")
        reached = cell["metrics"]["waypoints_reached"]["mean"]
        ax.set(title=f"{cell['task']}: {100 * reached:.0f} % reached", xlabel="x [m]", ylabel="y [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, out)
