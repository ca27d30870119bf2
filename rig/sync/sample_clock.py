"""Timing a stream that has no counter (the ILD1700 laser) from its nominal rate: the sensor's
crystal ticks out one sample every 1/rate, so sample i was taken at T0 + i·dt (NIDAS
TimetagAdjuster). The work is knowing i: samples the driver saw lost are added, samples lost
without trace (bytes dropped in a USB or OS buffer) show up as a lasting step in the floor of
the arrival times and are inferred, and a silence is bridged by the elapsed host time
(flywheel). The true rate (the crystal drifts too) comes out of the clock fit: device time is
i / nominal rate, and host ≈ f(device) as for any device clock."""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

import numpy as np

from rig.sync.clock_fit import ClockFit, fit_clock
from rig.sync.envelope import envelope_line, floor_line, sliding_minimum
from rig.sync.online import OnlineClockSync

RATE_WINDOW_S = 5.0  # windows whose envelope slopes give the robust rate
FLOOR_NOISE_FACTOR = 8.0  # loss threshold in units of the median |floor step|


@dataclass(frozen=True)
class SampleClockFit:
    index: np.ndarray  # int64 sample number from the first sample, losses included
    device_time_s: np.ndarray  # index / nominal rate
    clock: ClockFit  # host mapping of device_time_s (host_time_ns are the synced times)
    inferred_losses: tuple[tuple[int, int], ...]  # (position in the input, samples lost before)
    reported_lost: int  # losses the driver reported (dropped_before)
    overcount_events: int  # lasting steps down in the floor: indices counted too high (not fixed)
    rate_hz: float  # the true sample rate on the host clock

    @property
    def inferred_lost(self) -> int:
        return sum(count for _, count in self.inferred_losses)


def fit_sample_clock(
    arrival_ns: np.ndarray,
    nominal_rate_hz: float,
    *,
    dropped_before: np.ndarray | None = None,
    initial_index: np.ndarray | None = None,
    transport_delay_s: float = 0.0,
    silence_s: float = 0.5,
    loss_window_s: float = 2.0,
    window_s: float = 20.0,
) -> SampleClockFit:
    """Offline sample numbering and clock fit for a counter-less fixed-rate stream.

    `arrival_ns`: host arrival time of each sample (after `grouped_arrival_times_ns`).
    `dropped_before`: samples the driver knows were lost just before each sample.
    `initial_index`: a numbering to start from instead (e.g. the recorded device times ×
    nominal rate), refined by the same loss inference."""
    if not nominal_rate_hz > 0:
        raise ValueError(f"nominal_rate_hz must be > 0 (got {nominal_rate_hz})")
    arrival_ns = np.asarray(arrival_ns, dtype=np.int64)
    n = len(arrival_ns)
    if n == 0:
        raise ValueError("fit_sample_clock needs samples")
    nominal_dt = 1.0 / nominal_rate_hz
    host_s = (arrival_ns - arrival_ns[0]) * 1e-9 - transport_delay_s
    if initial_index is not None:
        counted = np.asarray(initial_index, dtype=np.int64) - int(initial_index[0])
    else:
        dropped = (
            np.zeros(n, dtype=np.int64)
            if dropped_before is None
            else np.asarray(dropped_before, dtype=np.int64)
        )
        counted = np.arange(n, dtype=np.int64) + np.cumsum(dropped) - dropped[0]
    reported = int(counted[-1] - (n - 1))
    starts = np.concatenate([[0], np.flatnonzero(np.diff(host_s) > silence_s) + 1, [n]])
    index = np.empty(n, dtype=np.int64)
    losses: list[tuple[int, int]] = []
    overcounts = 0
    rates = []
    for first, stop in itertools.pairwise(starts.tolist()):
        local = counted[first:stop] - counted[first]
        rate, segment_losses, segment_overcounts = _infer_losses(
            local, host_s[first:stop], nominal_dt, loss_window_s
        )
        offset = (
            0
            if first == 0
            else _flywheel(
                index[:first],
                host_s[:first],
                local,
                host_s[first:stop],
                nominal_dt,
                int(counted[first] - counted[first - 1]),
            )
        )
        index[first:stop] = offset + local
        rates.append(rate)
        losses.extend((first + position, count) for position, count in segment_losses)
        overcounts += segment_overcounts
    device_time = index * nominal_dt
    clock = fit_clock(
        device_time,
        arrival_ns,
        transport_delay_s=transport_delay_s,
        window_s=window_s,
        break_s=silence_s + 1.0,
        extra_starts=starts[1:-1].tolist(),
    )
    longest = max(range(len(rates)), key=lambda k: starts[k + 1] - starts[k])
    return SampleClockFit(
        index=index,
        device_time_s=device_time,
        clock=clock,
        inferred_losses=tuple(losses),
        reported_lost=reported,
        overcount_events=overcounts,
        rate_hz=nominal_rate_hz / rates[longest],
    )


def _flywheel(
    index_before: np.ndarray,
    host_before: np.ndarray,
    local_after: np.ndarray,
    host_after: np.ndarray,
    nominal_dt: float,
    counted_step: int,
) -> int:
    """The sample number at which the stream resumes after a silence: where the floor line of
    the end of the stream before meets the floor line of the start after (the crystal kept
    ticking; the lines rest on the least-delayed samples, so latency does not bias the count,
    and their slopes are robust fits, as they are extrapolated across the silence).

    A silence in the arrivals is either the sensor's (nothing sent: the count must move on
    by the silence's length) or the host's (a reader held off for a while: the samples
    waited in the buffers and arrive in a burst, and the count `counted_step` on from the
    last sample is right). The lines cannot tell them apart to the sample, as a backlog
    lifts the floor after a host's stall (on the twins, a 0.6 s stall under load came out
    2 samples long). A sensor's silence moves the lines' count by about the whole gap, a
    host's by about nothing: below half the gap, the count is kept."""
    tail = index_before * nominal_dt >= index_before[-1] * nominal_dt - RATE_WINDOW_S
    before = floor_line(index_before[tail] * nominal_dt, host_before[tail])
    head = local_after * nominal_dt <= RATE_WINDOW_S
    after = floor_line(local_after[head] * nominal_dt, host_after[head])
    resume_host = float(after(0.0))
    resumed = (resume_host - before.y_ref) / before.slope + before.x_ref
    counted = int(index_before[-1]) + max(1, counted_step)
    flywheel = max(int(index_before[-1]) + 1, round(resumed / nominal_dt))
    gap_samples = (host_after[0] - host_before[-1]) / nominal_dt
    return counted if flywheel - counted < 0.5 * gap_samples else flywheel


def _robust_rate(index: np.ndarray, host_s: np.ndarray, nominal_dt: float) -> float:
    """Host seconds per nominal sample interval (in units of the nominal interval): the median
    of the lower-envelope slopes of short windows, so the few windows with a loss step in
    them cannot bias it (a fit across a step would: 1 sample in 30 s is 13 ppm)."""
    x = index * nominal_dt
    duration = x[-1] - x[0]
    if len(x) < 2 or duration <= 0:
        return 1.0
    window = min(RATE_WINDOW_S, duration / 3)
    edges = [*np.searchsorted(x, np.arange(x[0], x[-1] - window / 2, window)).tolist(), len(x)]
    slopes = [
        envelope_line(x[a:b], host_s[a:b]).slope for a, b in itertools.pairwise(edges) if b - a > 2
    ]
    return float(np.median(slopes)) if slopes else envelope_line(x, host_s).slope


def _infer_losses(
    index: np.ndarray, host_s: np.ndarray, nominal_dt: float, loss_window_s: float
) -> tuple[float, list[tuple[int, int]], int]:
    """Add inferred losses to `index` in place; return (rate, [(position, count)], overcounts).

    With the rate known, d = host − rate·index·dt is flat but for latency (>= 0) and steps of
    k·dt after k lost samples. A step shows as the minimum over the next window exceeding the
    minimum over the previous one. Lost sample m of a step is placed just after the last sample
    still below the floor it raised; the first of a step raises it by only one interval, so it
    may be placed up to a few tenths of a second early (those samples then err by one
    interval), and samples that arrived in the same read as the loss cannot be told apart."""
    losses: list[tuple[int, int]] = []
    overcounts = 0
    n = len(index)
    rate = _robust_rate(index, host_s, nominal_dt)
    width = max(9, round(loss_window_s / nominal_dt)) | 1
    if n < 2 * width:
        return rate, losses, overcounts
    half = width // 2
    step = rate * nominal_dt
    positions = np.arange(n)
    d = host_s - rate * nominal_dt * index
    centred = sliding_minimum(d, width)
    ahead = centred[np.minimum(positions + half, n - 1)]
    behind = centred[np.maximum(positions - half, 0)]
    jump = ahead[1:] - behind[:-1]  # jump[j]: across the boundary after sample j
    # Above half an interval and well above the floor's own breathing (USB frame phases move
    # the floor of a window by a fraction of a millisecond).
    threshold = max(0.5 * step, FLOOR_NOISE_FACTOR * float(np.median(np.abs(jump))))
    overcounts = len(_runs(jump < -threshold))
    corrections = np.zeros(n, dtype=np.int64)
    runs = _merge_close(_runs(jump > threshold), width)  # one loss can break up a run
    for number, (run_start, run_stop) in enumerate(runs):
        # The floor on each side as a line (so a small rate error does not bias the step),
        # fitted over up to two windows but not into the neighbouring runs.
        before_start = max(runs[number - 1][1] if number else 0, run_start - 2 * width)
        after_stop = min(runs[number + 1][0] if number + 1 < len(runs) else n, run_stop + 2 * width)
        if run_start - before_start < 3 or after_stop - run_stop < 3:
            continue
        floor_before = envelope_line(
            positions[before_start:run_start].astype(np.float64), d[before_start:run_start]
        )
        floor_after = envelope_line(
            positions[run_stop:after_stop].astype(np.float64), d[run_stop:after_stop]
        )
        middle = (run_start + run_stop) / 2
        total = round(float(floor_after(middle) - floor_before(middle)) / step)
        if total < 1:
            continue
        first = max(0, run_start - width)
        stop = min(n, run_stop + width + 1)
        above = d[first:stop] - floor_before(positions[first:stop])
        # Lost sample m (1..total) goes just after the last sample below the old floor plus
        # (m - 0.5) intervals: no sample after m losses can be that low. Losses close together
        # come out as separate steps.
        lowest_step = np.floor(above / step + 0.5).astype(np.int64) + 1
        last_below = np.full(total + 1, -1, dtype=np.int64)
        usable = (lowest_step >= 1) & (lowest_step <= total)
        np.maximum.at(last_below, lowest_step[usable], np.flatnonzero(usable))
        step_starts = first + 1 + np.maximum.accumulate(last_below)[1:]
        corrections += np.searchsorted(step_starts, positions, side="right")
        locations, counts = np.unique(step_starts, return_counts=True)
        losses.extend(zip(locations.tolist(), counts.tolist(), strict=True))
    index += corrections
    return rate, sorted(losses), overcounts


def _merge_close(runs: list[tuple[int, int]], gap: int) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for start, stop in runs:
        if merged and start - merged[-1][1] < gap:
            merged[-1] = (merged[-1][0], stop)
        else:
            merged.append((start, stop))
    return merged


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of each run of True."""
    padded = np.concatenate([[False], mask, [False]])
    changes = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(changes[0::2].tolist(), changes[1::2].tolist(), strict=True))


class OnlineSampleClock:
    """Live numbering and mapping of a counter-less fixed-rate stream, batch by batch.

    Losses the driver reports advance the index at once; a silence longer than `silence_s` is
    bridged on the elapsed host time; an untraced loss is inferred when the floor of the
    arrival times over the last `loss_window_s` sits at least half an interval above the floor
    of the window before (both measured against the current map, so its offset error cancels),
    and the index jumps from then on. The samples of that window stay mis-numbered here; the
    offline `fit_sample_clock` places the step exactly."""

    def __init__(
        self,
        nominal_rate_hz: float,
        *,
        loss_window_s: float = 2.0,
        silence_s: float = 0.5,
        transport_delay_s: float = 0.0,
        window_s: float = 30.0,
    ) -> None:
        if not nominal_rate_hz > 0:
            raise ValueError(f"nominal_rate_hz must be > 0 (got {nominal_rate_hz})")
        self.nominal_rate_hz = nominal_rate_hz
        self.loss_window_s = loss_window_s
        self.silence_s = silence_s
        self.inferred_lost = 0
        self._sync = OnlineClockSync(
            window_s=window_s, transport_delay_s=transport_delay_s, break_s=silence_s + 1.0
        )
        self._next_index = 0
        self._last_arrival_ns: int | None = None
        # Each batch's least-delayed sample: (arrival ns, device time s), two windows' worth.
        self._floor: deque[tuple[int, float]] = deque()

    @property
    def skew_ppm(self) -> float:
        return self._sync.skew_ppm

    def update(self, arrival_ns: np.ndarray, dropped: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Number and map one batch: returns (device_time_s, synchronized host-epoch ns)."""
        arrival_ns = np.asarray(arrival_ns, dtype=np.int64).reshape(-1)
        if len(arrival_ns) == 0:
            return np.empty(0), np.empty(0, dtype=np.int64)
        dt = 1.0 / self.nominal_rate_hz
        start = self._next_index + int(dropped)
        if self._last_arrival_ns is not None and self._sync.ready:
            elapsed = (int(arrival_ns[0]) - self._last_arrival_ns) * 1e-9
            if elapsed > self.silence_s:
                rate = 1.0 + self._sync.skew_ppm * 1e-6
                start = max(start, self._next_index - 1 + round(elapsed / (rate * dt)))
                self._floor.clear()
        index = start + np.arange(len(arrival_ns))
        if self._sync.ready:
            index += self._untraced_loss(arrival_ns, index * dt, dt)
        device_time = index * dt
        synced = self._sync.update(device_time, arrival_ns)
        self._next_index = int(index[-1]) + 1
        self._last_arrival_ns = int(arrival_ns[-1])
        return device_time, synced

    def _untraced_loss(self, arrival_ns: np.ndarray, device_s: np.ndarray, dt: float) -> int:
        lateness = arrival_ns - self._sync.to_host_ns(device_s)
        least = int(np.argmin(lateness))
        self._floor.append((int(arrival_ns[least]), float(device_s[least])))
        window_ns = round(self.loss_window_s * 1e9)
        newest = int(arrival_ns[-1])
        while self._floor[0][0] < newest - 2 * window_ns:
            self._floor.popleft()
        if (
            self._floor[0][0] > newest - int(1.9 * window_ns)
            or self._sync.span_s < 2 * self.loss_window_s
        ):
            return 0  # not two full windows yet, or no settled slope
        arrival_s = np.array([a - newest for a, _ in self._floor]) * 1e-9
        device = np.array([d for _, d in self._floor])
        current = arrival_s >= -self.loss_window_s
        newest_quarter = arrival_s >= -self.loss_window_s / 4
        if current.all() or not newest_quarter.any():
            return 0
        # The floor of the previous window, extended over the current one along the live slope
        # (well determined over the sync window; a 2 s fit alone would be too noisy).
        slope = 1.0 + self._sync.skew_ppm * 1e-6
        previous_floor = floor_line(device[~current], arrival_s[~current], slope=slope)
        above = arrival_s - previous_floor(device)
        if float(np.min(above[current])) <= 0.5 * dt:
            return 0
        # The whole window is late: the loss lies at or before its start, so its newest quarter
        # is surely after the loss and measures the step.
        count = round(float(np.min(above[newest_quarter])) / dt)
        self.inferred_lost += count
        self._floor.clear()
        return count
