"""One evaluation episode stepped by the runner, and the hooks a caller plugs into it.

An :class:`Episode` holds one seeded env of a suite cell: it resets it (trajectory cells: aims
the primitive at the next waypoint), takes one action per control step from the lockstep runner
(:mod:`tensegrity_bench.evaluation.runner`), keeps the CoM path, flags failures and non-finite
actions, and summarises the episode's metrics at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tensegrity_bench.envs.tasks import TASK_DIM, task_tag
from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation import metrics, trajectory
from tensegrity_bench.evaluation.suites import Cell

PATH_STRIDE = 10  # control steps between the CoM samples a trajectory episode keeps (0.2 s)


def episode_seed(base: int, cell_index: int, episode: int) -> int:
    """The seed of one episode: independent of worker count and of the other cells."""
    return int(np.random.SeedSequence([base, cell_index, episode]).generate_state(1)[0])


@dataclass(frozen=True)
class Hooks:
    """What a caller may plug into the episodes it evaluates (in this process only: ``workers=0``).

    on_step(episode, primitive): after every control step, ``primitive`` the task whose policy chose
    the action (trajectory cells switch between them); the episode's ``path``, ``yaw``, ``steps``
    and ``env`` are current. planner(com_xy, yaw, waypoint, turning) -> primitive: replaces
    :func:`tensegrity_bench.evaluation.trajectory.plan` for trajectory cells.
    """

    on_step: Callable[[Episode, str], None] | None = None
    planner: Callable[[np.ndarray, float, np.ndarray, str | None], str] | None = None


NO_HOOKS = Hooks()


@dataclass
class Episode:
    """One episode's env and the record its metrics are computed from."""

    cell: Cell
    seed: int
    obs_mode: str
    env: TensegrityEnv = field(init=False)
    obs: Any = None
    done: bool = False
    steps: int = 0
    ret: float = 0.0
    flags: list[str] = field(default_factory=list)
    path: list[np.ndarray] = field(default_factory=list)
    primitive: str = "tracking"
    waypoints: np.ndarray | None = None
    next_waypoint: int = 0
    stopped: str | None = None  # the task's own termination, if it ended the episode
    hooks: Hooks = NO_HOOKS

    def __post_init__(self) -> None:
        self.env = TensegrityEnv(
            task=self.cell.task,
            bars=self.cell.bars,
            obs_mode=self.obs_mode,
            perturbations=self.cell.perturbations(),
            version=self.cell.version,
            morphology=self.cell.morphology,
        )

    def reset(self) -> Any:
        obs, info = self.env.reset(seed=self.seed, options=self.cell.reset_options())
        self.start, self.yaw0, self.yaw = info["com_xy"], info["yaw"], info["yaw"]
        self.target = info.get("target_xy")
        self.path = [info["com_xy"]]
        self.primitive = self.cell.task
        if self.cell.trajectory is not None:
            self.waypoints = trajectory.to_world(trajectory.TRAJECTORIES[self.cell.trajectory], self.start, self.yaw0)
            self._aim()
        self.obs = self._as_primitive(obs)
        return self.obs

    def _aim(self) -> None:
        """Trajectory mode: point the tracking goal at the next waypoint and choose the primitive."""
        assert self.waypoints is not None
        waypoint = self.waypoints[self.next_waypoint]
        self.env.task.set_goal(self.path[-1], waypoint)  # type: ignore[attr-defined]  # a Tracking task
        turning = self.primitive if task_tag(self.primitive, "turn_sign") else None
        planner = self.hooks.planner or trajectory.plan
        self.primitive = planner(self.path[-1], self.yaw, waypoint, turning)

    def _as_primitive(self, obs: Any) -> Any:
        """Give the observation the task vector of the primitive about to act (trajectory mode)."""
        if self.cell.trajectory is None:
            return obs
        sign = task_tag(self.primitive, "turn_sign")
        if sign is None:
            return obs
        vector = np.array([sign, 0.0], dtype=np.float32)
        if isinstance(obs, dict):
            obs["nodes"][:, -TASK_DIM:] = vector
        else:
            obs[-TASK_DIM:] = vector
        return obs

    def step(self, action: np.ndarray) -> None:
        if not np.all(np.isfinite(action)):
            self.flags.append(f"non-finite action at step {self.steps}")
            self.done = True
            return
        acted = self.primitive
        obs, reward, terminated, _, info = self.env.step(action)
        self.steps += 1
        self.ret += float(reward)
        self.path.append(info["com_xy"])
        self.yaw = info["yaw"]
        if terminated and "termination" in info and self.waypoints is not None:
            terminated = False  # composing primitives: the planner, not the tracking task, ends the episode
        if terminated:  # a failure is flagged; a task's own stop (v1: success, standing still) is not
            if "termination" in info:
                self.stopped = info["termination"]
            else:
                self.flags.append(f"{info.get('failure', 'terminated')} at step {self.steps}")
            self.done = True
        elif self.waypoints is not None:
            if np.linalg.norm(self.path[-1] - self.waypoints[self.next_waypoint]) < trajectory.REACH_RADIUS:
                self.next_waypoint += 1
            if self.next_waypoint == len(self.waypoints):
                self.done = True
            else:
                self._aim()
        if self.steps >= self.cell.steps:
            self.done = True
        self.obs = self._as_primitive(obs)
        if self.hooks.on_step is not None:
            self.hooks.on_step(self, acted)

    def summary(self) -> dict[str, Any]:
        path = np.asarray(self.path)
        # A task's own stop ends the motion, not the scoring window: rates are over the cell's steps.
        seconds = max(self.cell.steps if self.stopped else self.steps, 1) * self.env.robot.control_dt
        values: dict[str, float] = {"return": self.ret}
        if self.waypoints is not None:
            reference = np.vstack([self.start, self.waypoints])
            values["waypoints_reached"] = self.next_waypoint / len(self.waypoints)
            values["path_deviation"] = trajectory.path_deviation(path, reference)
            values["duration_s"] = seconds
        else:
            values.update(
                metrics.primitive_metrics(self.env.task, path, self.start, self.target, self.yaw0, self.yaw, seconds)
            )
        out = {"seed": self.seed, "steps": self.steps, "flags": self.flags, "metrics": values}
        if self.waypoints is not None:  # the trajectory figure draws these, in the start frame
            c, s = np.cos(-self.yaw0), np.sin(-self.yaw0)
            frame = np.array([[c, s], [-s, c]])
            out["path"] = np.round((path[::PATH_STRIDE] - self.start) @ frame, 3).tolist()
            out["waypoints"] = trajectory.TRAJECTORIES[str(self.cell.trajectory)].tolist()
        return out
