"""``tbench checkpoint``: carry a SAC run's checkpoint between machines through git (pack / unpack)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_bench.cli.errors import UserError

app = typer.Typer(
    help="Pack a SAC run's checkpoint small enough for git (its actions, not its replay buffer) and rebuild it.",
    no_args_is_help=True,
)


@app.command("pack")
def pack_cmd(
    run: Annotated[Path, typer.Argument(help="A SAC run directory with a checkpoint (it may be training).")],
    dest: Annotated[
        Path,
        typer.Argument(help="The pack folder to write (an older pack of the same run keeps its chunks, one is added)."),
    ],
) -> None:
    """Write RUN's checkpoint to DEST as networks, optimizers and RNG states plus the actions taken.

    A pack is ~22 bytes a step at 3 bars plus the networks (~2.6 MB) instead of the replay buffer's
    ~340 bytes a step; `tbench checkpoint unpack` rebuilds the buffer by replaying the actions in a
    fresh env. The actions lie in chunks that never change: packing over an older pack of the run
    keeps its chunks and adds one for the steps since. A ring buffer smaller than the run packs as
    long as the older pack ends inside the steps it still holds. Only SAC runs (g-sac, m-sac) pack.
    """
    from tensegrity_bench.baselines import packed, rundir

    try:
        meta = packed.pack(run, dest)
    except rundir.RunDirError as err:
        raise UserError(str(err)) from None
    size = sum(f.stat().st_size for f in dest.rglob("*") if f.is_file())
    typer.echo(f"packed {run} at step {meta['step']} into {dest} ({size / 1e6:.1f} MB)")


@app.command("unpack")
def unpack_cmd(
    dest: Annotated[Path, typer.Argument(help="A pack folder written by `tbench checkpoint pack`.")],
    run: Annotated[Path, typer.Argument(help="The run directory to rebuild (new, or an empty folder).")],
) -> None:
    """Rebuild the run directory RUN, checkpoint included, from the pack DEST; then `tbench train --resume RUN`.

    Replays the packed actions in a fresh env with the training loop's episode seeds. Prints whether
    the rebuilt replay buffer is bit-identical to the packed one (same machine and library versions)
    and records the carry in RUN/carried.json.
    """
    from tensegrity_bench.baselines import packed, rundir
    from tensegrity_bench.cli.progress import progress_bar

    try:
        meta = packed.read_pack(dest)
        with progress_bar() as bar:
            task = bar.add_task(f"rebuilding {meta['run']}", total=meta["step"])
            record = packed.unpack(dest, run, lambda done: bar.update(task, completed=done))
    except rundir.RunDirError as err:
        raise UserError(str(err)) from None
    if record["bit_identical"]:
        same = "bit-identical to the packed one"
    else:
        same = "NOT bit-identical to the packed one (another machine or library version: it goes on statistically)"
    typer.echo(f"unpacked {run} at step {record['step']}: replay buffer {same}; continue: tbench train --resume {run}")
