"""Progress display for a benchmark run: a rich bar on a terminal, nothing otherwise.

The bar shows episodes done out of the total, the ETA, failures and the running mean return
per (agent, game). Piped output (CI logs, ``| tee``) gets no bar at all: a run that is not
watched should not fill logs with redraws.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any, Protocol

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as _RichProgress

__all__ = ["NullProgress", "Progress", "RichProgress", "make_progress"]


class Progress(Protocol):
    """What the runner reports to."""

    def start(self, total: int, done: int) -> None:
        """Begin; ``done`` episodes were already on disk (resumed)."""

    def advance(self, record: Mapping[str, Any]) -> None:
        """One episode finished (ok or failed)."""

    def close(self) -> None:
        """The run ended (normally or not)."""


class NullProgress:
    """Reports nothing."""

    def start(self, total: int, done: int) -> None:
        """Ignore."""

    def advance(self, record: Mapping[str, Any]) -> None:
        """Ignore."""

    def close(self) -> None:
        """Ignore."""


class RichProgress:
    """A rich progress bar on stderr with ETA and running means."""

    def __init__(self) -> None:
        self._bar = _RichProgress(
            TextColumn("[bold]bench"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
            TextColumn("{task.fields[means]}"),
            console=Console(stderr=True),
            transient=False,
        )
        self._task: Any = None
        self._sums: dict[str, list[float]] = {}
        self._failed = 0

    def start(self, total: int, done: int) -> None:
        """Show the bar, already advanced by the resumed episodes."""
        self._bar.start()
        self._task = self._bar.add_task("bench", total=total, completed=done, means="")

    def advance(self, record: Mapping[str, Any]) -> None:
        """Advance and refresh the running means (bounded: one entry per agent x game)."""
        if record.get("status") == "ok":
            key = f"{record['agent']}/{record['game']}"
            acc = self._sums.setdefault(key, [0.0, 0.0])
            acc[0] += float(record.get("return", 0.0))
            acc[1] += 1
        else:
            self._failed += 1
        means = " ".join(f"{k}={s / n:.1f}" for k, (s, n) in sorted(self._sums.items()))
        if self._failed:
            means = f"[red]failed={self._failed}[/red] {means}"
        self._bar.update(self._task, advance=1, means=means[-160:])

    def close(self) -> None:
        """Stop redrawing."""
        self._bar.stop()


def make_progress(quiet: bool | None = None) -> Progress:
    """A rich bar when stderr is a terminal (and not ``quiet``), else :class:`NullProgress`."""
    if quiet is None:
        quiet = not sys.stderr.isatty()
    return NullProgress() if quiet else RichProgress()
