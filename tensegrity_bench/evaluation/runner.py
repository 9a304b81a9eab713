"""Run a cell's episodes in lockstep: one batched policy call per primitive per step.

The main process and each worker process own a share of the cell's episodes; every step, the
workers step theirs while the main process steps its own, then the main process stacks all
observations, calls each policy once on its batch and scatters the actions. Every episode draws
only from its own seed. ``workers=0`` runs everything in this process.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tensegrity_bench.envs.tasks import TASK_DIM
from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation import metrics, trajectory
from tensegrity_bench.evaluation.suites import Cell

TURN_SIGN = {"turn-ccw": 1.0, "turn-cw": -1.0}
PATH_STRIDE = 10  # control steps between the CoM samples a trajectory episode keeps (0.2 s)


def episode_seed(base: int, cell_index: int, episode: int) -> int:
    """The seed of one episode: independent of worker count and of the other cells."""
    return int(np.random.SeedSequence([base, cell_index, episode]).generate_state(1)[0])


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

    def __post_init__(self) -> None:
        self.env = TensegrityEnv(
            task=self.cell.task, bars=self.cell.bars, obs_mode=self.obs_mode, perturbations=self.cell.perturbations()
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
        self.env.task.set_goal(self.path[-1], waypoint)
        turning = self.primitive if self.primitive in TURN_SIGN else None
        self.primitive = trajectory.plan(self.path[-1], self.yaw, waypoint, turning)

    def _as_primitive(self, obs: Any) -> Any:
        """Give the observation the task vector of the primitive about to act (trajectory mode)."""
        if self.primitive not in TURN_SIGN or self.cell.trajectory is None:
            return obs
        vector = np.array([TURN_SIGN[self.primitive], 0.0], dtype=np.float32)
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
        obs, reward, terminated, _, info = self.env.step(action)
        self.steps += 1
        self.ret += float(reward)
        self.path.append(info["com_xy"])
        self.yaw = info["yaw"]
        if terminated:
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

    def summary(self) -> dict[str, Any]:
        path = np.asarray(self.path)
        seconds = max(self.steps, 1) * self.env.robot.control_dt
        values: dict[str, float] = {"return": self.ret}
        if self.waypoints is not None:
            reference = np.vstack([self.start, self.waypoints])
            values["waypoints_reached"] = self.next_waypoint / len(self.waypoints)
            values["path_deviation"] = trajectory.path_deviation(path, reference)
            values["duration_s"] = seconds
        elif self.cell.task == "tracking":
            values.update(metrics.tracking_metrics(path, self.start, self.target))
        else:
            values.update(
                metrics.turning_metrics(self.yaw0, self.yaw, self.start, path[-1], seconds, TURN_SIGN[self.cell.task])
            )
        out = {"seed": self.seed, "steps": self.steps, "flags": self.flags, "metrics": values}
        if self.waypoints is not None:  # the trajectory figure draws these, in the start frame
            c, s = np.cos(-self.yaw0), np.sin(-self.yaw0)
            frame = np.array([[c, s], [-s, c]])
            out["path"] = np.round((path[::PATH_STRIDE] - self.start) @ frame, 3).tolist()
            out["waypoints"] = trajectory.TRAJECTORIES[self.cell.trajectory].tolist()
        return out


def _stack(observations: list[Any]) -> Any:
    if isinstance(observations[0], dict):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack(observations)


class _Local:
    """A share of the episodes stepped in this process; also what a worker process runs."""

    def __init__(self) -> None:
        self.episodes: list[Episode] = []
        self._result: Any = None

    def start(self, cell: Cell, seeds: list[int], obs_mode: str) -> list[tuple[Any, str, bool]]:
        self.episodes = [Episode(cell, s, obs_mode) for s in seeds]
        return [(ep.reset(), ep.primitive, False) for ep in self.episodes]

    def step(self, actions: list[np.ndarray | None]) -> list[tuple[Any, str, bool]]:
        for ep, action in zip(self.episodes, actions, strict=True):
            if action is not None and not ep.done:
                ep.step(action)
        return [(ep.obs, ep.primitive, ep.done) for ep in self.episodes]

    def finish(self) -> list[dict[str, Any]]:
        out = [ep.summary() for ep in self.episodes]
        for ep in self.episodes:
            ep.env.close()
        self.episodes = []
        return out

    def submit(self, cmd: str, *args: Any) -> None:
        self._result = getattr(self, cmd)(*args)

    def collect(self) -> Any:
        return self._result


def _serve(conn: Any) -> None:
    """Worker process loop: a _Local driven over a pipe."""
    local = _Local()
    while True:
        cmd, args = conn.recv()
        if cmd == "close":
            conn.close()
            return
        conn.send(getattr(local, cmd)(*args))


class _Remote:
    """A share of the episodes stepped in a worker process."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()

    def submit(self, cmd: str, *args: Any) -> None:
        self.conn.send((cmd, args))

    def collect(self) -> Any:
        return self.conn.recv()

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self.conn.send(("close", ()))
        self.proc.join(timeout=5)


class Runner:
    """Runs cells on this process plus ``workers`` worker processes (0: in this process only).

    The main process steps a share of the episodes itself while the workers step theirs, then
    makes the batched policy calls: with two cores, one worker keeps both busy.
    """

    def __init__(self, workers: int) -> None:
        self.workers = workers
        ctx = mp.get_context("spawn")
        self._parts: list[Any] = [*(_Remote(ctx) for _ in range(workers)), _Local()]

    def close(self) -> None:
        for part in self._parts:
            if isinstance(part, _Remote):
                part.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _all(self, cmd: str, per_part: list[tuple[Any, ...]]) -> list[Any]:
        for part, args in zip(self._parts, per_part, strict=True):  # remotes first: they run meanwhile
            part.submit(cmd, *args)
        return [part.collect() for part in self._parts]

    def run(
        self,
        cell: Cell,
        seeds: list[int],
        obs_mode: str,
        act: Callable[[str, Any], np.ndarray],
        on_step: Callable[[int], None] | None = None,
    ) -> list[dict[str, Any]]:
        """Run one episode per seed; ``act(primitive, batch_obs)`` returns the batch's actions."""
        n = len(self._parts)
        states = self._all("start", [(cell, seeds[k::n], obs_mode) for k in range(n)])
        for _ in range(cell.steps):
            live = [(w, i, s) for w, ws in enumerate(states) for i, s in enumerate(ws) if not s[2]]
            if not live:
                break
            actions: list[list[np.ndarray | None]] = [[None] * len(ws) for ws in states]
            for primitive in sorted({s[1] for _, _, s in live}):
                group = [(w, i, s) for w, i, s in live if s[1] == primitive]
                batch = act(primitive, _stack([s[0] for _, _, s in group]))
                for (w, i, _), a in zip(group, batch, strict=True):
                    actions[w][i] = a
            states = self._all("step", [(a,) for a in actions])
            if on_step is not None:
                on_step(len(live))
        by_seed = {r["seed"]: r for share in self._all("finish", [()] * n) for r in share}
        return [by_seed[s] for s in seeds]
