"""``tbench sweep``: run a grid of trainings and evaluations from a sweep file, resumably."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_bench.cli.errors import UserError


def sweep_cmd(
    file: Annotated[Path, typer.Argument(help="Sweep file (TOML), e.g. baselines/v0/sweep_reference.toml.")],
    backend: Annotated[str, typer.Option(help="'local' (process pool) or 'ray'.")] = "local",
    address: Annotated[str | None, typer.Option(help="Ray cluster address (default: start a local instance).")] = None,
    workers: Annotated[int, typer.Option(help="Jobs at a time (local) / local Ray CPUs = workers x threads.")] = 1,
    threads: Annotated[int, typer.Option(help="Torch threads per training.")] = 2,
    dry_run: Annotated[bool, typer.Option(help="List the jobs and what each would do, run nothing.")] = False,
) -> None:
    """Train every (algo, task, bars, seed) of the file, then run its eval suites on the results."""
    from tensegrity_bench.sweep import SweepError, execute, load_sweep

    if workers < 1 or threads < 1:
        raise UserError(f"--workers and --threads must be >= 1, got {workers} and {threads}")
    if backend not in ("local", "ray"):
        raise UserError(f"--backend must be 'local' or 'ray', got {backend!r}")
    try:
        sweep = load_sweep(file)
    except SweepError as err:
        raise UserError(str(err)) from None
    if dry_run:
        for job in sweep.train:
            state = (
                "done"
                if (job.run / "policy.pt").is_file()
                else ("resume" if (job.run / "checkpoint" / "state.pt").is_file() else "start")
            )
            typer.echo(f"train {state:6s} {job.run}")
        for ev in sweep.evals:
            typer.echo(f"eval  {'done' if ev.out.is_file() else 'start':6s} {ev.out}")
        return
    try:
        execute(sweep, backend, workers, address, threads, on_done=typer.echo)
    except SweepError as err:
        raise UserError(str(err)) from None
