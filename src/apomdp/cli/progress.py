"""Progress bars on stderr (silent when stderr is not a terminal)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from apomdp.experiments.grid import display_label

ProgressFn = Callable[[int, int], None]


@contextmanager
def progress_bars(enabled: bool | None = None) -> Iterator[Callable[[str], ProgressFn]]:
    """Yield a factory ``task(label) -> update(done, total)``.

    Bars are drawn on stderr only if ``enabled`` (default: stderr is a terminal); a
    condition label's ``n=100`` reads ``iterations=100`` there.
    """
    show = sys.stderr.isatty() if enabled is None else enabled
    if not show:
        yield lambda label: lambda done, total: None
        return
    # imported here: rich costs ~40 ms, and most runs are not on a terminal
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    ) as bar:

        def factory(label: str) -> ProgressFn:
            task = bar.add_task(display_label(label), total=None)

            def update(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            return update

        yield factory
