"""The progress bar of an evaluation: label, cells done of total, cells from the cache, ETA."""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class CellProgress:
    """A rich progress bar on stderr while cells run; shows nothing unless `enabled` and the
    console is a terminal (rich's FORCE_COLOR=1 or TTY_COMPATIBLE=1 force one). Cells from
    the cache count as done from the start and do not enter the ETA."""

    def __init__(
        self,
        label: str,
        total: int,
        cached: int,
        enabled: bool,
        console: Console | None = None,
    ) -> None:
        console = console or Console(stderr=True)
        self.shown = enabled and console.is_terminal and total > 0
        self._bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("cells ({task.fields[cached]} cached)"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=console,
            redirect_stdout=False,
            redirect_stderr=False,
            disable=not self.shown,
        )
        self._task: TaskID = self._bar.add_task(
            label or "cells", total=total, completed=cached, cached=cached
        )

    def advance(self) -> None:
        """One more cell finished."""
        self._bar.advance(self._task)

    def __enter__(self) -> CellProgress:
        self._bar.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self._bar.stop()
