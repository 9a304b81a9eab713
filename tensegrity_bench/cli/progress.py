"""The one progress-bar layout the long-running commands share (rich)."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


def progress_bar(console: Console | None = None, transient: bool = False, auto_refresh: bool = True) -> Progress:
    """Description, bar, done/total, elapsed and remaining time.

    ``auto_refresh=False`` starts no refresh thread: the bar redraws when it is updated with
    ``refresh=True`` (the eval uses it, so that its worker processes can be forked).
    """
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=transient,
        auto_refresh=auto_refresh,
    )
