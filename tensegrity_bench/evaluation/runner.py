"""Run a cell's episodes in lockstep: one batched policy call per primitive per step.

A cell's episodes always form SHARDS fixed batches (every episode draws only from its own seed),
so a policy sees the same batches with any number of workers and results do not depend on it.
The batches of all cells form one queue: the main process and each worker process take the next
batch whenever they are free, step it in lockstep with their own copy of the policy files, and
send back only the episode summaries. No process waits for another between cells, and the main
process works while the workers are still starting. ``workers=0`` runs everything in this process.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Any

import numpy as np

from tensegrity_bench.envs.tasks import TASK_DIM
from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation import metrics, trajectory
from tensegrity_bench.evaluation.suites import Cell

TURN_SIGN = {"turn-ccw": 1.0, "turn-cw": -1.0}
PATH_STRIDE = 10  # control steps between the CoM samples a trajectory episode keeps (0.2 s)
SHARDS = 2  # a cell's episodes always split into this many lockstep batches, whatever the process count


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
    """Runs batches of episodes in lockstep in this process, with its own policy copies."""

    def __init__(self) -> None:
        self._policies: dict[str, Any] = {}

    def _policy(self, path: str) -> Any:
        if path not in self._policies:
            from tensegrity_bench.policy import Policy

            self._policies[path] = Policy(path)
        return self._policies[path]

    def run(self, cell: Cell, seeds: list[int], obs_mode: str, policy_paths: dict[str, str]) -> list[dict[str, Any]]:
        """Every episode of ``seeds``; per step, one batched call per primitive in use."""
        episodes = [Episode(cell, s, obs_mode) for s in seeds]
        if not episodes:
            return []
        policies = {primitive: self._policy(path) for primitive, path in policy_paths.items()}
        for policy in policies.values():
            policy.bind(episodes[0].env)
        for ep in episodes:
            ep.reset()
        for _ in range(cell.steps):
            live = [ep for ep in episodes if not ep.done]
            if not live:
                break
            for primitive in sorted({ep.primitive for ep in live}):
                group = [ep for ep in live if ep.primitive == primitive]
                actions = policies[primitive].act(_stack([ep.obs for ep in group]))
                for ep, action in zip(group, actions, strict=True):
                    ep.step(action)
        out = [ep.summary() for ep in episodes]
        for ep in episodes:
            ep.env.close()
        return out


def _serve(conn: Any) -> None:
    """Worker process loop: runs shares of cells until told to close; errors go back as messages."""
    import torch

    torch.set_num_threads(1)  # one policy thread per process: the processes already fill the cores
    local = _Local()
    while True:
        args = conn.recv()
        if args is None:
            conn.close()
            return
        try:
            conn.send(("ok", local.run(*args)))
        except Exception as err:  # report it to the main process, which raises it there
            conn.send(("error", (type(err).__name__, str(err))))


class _Remote:
    """A share of the episodes run in a worker process."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()

    def submit(self, *args: Any) -> None:
        self.conn.send(args)

    def collect(self) -> Any:
        try:
            status, payload = self.conn.recv()
        except (EOFError, OSError):
            raise RuntimeError(f"evaluation worker died (exit code {self.proc.exitcode})") from None
        if status == "ok":
            return payload
        kind, message = payload
        if kind == "PolicyError":
            from tensegrity_bench.policy import PolicyError

            raise PolicyError(message)
        raise RuntimeError(f"evaluation worker failed: {kind}: {message}")

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self.conn.send(None)
        self.proc.join(timeout=5)


@dataclass(frozen=True)
class CellJob:
    """What the runner needs to run one cell: its episode seeds and the policy file per primitive."""

    cell: Cell
    seeds: list[int]
    obs_mode: str
    policy_paths: dict[str, str]

    def shards(self) -> list[list[int]]:
        return [self.seeds[k::SHARDS] for k in range(SHARDS)]


class Runner:
    """Runs cells on this process plus ``workers`` worker processes (0: in this process only)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        ctx = mp.get_context("spawn")
        self._remotes = [_Remote(ctx) for _ in range(workers)]
        self._local = _Local()

    def close(self) -> None:
        for remote in self._remotes:
            remote.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run_all(self, jobs: list[CellJob], on_step: Callable[[int], None] | None = None) -> Iterator[list[dict]]:
        """Yield each cell's episode summaries (in seed order), cell by cell in order.

        Batches go to whichever process is free; a failing batch stops the run once the batches
        already running elsewhere have come back, and its error is raised here.
        """
        queue = deque((i, k) for i, job in enumerate(jobs) for k, shard in enumerate(job.shards()) if shard)
        expected = [sum(1 for shard in job.shards() if shard) for job in jobs]
        done: list[dict[int, list[dict]]] = [{} for _ in jobs]
        busy: dict[_Remote, tuple[int, int]] = {}

        def args(i: int, k: int) -> tuple[Any, ...]:
            job = jobs[i]
            return job.cell, job.shards()[k], job.obs_mode, job.policy_paths

        def finish(i: int, k: int, summaries: list[dict]) -> None:
            done[i][k] = summaries
            if on_step is not None:
                on_step(len(summaries) * jobs[i].cell.steps)

        next_cell = 0
        try:
            while queue or busy or next_cell < len(jobs):
                for remote in self._remotes:
                    if remote not in busy and queue:
                        busy[remote] = queue.popleft()
                        remote.submit(*args(*busy[remote]))
                if queue:  # this process takes a batch too
                    i, k = queue.popleft()
                    finish(i, k, self._local.run(*args(i, k)))
                elif busy:
                    wait([remote.conn for remote in busy])
                for remote in [r for r in busy if r.conn.poll()]:
                    finish(*busy.pop(remote), remote.collect())
                while next_cell < len(jobs) and len(done[next_cell]) == expected[next_cell]:
                    by_seed = {r["seed"]: r for share in done[next_cell].values() for r in share}
                    yield [by_seed[s] for s in jobs[next_cell].seeds]
                    done[next_cell] = {}
                    next_cell += 1
        except BaseException:
            for remote in busy:  # drain, so the workers are idle when they are closed
                with contextlib.suppress(Exception):
                    remote.collect()
            raise
