"""The campaign's live progress on the terminal (rich Live): runs and cells done and to do, what
is happening now (a run recording, a rest counting down, a prompt), the time left including the
rests, and the last run's regime. Without a terminal it prints a line at each change instead."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

from rich.console import Console
from rich.live import Live
from rich.panel import Panel
from rich.table import Table


@dataclass
class Figures:
    runs_done: int = 0
    runs_total: int = 0
    cells_done: int = 0
    cells_total: int = 0
    now: str = "starting"
    rest_until_monotonic: float | None = None  # a rest under way ends then
    recording_until_monotonic: float | None = None  # the run under way records until then
    time_left_s: float | None = None  # at the moment it was estimated
    rests_left_s: float = 0.0  # of which rests
    estimated_at_monotonic: float = 0.0
    last_run: str = "—"


def clock_text(seconds: float) -> str:
    seconds = max(0.0, seconds)
    minutes, rest = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{rest:02d}" if hours else f"{minutes}:{rest:02d}"


class CampaignProgress:
    """Thread-safe figures and their display; `update(...)` from the campaign's loop."""

    def __init__(self, title: str, console: Console, live: bool | None = None) -> None:
        self.title = title
        self.console = console
        self.live = console.is_terminal if live is None else live
        self.figures = Figures()
        self._lock = threading.Lock()
        self._view: Live | None = None
        self._last_line = ""

    def update(self, **changes: object) -> None:
        with self._lock:
            for name, value in changes.items():
                setattr(self.figures, name, value)
        if not self.live:
            line = self.line()
            if line != self._last_line:
                self.console.print(line, highlight=False, soft_wrap=True)
                self._last_line = line

    def say(self, text: str) -> None:
        """A message above the live view (or a line without one)."""
        self.console.print(text)

    def _time_left(self, figures: Figures) -> str:
        if figures.time_left_s is None:
            return "—"
        left = figures.time_left_s - (time.monotonic() - figures.estimated_at_monotonic)
        rests = f", rests {clock_text(figures.rests_left_s)}" if figures.rests_left_s else ""
        return f"about {clock_text(left)}{rests}"

    def _now(self, figures: Figures) -> str:
        now = time.monotonic()
        if figures.rest_until_monotonic is not None:
            return f"{figures.now}: {clock_text(figures.rest_until_monotonic - now)} left"
        if figures.recording_until_monotonic is not None:
            left = figures.recording_until_monotonic - now
            return f"{figures.now} ({clock_text(left)} to go)" if left > 0 else figures.now
        return figures.now

    def line(self) -> str:
        with self._lock:
            f = self.figures
            return (
                f"{self.title}: runs {f.runs_done}/{f.runs_total}, cells "
                f"{f.cells_done}/{f.cells_total}; {f.now}; time left {self._time_left(f)}; "
                f"last run {f.last_run}"
            )

    def render(self) -> Panel:
        with self._lock:
            f = self.figures
            table = Table.grid(padding=(0, 2))
            table.add_column(style="bold")
            table.add_column()
            table.add_row("runs", f"{f.runs_done} done, {f.runs_total - f.runs_done} to do")
            table.add_row("cells", f"{f.cells_done} done, {f.cells_total - f.cells_done} to do")
            table.add_row("now", self._now(f))
            table.add_row("time left", self._time_left(f))
            table.add_row("last run", f.last_run)
        return Panel(table, title=self.title)

    @contextlib.contextmanager
    def shown(self) -> Iterator[CampaignProgress]:
        if not self.live:
            yield self
            return
        live = Live(
            get_renderable=self.render,
            console=self.console,
            refresh_per_second=4,
            redirect_stdout=False,
            redirect_stderr=False,
        )
        with live as view:
            self._view = view
            try:
                yield self
            finally:
                self._view = None

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """The view stopped while the operator is asked something on the terminal."""
        view = self._view
        if view is None:
            yield
            return
        view.stop()
        try:
            yield
        finally:
            view.start()
