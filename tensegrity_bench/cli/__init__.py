"""The ``tbench`` command line (Typer): one sub-command per module in this package."""

from __future__ import annotations

import sys

import typer

from tensegrity_bench import __version__
from tensegrity_bench.cli.bench import bench, bench_env, bench_eval
from tensegrity_bench.cli.board import leaderboard_cmd, submit_cmd
from tensegrity_bench.cli.errors import UserError
from tensegrity_bench.cli.evaluate import eval_cmd, info
from tensegrity_bench.cli.export import export_cmd
from tensegrity_bench.cli.generate import generate
from tensegrity_bench.cli.hw import app as hw_app
from tensegrity_bench.cli.plot import app as plot_app
from tensegrity_bench.cli.render import rollout, view
from tensegrity_bench.cli.reproduce import reproduce_cmd
from tensegrity_bench.cli.sweep import sweep_cmd
from tensegrity_bench.cli.train import train

app = typer.Typer(
    name="tbench",
    help="tensegrity_bench: procedural tensegrity robots, locomotion tasks and benchmark suites.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.command(name="generate")(generate)
app.command(name="bench")(bench)
app.command(name="bench-env")(bench_env)
app.command(name="bench-eval")(bench_eval)
app.command(name="view")(view)
app.command(name="rollout")(rollout)
app.command(name="eval")(eval_cmd)
app.command(name="info")(info)
app.command(name="export")(export_cmd)
app.command(name="reproduce")(reproduce_cmd)
app.command(name="train")(train)
app.command(name="sweep")(sweep_cmd)
app.command(name="submit")(submit_cmd)
app.command(name="leaderboard")(leaderboard_cmd)
app.add_typer(hw_app, name="hw")
app.add_typer(plot_app, name="plot")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tbench {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """tensegrity_bench: procedural tensegrity robots, locomotion tasks and benchmark suites."""


def main() -> None:
    """Console-script entry point: run the app, turning a UserError into one line on stderr."""
    try:
        app(standalone_mode=False)
    except UserError as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except typer.Exit as done:
        sys.exit(done.exit_code)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except Exception as err:
        # Typer's bundled click raises its usage errors (unknown option, bad value) as ClickException.
        if hasattr(err, "format_message") and hasattr(err, "exit_code"):
            typer.echo(f"error: {err.format_message()}", err=True)
            sys.exit(err.exit_code)
        raise
