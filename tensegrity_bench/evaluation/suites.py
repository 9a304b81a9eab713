"""Evaluation suites: frozen, versioned tuples of cells that every policy is scored on the same way.

A cell is (task, task version, bars, perturbation, level) plus how it is run (episodes, episode
steps, the tracking waypoint offset). Suites are registered with ``@register_suite`` so a user
package can add its own; the five here follow the paper's Sec. V on the v1 tasks (suite version 2),
and the same five on the v0 tasks stay registered as ``<name>-v0`` (suite version 1) so v0 results
reproduce. Bump a suite's version whenever its cells change: leaderboards only compare results of
the same suite version, and no suite mixes task versions.

``--quick`` (:func:`quick`) keeps every cell but runs 2 episodes of 100 steps each: a smoke test of
the whole protocol, not a score.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from tensegrity_bench.envs.perturbations import PERTURBATIONS
from tensegrity_bench.envs.versions import EPISODE_STEPS
from tensegrity_bench.registry import Registry

if TYPE_CHECKING:
    from tensegrity_bench.evaluation.results import Results

PRIMITIVES = ("tracking", "turn-ccw", "turn-cw")  # the paper's primitives: every fixed suite is built of them
TASKS = PRIMITIVES  # its old name
TRACKING_OFFSETS_DEG = (-30.0, -15.0, 0.0, 15.0, 30.0)  # waypoint offsets of the nominal suite (paper Fig. 5a)
QUICK_EPISODES = 2
QUICK_STEPS = 100
V1_TRACKING_STEPS = 1000  # 20 s: Tracking-v1's time limit (authors' code)
V1_TURNING_STEPS = 500  # 10 s: the fixed window v1 turning is scored over (the authors' evaluation episodes)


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
    version: int | None = None  # the task version (env tbench/<Task>-v<version>); None: the task's latest
    morphology: str | None = None  # an MJCF file (``tbench eval --morphology``) instead of the family's N bars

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
        composed = any(c.trajectory for c in self.cells)
        return {c.task for c in self.cells} | (set(TASKS) if composed else set())


SUITES: Registry[Callable[[], Suite]] = Registry("suite")


def register_suite(name: str) -> Callable[[Callable[[], Suite]], Callable[[], Suite]]:
    """Decorator: register a function returning a Suite under ``name``."""

    def wrap(fn: Callable[[], Suite]) -> Callable[[], Suite]:
        return SUITES.add(name, fn)

    return wrap


def get_suite(name: str) -> Suite:
    """A registered suite by name."""
    return SUITES.get_or_raise(name)()


def quick(suite: Suite) -> Suite:
    """The documented smaller version: every cell, 2 episodes of 100 steps."""
    cells = tuple(
        replace(c, episodes=min(c.episodes, QUICK_EPISODES), steps=min(c.steps, QUICK_STEPS)) for c in suite.cells
    )
    return replace(suite, cells=cells)


def _steps(task: str, version: int) -> int:
    if version == 0:
        return EPISODE_STEPS
    return V1_TRACKING_STEPS if task == "tracking" else V1_TURNING_STEPS


def _nominal(version: int) -> tuple[Cell, ...]:
    cells = tuple(
        Cell("tracking", 3, offset_deg=o, episodes=20, steps=_steps("tracking", version), version=version)
        for o in TRACKING_OFFSETS_DEG
    )
    return cells + tuple(Cell(t, 3, episodes=20, steps=_steps(t, version), version=version) for t in TASKS[1:])


def _robustness(version: int) -> tuple[Cell, ...]:
    return tuple(
        Cell(task, 3, name, level, episodes=10, steps=_steps(task, version), version=version)
        for name in ("stiffness", "obs_noise", "slope", "dynamic_stiffness", "actuation_bias")
        for level in PERTURBATIONS[name].levels
        for task in TASKS
    )


def _cross_morphology(version: int) -> tuple[Cell, ...]:
    steps = _steps("tracking", version)
    return tuple(Cell("tracking", bars, episodes=100, steps=steps, version=version) for bars in (3, 4, 5))


def _trajectory(version: int) -> tuple[Cell, ...]:
    from tensegrity_bench.evaluation.trajectory import TRAJECTORIES, TRAJECTORY_STEPS

    return tuple(
        Cell("tracking", 3, episodes=3, steps=TRAJECTORY_STEPS, trajectory=name, version=version)
        for name in TRAJECTORIES
    )


def _hardware(version: int) -> tuple[Cell, ...]:
    return tuple(Cell(task, 3, episodes=1, steps=_steps(task, version), version=version) for task in TASKS)


_BUILDERS = {
    "nominal": (_nominal, "paper Fig. 5: tracking dispersion per waypoint offset, yaw rates"),
    "robustness": (_robustness, "paper Fig. 8: the five perturbation families at their levels"),
    "cross-morphology": (_cross_morphology, "paper Fig. 7: zero-shot transfer of a 3-bar graph policy"),
    "trajectory": (_trajectory, "paper Fig. 6: a planner switching primitives along waypoints"),
    "hardware": (_hardware, "paper Sec. V-F: sim-to-real trials of the three primitives"),
}


def _register_both(name: str) -> None:
    """``name`` on the v1 tasks (suite version 2) and ``name-v0`` on the v0 tasks (suite version 1)."""
    build, description = _BUILDERS[name]
    register_suite(name)(lambda: Suite(name, 2, build(1), description))
    register_suite(f"{name}-v0")(lambda: Suite(f"{name}-v0", 1, build(0), f"{description} (v0 tasks)"))


for _name in _BUILDERS:
    _register_both(_name)


def suite_of(results: Results) -> str:
    """The suite a results file belongs to: files made before v1 name ``nominal`` at suite version 1,
    which is ``nominal-v0`` now (the v0 tasks); every other file names its suite."""
    name, version = results.suite, results.suite_version
    if version == 1 and not name.endswith("-v0") and f"{name}-v0" in SUITES:
        return f"{name}-v0"
    return name
