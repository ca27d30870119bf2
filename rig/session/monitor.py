"""What the live view shows, computed from the streams as they arrive: each stream's rate and
drops, the latest angle and displacement, rotations counted and the relay's measured duty.
The runner feeds it from the instruments' batches and `rig replay` from a recorded file, so
both show the same figures for the same samples."""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from rig.analysis.rotation import TopPassCounter
from rig.analysis.settings import AnalysisSettings

# How far past the upright the angle must be for a pass over the top to count (far beyond the
# encoder's noise: a 10-bit count is 0.006 rad): the analysis's own, so both count alike.
TOP_HYSTERESIS_RAD: float = AnalysisSettings.model_fields["top_hysteresis"].default
RATE_WINDOW_S = 2.0  # rates and duty are measured over this much of the most recent data
# Consecutive relay samples further apart than this leave the time between them unseen: a
# gap in the data is not evidence that the relay held still [session s].
SEEN_GAP_S = 0.05


@dataclass
class StreamFigures:
    samples: int = 0
    dropped: int = 0
    flagged: int = 0  # samples the instrument marked bad (laser error codes)
    rate_hz: float = 0.0
    last_time_s: float = math.nan


@dataclass
class MonitorSnapshot:
    """A consistent copy of the figures for one redraw."""

    angle: StreamFigures
    laser: StreamFigures
    angle_deg: float  # latest angle, wrapped to ±180° (0 hanging)
    rotations: int  # passes over the top, either direction
    net_rotations: int  # signed: + one way, − the other
    displacement_mm: float  # latest good displacement
    relay_duty: float  # fraction of switching samples on over the rate window
    switching_level: int  # the latest relay signal (0 off, 1 on; 0 before any sample)
    relay_seen_s: float  # session time the relay signal has been observed, gaps excluded
    relay_seen_at_change_s: float  # relay_seen_s at its latest change of level
    relay_seen_at_mark_s: float | None  # relay_seen_s at the marked time (None: not reached)
    session_time_s: float  # latest sample of any stream [s]


class _RateWindow:
    """Samples per second over the most recent `RATE_WINDOW_S` of stream time."""

    def __init__(self) -> None:
        self._chunks: deque[tuple[float, int]] = deque()
        self._counted = 0  # samples of every chunk but the oldest (kept, not re-summed)

    def add(self, end_time_s: float, count: int) -> float:
        if self._chunks:
            self._counted += count
        self._chunks.append((end_time_s, count))
        while self._chunks and end_time_s - self._chunks[0][0] > RATE_WINDOW_S:
            self._chunks.popleft()
            self._counted -= self._chunks[0][1] if self._chunks else 0
        if len(self._chunks) < 2:
            return 0.0
        span = end_time_s - self._chunks[0][0]
        return self._counted / span if span > 0 else 0.0


@dataclass
class _AngleTracker:
    passes: TopPassCounter = field(default_factory=lambda: TopPassCounter(TOP_HYSTERESIS_RAD))
    rotations: int = 0
    switching_level: int | None = None
    last_relay_sample_s: float | None = None
    relay_seen_s: float = 0.0
    relay_seen_at_change_s: float = 0.0
    mark_s: float | None = None
    relay_seen_at_mark_s: float | None = None
    switching_window: deque[tuple[float, int, int]] = field(default_factory=deque)


class SessionMonitor:
    """Thread-safe accumulator of the live figures; `snapshot()` for display."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._angle = StreamFigures()
        self._laser = StreamFigures()
        self._angle_rate = _RateWindow()
        self._laser_rate = _RateWindow()
        self._tracker = _AngleTracker()
        self._angle_deg = math.nan
        self._displacement_mm = math.nan

    def add_angle(
        self,
        time_s: np.ndarray,
        angle_rad: np.ndarray,
        switching: np.ndarray,
        dropped: int = 0,
    ) -> None:
        """Encoder samples: session time [s], the angle from hanging, unwrapped [rad]."""
        with self._lock:
            figures = self._angle
            figures.dropped += dropped
            if len(time_s) == 0:
                return
            figures.samples += len(time_s)
            figures.last_time_s = float(time_s[-1])
            figures.rate_hz = self._angle_rate.add(float(time_s[-1]), len(time_s))
            self._track_rotations(np.asarray(angle_rad, dtype=np.float64))
            self._track_switching(np.asarray(time_s, dtype=np.float64), np.asarray(switching))

    def _track_rotations(self, angle_rad: np.ndarray) -> None:
        tracker = self._tracker
        # The top is at ±π; a pass counts once the angle is clearly past it, so the encoder's
        # noise while the pendulum hovers upright is not counted as passes.
        _, directions = tracker.passes.feed(angle_rad)
        tracker.rotations += len(directions)
        self._angle_deg = math.degrees(math.remainder(float(angle_rad[-1]), 2 * math.pi))

    def _track_switching(self, time_s: np.ndarray, switching: np.ndarray) -> None:
        tracker = self._tracker
        levels = (switching != 0).astype(np.int8)
        previous = levels[0] if tracker.switching_level is None else tracker.switching_level
        start = time_s[0] if tracker.last_relay_sample_s is None else tracker.last_relay_sample_s
        steps = np.diff(np.concatenate([[start], time_s]))
        seen = tracker.relay_seen_s + np.cumsum(np.where(steps <= SEEN_GAP_S, steps, 0.0))
        changes = np.flatnonzero(np.diff(np.concatenate([[previous], levels])))
        if len(changes):
            tracker.relay_seen_at_change_s = float(seen[changes[-1]])
        if tracker.mark_s is not None and tracker.relay_seen_at_mark_s is None:
            reached = np.flatnonzero(time_s >= tracker.mark_s)
            if len(reached):
                tracker.relay_seen_at_mark_s = float(seen[reached[0]])
        tracker.relay_seen_s = float(seen[-1])
        tracker.last_relay_sample_s = float(time_s[-1])
        tracker.switching_level = int(levels[-1])
        end_time_s = float(time_s[-1])
        window = tracker.switching_window
        window.append((end_time_s, int(np.count_nonzero(levels)), len(levels)))
        while window and end_time_s - window[0][0] > RATE_WINDOW_S:
            window.popleft()

    def mark_relay(self, time_s: float) -> None:
        """Start measuring the relay from session time `time_s` (an output-on or -off): the
        samples before it may still be on their way, so the mark is set when they arrive."""
        with self._lock:
            self._tracker.mark_s = time_s
            self._tracker.relay_seen_at_mark_s = None

    def add_displacement(
        self, time_s: np.ndarray, displacement_mm: np.ndarray, flags: np.ndarray, dropped: int = 0
    ) -> None:
        """Laser samples: displacement [mm], NaN where `flags` != 0."""
        with self._lock:
            figures = self._laser
            figures.dropped += dropped
            if len(time_s) == 0:
                return
            figures.samples += len(time_s)
            figures.flagged += int(np.count_nonzero(flags))
            figures.last_time_s = float(time_s[-1])
            figures.rate_hz = self._laser_rate.add(float(time_s[-1]), len(time_s))
            good = np.flatnonzero(np.asarray(flags) == 0)
            if len(good):
                self._displacement_mm = float(displacement_mm[good[-1]])

    def snapshot(self) -> MonitorSnapshot:
        with self._lock:
            tracker = self._tracker
            on = sum(item[1] for item in tracker.switching_window)
            total = sum(item[2] for item in tracker.switching_window)
            times = [t for t in (self._angle.last_time_s, self._laser.last_time_s) if t == t]
            return MonitorSnapshot(
                angle=StreamFigures(**vars(self._angle)),
                laser=StreamFigures(**vars(self._laser)),
                angle_deg=self._angle_deg,
                rotations=tracker.rotations,
                net_rotations=tracker.passes.net,
                displacement_mm=self._displacement_mm,
                relay_duty=on / total if total else math.nan,
                switching_level=tracker.switching_level or 0,
                relay_seen_s=tracker.relay_seen_s,
                relay_seen_at_change_s=tracker.relay_seen_at_change_s,
                relay_seen_at_mark_s=tracker.relay_seen_at_mark_s,
                session_time_s=max(times) if times else 0.0,
            )
