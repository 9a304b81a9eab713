"""Tasks: reset of the goal, the task vector in the observation, and the rewards.

v0 rewards, as the paper prints them (Sec. IV-C, lambda_1 = lambda_2 = lambda_turn = 50, lambda_c = 0.01):

* tracking: d_tr = unit(p_target - p0), d_a = d_tr . (p - p0), d_b = |d_tr x (p - p0)|,
  P = lambda_1 d_a exp(-d_b^2 / (2 sigma^2)) - lambda_2 |p - p_target|, r = P(p_t+1) - P(p_t) - c;
* turning (d = +1 CCW, -1 CW): P = -lambda_turn |p - p0|^2, r = d (psi_t+1 - psi_t) + P(p_t+1) - P(p_t) - c;
* control cost c = lambda_c sum_i (a_i - l0_i)^2, a_i the commanded length, l0_i the nominal one.

v1 rewards (the default), as the authors' released code computes them (``docs/versions.md``):
:mod:`tensegrity_bench.envs.tasks_v1`.

A task is registered with :func:`register_task` (name and version) so user packages can add their own.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from tensegrity_bench.registry import Registry, ensure_plugins

LAMBDA_1 = 50.0  # tracking progress weight (paper Sec. IV-C)
LAMBDA_2 = 50.0  # tracking distance weight (paper Sec. IV-C)
LAMBDA_TURN = 50.0  # turning drift weight (paper Sec. IV-C)
LAMBDA_C = 0.01  # control cost weight, 1/m^2 (paper Sec. IV-C)
SIGMA_TR = 0.15  # m, lateral tolerance of the tracking potential (authors' code)
MAX_OFFSET = math.radians(30.0)  # waypoint offset bound |delta psi| (authors' code)
TARGET_DISTANCE = 2.0  # m, waypoint distance from the start (our choice: about 10 s of rolling)
TRACK_UNIT_BEYOND = 1.0  # m, tracking vector is a unit direction beyond this distance (authors' code)
TASK_DIM = 2  # length of every task vector


class Task:
    """Goal sampling, task vector and reward of one locomotion primitive.

    The env sets ``dt`` (s per control step) before the first reset. Hooks past ``reward_task``
    have v0 defaults that a v1 task overrides: the control cost, an alive bonus and a task
    termination (success, standing still).
    """

    name: str = ""
    dt: float = 0.02

    def reset(self, rng: np.random.Generator, start_xy: np.ndarray, yaw: float, options: dict[str, Any]) -> None:
        """Draw this episode's goal from ``rng`` (``options`` may pin it)."""
        self.start_xy = start_xy.copy()

    def task_vector(self, com_xy: np.ndarray) -> np.ndarray:
        """The task part of the observation (length TASK_DIM)."""
        raise NotImplementedError

    def reward_task(self, com_before: np.ndarray, com_after: np.ndarray, yaw_before: float, yaw_after: float) -> float:
        """Task reward of one control step, before the control cost."""
        raise NotImplementedError

    def control_cost(self, command: np.ndarray, active_length: np.ndarray, nominal: np.ndarray) -> float:
        """Cost of the step's commands (m); v0: lambda_c * sum (a_i - l0_i)^2 against the nominal lengths."""
        return control_cost(command, nominal)

    def reward_alive(self) -> float:
        """Bonus per step for still being in the episode (v0: none)."""
        return 0.0

    def termination(self, com_xy: np.ndarray, qvel: np.ndarray) -> str | None:
        """Why the task ends the episode here (``"success"``, ``"stopped"``), or None (v0: never)."""
        return None

    def info(self) -> dict[str, Any]:
        """Task quantities to report in ``info``."""
        return {}


TaskFactory = Callable[..., Task]
TASKS: Registry[TaskFactory] = Registry("task")  # name -> factory of the task's latest version
TASK_VERSIONS: dict[tuple[str, int], TaskFactory] = {}  # (name, version) -> factory


def register_task(name: str, version: int = 0, **tags: Any) -> Callable[[TaskFactory], TaskFactory]:
    """Decorator: register a Task factory under ``name`` and ``version`` (e.g. ``"tracking"``, 1).

    The factory takes the task's keyword arguments (``gym.make(id, alive=False)`` passes them on).
    ``TASKS`` keeps the highest version of each name. ``tags`` describe the task for the code that
    scores it, once: ``score=(metric, sign)`` (the board's per-cell score; higher is better after
    the sign) and ``turn_sign=+1/-1`` for in-place turns (the task vector and the planner use it).
    """

    def wrap(factory: TaskFactory) -> TaskFactory:
        if (name, version) in TASK_VERSIONS:
            raise ValueError(f"task {name!r} version {version} is already registered")
        TASK_VERSIONS[(name, version)] = factory
        if max(v for n, v in TASK_VERSIONS if n == name) == version:
            TASKS[name] = factory
        TASKS.tag(name, **tags)
        return factory

    return wrap


def task_tag(name: str, tag: str, default: Any = None) -> Any:
    """A registered task's tag (see :func:`register_task`), or ``default`` (also for unknown names)."""
    return TASKS.tags(name).get(tag, default) if name in TASKS else default


def task_versions(name: str) -> list[int]:
    """Registered versions of task ``name``, oldest first."""
    ensure_plugins()
    return sorted(v for n, v in TASK_VERSIONS if n == name)


def make_task(name: str, version: int | None = None, **kwargs: Any) -> Task:
    """A fresh Task by registered name and version (None: the latest), with its keyword arguments.

    Raises:
        ValueError: no such task or version, or a keyword the task does not take.
    """
    TASKS.get_or_raise(name)
    versions = task_versions(name)
    version = versions[-1] if version is None else version
    if version not in versions:
        raise ValueError(f"task {name!r} has no version {version}; known: {', '.join(map(str, versions))}")
    factory = TASK_VERSIONS[(name, version)]
    try:
        return factory(**kwargs)
    except TypeError as err:
        raise ValueError(f"task {name!r} v{version} does not take keywords {sorted(kwargs)}: {err}") from None


def control_cost(lengths: np.ndarray, nominal: np.ndarray) -> float:
    """lambda_c * sum_i (a_i - l0_i)^2 with lengths in m."""
    diff = lengths - nominal
    return LAMBDA_C * float(np.dot(diff, diff))


@register_task("tracking", score=("approach", 1.0))
class Tracking(Task):
    """Roll to a waypoint at offset |delta psi| <= 30 deg from the initial heading, 2 m away."""

    name = "tracking"

    def reset(self, rng: np.random.Generator, start_xy: np.ndarray, yaw: float, options: dict[str, Any]) -> None:
        super().reset(rng, start_xy, yaw, options)
        offset = float(options.get("offset", rng.uniform(-MAX_OFFSET, MAX_OFFSET)))
        distance = float(options.get("distance", TARGET_DISTANCE))
        self.offset = offset
        self.set_goal(start_xy, start_xy + distance * np.array([math.cos(yaw + offset), math.sin(yaw + offset)]))

    def set_goal(self, start_xy: np.ndarray, target_xy: np.ndarray) -> None:
        """Track from ``start_xy`` to ``target_xy`` (the planner of the trajectory suite moves it)."""
        self.start_xy = np.array(start_xy, dtype=float)
        self.target_xy = np.array(target_xy, dtype=float)
        gap = float(np.linalg.norm(self.target_xy - self.start_xy))
        if gap > 1e-9:
            self.direction = (self.target_xy - self.start_xy) / gap
        elif not hasattr(self, "direction"):  # on the target already: keep the last direction, else +x
            self.direction = np.array([1.0, 0.0])
        self._start = (float(self.start_xy[0]), float(self.start_xy[1]))
        self._target = (float(self.target_xy[0]), float(self.target_xy[1]))
        self._dir = (float(self.direction[0]), float(self.direction[1]))

    def potential(self, p: np.ndarray) -> float:
        """P_tr(p) of the paper (scalar arithmetic: it runs twice per step)."""
        px, py = float(p[0]), float(p[1])
        rx, ry = px - self._start[0], py - self._start[1]
        ux, uy = self._dir
        along = ux * rx + uy * ry
        lateral = abs(ux * ry - uy * rx)
        to_target = math.hypot(px - self._target[0], py - self._target[1])
        return LAMBDA_1 * along * math.exp(-(lateral**2) / (2 * SIGMA_TR**2)) - LAMBDA_2 * to_target

    def task_vector(self, com_xy: np.ndarray) -> np.ndarray:
        x, y = com_xy.tolist()  # scalar arithmetic: it runs every step
        dx, dy = self._target[0] - x, self._target[1] - y
        dist = math.hypot(dx, dy)
        scale = 1.0 / dist if dist > TRACK_UNIT_BEYOND else 1.0
        return np.array((dx * scale, dy * scale))

    def reward_task(self, com_before: np.ndarray, com_after: np.ndarray, yaw_before: float, yaw_after: float) -> float:
        return self.potential(com_after) - self.potential(com_before)

    def info(self) -> dict[str, Any]:
        return {"target_xy": self.target_xy.copy(), "target_offset": self.offset}


class Turning(Task):
    """Turn in place: yaw change in the chosen direction, penalised for leaving the start."""

    direction: float = 1.0

    def potential(self, p: np.ndarray) -> float:
        """P_turn(p) of the paper."""
        dx, dy = float(p[0] - self.start_xy[0]), float(p[1] - self.start_xy[1])
        return -LAMBDA_TURN * (dx * dx + dy * dy)

    def task_vector(self, com_xy: np.ndarray) -> np.ndarray:
        return self._vector

    def reset(self, rng: np.random.Generator, start_xy: np.ndarray, yaw: float, options: dict[str, Any]) -> None:
        super().reset(rng, start_xy, yaw, options)
        self._vector = np.array([self.direction, 0.0])

    def reward_task(self, com_before: np.ndarray, com_after: np.ndarray, yaw_before: float, yaw_after: float) -> float:
        return self.direction * (yaw_after - yaw_before) + self.potential(com_after) - self.potential(com_before)


@register_task("turn-ccw", score=("yaw_rate_deg_s", 1.0), turn_sign=1.0)
class TurnCCW(Turning):
    """Counter-clockwise in-place turning (d = +1)."""

    name = "turn-ccw"
    direction = 1.0


@register_task("turn-cw", score=("yaw_rate_deg_s", 1.0), turn_sign=-1.0)
class TurnCW(Turning):
    """Clockwise in-place turning (d = -1)."""

    name = "turn-cw"
    direction = -1.0
