"""Sweeps: a grid of trainings (algos x tasks x bars x seeds), then the eval suites on each result.

A sweep file (TOML, see ``baselines/v0/sweep_reference.toml``)::

    [sweep]
    steps = 100000                       # env steps per training
    algos = ["g-sac-2", "m-sac", "td3", "ppo"]
    tasks = ["tracking", "turn-ccw", "turn-cw"]
    bars = [3]
    seeds = [0, 1, 2]
    suites = ["nominal", "robustness"]   # run once per (algo, bars, seed) with its three task policies
    version = 1                          # task version trained on (0: the v0 tasks, with the -v0 suites)
    matmul = "blas"                      # the SAC jobs' fp32 products: blas or onednn (tbench train --matmul)
    quick = false                        # evaluate with the suites' --quick versions
    runs = "runs"                        # run directories go here (relative to the sweep file's folder)
    results = "results"                  # results JSON go here

Re-running a sweep skips finished trainings (``policy.pt`` exists) and evaluations (results file
exists), resumes killed trainings from their checkpoint (refused where the run's own products, in
its ``config.json``, are not the file's) and starts the rest. Jobs run on a local
process pool, or as Ray tasks (``backend="ray"``, a local instance or ``address``); trainings first,
then the evaluations that need them.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tensegrity_bench.evaluation.suites import PRIMITIVES

if TYPE_CHECKING:
    from tensegrity_bench.baselines.matmul import Matmul

ALGOS = ("g-sac-1", "g-sac-2", "g-sac-3", "m-sac", "td3", "ppo")
TASKS = PRIMITIVES


class SweepError(ValueError):
    """A sweep file that cannot be used (one-line message)."""


@dataclass(frozen=True)
class TrainJob:
    algo: str
    task: str
    bars: int
    seed: int
    steps: int
    run: Path
    version: int = 1  # task version trained on
    matmul: Matmul = "blas"  # the SAC jobs' fp32 products (SACConfig.matmul); PPO and TD3 ignore it

    @property
    def name(self) -> str:
        return self.run.name


@dataclass(frozen=True)
class EvalJob:
    algo: str
    bars: int
    seed: int
    suite: str
    quick: bool
    policies: tuple[tuple[str, Path], ...]  # (task, policy.pt)
    out: Path


@dataclass(frozen=True)
class Sweep:
    train: tuple[TrainJob, ...]
    evals: tuple[EvalJob, ...]


def load_sweep(path: Path) -> Sweep:
    """Parse and check a sweep file; expand it into jobs."""
    from tensegrity_bench.evaluation.suites import SUITES

    if not path.is_file():
        raise SweepError(f"sweep file {path} does not exist")
    try:
        table = tomllib.loads(path.read_text()).get("sweep")
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path} is not valid TOML ({err})") from None
    if not isinstance(table, dict):
        raise SweepError(f"{path} needs a [sweep] table")

    def listed(key: str, allowed: tuple | None = None, kind: type = str) -> list:
        values = table.get(key)
        if not isinstance(values, list) or not values or not all(isinstance(v, kind) for v in values):
            raise SweepError(f"sweep.{key} must be a non-empty list of {kind.__name__}")
        bad = [v for v in values if allowed is not None and v not in allowed]
        if bad:
            raise SweepError(f"sweep.{key} has {bad[0]!r}; allowed: {', '.join(map(str, allowed or ()))}")
        return values

    algos, tasks = listed("algos", ALGOS), listed("tasks", TASKS)
    bars, seeds = listed("bars", tuple(range(3, 13)), int), listed("seeds", None, int)
    suites = table.get("suites", [])
    offline = [s for s in SUITES if not s.startswith("hardware")]
    unknown = [s for s in suites if s not in offline]
    if unknown:
        raise SweepError(f"sweep.suites has {unknown[0]!r}; allowed: {', '.join(offline)}")
    steps = table.get("steps")
    if not isinstance(steps, int) or steps < 1:
        raise SweepError(f"sweep.steps must be a whole number >= 1, got {steps!r}")
    version = table.get("version", 1)
    if version not in (0, 1):
        raise SweepError(f"sweep.version must be 1 (the default) or 0, got {version!r}")
    for suite in suites:  # no suite of another task version: its cells would not fit the policies
        if not {c.version for c in SUITES[suite]().cells} <= {version, None}:
            raise SweepError(f"sweep.suites has {suite!r}, a suite of other task versions than sweep.version {version}")
    products: Matmul = "blas"
    if table.get("matmul", "blas") != "blas":
        from tensegrity_bench.baselines.matmul import check

        try:
            products = check(str(table["matmul"]), "cpu")
        except ValueError as err:
            raise SweepError(f"sweep.matmul: {err}") from None
    base = path.parent
    runs, results = base / table.get("runs", "runs"), base / table.get("results", "results")
    quick = bool(table.get("quick", False))
    train = tuple(
        TrainJob(a, t, b, s, steps, runs / f"{a}-{t}-{b}bar-s{s}", version, products)
        for a in algos
        for t in tasks
        for b in bars
        for s in seeds
    )
    by_key = {(j.algo, j.task, j.bars, j.seed): j.run / "policy.pt" for j in train}
    evals = []
    for a in algos:
        for b in bars:
            for s in seeds:
                for suite in suites:
                    kind = suite.removesuffix("-v0")  # the results folder says the version
                    if kind == "cross-morphology" and not a.startswith("g-sac"):
                        continue  # only graph policies act on other bar counts
                    needed = ("tracking",) if kind == "cross-morphology" else TASKS
                    if not all((a, t, b, s) in by_key for t in needed):
                        raise SweepError(f"suite {suite!r} needs {', '.join(needed)} trained for {a}")
                    policies = tuple((t, by_key[(a, t, b, s)]) for t in needed)
                    tag = "-quick" if quick else ""
                    evals.append(
                        EvalJob(a, b, s, suite, quick, policies, results / f"{kind}-{a}-{b}bar-s{s}{tag}.json")
                    )
    return Sweep(train, tuple(evals))


def run_train(job: TrainJob, threads: int = 2) -> str:
    """Train (or resume, or skip) one job; returns what happened."""
    from tensegrity_bench.baselines import rundir
    from tensegrity_bench.baselines.sac import SACConfig
    from tensegrity_bench.baselines.sac import train as train_sac
    from tensegrity_bench.baselines.sb3_algos import SB3Config, train_sb3

    if (job.run / "policy.pt").is_file():
        return f"done    {job.name}"
    resume = (job.run / "checkpoint" / "state.pt").is_file()
    common: dict[str, Any] = {
        "task": job.task,
        "version": job.version,
        "bars": job.bars,
        "steps": job.steps,
        "seed": job.seed,
        "threads": threads,
    }
    if job.algo.startswith("g-sac"):
        config: Any = SACConfig(algo="g-sac", layers=int(job.algo[-1]), matmul=job.matmul, **common)
    elif job.algo == "m-sac":
        config = SACConfig(algo="m-sac", matmul=job.matmul, **common)
    else:
        config = SB3Config(algo=job.algo, **common)
    if resume and isinstance(config, SACConfig):
        own = rundir.read_config(job.run).get("matmul", "blas")  # a run keeps the products it started with
        if own != config.matmul:
            raise SweepError(f"{job.run} trained on matmul {own!r}, the sweep file says {config.matmul!r}")
    if not resume:
        if (job.run / "config.json").exists():  # started but killed before its first checkpoint
            import shutil

            shutil.rmtree(job.run)
        rundir.write_config(job.run, config)
    (train_sac if isinstance(config, SACConfig) else train_sb3)(config, job.run, resume=resume)
    return f"{'resumed' if resume else 'trained'} {job.name}"


def run_eval(job: EvalJob) -> str:
    """Evaluate (or skip) one job; returns what happened."""
    from tensegrity_bench.evaluation.evaluate import evaluate
    from tensegrity_bench.evaluation.results import write_results
    from tensegrity_bench.evaluation.suites import get_suite, quick
    from tensegrity_bench.policy import Policy

    if job.out.is_file():
        return f"done    {job.out.name}"
    suite = get_suite(job.suite)
    suite = quick(suite) if job.quick else suite
    loaded = {task: Policy(path) for task, path in job.policies}
    if job.suite.removesuffix("-v0") == "cross-morphology":
        loaded = {"tracking": loaded["tracking"]}
    results = evaluate(suite, loaded, seed=job.seed, quick=job.quick)
    job.out.parent.mkdir(parents=True, exist_ok=True)
    write_results(results, job.out)
    return f"wrote   {job.out.name}"


def execute(
    sweep: Sweep,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    threads: int = 2,
    on_done: Callable[[str], None] = print,
) -> None:
    """Run every job of a sweep on a process pool or on Ray: trainings, then evaluations."""
    if backend == "local":
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for line in pool.map(run_train, sweep.train, [threads] * len(sweep.train)):
                on_done(line)
            for line in pool.map(run_eval, sweep.evals):
                on_done(line)
        return
    if backend != "ray":
        raise SweepError(f"backend must be 'local' or 'ray', got {backend!r}")
    try:
        import ray
    except ImportError:
        raise SweepError("the ray backend needs Ray: pip install 'tensegrity-bench[ray]'") from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers * threads, include_dashboard=False, log_to_driver=False)
    try:
        train = ray.remote(num_cpus=threads)(run_train)
        evaluate_remote = ray.remote(num_cpus=1)(run_eval)
        for line in ray.get([train.remote(job, threads) for job in sweep.train]):  # type: ignore[call-arg]
            on_done(line)
        for line in ray.get([evaluate_remote.remote(job) for job in sweep.evals]):
            on_done(line)
    finally:
        if started:
            ray.shutdown()
