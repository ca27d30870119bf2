"""Passes over the top and the rotation statistics built on them. The pendulum pair hangs in
potential wells centred on θ = 2πm; it goes over the top when θ crosses (2m+1)π. A pass counts
only once θ is `hysteresis` beyond the upright, so encoder noise at the top is not a pass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Passes:
    """Times [s] and directions (+1: θ increasing) of passes over the top."""

    times: np.ndarray
    directions: np.ndarray


@dataclass(frozen=True)
class RotationStats:
    passes: Passes
    rotating_share: float  # share of the time spent in same-direction revolutions [1]
    switches: int  # changes between rotating and not rotating [1]
    mean_rate: float  # (θ_end − θ_start)/duration [rad/s]
    direction: str  # "positive", "negative", "both" or "none"


def passes_over_top(t: np.ndarray, theta: np.ndarray, hysteresis: float) -> Passes:
    """Schmitt-trigger on the well index: the well changes from m to m±1 once θ is past
    (2m±1)π by `hysteresis`."""
    counter = TopPassCounter(hysteresis)
    indices, directions = counter.feed(theta)
    return Passes(np.asarray(t, dtype=float)[indices], directions)


class TopPassCounter:
    """The Schmitt trigger of `passes_over_top`, fed in pieces (a live session's batches):
    `well` is the well θ was last clearly in, from the first sample's."""

    def __init__(self, hysteresis: float) -> None:
        self.width = hysteresis / (2 * np.pi)
        self.well: int | None = None
        self.first_well: int | None = None

    @property
    def net(self) -> int:
        """Passes one way less passes the other so far."""
        return 0 if self.well is None or self.first_well is None else self.well - self.first_well

    def feed(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(indices into `theta`, directions) of the passes in this piece; one index repeats
        when a sample is more than one well on."""
        shifted = (np.asarray(theta, dtype=float) + np.pi) / (2 * np.pi)
        if len(shifted) == 0:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        if self.well is None:
            self.well = self.first_well = int(np.floor(shifted[0]))
        upper = np.floor(shifted - self.width)  # well index if θ is read as low as it could be
        lower = np.floor(shifted + self.width)  # … and as high
        # Only where a reading changes can the well change (the piece's first sample compared
        # with the well it starts in).
        before_upper = np.concatenate(([self.well], upper[:-1]))
        before_lower = np.concatenate(([self.well], lower[:-1]))
        candidates = np.flatnonzero((upper != before_upper) | (lower != before_lower))
        indices: list[int] = []
        directions: list[int] = []
        well = self.well
        for index in candidates:
            if upper[index] > well:  # clearly beyond the top, going up
                now = int(upper[index])
            elif lower[index] < well:
                now = int(lower[index])
            else:
                continue
            indices.extend([int(index)] * abs(now - well))
            directions.extend([1 if now > well else -1] * abs(now - well))
            well = now
        self.well = well
        return np.asarray(indices, dtype=int), np.asarray(directions, dtype=int)


def rotation_stats(
    t: np.ndarray, theta: np.ndarray, hysteresis: float, max_gap: float
) -> RotationStats:
    """Time between two same-direction passes at most `max_gap` apart is time rotating."""
    passes = passes_over_top(t, theta, hysteresis)
    duration = float(t[-1] - t[0])
    gaps = np.diff(passes.times)
    same_way = passes.directions[1:] == passes.directions[:-1]
    rotating_gap = same_way & (gaps <= max_gap)
    rotating_time = float(np.sum(gaps[rotating_gap]))
    # Stretches before the first and after the last pass belong to a rotation that runs on.
    starts_rotating = bool(rotating_gap.size and rotating_gap[0])
    starts_rotating = starts_rotating and passes.times[0] - t[0] <= max_gap
    ends_rotating = bool(rotating_gap.size and rotating_gap[-1])
    ends_rotating = ends_rotating and t[-1] - passes.times[-1] <= max_gap
    if starts_rotating:
        rotating_time += float(passes.times[0] - t[0])
    if ends_rotating:
        rotating_time += float(t[-1] - passes.times[-1])
    # Switches between rotating and not: edges of the runs of rotating gaps, less the ends.
    padded = np.concatenate(([0], rotating_gap.astype(int), [0]))
    switches = int(np.count_nonzero(np.diff(padded))) - int(starts_rotating) - int(ends_rotating)
    signs = set(passes.directions.tolist())
    direction = {frozenset(): "none", frozenset({1}): "positive", frozenset({-1}): "negative"}.get(
        frozenset(signs), "both"
    )
    return RotationStats(
        passes=passes,
        rotating_share=min(1.0, rotating_time / duration) if duration > 0 else 0.0,
        switches=switches,
        mean_rate=float(theta[-1] - theta[0]) / duration if duration > 0 else 0.0,
        direction=direction,
    )
