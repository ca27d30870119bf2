"""The live terminal view of a session (rich Live): streams, angle, displacement, rotations,
the relay's duty, the thermal budget, events and marks. Without a terminal (CI, pipes) it
prints a one-line status now and then instead of redrawing."""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from types import TracebackType

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from rig.session.monitor import MonitorSnapshot, SessionMonitor

PLAIN_STATUS_INTERVAL_S = 5.0


@dataclass
class ThermalFigures:
    heated_s: float
    max_on_s: float
    counting: str  # "output_on" or "relay_on"
    rest_remaining_s: float


@dataclass
class SessionStatus:
    """What the runner (or replay) reports beside the stream figures."""

    title: str
    duration_s: float
    phase: str = "starting"
    output_on: bool = False
    origin_s: float | None = None  # session time the duration counts from (output-on)
    thermal: ThermalFigures | None = None
    events: deque[str] = field(default_factory=lambda: deque(maxlen=6))
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def set(self, **changes: object) -> None:
        with self.lock:
            for name, value in changes.items():
                setattr(self, name, value)

    def add_event(self, time_s: float, text: str) -> None:
        with self.lock:
            self.events.append(f"{time_s:8.2f} s  {text}")


def _number(value: float, spec: str, unit: str = "") -> str:
    return "—" if value != value or math.isinf(value) else f"{value:{spec}}{unit}"


def render(snapshot: MonitorSnapshot, status: SessionStatus) -> Group:
    with status.lock:
        events = list(status.events)
        thermal = status.thermal
        phase, output_on = status.phase, status.output_on
        title, duration, origin = status.title, status.duration_s, status.origin_s
    elapsed = 0.0 if origin is None else max(0.0, snapshot.session_time_s - origin)
    progress = min(1.0, elapsed / duration) if duration > 0 else 0.0
    header = Text.assemble(
        (f"{title}  ", "bold"),
        (f"{phase}  ", "cyan"),
        ("OUTPUT ON" if output_on else "output off", "bold red" if output_on else "green"),
        f"   {elapsed:7.1f} / {duration:.0f} s  ({progress:4.0%})",
    )
    streams = Table(box=None, pad_edge=False, expand=False)
    for column in ("stream", "rate", "samples", "dropped", "flagged"):
        streams.add_column(column, justify="right" if column != "stream" else "left")
    for name, figures in (("encoder", snapshot.angle), ("laser", snapshot.laser)):
        streams.add_row(
            name,
            _number(figures.rate_hz, ".0f", " Hz"),
            str(figures.samples),
            Text(str(figures.dropped), style="bold red" if figures.dropped else ""),
            str(figures.flagged),
        )
    motion = Table(box=None, pad_edge=False, show_header=False)
    motion.add_column()
    motion.add_column(justify="right")
    motion.add_row("angle", _number(snapshot.angle_deg, "+7.1f", "°"))
    motion.add_row("rotations", f"{snapshot.rotations} (net {snapshot.net_rotations:+d})")
    motion.add_row("displacement", _number(snapshot.displacement_mm, "+8.3f", " mm"))
    motion.add_row("relay duty", _number(snapshot.relay_duty * 100, ".0f", " %"))
    if thermal is not None:
        what = "output-on" if thermal.counting == "output_on" else "relay on-time"
        used = f"{thermal.heated_s:.0f} / {thermal.max_on_s:.0f} s {what}"
        if thermal.rest_remaining_s > 0 and not output_on:
            used += f", resting {thermal.rest_remaining_s:.0f} s more"
        motion.add_row("thermal budget", used)
    parts: list[object] = [header, streams, motion]
    if events:
        parts.append(Panel(Text("\n".join(events)), title="events", title_align="left"))
    parts.append(Text("type a note + Enter to mark the moment", style="dim"))
    return Group(*parts)  # type: ignore[arg-type]


def plain_status(snapshot: MonitorSnapshot, status: SessionStatus) -> str:
    origin = status.origin_s
    elapsed = 0.0 if origin is None else max(0.0, snapshot.session_time_s - origin)
    return (
        f"{status.phase} t={elapsed:.1f}/{status.duration_s:.0f}s "
        f"output={'on' if status.output_on else 'off'} "
        f"encoder={snapshot.angle.rate_hz:.0f}Hz/{snapshot.angle.samples}"
        f" drops={snapshot.angle.dropped} "
        f"laser={snapshot.laser.rate_hz:.0f}Hz/{snapshot.laser.samples}"
        f" drops={snapshot.laser.dropped} rotations={snapshot.rotations}"
    )


class LiveView:
    """Context manager: redraws on a terminal, else prints a status line every few seconds."""

    def __init__(
        self,
        monitor: SessionMonitor,
        status: SessionStatus,
        console: Console | None = None,
        enabled: bool | None = None,
    ) -> None:
        self.monitor = monitor
        self.status = status
        self.console = console or Console(stderr=True)
        self.enabled = self.console.is_terminal if enabled is None else enabled
        self._live: Live | None = None
        self._last_plain = 0.0

    def __enter__(self) -> LiveView:
        if self.enabled:
            self._live = Live(
                render(self.monitor.snapshot(), self.status),
                console=self.console,
                refresh_per_second=4,
                transient=False,
            )
            self._live.__enter__()
        return self

    def refresh(self) -> None:
        snapshot = self.monitor.snapshot()
        if self._live is not None:
            self._live.update(render(snapshot, self.status))
        elif time.monotonic() - self._last_plain >= PLAIN_STATUS_INTERVAL_S:
            self._last_plain = time.monotonic()
            print(plain_status(snapshot, self.status), file=sys.stderr, flush=True)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._live is not None:
            self._live.update(render(self.monitor.snapshot(), self.status))
            self._live.__exit__(exc_type, exc, traceback)
            self._live = None
