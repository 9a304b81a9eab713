"""``tbench train``: the reference baselines (G-SAC-1/2/3, M-SAC, PPO, TD3) into a run directory."""

from __future__ import annotations

import contextlib
import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tensegrity_bench.cli.errors import UserError, check_writable_dir
from tensegrity_bench.cli.progress import progress_bar

if TYPE_CHECKING:
    from tensegrity_bench.baselines.matmul import Matmul

ALGOS = ("g-sac", "m-sac", "ppo", "td3")


def parse_task_options(pairs: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings to task keywords; VALUE is JSON (``false``, ``0.5``), else the string."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip().isidentifier():
            raise UserError(f"--task-option takes KEY=VALUE, got {pair!r}")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def train(
    algo: Annotated[str, typer.Option(help=f"One of {', '.join(ALGOS)}.")] = "g-sac",
    layers: Annotated[int, typer.Option(help="G-SAC message-passing layers: 1, 2 or 3.")] = 2,
    task: Annotated[
        str, typer.Option(help="A registered task: tracking, turn-ccw, turn-cw or a plugin's (`tbench info`).")
    ] = "tracking",
    version: Annotated[
        int | None,
        typer.Option(
            help="Task version: 1 (the authors' released code) or 0 (the paper's printed rewards); default the latest."
        ),
    ] = None,
    task_option: Annotated[
        list[str] | None,
        typer.Option(
            "--task-option",
            help="A task keyword, KEY=VALUE with a JSON value (e.g. alive=false for TurnCCW-v1); repeatable.",
        ),
    ] = None,
    bars: Annotated[int, typer.Option(help="Morphology to train on (3-12).")] = 3,
    morphology: Annotated[
        Path | None,
        typer.Option(help="Train on this MJCF (its .graph.json beside it, from `tbench generate`) instead of --bars."),
    ] = None,
    steps: Annotated[
        int | None, typer.Option(help="Env steps in total (default 100000; with --resume, a new total for the run).")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of torch, numpy and every episode.")] = 0,
    out: Annotated[
        Path | None, typer.Option(help="Run directory (default runs/<algo>-<task>-<bars>bar-s<seed>).")
    ] = None,
    resume: Annotated[Path | None, typer.Option(help="Continue the run in this directory from its checkpoint.")] = None,
    threads: Annotated[
        int | None,
        typer.Option(help="Torch threads (default 2; with --resume, the run's own unless given)."),
    ] = None,
    device: Annotated[
        str | None,
        typer.Option(
            help="Where the networks train: cpu (default) or cuda[:N]; with --resume, the run's own unless given."
        ),
    ] = None,
    compiled: Annotated[
        bool,
        typer.Option(
            "--compile",
            help="SAC (g-sac, m-sac) on the CPU: its update through torch.compile (faster; other bits than eager,"
            " see README).",
        ),
    ] = False,
    matmul: Annotated[
        str | None,
        typer.Option(
            help="SAC on the CPU: its fp32 matrix products on blas (torch's BLAS, default) or onednn (AVX-512 CPUs;"
            " faster for G-SAC on the EPYC measured, other bits, see README); with --resume, the run's own.",
        ),
    ] = None,
    checkpoint_minutes: Annotated[float, typer.Option(help="Minutes between checkpoints.")] = 5.0,
    tensorboard: Annotated[
        Path | None,
        typer.Option(help="Also log the curve to TensorBoard event files in DIR/<run name> (SB3 algos: SB3's logger)."),
    ] = None,
    snapshot_every: Annotated[
        int | None,
        typer.Option(help="Env steps between policy snapshots, RUN/snapshots/policy-STEP.pt (default 0: none)."),
    ] = None,
) -> None:
    """Train a reference baseline: curve.csv, checkpoints every few minutes, policy.pt at the end."""
    from tensegrity_bench.baselines import rundir
    from tensegrity_bench.baselines.device import check_device
    from tensegrity_bench.baselines.sac import SACConfig
    from tensegrity_bench.baselines.sac import train as train_sac
    from tensegrity_bench.baselines.sb3_algos import SB3Config, check_resumable, train_sb3
    from tensegrity_bench.envs import TASKS

    if threads is not None and threads < 1:
        raise UserError(f"--threads must be >= 1, got {threads}")
    try:
        device = None if device is None else check_device(device)
    except ValueError as err:
        raise UserError(str(err)) from None
    if snapshot_every is not None and snapshot_every < 0:
        raise UserError(f"--snapshot-every must be >= 0 (0: no snapshots), got {snapshot_every}")
    if tensorboard is not None:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise UserError("--tensorboard needs the tensorboard package: pip install 'tensegrity-bench[tensorboard]'")
    held = contextlib.ExitStack()  # the run's lock (rundir.locked), from its first write to training's end
    if resume is not None:
        try:
            raw = rundir.read_config(resume)
        except rundir.RunDirError as err:
            raise UserError(str(err)) from None
        cls = SACConfig if raw["algo"] in ("g-sac", "m-sac") else SB3Config
        raw.setdefault("version", 0)  # runs started before v1 trained on the v0 tasks
        try:
            config: SACConfig | SB3Config = rundir.config_from_json(resume, raw, cls)
            done = rundir.checkpoint_step(resume)
            if cls is SB3Config:
                check_resumable(resume)
        except rundir.RunDirError as err:
            raise UserError(str(err)) from None
        changes: dict[str, int] = {}  # a new budget or snapshot interval is part of the run: config.json records it
        if snapshot_every is not None and snapshot_every != config.snapshot_every:
            changes["snapshot_every"] = snapshot_every
        if steps is not None and steps != config.steps:
            if steps <= done:
                raise UserError(f"--steps {steps} with --resume {resume}: its checkpoint is at step {done} already")
            changes["steps"] = steps
        run = resume
        if compiled and not getattr(config, "compile", False):
            raise UserError(f"--compile with --resume {resume}: a run keeps the update it started with (config.json)")
        if isinstance(config, SACConfig):
            from tensegrity_bench.baselines.matmul import check as check_matmul

            if matmul is not None and matmul != config.matmul:
                raise UserError(
                    f"--matmul {matmul} with --resume {resume}: a run keeps the products it started with"
                    f" ({config.matmul}, config.json)"
                )
            try:  # a run on oneDNN's products goes on only where they run
                check_matmul(config.matmul, device or config.device)
            except ValueError as err:
                raise UserError(f"--resume {resume}: its --matmul {config.matmul}: {err}") from None
        elif matmul is not None:
            raise UserError(f"--matmul: SAC's products (g-sac, m-sac) only, got {config.algo}")
        if config.task not in TASKS:
            raise UserError(
                f"--resume {resume}: its task {config.task!r} is not registered (a plugin's task needs the plugin:"
                " install it, or set TBENCH_PLUGINS)"
            )
        if device is None:  # before config.json is rewritten below: a refused resume changes nothing
            try:
                check_device(config.device)
            except ValueError as err:
                raise UserError(f"--resume {resume}: {err} (--device moves the run)") from None
        try:
            held.enter_context(rundir.locked(resume))
        except rundir.RunDirError as err:
            raise UserError(str(err)) from None
        if changes:
            if "steps" in changes:
                typer.echo(f"extending {resume} from {config.steps} to {steps} env steps (checkpoint at {done})")
            config = dataclasses.replace(config, **changes)  # type: ignore[arg-type]
            rundir.rewrite_config(resume, config)
        if threads is not None and threads != config.threads:
            # Threads change speed, not what is learnt; config.json keeps the count the run started with.
            typer.echo(f"resuming with {threads} torch threads (the run started with {config.threads})")
            config = dataclasses.replace(config, threads=threads)
        if device is not None and device != config.device:
            # Like threads, config.json keeps the device the run started on; the last bits differ between them.
            typer.echo(f"resuming on {device} (the run started on {config.device})")
            config = dataclasses.replace(config, device=device)
    else:
        if algo not in ALGOS:
            raise UserError(f"--algo must be one of {', '.join(ALGOS)}, got {algo!r}")
        if task not in TASKS:
            raise UserError(f"--task must be a registered task ({', '.join(TASKS)}), got {task!r}")
        if layers not in (1, 2, 3):
            raise UserError(f"--layers must be 1, 2 or 3, got {layers}")
        if not 3 <= bars <= 12:
            raise UserError(f"--bars must be a whole number from 3 to 12, got {bars}")
        if compiled:
            from tensegrity_bench.baselines.sac import check_compile

            try:
                check_compile(algo, device or "cpu")
            except ValueError as err:
                raise UserError(f"--compile: {err}") from None
        products: Matmul = "blas"
        if matmul is not None:
            from tensegrity_bench.baselines.matmul import check as check_matmul

            if algo not in ("g-sac", "m-sac"):
                raise UserError(f"--matmul: SAC's products (g-sac, m-sac) only, got {algo}")
            try:
                products = check_matmul(matmul, device or "cpu")
            except ValueError as err:
                raise UserError(f"--matmul: {err}") from None
        steps = 100_000 if steps is None else steps
        if steps < 1:
            raise UserError(f"--steps must be >= 1, got {steps}")
        snapshot_every = snapshot_every or 0
        if morphology is not None:
            from tensegrity_bench.generator.cache import MorphologyError, load_morphology_file

            try:
                bars = load_morphology_file(morphology).spec.bars
            except MorphologyError as err:
                raise UserError(str(err)) from None
        task_kwargs = parse_task_options(task_option or [])
        from tensegrity_bench.envs.tasks import make_task, task_versions

        version = task_versions(task)[-1] if version is None else version
        try:  # the task must take these keywords before a run directory is made
            make_task(task, version, **task_kwargs)
        except ValueError as err:
            raise UserError(f"--task {task} --version {version}: {err}") from None
        tag = f"g-sac-{layers}" if algo == "g-sac" else algo
        run = out or Path("runs") / f"{tag}-{task}-{bars}bar-s{seed}"
        check_writable_dir(run, "--out")
        common: dict[str, Any] = {
            "algo": algo,
            "task": task,
            "version": version,
            "task_kwargs": task_kwargs,
            "morphology": None if morphology is None else str(morphology),
            "bars": bars,
            "steps": steps,
            "seed": seed,
            "checkpoint_minutes": checkpoint_minutes,
            "snapshot_every": snapshot_every,
            **({} if threads is None else {"threads": threads}),  # else the config's default
            **({} if device is None else {"device": device}),
        }
        if algo in ("g-sac", "m-sac"):
            config = SACConfig(layers=layers, compile=compiled, matmul=products, **common)
        else:
            config = SB3Config(**common)
        try:
            rundir.write_config(run, config)
            held.enter_context(rundir.locked(run))
        except rundir.RunDirError as err:
            raise UserError(str(err)) from None

    # PPO collects whole rollouts: its last step is the budget rounded up to one
    total = config.steps
    if isinstance(config, SB3Config) and config.algo == "ppo":
        total = -(-config.steps // config.n_steps) * config.n_steps
    with held, progress_bar() as bar:
        job = bar.add_task(f"{run.name}", total=total)

        def progress(step: int, sps: float, recent: float | None) -> None:
            bar.update(job, completed=step, description=f"{run.name} {sps:6.1f} steps/s  return {recent:8.2f}")

        if isinstance(config, SACConfig):
            policy = train_sac(config, run, resume=resume is not None, on_progress=progress, tensorboard=tensorboard)
        else:
            policy = train_sb3(config, run, resume=resume is not None, on_progress=progress, tensorboard=tensorboard)
        bar.update(job, completed=total)
    _summary(run, policy)


def _summary(run: Path, policy: Path) -> None:
    """The closing table: steps, wall-clock, steps/s, the last 10 episodes' return, the policy files."""
    import pandas as pd
    from rich.console import Console
    from rich.table import Table

    curve = pd.read_csv(run / "curve.csv")
    episodes, evals = curve["episodic_return"].dropna(), curve["eval_return"].dropna()
    steps, wall = (int(curve["step"].iloc[-1]), float(curve["wall_time_s"].iloc[-1])) if len(curve) else (0, 0.0)
    table = Table(title=f"{run.name}: done", show_header=False)
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_row("env steps", f"{steps:,}")
    table.add_row("wall-clock", f"{wall / 60:.1f} min")
    table.add_row("steps/s (whole run)", f"{steps / wall:.1f}" if wall > 0 else "-")
    if len(episodes):
        recent = episodes.iloc[-10:]
        table.add_row(f"return, last {len(recent)} episodes", f"{recent.mean():.2f}")
    if len(evals):
        table.add_row("last deterministic eval return", f"{evals.iloc[-1]:.2f}")
    for label, path in (("policy file (TorchScript)", policy), ("policy file (ONNX)", policy.with_suffix(".onnx"))):
        if path.is_file():
            table.add_row(label, str(path))
    Console().print(table)
