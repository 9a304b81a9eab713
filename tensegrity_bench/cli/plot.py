"""``tbench plot``: the paper's figures from run directories and results files."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from tensegrity_bench.cli.errors import UserError, check_new_file, check_writable_dir

if TYPE_CHECKING:
    from tensegrity_bench.evaluation.results import Results

app = typer.Typer(help="Figures from runs and results (written to results/figures/).", no_args_is_help=True)
FIGURES = Path("results") / "figures"


Overwrite = Annotated[bool, typer.Option(help="Replace an existing figure (committed ones are kept otherwise).")]


def _writable(out: Path, overwrite: bool) -> None:
    check_writable_dir(out.parent, "--out")
    check_new_file(out, overwrite, "figures")


def _same_kind(paths: list[Path], data: list[Results]) -> None:
    """Smoke tests (--quick) and full suites measure different things: one figure takes one kind."""
    kinds = {d.quick for d in data}
    if len(kinds) > 1:
        quick = next(p for p, d in zip(paths, data, strict=True) if d.quick)
        raise UserError(f"{quick} is a --quick smoke test and the other inputs are full suites: plot them apart")


def _results(path: Path, suite: str | None = None) -> Results:
    from tensegrity_bench.evaluation.results import ResultsError, read_results
    from tensegrity_bench.evaluation.suites import suite_of

    try:
        data = read_results(path)
    except ResultsError as err:
        raise UserError(str(err)) from None
    if suite is not None and suite_of(data).removesuffix("-v0") != suite:
        raise UserError(f"{path} is a {data.suite!r} result; this figure needs the {suite!r} suite")
    return data


@app.command("curves")
def curves(
    runs: Annotated[list[Path], typer.Argument(help="Run directories (from `tbench train`).")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = FIGURES / "learning_curves.png",
    smooth: Annotated[int, typer.Option(help="Episodes in each run's trailing mean of the return.")] = 10,
    overwrite: Overwrite = False,
) -> None:
    """Learning curves against env steps and wall-clock (paper Fig. 4)."""
    from tensegrity_bench.plots import learning_curves

    if smooth < 1:
        raise UserError(f"--smooth must be a whole number of episodes >= 1, got {smooth}")
    for run in runs:
        if not (run / "config.json").is_file() or not (run / "curve.csv").is_file():
            raise UserError(f"{run} is not a run directory (needs config.json and curve.csv)")
    _writable(out, overwrite)
    try:
        typer.echo(f"wrote {learning_curves(runs, out, smooth)}")
    except ValueError as err:  # a run with no episode yet, or seeds whose curves do not overlap
        raise UserError(f"cannot draw the learning curves: {err}") from None


@app.command("nominal")
def nominal(
    results: Annotated[list[Path], typer.Argument(help="Nominal-suite results, one per policy.")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = FIGURES / "tracking_turning.png",
    overwrite: Overwrite = False,
) -> None:
    """Tracking dispersion per waypoint offset and yaw rates (paper Fig. 5)."""
    from tensegrity_bench.plots import tracking_and_turning

    data = [_results(p, "nominal") for p in results]
    _same_kind(results, data)
    _writable(out, overwrite)
    typer.echo(f"wrote {tracking_and_turning(data, out)}")


@app.command("cross-morphology")
def cross(
    results: Annotated[Path, typer.Argument(help="A cross-morphology results file.")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = FIGURES / "cross_morphology.png",
    overwrite: Overwrite = False,
) -> None:
    """Final positions around the target on 3, 4 and 5 bars (paper Fig. 7)."""
    from tensegrity_bench.plots import cross_morphology

    data = _results(results, "cross-morphology")
    _writable(out, overwrite)
    typer.echo(f"wrote {cross_morphology(data, out)}")


@app.command("robustness")
def robust(
    results: Annotated[list[Path], typer.Argument(help="Robustness results, one per policy.")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = FIGURES / "robustness.png",
    overwrite: Overwrite = False,
) -> None:
    """Tracking approach and yaw rate per perturbation family and level, per policy (paper Fig. 8)."""
    from tensegrity_bench.plots import robustness

    data = [_results(p, "robustness") for p in results]
    _same_kind(results, data)
    for path, res in zip(results, data, strict=True):
        if any("approach" not in c.metrics for c in res.cells if c.task == "tracking"):
            raise UserError(
                f"{path} has no tracking metric 'approach' (an older tbench wrote it): re-run `tbench eval` for it"
            )
    _writable(out, overwrite)
    typer.echo(f"wrote {robustness(data, out)}")


@app.command("trajectory")
def traj(
    results: Annotated[Path, typer.Argument(help="A trajectory results file.")],
    out: Annotated[Path, typer.Option(help="PNG to write.")] = FIGURES / "trajectories.png",
    overwrite: Overwrite = False,
) -> None:
    """Composed infinity, spiral and flower runs over their waypoints (paper Fig. 6)."""
    from tensegrity_bench.plots import trajectories

    data = _results(results, "trajectory")
    _writable(out, overwrite)
    typer.echo(f"wrote {trajectories(data, out)}")
