"""How well a twin session's streams share one clock: each recorded sample's synchronized time
against the time the twin really took it (its ground truth), per stream and between the
encoder and the laser. The issue's target is an inter-stream alignment error below 0.5 ms.

A sample's error is its recorded time minus its true time, both on the session clock. The
encoder's samples are found in the truth by their device time (the board's clock, exact in
the stream); the laser's by their recorded sample numbers, offset to where the first one was
truly taken (`laser_rows`). The inter-stream error at an encoder sample is its
error minus the laser's error at the same true time (the laser's errors, a smooth function of
time, interpolated between its samples): what a plot of angle against displacement is off by."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rig.session_data import SessionData

# The first laser value's recorded time is this near its true one (session s: a starved host
# and a young clock fit can put it seconds late, ten times that with twins at 10x).
PLACING_WINDOW_S = 10.0
PREFIX_VALUES = 64  # the first recorded values every candidate offset is checked against


class AlignmentError(ValueError):
    """The recording cannot be matched with the truth (samples lost, or another session)."""


@dataclass(frozen=True)
class StreamError:
    """Recorded minus true time of one stream's samples [ms]."""

    samples: int
    median_ms: float  # signed: the stream's offset
    p99_abs_ms: float
    max_abs_ms: float

    @staticmethod
    def of(error_s: np.ndarray) -> StreamError:
        magnitude = np.abs(error_s) * 1e3
        return StreamError(
            samples=len(error_s),
            median_ms=float(np.median(error_s) * 1e3),
            p99_abs_ms=float(np.percentile(magnitude, 99)),
            max_abs_ms=float(magnitude.max()),
        )


@dataclass(frozen=True)
class Alignment:
    encoder: StreamError
    laser: StreamError
    compared: int  # encoder samples within the laser's span
    p99_ms: float  # of |encoder error − laser error| at the encoder's samples
    max_ms: float

    def summary(self) -> str:
        return (
            f"inter-stream alignment: max {self.max_ms:.3f} ms, p99 {self.p99_ms:.3f} ms over "
            f"{self.compared} encoder samples; encoder error median {self.encoder.median_ms:+.3f}"
            f" ms (p99 |e| {self.encoder.p99_abs_ms:.3f}, max {self.encoder.max_abs_ms:.3f}); "
            f"laser error median {self.laser.median_ms:+.3f} ms (p99 |e| "
            f"{self.laser.p99_abs_ms:.3f}, max {self.laser.max_abs_ms:.3f})"
        )


def twin_alignment(
    data: SessionData,
    encoder_truth: dict[str, np.ndarray],
    laser_truth: dict[str, np.ndarray],
    session_ns_of_plant: Callable[[np.ndarray], np.ndarray],
    since_s: float = 0.0,
) -> Alignment:
    """The alignment of a recording of twins with their truth (`TwinRig.truth()`: `.encoder`
    from the board's last boot, `.laser`). `session_ns_of_plant` maps plant times to the
    session clock's ns; only samples truly taken `since_s` or later (session s) count."""
    if data.angle is None or data.displacement is None:
        raise AlignmentError("the recording needs both the encoder and the laser stream")

    def session_s(plant_s: np.ndarray) -> np.ndarray:
        ns = np.asarray(session_ns_of_plant(np.asarray(plant_s, dtype=np.float64)))
        return (ns - data.start_time_ns) * 1e-9

    encoder_error, encoder_true = _encoder_errors(data, encoder_truth, session_s)
    laser_error, laser_true = _laser_errors(data, laser_truth, session_s)
    encoder_keep, laser_keep = encoder_true >= since_s, laser_true >= since_s
    encoder_error, encoder_true = encoder_error[encoder_keep], encoder_true[encoder_keep]
    laser_error, laser_true = laser_error[laser_keep], laser_true[laser_keep]
    if len(encoder_error) < 2 or len(laser_error) < 2:
        raise AlignmentError(f"too few samples after {since_s:g} s to compare")
    order = np.argsort(laser_true)
    laser_true_sorted, laser_error_sorted = laser_true[order], laser_error[order]
    inside = (encoder_true >= laser_true_sorted[0]) & (encoder_true <= laser_true_sorted[-1])
    if not inside.any():
        raise AlignmentError("the two streams do not overlap in time")
    between = np.abs(
        encoder_error[inside]
        - np.interp(encoder_true[inside], laser_true_sorted, laser_error_sorted)
    )
    return Alignment(
        encoder=StreamError.of(encoder_error),
        laser=StreamError.of(laser_error),
        compared=int(inside.sum()),
        p99_ms=float(np.percentile(between, 99) * 1e3),
        max_ms=float(between.max() * 1e3),
    )


def _encoder_errors(
    data: SessionData,
    truth: dict[str, np.ndarray],
    session_s: Callable[[np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """(recorded − true time, true time) of each recorded encoder sample, matched by its device
    time in µs (exact for both protocols: µs frames, ms lines)."""
    assert data.angle is not None
    recorded = np.round(data.angle.device_time * 1e6).astype(np.int64)
    sent = np.round(np.asarray(truth["device_time_s"]) * 1e6).astype(np.int64)
    order = np.argsort(sent, kind="stable")
    where = np.clip(np.searchsorted(sent[order], recorded), 0, len(sent) - 1)
    rows = order[where]
    matched = sent[rows] == recorded
    if matched.mean() < 0.99:
        raise AlignmentError(
            f"only {matched.mean():.1%} of the recorded encoder samples are in the truth"
        )
    true_s = session_s(np.asarray(truth["t_sample"])[rows[matched]])
    return data.angle.time[matched] - true_s, true_s


def laser_rows(
    data: SessionData,
    truth: dict[str, np.ndarray],
    session_s: Callable[[np.ndarray], np.ndarray],
) -> np.ndarray:
    """The row of each recorded laser value among the values the sensor sent. The recorded
    sample numbers fix the rows but for one offset; the offsets that put the first value
    within `PLACING_WINDOW_S` of its true time, and every recorded value on a sent one equal
    to it, are candidates, and the one whose times agree best with the truth is taken (a
    support at rest sends runs of equal values, so values alone cannot place them)."""
    assert data.displacement is not None
    stream = data.displacement
    sent = np.asarray(truth["sent"], dtype=bool)
    digits = np.asarray(truth["digits"])[sent].astype(np.int64)
    taken_s = session_s(np.asarray(truth["t_sample"])[sent])
    if len(stream.digits) < 2 or len(digits) < len(stream.digits):
        raise AlignmentError("too few laser values to place them in what the sensor sent")
    steps = np.diff(stream.device_time)
    period = float(np.median(steps[steps > 0]))
    relative = np.round((stream.device_time - stream.device_time[0]) / period).astype(np.int64)
    recorded = np.asarray(stream.digits, dtype=np.int64)
    near = int(np.searchsorted(taken_s, stream.time[0] - PLACING_WINDOW_S))
    far = min(
        int(np.searchsorted(taken_s, stream.time[0] + PLACING_WINDOW_S, side="right")),
        len(digits) - int(relative[-1]),
    )
    if far <= near:
        raise AlignmentError("the recorded laser values do not fit in what the sensor sent")
    # Offsets whose first values match (cheap, all at once), then each checked whole.
    head = min(PREFIX_VALUES, int(np.searchsorted(relative, relative[0] + PREFIX_VALUES)))
    prefix = relative[:head]
    stretch = digits[near : far + int(prefix[-1])]
    shifted = np.lib.stride_tricks.sliding_window_view(stretch, int(prefix[-1]) + 1)
    starts = near + np.flatnonzero((shifted[:, prefix] == recorded[:head]).all(axis=1))
    best: tuple[float, int] | None = None
    for start in starts[starts < far].tolist():
        rows = start + relative
        if not np.array_equal(digits[rows], recorded):
            continue
        error = float(np.median(np.abs(stream.time - taken_s[rows])))
        if best is None or error < best[0]:
            best = (error, start)
    if best is None:
        raise AlignmentError("the recorded laser values are not the ones sent at their numbers")
    return best[1] + relative


def _laser_errors(
    data: SessionData,
    truth: dict[str, np.ndarray],
    session_s: Callable[[np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """(recorded − true time, true time) of each recorded laser value (`laser_rows`)."""
    assert data.displacement is not None
    rows = laser_rows(data, truth, session_s)
    sent = np.asarray(truth["sent"], dtype=bool)
    true_s = session_s(np.asarray(truth["t_sample"])[sent][rows])
    return data.displacement.time - true_s, true_s
