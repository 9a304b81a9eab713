"""``tbench bench-env``: env steps/s against bare MuJoCo on the same model, printed as a ratio."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from tensegrity_bench.bench.env_overhead import measure
from tensegrity_bench.cli.errors import UserError
from tensegrity_bench.envs import ENV_IDS


def bench_env(
    bars: Annotated[list[int] | None, typer.Option("--bars", help="Bar counts to measure; repeatable.")] = None,
    env_id: Annotated[str, typer.Option("--env", help="Env id.")] = "tbench/Tracking-v0",
    steps: Annotated[int, typer.Option(help="Control steps per side and round.")] = 2000,
    rounds: Annotated[int, typer.Option(help="Alternating rounds; the best of each side is kept.")] = 3,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object instead of a table.")] = False,
) -> None:
    """Measure the env's overhead over raw mujoco.mj_step (same model, 20 substeps, same actions)."""
    if env_id not in ENV_IDS:
        raise UserError(f"--env must be one of {', '.join(ENV_IDS)}, got {env_id!r}")
    if steps < 1 or rounds < 1:
        raise UserError(f"--steps and --rounds must be >= 1, got {steps} and {rounds}")
    results = [measure(env_id, n, mode, steps, rounds) for n in (bars or [3, 5]) for mode in ("flat", "graph")]
    if as_json:
        typer.echo(json.dumps([{**r.__dict__, "overhead": r.overhead} for r in results]))
        return
    table = Table(title=f"{env_id}: control steps/s (20 x 1 ms physics), best of {rounds} x {steps}")
    for col in ("bars", "obs", "raw mj_step", "env.step", "overhead"):
        table.add_column(col, justify="right")
    for r in results:
        table.add_row(
            str(r.bars),
            r.obs_mode,
            f"{r.raw_steps_per_s:,.0f}",
            f"{r.env_steps_per_s:,.0f}",
            f"{100 * r.overhead:+.1f} %",
        )
    Console().print(table)
