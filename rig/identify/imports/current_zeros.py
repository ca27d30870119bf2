"""Where the coil's current crosses zero, read off the laser: for relays that stop conducting
only there (thyristor and zero-crossing SSRs), an opening comes up to half a mains period after
its command, at the first current zero after it.

While the coil conducts, the pull ∝ i² ripples at twice the mains frequency with its minima at
the current's zeros, and the support's acceleration (a mass: no phase lag) follows it. The
ripple's phase is measured on each conduction interval (demodulated at 100 Hz), unwrapped
from interval to interval (the mains frequency wanders a little) and smoothed; the current's
zeros are then known at any time between, on the laser's clock."""

from __future__ import annotations

import math

import numpy as np

RIPPLE_HZ = 100.0  # twice the 50 Hz mains
HALF_PERIOD_S = 1.0 / RIPPLE_HZ  # between current zeros
SETTLE_S = 0.02  # [s] at least, after a closing: the current's decaying offset adds 50 Hz
SMOOTHING_INTERVALS = 7  # a moving line through this many intervals' phases


class CurrentZeros:
    """The current's zeros on the laser's clock, from the acceleration's ripple."""

    def __init__(self, times: np.ndarray, phases: np.ndarray) -> None:
        self._times = times
        self._phases = phases

    @classmethod
    def measure(cls, acceleration: np.ndarray, rate: float,
                intervals: list[tuple[float, float]]) -> CurrentZeros | None:
        """From conduction intervals (start, end) [s laser time]; None with too few."""
        times, phases, weights = [], [], []
        for start, end in intervals:
            # The later half: the current's decaying offset (over L/R) is gone by then.
            a = math.ceil((start + max(SETTLE_S, 0.5 * (end - start))) * rate)
            b = math.floor(end * rate)
            if b - a < round(2 * HALF_PERIOD_S * rate) or a < 0 or b > len(acceleration):
                continue
            t = np.arange(a, b) / rate
            segment = acceleration[a:b] - np.mean(acceleration[a:b])
            amplitude = np.sum(segment * np.exp(-2j * math.pi * RIPPLE_HZ * t))
            if not np.isfinite(amplitude) or abs(amplitude) == 0:
                continue
            times.append(0.5 * (t[0] + t[-1]))
            phases.append(float(np.angle(amplitude)))
            weights.append(float(np.abs(amplitude)))
        if len(times) < 3:
            return None
        unwrapped = np.unwrap(np.array(phases))
        smooth = np.empty_like(unwrapped)
        half = SMOOTHING_INTERVALS // 2
        centres = np.array(times)
        for k in range(len(centres)):
            lo, hi = max(0, k - half), min(len(centres), k + half + 1)
            if hi - lo >= 3:
                fit = np.polyfit(centres[lo:hi] - centres[k], unwrapped[lo:hi], 1,
                                 w=np.array(weights[lo:hi]))
                smooth[k] = fit[1]
            else:
                smooth[k] = unwrapped[k]
        return cls(centres, smooth)

    def next_zero(self, t: np.ndarray) -> np.ndarray:
        """The first current zero at or after each time [s laser time]: the ripple
        a ∝ cos(2π·100 t + ψ) is least, i = 0, where 2π·100 t + ψ = π (mod 2π)."""
        psi = np.interp(t, self._times, self._phases)
        cycles = (np.pi - psi) / (2 * math.pi) - RIPPLE_HZ * t
        return t + np.mod(cycles, 1.0) / RIPPLE_HZ
