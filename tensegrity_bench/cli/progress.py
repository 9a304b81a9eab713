"""The one progress-bar layout the long-running commands share (rich), with plain lines off a terminal."""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

LINE_EVERY_S = 30.0  # off a terminal (a log file, CI), one plain progress line at most this often


class _Progress(Progress):
    """A rich Progress that, when its console is not a terminal, also prints a plain line now and then.

    A redirected bar draws nothing until it ends, so a long eval or training run written to a log
    would be silent for minutes; these lines say how far it is.
    """

    def __init__(self, *columns: Any, **kwargs: Any) -> None:
        super().__init__(*columns, **kwargs)
        self._last_line = time.monotonic()

    def update(self, task_id: Any, **kwargs: Any) -> None:  # type: ignore[override]
        super().update(task_id, **kwargs)
        self._line(task_id)

    def advance(self, task_id: Any, advance: float = 1) -> None:
        super().advance(task_id, advance)
        self._line(task_id)

    def _line(self, task_id: Any) -> None:
        now = time.monotonic()
        if self.console.is_terminal or now - self._last_line < LINE_EVERY_S:
            return
        self._last_line = now
        task = self._tasks[task_id]
        share = f" ({100 * task.completed / task.total:.0f} %)" if task.total else ""
        self.console.print(
            f"{task.description}: {task.completed:,.0f} / {task.total or 0:,.0f}{share}, "
            f"{task.elapsed or 0:.0f} s elapsed",
            highlight=False,
        )


def progress_bar(console: Console | None = None, transient: bool = False, auto_refresh: bool = True) -> Progress:
    """Description, bar, done/total, elapsed and remaining time.

    ``auto_refresh=False`` starts no refresh thread: the bar redraws when it is updated with
    ``refresh=True`` (the eval uses it, so that its worker processes can be forked). Off a terminal
    it also prints a plain progress line at most every ``LINE_EVERY_S`` seconds.
    """
    return _Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=transient,
        auto_refresh=auto_refresh,
    )
