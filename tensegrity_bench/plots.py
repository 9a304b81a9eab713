"""Figures of the paper from run directories and results files (matplotlib, Agg, deterministic PNG)."""

from __future__ import annotations

import functools
import itertools
import json
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from tensegrity_bench.envs.tasks import task_tag
from tensegrity_bench.evaluation.results import CellResult, Results, Summary
from tensegrity_bench.evaluation.suites import PRIMITIVES

SMOOTH = 10  # episodes in the moving average of a learning curve
LINE_STYLES = ("-", "--", ":", "-.")  # an algo's lines of other budgets or task keywords, in one figure
# One colour per reference algo in every figure; any other label takes C6, C7, ... in order of appearance.
REFERENCE_COLORS = {"g-sac-2": "C0", "m-sac": "C1", "td3": "C2", "ppo": "C3", "g-sac-1": "C4", "g-sac-3": "C5"}


def palette(labels: Iterable[str]) -> dict[str, str]:
    """Legend label -> matplotlib colour: a reference algo's own (:data:`REFERENCE_COLORS`), else the next spare."""
    spare = (f"C{k}" for k in itertools.count(len(REFERENCE_COLORS)))
    return {label: REFERENCE_COLORS.get(label) or next(spare) for label in dict.fromkeys(labels)}


def _family_key(cell: CellResult, tasks: tuple[str, ...]) -> tuple[str, str, str] | None:
    """(family, level, task) of a robustness cell of one of ``tasks``."""
    return (cell.perturbation, json.dumps(cell.level), cell.task) if cell.task in tasks else None


def _save(fig: Any, out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, metadata={"Software": None})
    return out


def _curve(run: Path, smooth: int = SMOOTH) -> tuple[dict[str, Any], np.ndarray, np.ndarray, np.ndarray]:
    """A run's config and its (steps, wall-clock, return) curve, the return a trailing ``smooth``-episode mean."""
    import pandas as pd

    config = json.loads((run / "config.json").read_text())
    episodes = pd.read_csv(run / "curve.csv").dropna(subset=["episodic_return"])  # eval rows have no return
    r, s, w = (episodes[c].to_numpy() for c in ("episodic_return", "step", "wall_time_s"))
    if len(r) >= smooth:  # trailing moving average, plotted at the episode that completes it
        r, s, w = np.convolve(r, np.ones(smooth) / smooth, mode="valid"), s[smooth - 1 :], w[smooth - 1 :]
    return config, s, w, r


def run_algo(config: dict[str, Any]) -> str:
    """A run's algorithm as the policy files name it (g-sac-N, m-sac, td3, ppo)."""
    return f"g-sac-{config['layers']}" if config["algo"] == "g-sac" else str(config["algo"])


def _run_kind(config: dict[str, Any]) -> tuple[int, str, int, bool, str]:
    """What makes runs of one algo and task comparable: task version, task keywords, budget, compiled
    update, the products' library (``--matmul``; config.json files before it lack it: blas)."""
    kwargs = json.dumps(config.get("task_kwargs") or {}, sort_keys=True)
    compiled = bool(config.get("compile", False))
    return int(config.get("version", 0)), kwargs, int(config["steps"]), compiled, str(config.get("matmul", "blas"))


def line_looks(lines: Sequence[tuple[str, str, str]]) -> dict[tuple[str, str], dict[str, str]]:
    """(task, label, algo) of each line of a figure, in drawing order -> its matplotlib colour and line style.

    The colour is the algo's (:func:`palette`); an algo's lines on one task take :data:`LINE_STYLES`
    in turn, so a 1.5M run and the same algo's 300k seeds read as one algo at two budgets.
    """
    colors = palette(algo for _, _, algo in lines)
    looks: dict[tuple[str, str], dict[str, str]] = {}
    taken: dict[tuple[str, str], int] = {}
    for task, label, algo in lines:
        k = taken.get((task, algo), 0)
        taken[(task, algo)] = k + 1
        looks[(task, label)] = {"color": colors[algo], "linestyle": LINE_STYLES[k % len(LINE_STYLES)]}
    return looks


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


def learning_curves(runs: Sequence[Path], out: Path, smooth: int = SMOOTH) -> Path:
    """Paper Fig. 4: episodic return against env steps and against wall-clock.

    Each run's return is a trailing mean over ``smooth`` episodes (a run with fewer: its raw returns);
    a longer window keeps runs of thousands of episodes readable beside each other.

    Runs are seeds of one line when they share algo, task, task version, task keywords and budget;
    a line is their mean with the min-max band over seeds (a single run: its own line). Lines of one
    algo that differ in budget or keywords say so in their label and share the algo's colour, told
    apart by line style (solid, dashed, dotted, ... in the order the runs come); two runs of one seed
    in a line are refused.
    """
    groups: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    seeds: dict[tuple[str, str], dict[int, Path]] = {}
    algos: dict[str, str] = {}  # line label -> its algo
    if smooth < 1:
        raise ValueError(f"smooth must be at least 1 episode, got {smooth}")
    configs = {run: _curve(run, smooth) for run in runs}
    kinds: dict[tuple[str, str], set[tuple[Any, ...]]] = {}
    for config, *_ in configs.values():
        kinds.setdefault((config["task"], run_algo(config)), set()).add(_run_kind(config))
    for run, (config, steps, wall, ret) in configs.items():
        if len(steps) == 0:
            raise ValueError(f"{run} has no finished episode yet")
        algo = label = run_algo(config)
        if len(kinds[(config["task"], algo)]) > 1:  # say what tells this line from the algo's others
            version, kwargs, budget, compiled, products = _run_kind(config)
            label += f" v{version} {budget // 1000}k" + "".join(f" {k}={v}" for k, v in json.loads(kwargs).items())
            label += " compiled" * compiled + f" {products}" * (products != "blas")
        earlier = seeds.setdefault((config["task"], label), {}).setdefault(int(config["seed"]), run)
        if earlier != run:
            raise ValueError(f"{earlier} and {run} are both seed {config['seed']} of {label} on {config['task']}")
        groups.setdefault((config["task"], label), []).append((steps, wall, ret))
        algos[label] = algo
    tasks = sorted({task for task, _ in groups})
    fig = Figure(figsize=(9, 3 * len(tasks)))
    axes = fig.subplots(len(tasks), 2, squeeze=False)
    looks = line_looks([(task, label, algos[label]) for task, label in groups])
    for (task, label), curves in groups.items():
        look = looks[(task, label)]
        row = tasks.index(task)
        if len(curves) == 1:
            steps, wall, ret = curves[0]
            axes[row, 0].plot(steps, ret, label=label, alpha=0.8, **look)
            axes[row, 1].plot(wall / 60, ret, label=label, alpha=0.8, **look)
            continue
        band = seed_band(curves)
        name = f"{label} ({len(curves)} seeds)"
        for ax, x in ((axes[row, 0], band["steps"]), (axes[row, 1], band["wall"] / 60)):
            ax.plot(x, band["mean"], label=name, **look)
            ax.fill_between(x, band["low"], band["high"], color=look["color"], alpha=0.2, linewidth=0)
    for row, task in enumerate(tasks):
        axes[row, 0].set(xlabel="env steps", ylabel=f"{task} return ({smooth}-episode mean)")
        axes[row, 1].set(xlabel="wall-clock [min]")
        axes[row, 0].legend(fontsize=8)
    return _save(fig, out)


def _label(results: Results) -> str:
    """A policy's legend label: its algo (the tracking policy's, for multi-primitive results)."""
    return results.policy.algo or str(results.policy.metadata.get("name"))


def seed_summary(
    results: Sequence[Results], metric: str, key: Callable[[CellResult], Any]
) -> dict[str, dict[Any, tuple[float, float, float, int]]]:
    """Per policy label and cell key: (mean, low, high, policies) of ``metric`` over distinct policies.

    Results of one label (the algo) from different policy files are seeds: the mean is over their
    cell means and low/high their min and max, as the learning curves' band. A label with a single
    policy keeps the cell's own 95 % bootstrap interval over episodes. ``key(cell)`` names a cell
    (None skips it); the same policy in two results files counts once.
    """
    samples: dict[str, dict[Any, dict[str, Summary]]] = {}
    for res in results:
        for cell in res.cells:
            k = key(cell)
            if k is not None and metric in cell.metrics:
                by_policy = samples.setdefault(_label(res), {}).setdefault(k, {})
                by_policy[res.played(cell.task).sha256] = cell.metrics[metric]
    summary: dict[str, dict[Any, tuple[float, float, float, int]]] = {}
    for label, cells in samples.items():
        summary[label] = {}
        for k, by_policy in cells.items():
            values = list(by_policy.values())
            if len(values) == 1:
                summary[label][k] = (*values[0].floats(), 1)  # NaN for a null: matplotlib leaves it out
            else:
                means = [v.floats()[0] for v in values]
                summary[label][k] = (float(np.mean(means)), min(means), max(means), len(means))
    return summary


def _legend(label: str, points: Sequence[tuple[float, float, float, int]]) -> str:
    counts = sorted({n for *_, n in points})
    if counts == [1]:
        return label
    seeds = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    return f"{label} ({seeds} seeds)"


def _bars_title(*summaries: dict[str, dict[Any, tuple[float, float, float, int]]]) -> str:
    """The legend title that says what the error bars are."""
    counts = {n for summary in summaries for cells in summary.values() for *_, n in cells.values()}
    if counts == {1}:
        return "bars: 95 % CI over episodes"
    return "bars: min-max over seeds" if 1 not in counts else "bars: seed min-max (1 seed: 95 % CI)"


def _errorbar(ax: Any, x: Any, points: Sequence[tuple[float, float, float, int]], **kwargs: Any) -> None:
    means = np.array([p[0] for p in points])
    low, high = means - [p[1] for p in points], np.array([p[2] for p in points]) - means
    ax.errorbar(x, means, yerr=[low, high], capsize=3, **kwargs)


def tracking_and_turning(results: Sequence[Results], out: Path) -> Path:
    """Paper Fig. 5: tracking dispersion per waypoint offset and yaw rates of both turns, per algo.

    Several results of one algo are its seeds: their mean with the min-max over seeds (see
    :func:`seed_summary`); a single one is drawn with its 95 % interval over episodes.
    """
    fig = Figure(figsize=(9, 3.5))
    a, b = fig.subplots(1, 2)
    dispersion = seed_summary(results, "rms_final_distance", lambda c: c.offset_deg if c.task == "tracking" else None)
    turning = seed_summary(results, "yaw_rate_deg_s", lambda c: c.task if task_tag(c.task, "turn_sign") else None)
    labels = list(dict.fromkeys([*dispersion, *turning]))
    turns = [t for t in PRIMITIVES if task_tag(t, "turn_sign") and any(t in v for v in turning.values())]
    width = 0.8 / max(len(labels), 1)
    colors = palette(labels)
    for k, label in enumerate(labels):
        color = colors[label]
        offsets = sorted(dispersion.get(label, {}))
        if offsets:
            points = [dispersion[label][o] for o in offsets]
            _errorbar(a, np.asarray(offsets) + 1.5 * k, points, fmt="o-", color=color, label=_legend(label, points))
        present = [t for t in turns if t in turning.get(label, {})]
        if present:
            points = [turning[label][t] for t in present]
            x = np.array([turns.index(t) for t in present]) + width * k
            b.bar(x, [p[0] for p in points], width=width, color=color, alpha=0.8, label=_legend(label, points))
            _errorbar(b, x, points, fmt="none", ecolor="k")
    b.set_xticks(np.arange(len(turns)) + width * (len(labels) - 1) / 2, turns)
    b.axhline(0.0, color="k", lw=0.6)
    a.set(xlabel="waypoint offset [deg]", ylabel="RMS final distance to target [m]")
    b.set(ylabel="yaw rate in the asked direction [deg/s]")
    title = _bars_title(dispersion, turning)
    a.legend(fontsize=8, title=title, title_fontsize=8)
    b.legend(fontsize=8, title=title, title_fontsize=8)
    return _save(fig, out)


def cross_morphology(results: Results, out: Path) -> Path:
    """Paper Fig. 7: final positions in the target's frame (target at the origin) for 3, 4, 5 bars."""
    cells = [c for c in results.cells if c.task == "tracking"]
    fig = Figure(figsize=(3.2 * len(cells), 3.2))
    axes = fig.subplots(1, len(cells), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        along = [e["final_along"] for e in cell.per_episode]
        lateral = [e["final_lateral"] for e in cell.per_episode]
        ax.scatter(lateral, along, s=10, alpha=0.6)
        ax.scatter([0], [0], marker="*", s=120, color="orange", label="target")
        rms = cell.metrics["rms_final_distance"].floats()[0]
        ax.set(title=f"{cell.bars} bars: RMS {rms:.2f} m", xlabel="lateral [m]", ylabel="along [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, out)


def robustness(results: Sequence[Results], out: Path) -> Path:
    """Paper Fig. 8: tracking approach and turning yaw rate per perturbation level, one colour per algo.

    Seeds of one algo are drawn as their mean with the min-max over seeds (see :func:`seed_summary`).
    """
    families = sorted({c.perturbation for res in results for c in res.cells})
    fig = Figure(figsize=(3.2 * len(families), 6))
    axes = fig.subplots(2, len(families), squeeze=False)
    rows = ((("tracking",), "approach"), (("turn-ccw", "turn-cw"), "yaw_rate_deg_s"))
    titles = []
    for row, (tasks, metric) in enumerate(rows):
        summary = seed_summary(
            results,
            metric,
            functools.partial(_family_key, tasks=tasks),
        )
        titles.append(_bars_title(summary))
        colors = palette(summary)
        for col, family in enumerate(families):
            ax = axes[row, col]
            levels = sorted({lv for cells in summary.values() for fam, lv, _ in cells if fam == family}, key=json.loads)
            for k, (label, cells) in enumerate(summary.items()):
                x = np.arange(len(levels)) + 0.1 * k
                for style, task in zip(("o-", "s--"), tasks, strict=False):
                    points = [cells[(family, lv, task)] for lv in levels if (family, lv, task) in cells]
                    if points:
                        xs = [x[i] for i, lv in enumerate(levels) if (family, lv, task) in cells]
                        name = f"{_legend(label, points)} {task}"
                        _errorbar(ax, xs, points, fmt=style, color=colors[label], label=name)
            ax.set_xticks(np.arange(len(levels)), [str(json.loads(lv)) for lv in levels], rotation=45, fontsize=7)
            ax.set(ylabel=metric if col == 0 else None)
            axes[0, col].set_title(family)
    for row in range(2):
        axes[row, 0].legend(fontsize=7, title=titles[row], title_fontsize=7)
    return _save(fig, out)


def trajectories(results: Results, out: Path) -> Path:
    """Paper Fig. 6: CoM paths of the composed infinity, spiral and flower runs over their waypoints."""
    cells = results.cells
    fig = Figure(figsize=(3.4 * len(cells), 3.4))
    axes = fig.subplots(1, len(cells), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        for k, ep in enumerate(cell.per_episode):
            path = np.asarray(ep["path"])
            ax.plot(path[:, 0], path[:, 1], color="#d62020", alpha=0.7, label="CoM" if k == 0 else None)
        waypoints = np.vstack([[0.0, 0.0], cell.per_episode[0]["waypoints"]])  # from the start
        ax.plot(waypoints[:, 0], waypoints[:, 1], "o--", color="orange", label="waypoints")
        reached = cell.metrics["waypoints_reached"].floats()[0]
        ax.set(title=f"{cell.task}: {100 * reached:.0f} % reached", xlabel="x [m]", ylabel="y [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(fontsize=8)
    return _save(fig, out)
