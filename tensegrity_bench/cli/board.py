"""``tbench submit`` (append a results file to its suite's leaderboard) and ``tbench leaderboard``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from tensegrity_bench.cli.errors import UserError

ROOT_HELP = "Leaderboard directory."


def submit_cmd(
    results: Annotated[Path, typer.Argument(help="A results JSON written by `tbench eval` (not --quick).")],
    name: Annotated[str, typer.Option(help="Submission name, unique on the board.")],
    train_steps: Annotated[int | None, typer.Option(help="Env steps the policy was trained for.")] = None,
    seed: Annotated[int | None, typer.Option(help="Training seed of the policy.")] = None,
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("leaderboards"),
) -> None:
    """Validate a results file against its suite and append it to leaderboards/<suite>.csv."""
    from tensegrity_bench.leaderboard import LeaderboardError, submit

    if not name.strip() or "," in name or "\n" in name:
        raise UserError(f"--name must be non-empty text without commas or newlines, got {name!r}")
    if train_steps is not None and train_steps < 1:
        raise UserError(f"--train-steps must be >= 1, got {train_steps}")
    try:
        path = submit(results, root, name.strip(), train_steps, seed)
    except LeaderboardError as err:
        raise UserError(str(err)) from None
    typer.echo(f"added {name} to {path}")


def leaderboard_cmd(
    suite: Annotated[str, typer.Argument(help="Suite name, e.g. nominal.")],
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("leaderboards"),
) -> None:
    """Rank the algorithms on a suite's leaderboard: IQM over seeds x cells, 95 % stratified bootstrap."""
    from tensegrity_bench.leaderboard import LeaderboardError, board_path, ranking, read_board

    path = board_path(root, suite)
    if not path.exists():
        raise UserError(f"no leaderboard for {suite!r} at {path}")
    try:
        rows = read_board(path)
    except LeaderboardError as err:
        raise UserError(str(err)) from None
    table = Table(title=f"{suite}: best-normalized score (1 = best on the board per cell)")
    for col in ("rank", "algo", "seeds", "cells", "IQM", "95 % CI", "submissions"):
        table.add_column(col, justify="right" if col not in ("algo", "submissions") else "left")
    for k, r in enumerate(ranking(rows), start=1):
        table.add_row(
            str(k),
            r["algo"],
            str(r["runs"]),
            str(r["cells"]),
            f"{r['iqm']:.3f}",
            f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}]" if r["runs"] > 1 else "n/a (1 seed)",
            ", ".join(r["submissions"]),
        )
    Console().print(table)
