"""The ``tbench`` command line (Typer): one sub-command per module in this package."""

from __future__ import annotations

import inspect
import sys

import typer
from rich.markup import escape

from tensegrity_bench import __version__
from tensegrity_bench.cli.bench import bench, bench_env, bench_eval
from tensegrity_bench.cli.board import leaderboard_cmd, submit_cmd
from tensegrity_bench.cli.checkpoint import app as checkpoint_app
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
app.add_typer(checkpoint_app, name="checkpoint")
app.add_typer(hw_app, name="hw")
app.add_typer(plot_app, name="plot")


def _help_from_docstrings(group: typer.Typer) -> None:
    """Give every command of ``group`` its docstring as help text the way rich renders it well.

    Typer's rich mode keeps a docstring's line breaks (wrapped again at the terminal's width, they break
    mid-sentence) and reads brackets as markup ("[prism.v0]" would vanish): each paragraph becomes one
    line, escaped.
    """
    for command in group.registered_commands:
        doc = inspect.getdoc(command.callback)
        if command.help is None and doc:
            command.help = "\n\n".join(escape(" ".join(paragraph.split())) for paragraph in doc.split("\n\n"))
    for sub in group.registered_groups:
        if sub.typer_instance is not None:
            _help_from_docstrings(sub.typer_instance)


_help_from_docstrings(app)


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
