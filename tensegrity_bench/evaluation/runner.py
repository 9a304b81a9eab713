"""Run a cell's episodes in lockstep: one batched policy call per primitive per step.

A cell's episodes always form SHARDS fixed batches (every episode draws only from its own seed),
so a policy sees the same batches with any number of workers and results do not depend on it.
The batches of all cells form one list: the main process and each worker process take the next
batch (a shared counter) whenever they are free, step it in lockstep with their own copy of the
policy files, and send back only the episode summaries through a queue. No process waits for
another, and the main process works while the workers are still starting. ``workers=0`` runs everything in this process.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from tensegrity_bench.evaluation.episode import (  # noqa: F401  (their old import path)
    NO_HOOKS,
    PATH_STRIDE,
    Episode,
    Hooks,
    episode_seed,
)
from tensegrity_bench.evaluation.suites import Cell

SHARDS = 2  # a cell's episodes always split into this many lockstep batches, whatever the process count


def start_method() -> str:
    """How worker processes start: forked on Linux from a single-threaded process, else spawned.

    A forked worker starts in milliseconds with everything imported, where a spawned one spends
    seconds importing torch and MuJoCo (a 1-worker nominal eval: 21.5 s forked vs 28.2 s spawned).
    Forking while another thread runs can leave the child holding a lock (stderr's, a logger's) that
    no thread will ever release, so a process with other Python threads (a progress bar's refresh
    thread, a Ray worker) spawns. A forked worker runs torch on one thread: no OpenMP pool in use.
    """
    return "fork" if sys.platform == "linux" and threading.active_count() == 1 else "spawn"


def _stack(observations: list[Any]) -> Any:
    if isinstance(observations[0], dict):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack(observations)


class _Local:
    """Runs batches of episodes in lockstep in this process, with its own policy copies."""

    def __init__(self, hooks: Hooks = NO_HOOKS) -> None:
        self._policies: dict[tuple[str, bool], Any] = {}
        self.hooks = hooks

    def _policy(self, path: str, native: bool) -> Any:
        if (path, native) not in self._policies:
            from tensegrity_bench.policy import Policy

            self._policies[path, native] = Policy(path, native=native)
        return self._policies[path, native]

    def run(
        self, cell: Cell, seeds: list[int], obs_mode: str, policy_paths: dict[str, str], native: bool = False
    ) -> list[dict[str, Any]]:
        """Every episode of ``seeds``; per step, one batched call per primitive in use (``native``: its runtime)."""
        episodes = [Episode(cell, s, obs_mode, hooks=self.hooks) for s in seeds]
        if not episodes:
            return []
        policies = {primitive: self._policy(path, native) for primitive, path in policy_paths.items()}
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


def _serve(conn: Any, claim: Any, results: Any) -> None:
    """Worker process loop: take the next batch of the job list whenever free, until none is left.

    The job list comes through ``conn``; each batch's summaries (or its error) go onto ``results``,
    whose feeder thread sends them while the next batch already runs. ``None`` ends the process.
    """
    import torch

    torch.set_num_threads(1)  # one policy thread per process: the processes already fill the cores
    local = _Local()
    while True:
        jobs = conn.recv()
        if jobs is None:
            results.cancel_join_thread()  # the main process has all it wants: exit without flushing
            conn.close()
            return
        batches = _batches(jobs)
        while (index := _take(claim, len(batches))) is not None:
            try:
                results.put(("ok", index, local.run(*_batch_args(jobs, *batches[index]))))
            except Exception as err:  # report it to the main process, which raises it there
                results.put(("error", index, (type(err).__name__, str(err))))


def _take(claim: Any, total: int) -> int | None:
    """Claim the next batch index shared by all processes; None when every batch is taken."""
    with claim.get_lock():
        index = claim.value
        if index >= total:
            return None
        claim.value = index + 1
    return index


class _Remote:
    """A worker process that takes batches from the shared job list."""

    def __init__(self, ctx: Any, claim: Any, results: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, claim, results), daemon=True)
        self.proc.start()

    def start(self, jobs: list[CellJob]) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):  # a dead worker is noticed while waiting on it
            self.conn.send(jobs)

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self.conn.send(None)
        self.proc.join(timeout=5)
        if self.proc.is_alive():  # still in a batch of a run that was given up
            self.proc.terminate()


def _worker_error(*payload: Any) -> Exception:
    """The exception a failed batch stands for: its own (this process) or a worker's (kind, message)."""
    if len(payload) == 1 and isinstance(payload[0], Exception):
        return payload[0]
    kind, message = payload
    if kind == "PolicyError":
        from tensegrity_bench.policy import PolicyError

        return PolicyError(message)
    return RuntimeError(f"evaluation worker failed: {kind}: {message}")


@dataclass(frozen=True)
class CellJob:
    """What the runner needs to run one cell: its episode seeds and the policy file per primitive.

    ``native``: the policies act through the native runtime (``Policy(path, native=True)``).
    """

    cell: Cell
    seeds: list[int]
    obs_mode: str
    policy_paths: dict[str, str]
    native: bool = False

    def shards(self) -> list[list[int]]:
        return [self.seeds[k::SHARDS] for k in range(SHARDS)]


def _batches(jobs: list[CellJob]) -> list[tuple[int, int]]:
    """(job, shard) of every non-empty batch, in the order processes take them."""
    return [(i, k) for i, job in enumerate(jobs) for k, shard in enumerate(job.shards()) if shard]


def _batch_args(jobs: list[CellJob], i: int, k: int) -> tuple[Any, ...]:
    job = jobs[i]
    return job.cell, job.shards()[k], job.obs_mode, job.policy_paths, job.native


class Runner:
    """Runs cells on this process plus ``workers`` worker processes (0: in this process only).

    A Runner runs one job list; the workers start at construction, so they boot while the caller
    prepares the jobs, and end at ``close``.
    """

    POLL_S = 0.2  # how often a waiting main process checks that its workers are alive

    def __init__(self, workers: int, hooks: Hooks = NO_HOOKS) -> None:
        if hooks != NO_HOOKS and workers:
            raise ValueError(f"hooks run in this process: evaluate with workers=0, not {workers}")
        self.workers = workers
        ctx = mp.get_context(start_method())
        self._claim = ctx.Value("q", 0)  # index of the next batch nobody has taken
        self._results = ctx.Queue()
        self._remotes = [_Remote(ctx, self._claim, self._results) for _ in range(workers)]
        self._local = _Local(hooks)
        self._used = False

    def close(self) -> None:
        with self._claim.get_lock():
            self._claim.value = 1 << 62  # nobody takes another batch
        for remote in self._remotes:
            remote.close()
        self._results.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run_all(self, jobs: list[CellJob], on_step: Callable[[int], None] | None = None) -> Iterator[list[dict]]:
        """Yield each cell's episode summaries (in seed order), cell by cell in order.

        Every process takes the next batch when it is free; a failing batch stops the taking of
        new ones, and its error is raised here once the batches already running have come back.
        """
        if self._used:
            raise RuntimeError("a Runner runs one job list; make another for the next")
        self._used = True
        batches = _batches(jobs)
        expected = [sum(1 for shard in job.shards() if shard) for job in jobs]
        done: list[dict[int, list[dict]]] = [{} for _ in jobs]
        pending = set(range(len(batches)))
        error: Exception | None = None
        next_cell = 0
        for remote in self._remotes:
            remote.start(jobs)

        def finish(status: str, index: int, payload: Any) -> None:
            nonlocal error
            pending.discard(index)
            if status == "error":
                error = error or _worker_error(*payload)
                with self._claim.get_lock():  # nobody takes another batch; wait only for those taken
                    taken, self._claim.value = min(self._claim.value, len(batches)), len(batches)
                pending.difference_update(range(taken, len(batches)))
                return
            i, k = batches[index]
            done[i][k] = payload
            if on_step is not None:
                on_step(len(payload) * jobs[i].cell.steps)

        def ready() -> Iterator[list[dict]]:
            nonlocal next_cell
            while error is None and next_cell < len(jobs) and len(done[next_cell]) == expected[next_cell]:
                by_seed = {r["seed"]: r for share in done[next_cell].values() for r in share}
                yield [by_seed[s] for s in jobs[next_cell].seeds]
                done[next_cell] = {}
                next_cell += 1

        while pending:
            with contextlib.suppress(queue.Empty):
                while True:  # whatever the workers have sent meanwhile
                    finish(*self._results.get_nowait())
            yield from ready()
            index = _take(self._claim, len(batches)) if error is None else None
            if index is not None:  # this process takes a batch too
                try:
                    finish("ok", index, self._local.run(*_batch_args(jobs, *batches[index])))
                except Exception as err:
                    finish("error", index, (err,))
            elif pending:
                try:
                    finish(*self._results.get(timeout=self.POLL_S))
                except queue.Empty:
                    dead = [r.proc.exitcode for r in self._remotes if not r.proc.is_alive()]
                    if dead:
                        raise RuntimeError(f"evaluation worker died (exit code {dead[0]})") from None
        if error is not None:
            raise error
        yield from ready()
