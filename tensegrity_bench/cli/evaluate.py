"""``tbench eval`` (score policy files on a suite) and ``tbench info`` (what is registered)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from tensegrity_bench.cli.errors import UserError, check_new_file, check_writable_dir
from tensegrity_bench.cli.progress import progress_bar

if TYPE_CHECKING:
    from tensegrity_bench.evaluation.results import CellResult, Results

HEADLINE = {  # the metrics shown in the summary table, per task
    "tracking": ("rms_final_distance", "approach", "success", "return"),
    "turn-ccw": ("yaw_rate_deg_s", "com_drift", "return"),
    "turn-cw": ("yaw_rate_deg_s", "com_drift", "return"),
}
TRAJECTORY_HEADLINE = ("waypoints_reached", "path_deviation", "return")


def _parse_policies(main: Path | None, extra: list[str]) -> dict[str, Path]:
    from tensegrity_bench.envs import TASKS

    out: dict[str, Path] = {}
    for item in extra:
        task, sep, path = item.partition("=")
        if not sep or task not in TASKS or not path:
            raise UserError(f"--policy takes TASK=FILE with TASK one of {', '.join(TASKS)}, got {item!r}")
        out[task] = Path(path)
    if main is not None:
        for task in TASKS:
            out.setdefault(task, main)
    if not out:
        raise UserError("give a POLICY file, or --policy TASK=FILE for each primitive")
    return out


def eval_cmd(
    policy: Annotated[
        Path | None, typer.Argument(help="Policy file (TorchScript + tbench.json) for every primitive.")
    ] = None,
    suite: Annotated[str, typer.Option(help="Suite name: see `tbench info`.")] = "nominal",
    policies: Annotated[
        list[str] | None, typer.Option("--policy", help="TASK=FILE, one policy per primitive (overrides POLICY).")
    ] = None,
    task: Annotated[str | None, typer.Option(help="Only the cells of this task.")] = None,
    episodes: Annotated[int | None, typer.Option(help="Episodes per cell (default: the suite's).")] = None,
    out: Annotated[Path | None, typer.Option(help="Results JSON (default results/<suite>-<policy>.json).")] = None,
    quick: Annotated[
        bool, typer.Option(help="The documented smoke-test version: 2 episodes x 100 steps per cell.")
    ] = False,
    seed: Annotated[int, typer.Option(help="Base seed of every episode.")] = 0,
    workers: Annotated[
        int | None, typer.Option(help="Worker processes beside this one (default: cores - 1; 0 = this process only).")
    ] = None,
    morphology: Annotated[
        Path | None,
        typer.Option(help="Run every cell on this MJCF (its .graph.json beside it) instead of the suite's robot."),
    ] = None,
    any_task: Annotated[
        bool, typer.Option("--any-task", help="Score a policy on cells of a task other than the one it was trained on.")
    ] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing results file.")] = False,
    native: Annotated[
        bool,
        typer.Option(help="Act through the native runtime (G-SAC and M-SAC files; float-rounding apart, not bitwise)."),
    ] = False,
) -> None:
    """Score policy files on a fixed suite; writes a results JSON and prints a summary table.

    POLICY plays every cell that no --policy TASK=FILE names; where its metadata names another task
    than such a cell's (and not "any", a policy made for every primitive), it is refused (a tracking
    policy on turning cells scores nothing a board should pool) unless --any-task.
    The default results name is the suite and the policy's run name (its metadata ``name``), and an
    existing results file is kept unless --overwrite.
    """
    from dataclasses import replace

    from tensegrity_bench.evaluation.evaluate import evaluate
    from tensegrity_bench.evaluation.results import write_results
    from tensegrity_bench.evaluation.suites import get_suite
    from tensegrity_bench.evaluation.suites import quick as quick_suite
    from tensegrity_bench.policy import ANY_TASK, Policy, PolicyError

    if suite.removesuffix("-v0") == "hardware":
        raise UserError("the hardware suite runs on the robot: use `tbench hw eval` (with --twin for the digital twin)")
    try:
        chosen = get_suite(suite)
    except ValueError as err:
        raise UserError(str(err)) from None
    if quick:
        chosen = quick_suite(chosen)
    if task is not None:
        cells = tuple(c for c in chosen.cells if c.task == task and c.trajectory is None)
        if not cells:
            raise UserError(f"--task {task!r} selects no cell of suite {suite!r}")
        chosen = replace(chosen, cells=cells)
    if morphology is not None:
        from tensegrity_bench.generator.cache import MorphologyError, load_morphology_file

        try:
            model = load_morphology_file(morphology)
        except MorphologyError as err:
            raise UserError(str(err)) from None
        if len({c.bars for c in chosen.cells}) > 1:
            raise UserError(f"--morphology replaces the one robot of a suite; {suite!r} spans several bar counts")
        cells = tuple(replace(c, bars=model.spec.bars, morphology=str(morphology)) for c in chosen.cells)
        chosen = replace(chosen, cells=cells)
    if episodes is not None:
        if episodes < 1:
            raise UserError(f"--episodes must be >= 1, got {episodes}")
        chosen = replace(chosen, cells=tuple(replace(c, episodes=episodes) for c in chosen.cells))
    if workers is not None and workers < 0:
        raise UserError(f"--workers must be >= 0, got {workers}")
    paths = _parse_policies(policy, policies or [])
    try:
        loaded_by_path = {p: Policy(p, native=native) for p in set(paths.values())}
    except PolicyError as err:
        raise UserError(str(err)) from None
    loaded = {t: loaded_by_path[p] for t, p in paths.items()}
    explicit = {item.partition("=")[0].strip() for item in policies or []}
    for cell_task in sorted(chosen.tasks() - explicit):  # --policy TASK=FILE says which cells a file plays
        pol = loaded.get(cell_task)
        if pol is not None and pol.meta.task not in (cell_task, ANY_TASK) and not any_task:
            raise UserError(
                f"{pol.path} was trained on {pol.meta.task} but would play the suite's {cell_task} cells: give "
                f"--policy {cell_task}=FILE, --task {pol.meta.task} for its own cells, or --any-task to score it anyway"
            )
    versions = {c.version for c in chosen.cells if c.version is not None}
    notes = [  # a policy scored across task versions: allowed (a transfer), and said after the run
        f"note: {task} policy {pol.path} was trained on task version {pol.meta.version}; "
        f"suite {chosen.name} runs version {', '.join(map(str, sorted(versions)))}"
        for task, pol in sorted(loaded.items())
        if versions and pol.meta.version not in versions
    ]
    first = loaded_by_path[policy] if policy is not None else next(iter(loaded.values()))
    name = first.meta.name or first.path.stem
    out = out or Path("results") / f"{chosen.name}-{name}{'-quick' if quick else ''}.json"
    if out.is_dir():
        raise UserError(f"--out {out} is a directory; give a file name")
    check_new_file(out, overwrite, "results")
    check_writable_dir(out.parent, "--out")

    total = sum(c.episodes * c.steps for c in chosen.cells)
    console = Console()
    try:
        with progress_bar(console, transient=True, auto_refresh=False) as bar:  # no thread: workers fork
            job = bar.add_task(f"{chosen.name}: env steps", total=total)
            results = evaluate(
                chosen,
                loaded,
                seed=seed,
                workers=workers,
                quick=quick,
                on_step=lambda n: bar.update(job, advance=n, refresh=True),
            )
    except PolicyError as err:
        raise UserError(str(err)) from None
    out.parent.mkdir(parents=True, exist_ok=True)
    write_results(results, out)
    _print_table(console, results)
    console.print(f"wrote {out}")
    for note in notes:
        typer.echo(note, err=True)


def cell_label(cell: CellResult) -> str:
    """A cell as its table row names it: task, bars, level or waypoint offset (the family is the section)."""
    label = f"{cell.task} {cell.bars}b"
    if cell.level is not None:
        label += f" {json.dumps(cell.level)}"
    if cell.offset_deg is not None:
        label += f" {cell.offset_deg:+g}°"
    return label


def _print_table(console: Console, results: Results) -> None:
    """One row per cell and headline metric, a section per perturbation family closed by its summary:
    the headline metric's mean over the family's cells per task, and its flagged episodes. Fits 80 columns."""
    from rich import box

    title = f"{results.suite} v{results.suite_version}{' (quick)' if results.quick else ''}"
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("cell", overflow="fold", max_width=22)
    table.add_column("metric", no_wrap=True)
    table.add_column("mean [95 % CI]", max_width=26)
    table.add_column("n (flag.)", justify="right", no_wrap=True)
    families: dict[str, list[CellResult]] = {}
    for cell in results.cells:
        families.setdefault(cell.perturbation, []).append(cell)
    for family, cells in families.items():
        table.add_row(f"[bold]{family}[/bold]", "", "", "")
        for cell in cells:
            names = [m for m in HEADLINE.get(cell.task, TRAJECTORY_HEADLINE) if m in cell.metrics]
            for k, metric in enumerate(names):
                mean, low, high = cell.metrics[metric].floats()
                first = k == 0
                table.add_row(
                    cell_label(cell) if first else "",
                    metric,
                    f"{mean:.3g} [{low:.3g}, {high:.3g}]",
                    f"{cell.episodes} ({len(cell.flagged)})" if first else "",
                )
        for task in dict.fromkeys(c.task for c in cells):
            same = [c for c in cells if c.task == task]
            metric = next(iter(HEADLINE.get(task, TRAJECTORY_HEADLINE)))
            means = [c.metrics[metric].floats()[0] for c in same if metric in c.metrics]
            if len(means) > 1:
                label = f"[italic]{task}: mean of {len(means)}[/italic]"
                flagged = sum(len(c.flagged) for c in same)
                table.add_row(label, metric, f"{sum(means) / len(means):.3g}", f"({flagged})")
        table.add_section()
    console.print(table)


def info() -> None:
    """List the registered tasks, perturbations (with levels), suites and plugins."""
    from tensegrity_bench import plugins
    from tensegrity_bench.envs import TASKS, env_id, task_versions
    from tensegrity_bench.envs.perturbations import PERTURBATIONS
    from tensegrity_bench.evaluation.suites import SUITES, get_suite

    console = Console()
    tasks = Table(title="tasks")
    tasks.add_column("name")
    tasks.add_column("gymnasium ids (default first)")
    for name in TASKS:
        tasks.add_row(name, ", ".join(env_id(name, v) for v in reversed(task_versions(name))))
    console.print(tasks)
    perts = Table(title="perturbations")
    for col in ("name", "levels", "unit", "what"):
        perts.add_column(col)
    for fam in PERTURBATIONS.values():
        perts.add_row(fam.name, ", ".join(str(lv) for lv in fam.levels), fam.unit, fam.doc)
    console.print(perts)
    suites = Table(title="suites")
    for col in ("name", "version", "cells", "episodes", "what"):
        suites.add_column(col)
    for name in SUITES:
        s = get_suite(name)
        suites.add_row(s.name, str(s.version), str(len(s.cells)), str(sum(c.episodes for c in s.cells)), s.description)
    console.print(suites)
    if plugins.LOADED or plugins.FAILED:
        table = Table(title=f"plugins (entry points {plugins.GROUP!r}, ${plugins.ENV_VAR})")
        for col in ("name", "module", "status"):
            table.add_column(col)
        for name, module in plugins.LOADED.items():
            table.add_row(name, module, "loaded")
        for name, why in plugins.FAILED.items():
            table.add_row(name, "", f"failed: {why}")
        console.print(table)
