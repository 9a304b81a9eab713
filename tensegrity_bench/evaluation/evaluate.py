"""Score policies on a suite: run every cell and aggregate its metrics into one results record."""

from __future__ import annotations

import contextlib
import datetime as dt
import os
from collections.abc import Callable, Iterator, Mapping, Sequence

from tensegrity_bench import __version__
from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation.episode import NO_HOOKS, Hooks, episode_seed
from tensegrity_bench.evaluation.metrics import aggregate
from tensegrity_bench.evaluation.results import CellResult, PolicyRecord, Results
from tensegrity_bench.evaluation.runner import CellJob, Runner
from tensegrity_bench.evaluation.suites import SUITES, Suite, get_suite
from tensegrity_bench.policy import Policy, PolicyError
from tensegrity_bench.provenance import provenance


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """Policies run on one torch thread in every process, this one included, for the block.

    A batch's actions then do not depend on which process runs it (a multi-threaded reduction sums
    in another order) nor on the caller's thread count; the caller's setting is restored after.
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def evaluate(
    suite: Suite,
    policies: dict[str, Policy],
    seed: int = 0,
    workers: int | None = None,
    quick: bool = False,
    on_step: Callable[[int], None] | None = None,
    on_cell: Callable[[CellResult], None] | None = None,
    hooks: Hooks = NO_HOOKS,
    episode_seeds: Mapping[str, Sequence[int]] | None = None,
) -> Results:
    """Run ``suite`` with one policy per primitive task it needs; returns the results record.

    Episode seeds follow ``seed``, the cell's index in the registered suite of that name (so a
    subset, e.g. ``tbench eval --task``, plays the same episodes as the whole suite; a cell the
    registered suite lacks uses its position in ``suite``) and the episode's number;
    ``episode_seeds`` (cell key -> seeds) replays recorded ones instead (``tbench reproduce``).
    ``hooks`` (:class:`tensegrity_bench.evaluation.episode.Hooks`): a per-step callback and a
    trajectory planner, run in this process (``workers`` must be 0 with hooks).

    Raises:
        PolicyError: a policy is missing for a primitive, or does not fit a cell's env.
    """
    missing = sorted(suite.tasks() - set(policies))
    if missing:
        raise PolicyError(f"suite {suite.name!r} needs a policy for {', '.join(missing)}")
    obs_modes = {p.meta.obs_mode for p in policies.values()}
    if len(obs_modes) != 1:
        raise PolicyError("all policies of one evaluation must share an obs_mode (flat or graph)")
    obs_mode = obs_modes.pop()
    runtimes = {p.runtime for p in policies.values()}
    if len(runtimes) != 1:
        raise PolicyError(f"all policies of one evaluation must share a runtime, got {', '.join(sorted(runtimes))}")
    runtime = runtimes.pop()
    if workers is None:  # hooks run in this process
        workers = 0 if hooks != NO_HOOKS else max((os.cpu_count() or 1) - 1, 0)

    registered = {c.key: i for i, c in enumerate(get_suite(suite.name).cells)} if suite.name in SUITES else {}
    indices = [registered.get(cell.key, position) for position, cell in enumerate(suite.cells)]
    jobs = []
    morphologies: list[dict[str, str]] = []  # per cell: the model it runs on (file or generated) and its digest
    for index, cell in zip(indices, suite.cells, strict=True):  # every env must fit its policies before any runs
        needed = {cell.task} | (suite.tasks() if cell.trajectory else set())
        probe = TensegrityEnv(
            task=cell.task, bars=cell.bars, obs_mode=obs_mode, version=cell.version, morphology=cell.morphology
        )
        for task in needed:
            policies[task].bind(probe)
        probe.close()
        morphologies.append({"source": probe.morphology.source, "sha256": probe.morphology.digest})
        seeds = [episode_seed(seed, index, k) for k in range(cell.episodes)]
        if episode_seeds is not None and cell.key in episode_seeds:
            seeds = list(episode_seeds[cell.key])
        paths = {task: str(policies[task].path) for task in needed}
        jobs.append(CellJob(cell, seeds, obs_mode, paths, native=runtime == "native"))

    cells = []
    with _one_torch_thread(), Runner(workers, hooks) as runner:
        for position, (job, episodes) in enumerate(zip(jobs, runner.run_all(jobs, on_step), strict=True)):
            cell = job.cell
            values: dict[str, list[float]] = {}
            for ep in episodes:
                for name, value in ep["metrics"].items():
                    values.setdefault(name, []).append(float(value))
            record = CellResult.for_cell(
                cell,
                aggregate(dict(values), seed + indices[position]),
                morphology=morphologies[position],
                flagged=[{"seed": ep["seed"], "flags": ep["flags"]} for ep in episodes if ep["flags"]],
                per_episode=[
                    {
                        "seed": ep["seed"],
                        "steps": ep["steps"],
                        **ep["metrics"],
                        **{k: ep[k] for k in ("path", "waypoints") if k in ep},
                    }
                    for ep in episodes
                ],
            )
            cells.append(record)
            if on_cell is not None:
                on_cell(record)
    main = policies.get("tracking") or next(iter(policies.values()))
    return Results(
        suite=suite.name,
        suite_version=suite.version,
        quick=quick,
        seed=seed,
        tbench_version=__version__,
        created=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        provenance={**provenance(), "policy_runtime": runtime},
        policy=PolicyRecord.of(main),
        primitives={task: PolicyRecord.of(p) for task, p in sorted(policies.items()) if task in suite.tasks()},
        cells=cells,
    )
