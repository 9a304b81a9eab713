"""``tbench reproduce``: re-run a results file and compare every cell with the committed numbers."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import typer
from rich import box
from rich.console import Console
from rich.table import Table

from tensegrity_bench.cli.errors import UserError, check_writable_dir


def reproduce_cmd(
    results: Annotated[Path, typer.Argument(help="A results JSON from `tbench eval`.")],
    workers: Annotated[
        int | None,
        typer.Option(help="Worker processes beside this one (default: cores - 1); results do not depend on it."),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Also write the per-cell report as JSON here.")] = None,
) -> None:
    """Re-run RESULTS with its policy files and seed; per cell and metric: inside the committed interval?

    Bit-identical numbers are expected only on the same machine and library versions as the
    committed run (its provenance); elsewhere the means should fall inside the committed 95 %
    intervals and Welch's t-test should not separate the two runs' episodes. A record without the
    CPU's family and model (made before 2026-12-24) is matched on the CPU's name, and says so.
    """
    from tensegrity_bench.evaluation.reproduce import reproduce
    from tensegrity_bench.evaluation.results import ResultsError
    from tensegrity_bench.policy import PolicyError

    if workers is not None and workers < 0:
        raise UserError(f"--workers must be >= 0, got {workers}")
    if out is not None:
        check_writable_dir(out.parent, "--out")
    try:
        report = reproduce(results, workers)
    except (ResultsError, PolicyError) as err:
        raise UserError(str(err)) from None
    from tensegrity_bench.cli.evaluate import cell_label

    cells = {c.key: c for c in report.new_results.cells}
    table = Table(title=f"reproduce {results.name}", box=box.SIMPLE_HEAD, pad_edge=False, padding=0)
    table.add_column("cell", overflow="fold", max_width=16)  # a section per perturbation family: fits 80 columns
    table.add_column("metric", no_wrap=True)
    table.add_column("committed [95 % CI]", justify="right", no_wrap=True)
    for col in ("re-run", "in CI", "Welch p"):  # per-metric bit-identity: the summary line and --out
        table.add_column(col, justify="right", no_wrap=True)
    family, previous = None, None
    for c in report.checks:
        cell = cells[c.cell]
        if cell.perturbation != family:
            if family is not None:
                table.add_section()
            family = cell.perturbation
            table.add_row(f"[bold]{family}[/bold]", "", "", "", "", "")
        table.add_row(
            cell_label(cell) if c.cell != previous else "",
            c.metric,
            f"{c.committed_mean:.3g} [{c.ci_low:.3g}, {c.ci_high:.3g}]",
            f"{c.new_mean:.3g}",
            "yes" if c.inside else "NO",
            "-" if c.p_value is None else f"{c.p_value:.2f}",
        )
        previous = c.cell
    console = Console()
    console.print(table)
    inside = sum(c.inside for c in report.checks)
    separated = sum(c.p_value is not None and c.p_value < 0.05 for c in report.checks)
    if not report.same_machine:
        machine = "another machine or library versions"
    elif report.cpu_id_compared:
        machine = "the same machine and library versions"
    else:  # the committed record predates the CPU's family/model in provenance
        machine = "the same CPU name, ISA flags and library versions; the record has no CPU family/model"
    console.print(
        f"{inside} of {len(report.checks)} cell metrics inside the committed 95 % interval; "
        f"{separated} with Welch p < 0.05; bit-identical: {'yes' if report.identical else 'no'} "
        f"(re-run on {machine})"
    )
    if out is not None:
        from tensegrity_bench.atomic import atomic_path

        record = {
            "results": report.path,
            "same_machine": report.same_machine,
            "cpu_id_compared": report.cpu_id_compared,
            "identical": report.identical,
            "checks": [{**asdict(c), "inside": c.inside} for c in report.checks],
        }
        with atomic_path(out) as tmp:
            tmp.write_text(json.dumps(record, indent=1) + "\n")
        console.print(f"wrote {out}")
