"""Live mapping of a device clock onto the host clock, for the live view and for scheduling.

Each incoming batch of (device time, receive time) pairs is reduced to one floor point per
`block_s` of device time (the least-delayed sample). Every `refit_interval_s` of device time the
line is refitted: its slope is that of the lower envelope of the floor points of the last
`window_s` where it spans their middle (the line under all of them that is highest there: the
latency above the floor is one-sided, so the few least-delayed points carry the slope, and a
stretch of high latency, such as the backlog a stream starts with, does not tilt it; the slope
matters because the line is extrapolated), its offset by the lowest floor point of the last
`offset_window_s`. It is lowered at once if a sample arrives before it (no sample can arrive
before it was sent: ArduPilot's JitterCorrection rule). Until the floor spans
`min_slope_span_s` only the offset is tracked (slope 1). A device reset or clock jump starts
the fit again.

The times returned never run backwards, within a batch or across batches (a refit or a lowered
line would otherwise map a sample before one already handed out): a sample the current line
puts before its predecessor is held at the predecessor's time (plus `min_step_ns`), which is
the least change that keeps the order (LSL's monotonize); every other sample keeps its mapped
time. `max_held_s` says how far samples were held at most."""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np

from rig.sync.clock_fit import segment_starts
from rig.sync.envelope import Line, envelope_line, floor_line

# Largest clock error believed (a ceramic resonator is within about 0.5 %).
MAX_SKEW = 0.02


class OnlineClockSync:
    def __init__(
        self,
        *,
        window_s: float = 30.0,
        block_s: float = 0.05,
        refit_interval_s: float = 0.5,
        min_slope_span_s: float = 0.2,
        offset_window_s: float = 5.0,
        break_s: float = 0.5,
        transport_delay_s: float = 0.0,
        min_step_ns: int = 0,
    ) -> None:
        """`min_step_ns`: the least step between consecutive returned times (0: equal times
        allowed, 1: strictly increasing, so a recording keeps the stream's order by time)."""
        if not (window_s > 0 and block_s > 0 and refit_interval_s > 0 and break_s > 0):
            raise ValueError("window_s, block_s, refit_interval_s and break_s must be > 0")
        if min_step_ns < 0:
            raise ValueError(f"min_step_ns must be >= 0 (got {min_step_ns})")
        self.window_s = window_s
        self.block_s = block_s
        self.refit_interval_s = refit_interval_s
        self.break_s = break_s
        self.min_slope_span_s = min_slope_span_s
        self.offset_window_s = offset_window_s
        self.transport_delay_s = transport_delay_s
        self.min_step_ns = min_step_ns
        self.resets = 0  # how many times the device clock broke and the fit restarted
        self.max_held_s = 0.0  # the most a returned time was held back from its mapping
        self._host_ref_ns: int | None = None
        self._last_returned_ns: int | None = None
        self._restart()

    def _restart(self) -> None:
        self._floor: deque[tuple[float, float]] = deque()  # completed blocks (x, y)
        self._pending_block: int | None = None  # block number of the open block
        self._pending_point: tuple[float, float] = (0.0, 0.0)
        self._line: Line | None = None
        self._last_refit_x = -np.inf
        self._last: tuple[float, float] | None = None  # last (device s, host s)

    @property
    def ready(self) -> bool:
        return self._line is not None

    @property
    def span_s(self) -> float:
        """Device seconds covered by the floor points the slope is fitted to."""
        if not self._floor:
            return 0.0
        return self._pending_point[0] - self._floor[0][0]

    @property
    def skew_ppm(self) -> float:
        """Current estimate of the device clock error (positive: the device runs slow)."""
        return 0.0 if self._line is None else (self._line.slope - 1.0) * 1e6

    def update(self, device_s: np.ndarray, receive_ns: np.ndarray) -> np.ndarray:
        """Take in a batch and return its samples' synchronized host-epoch ns, non-decreasing
        from the times returned before (see the module's notes)."""
        device_s = np.asarray(device_s, dtype=np.float64).reshape(-1)
        receive_ns = np.asarray(receive_ns, dtype=np.int64).reshape(-1)
        if len(device_s) != len(receive_ns):
            raise ValueError("device_s and receive_ns differ in length")
        if len(device_s) == 0:
            return np.empty(0, dtype=np.int64)
        if not np.isfinite(device_s).all():
            raise ValueError("device times must be finite (drop undecodable samples first)")
        if self._host_ref_ns is None:
            self._host_ref_ns = int(receive_ns[0])
        host_s = (receive_ns - self._host_ref_ns) * 1e-9 - self.transport_delay_s
        if self._last is not None:
            breaks = (
                segment_starts(
                    np.concatenate([[self._last[0]], device_s]),
                    np.concatenate([[self._last[1]], host_s]),
                    self.break_s,
                )[1:]
                - 1
            )
        else:
            breaks = segment_starts(device_s, host_s, self.break_s)[1:]
        bounds = [0, *breaks.tolist(), len(device_s)]
        mapped = np.empty(len(device_s))
        for first, stop in itertools.pairwise(bounds):
            if first in breaks:
                self.resets += 1
                self._restart()
            if stop > first:
                mapped[first:stop] = self._take(device_s[first:stop], host_s[first:stop])
        return self._monotonic(self._host_ref_ns + np.round(mapped * 1e9).astype(np.int64))

    def _monotonic(self, mapped_ns: np.ndarray) -> np.ndarray:
        """out_i = max(mapped_i, out_(i-1) + min_step): with z_i = out_i − i·step this is a
        running maximum of mapped_i − i·step."""
        steps = self.min_step_ns * np.arange(len(mapped_ns), dtype=np.int64)
        shifted = mapped_ns - steps
        if self._last_returned_ns is not None:
            shifted[0] = max(int(shifted[0]), self._last_returned_ns + self.min_step_ns)
        returned = np.maximum.accumulate(shifted) + steps
        self.max_held_s = max(self.max_held_s, float(np.max(returned - mapped_ns)) * 1e-9)
        self._last_returned_ns = int(returned[-1])
        return returned

    def to_host_ns(self, device_s: np.ndarray) -> np.ndarray:
        """Map device times with the current line (e.g. samples that share a stream's clock);
        not held monotonic against what `update` returned."""
        if self._line is None or self._host_ref_ns is None:
            raise RuntimeError("no clock estimate yet: call update() with samples first")
        return self._host_ref_ns + np.round(self._line(device_s) * 1e9).astype(np.int64)

    def _fit(self, prior_slope: float) -> Line:
        points = [*self._floor, self._pending_point]
        fx = np.array([p[0] for p in points])
        fy = np.array([p[1] for p in points])
        recent = fx[-1] - self.offset_window_s
        if fx[-1] - fx[0] >= self.min_slope_span_s:
            slope = envelope_line(fx, fy).slope
            if abs(slope - 1.0) <= MAX_SKEW:
                return floor_line(fx, fy, slope=slope, offset_from=recent)
        return floor_line(fx, fy, slope=prior_slope, offset_from=recent)

    def _take(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        slope = 1.0 if self._line is None else self._line.slope
        residual = y - slope * x
        blocks = np.floor(x / self.block_s).astype(np.int64)
        # The lowest point of each block in this batch (x is increasing within a segment).
        change = np.flatnonzero(np.diff(blocks)) + 1
        starts = np.concatenate([[0], change])
        for block, start, stop in zip(
            blocks[starts].tolist(), starts.tolist(), [*change.tolist(), len(x)], strict=True
        ):
            lowest = start + int(np.argmin(residual[start:stop]))
            point = (float(x[lowest]), float(y[lowest]))
            if block == self._pending_block:
                held_x, held_y = self._pending_point
                if point[1] - slope * point[0] < held_y - slope * held_x:
                    self._pending_point = point
                continue
            if self._pending_block is not None:
                self._floor.append(self._pending_point)
            self._pending_block, self._pending_point = block, point
        newest = float(x[-1])
        while self._floor and self._floor[0][0] < newest - self.window_s:
            self._floor.popleft()
        # Refit often while the estimate is young (its error shrinks as the span grows).
        age = newest - (self._floor[0][0] if self._floor else self._pending_point[0])
        interval = min(self.refit_interval_s, 0.1 * age)
        if self._line is None or newest - self._last_refit_x >= interval:
            self._line = self._fit(slope)
            self._last_refit_x = newest
        lowest_residual = float(np.min(y - self._line(x)))
        if lowest_residual < 0:
            self._line = Line(
                self._line.x_ref, self._line.y_ref + lowest_residual, self._line.slope
            )
        self._last = (float(x[-1]), float(y[-1]))
        return self._line(x)
