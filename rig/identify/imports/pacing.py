"""Line times of the legacy sketch finer than its millisecond stamps.

The sketch stamps each line with `millis()`: whole milliseconds, and a count that Timer0
advances every 1.024 ms with a double step now and then. A stamp is therefore up to about
1 ms behind the moment it was read (0.3 ms RMS), which on a pendulum swinging at 10 rad/s is
3 mrad of angle: more than the encoder's own quantisation. The loop itself runs at a steady
pace (one pass per line, a few ms each, set by the read-outs and the serial output), so a
moving straight line through the stamps against the line number gives each line's time to a
few tens of µs. Stretches where the pace breaks (lines lost in bulk, a stall of the port, a
board reset) are fitted separately. What stays is the stamps' mean lag behind the true
reading times, a constant the alignment with the laser absorbs."""

from __future__ import annotations

import itertools

import numpy as np

HALF_WINDOW_LINES = 32  # lines on each side of the moving line (about ±0.09 s at 370/s)
PACE_BREAK_S = 0.005  # a step this far from the steady pace starts a new stretch


def _stretches(stamps: np.ndarray, lines: np.ndarray) -> list[slice]:
    steps = np.diff(stamps)
    line_steps = np.diff(lines)
    pace = float(np.median(steps / np.maximum(line_steps, 1)))
    breaks = (
        np.flatnonzero((line_steps <= 0) | (np.abs(steps - pace * line_steps) > PACE_BREAK_S)) + 1
    )
    bounds = [0, *breaks.tolist(), len(stamps)]
    return [slice(a, b) for a, b in itertools.pairwise(bounds)]


def _moving_line(x: np.ndarray, y: np.ndarray, half: int) -> np.ndarray:
    """Each y replaced by the least-squares line through its ±half neighbours (by index),
    evaluated at its x (fewer neighbours near the ends)."""
    n = len(x)
    if n < 3:
        return y.copy()
    x0, y0 = x - x[0], y - y[0]  # small numbers keep the sums exact enough

    def window_sums(values: np.ndarray) -> np.ndarray:
        total = np.concatenate(([0.0], np.cumsum(values)))
        lo = np.clip(np.arange(n) - half, 0, n)
        hi = np.clip(np.arange(n) + half + 1, 0, n)
        return total[hi] - total[lo]

    count = window_sums(np.ones(n))
    sx, sy = window_sums(x0), window_sums(y0)
    sxx, sxy = window_sums(x0 * x0), window_sums(x0 * y0)
    spread = count * sxx - sx * sx
    slope = np.where(spread > 0, (count * sxy - sx * sy) / np.where(spread > 0, spread, 1.0), 0.0)
    intercept = (sy - slope * sx) / count
    return y[0] + intercept + slope * x0


def paced_times(
    stamps: np.ndarray, lines: np.ndarray, half_window: int = HALF_WINDOW_LINES
) -> np.ndarray:
    """[s] each line's time from its stamp [s] and its line number (lines the decoder
    dropped still count, so the pace holds across them)."""
    stamps = np.asarray(stamps, dtype=float)
    lines = np.asarray(lines, dtype=float)
    if len(stamps) < 3:
        return stamps.copy()
    out = np.empty_like(stamps)
    for stretch in _stretches(stamps, lines):
        out[stretch] = _moving_line(lines[stretch], stamps[stretch], half_window)
    return out
