"""Evaluation suites: frozen, versioned tuples of cells that every policy is scored on the same way.

A cell is (task, bars, perturbation, level) plus how it is run (episodes, episode steps, the
tracking waypoint offset). Suites are registered with ``@register_suite`` so a user package can add
its own; the four here follow the paper's Sec. V. Bump a suite's version whenever its cells change:
leaderboards only compare results of the same suite version.

``--quick`` (:func:`quick`) keeps every cell but runs 2 episodes of 100 steps each: a smoke test of
the whole protocol, not a score.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from tensegrity_bench.envs.tensegrity_env import EPISODE_STEPS
from tensegrity_bench.perturbations import PERTURBATIONS

TASKS = ("tracking", "turn-ccw", "turn-cw")
TRACKING_OFFSETS_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)  # waypoint offsets of the nominal suite (paper Fig. 5a)
QUICK_EPISODES = 2
QUICK_STEPS = 100


@dataclass(frozen=True)
class Cell:
    """One scored condition."""

    task: str
    bars: int
    perturbation: str = "none"
    level: Any = None
    episodes: int = 10
    steps: int = EPISODE_STEPS
    offset_deg: float | None = None  # tracking waypoint offset; None draws it per episode
    trajectory: str | None = None  # trajectory suite: the waypoint sequence name

    @property
    def key(self) -> str:
        """A readable unique id within a suite."""
        parts = [self.trajectory or self.task, f"{self.bars}bar", self.perturbation]
        if self.level is not None:
            parts.append(str(self.level))
        if self.offset_deg is not None:
            parts.append(f"offset{self.offset_deg:+g}")
        return "/".join(parts)

    def perturbations(self) -> list[tuple[str, Any]]:
        """The env's perturbation list for this cell."""
        return [] if self.perturbation == "none" else [(self.perturbation, self.level)]

    def reset_options(self) -> dict[str, Any]:
        """Options for ``env.reset`` that pin this cell's goal."""
        return {} if self.offset_deg is None else {"offset": math.radians(self.offset_deg)}


@dataclass(frozen=True)
class Suite:
    """A named, versioned, frozen tuple of cells."""

    name: str
    version: int
    cells: tuple[Cell, ...]
    description: str

    def tasks(self) -> set[str]:
        """Primitive tasks whose policies this suite needs."""
        return {c.task for c in self.cells} | (
            {"tracking", "turn-ccw", "turn-cw"} if self.name == "trajectory" else set()
        )


SUITES: dict[str, Callable[[], Suite]] = {}


def register_suite(name: str) -> Callable[[Callable[[], Suite]], Callable[[], Suite]]:
    """Decorator: register a function returning a Suite under ``name``."""

    def wrap(fn: Callable[[], Suite]) -> Callable[[], Suite]:
        if name in SUITES:
            raise ValueError(f"suite {name!r} is already registered")
        SUITES[name] = fn
        return fn

    return wrap


def get_suite(name: str) -> Suite:
    """A registered suite by name."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; known: {', '.join(sorted(SUITES))}")
    return SUITES[name]()


def quick(suite: Suite) -> Suite:
    """The documented smaller version: every cell, 2 episodes of 100 steps."""
    cells = tuple(
        replace(c, episodes=min(c.episodes, QUICK_EPISODES), steps=min(c.steps, QUICK_STEPS)) for c in suite.cells
    )
    return replace(suite, cells=cells)


@register_suite("nominal")
def nominal() -> Suite:
    """3-bar, no perturbation: tracking at five waypoint offsets, both turning directions."""
    cells = tuple(Cell("tracking", 3, offset_deg=o, episodes=20) for o in TRACKING_OFFSETS_DEG)
    cells += (Cell("turn-ccw", 3, episodes=20), Cell("turn-cw", 3, episodes=20))
    return Suite("nominal", 1, cells, "paper Fig. 5: tracking dispersion per waypoint offset, yaw rates")


@register_suite("robustness")
def robustness() -> Suite:
    """3-bar, every perturbation family x every level x the three tasks (paper Fig. 8)."""
    cells = tuple(
        Cell(task, 3, name, level, episodes=10)
        for name in ("stiffness", "obs_noise", "slope", "dynamic_stiffness", "actuation_bias")
        for level in PERTURBATIONS[name].levels
        for task in TASKS
    )
    return Suite("robustness", 1, cells, "paper Fig. 8: the five perturbation families at their levels")


@register_suite("cross-morphology")
def cross_morphology() -> Suite:
    """The same tracking policy on 3, 4 and 5 bars, 100 trials each from random poses (paper Fig. 7)."""
    cells = tuple(Cell("tracking", bars, episodes=100) for bars in (3, 4, 5))
    return Suite("cross-morphology", 1, cells, "paper Fig. 7: zero-shot transfer of a 3-bar graph policy")


@register_suite("trajectory")
def trajectory() -> Suite:
    """Infinity, spiral and six-petal flower waypoint sequences, composed from the three primitives."""
    from tensegrity_bench.evaluation.trajectory import TRAJECTORIES, TRAJECTORY_STEPS

    cells = tuple(Cell("tracking", 3, episodes=3, steps=TRAJECTORY_STEPS, trajectory=name) for name in TRAJECTORIES)
    return Suite("trajectory", 1, cells, "paper Fig. 6: a planner switching primitives along waypoints")


@register_suite("hardware")
def hardware() -> Suite:
    """Physical-robot trials (``tbench hw eval``): one trial per primitive on the 3-bar robot.

    A hardware results file holds the one cell of its task; the board accepts any of these cells.
    """
    cells = tuple(Cell(task, 3, episodes=1) for task in TASKS)
    return Suite("hardware", 1, cells, "paper Sec. V-F: sim-to-real trials of the three primitives")
