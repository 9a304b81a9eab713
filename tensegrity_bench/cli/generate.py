"""``tbench generate``: build N-bar prism morphologies (MJCF, graph JSON, preview PNG)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from tensegrity_bench.cli.errors import UserError, check_writable_dir
from tensegrity_bench.generator.build import GenerationError, SagWarning, write_morphology
from tensegrity_bench.generator.build import generate as build_morphology
from tensegrity_bench.generator.spec import MAX_BARS, MIN_BARS, SpecError, load_spec, parse_overrides


def _parse_bars(values: list[str]) -> list[int]:
    out = []
    for raw in values:
        for part in raw.split(","):
            try:
                bars = int(part.strip())
            except ValueError:
                bars = None
            if bars is None or not MIN_BARS <= bars <= MAX_BARS:
                raise UserError(f"--bars must be a whole number from {MIN_BARS} to {MAX_BARS}, got {part.strip()!r}")
            out.append(bars)
    return out


def generate(
    bars: Annotated[
        list[str],
        typer.Option(
            "--bars", "-n", help=f"Number of rods, {MIN_BARS}-{MAX_BARS}; repeat or comma-separate for several."
        ),
    ] = ["3"],  # noqa: B006 (typer reads it, never mutates it)
    out: Annotated[Path, typer.Option("--out", "-o", help="Directory to write into (created if needed).")] = Path(
        "morphologies"
    ),
    family: Annotated[str, typer.Option(help="Morphology family spec under generators/.")] = "prism",
    physics: Annotated[
        str, typer.Option(help="Physics variant of the family spec: v1 (the authors' code, default) or v0.")
    ] = "v1",
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a spec value, KEY=VALUE (e.g. --set prestress=350); repeatable."),
    ] = None,
    preview: Annotated[bool, typer.Option(help="Also write the PNG preview.")] = True,
    mesh: Annotated[
        bool, typer.Option(help="Also write prismN.glb, a glTF mesh of the home pose (rods, caps, cables).")
    ] = False,
    mirror: Annotated[
        bool,
        typer.Option(help='Build the mirror image: the prism of the other handedness (graph JSON: "mirror": true).'),
    ] = False,
) -> None:
    """Form-find N-bar prism tensegrities and write prismN.xml, prismN.graph.json and prismN.png.

    The same spec gives the same bytes on one machine (across machines the settled keyframes can
    differ in their last digits). Spec defaults live in generators/prism.toml; its
    [prism.v0] table holds the v0 physics (--physics v0).
    """
    counts = _parse_bars(bars)
    try:
        overrides = parse_overrides(set_ or [])
        specs = [load_spec(family, {**overrides, "bars": n}, physics=physics) for n in counts]
    except SpecError as err:
        raise UserError(str(err)) from None
    check_writable_dir(out, "--out")
    morphs = []
    for spec in specs:
        try:
            with warnings.catch_warnings(record=True) as caught:  # a SagWarning is a one-line note, not a stack
                warnings.simplefilter("always", SagWarning)
                morphs.append(build_morphology(spec, mirror=mirror))
        except (SpecError, GenerationError) as err:
            raise UserError(f"prism{spec.bars}: {err}" if len(specs) > 1 else str(err)) from None
        for warning in caught:
            typer.echo(f"warning: prism{spec.bars}: {warning.message}", err=True)

    rows = [
        ("rods / active / passive", lambda s: f"{s['rods']} / {s['active_cables']} / {s['passive_cables']}"),
        ("directed edges", lambda s: str(s["directed_edges"])),
        ("mass", lambda s: f"{s['mass_kg']:.1f} kg"),
        ("cross-cable tension", lambda s: f"{s['passive_tension_N']:.0f} N"),
        ("ring-cable tension", lambda s: f"{s['active_tension_N']:.1f} N"),
        ("rod compression", lambda s: f"{s['rod_compression_N']:.0f} N"),
        ("equilibrium residual", lambda s: f"{s['equilibrium_residual_N']:.1e} N"),
        ("force-density nullity", lambda s: str(s["force_density_nullity"])),
        ("resting faces", lambda s: str(s["resting_faces"])),
        ("gravity sag vs form-found", lambda s: f"{100 * s['home_shape_error']:.1f} %"),
        ("cross-cable tension at home", lambda s: "{:.0f}-{:.0f} N".format(*s["home_passive_tension_N"])),
    ]
    table = Table(title=f"written to {out}/")
    table.add_column("")
    for morph in morphs:
        write_morphology(morph, out, preview=preview, mesh=mesh)
        table.add_column(morph.name, justify="right")
    for label, cell in rows:
        table.add_row(label, *(cell(m.summary) for m in morphs))
    Console().print(table)
