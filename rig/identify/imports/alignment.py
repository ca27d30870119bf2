"""Putting a laser capture on the Arduino capture's clock when nothing recorded both: the two
files start at unrelated moments and their clocks run at slightly different rates.

The physics gives a common event: when the relay opens, the circuit opens and the solenoid's
pull stops at once, so the support's acceleration steps down. The switching signal is in the
Arduino text; the acceleration is in the laser's displacement (a Savitzky–Golay second
derivative). For a trial offset δ (an event at Arduino time e appears at laser time e + δ),
the step detector

    S(δ) = Σ_edges sign · [mean ÿ over (e+δ, e+δ+w) − mean ÿ over (e+δ−w, e+δ)]

peaks at the true offset. All lags are tried at once by an FFT cross-correlation over every
edge; then the offset is found from the openings alone, separately in blocks of the session,
and a straight line through them gives the offset at the start and the clocks' rate
difference. Uncertainties come from a bootstrap over the edges of each block.

Why openings only: at a closing the current builds up from zero over the circuit's L/R with
a transient that depends on the mains phase and overshoots (the pull peaks some 8 ms after
the closing), so the closings' step sits a few ms late by an amount no simple correction
gets right to a millisecond. Their lag behind the openings is measured and reported (the
pull's build-up, from the data). The assumption said plainly: the relay stops conducting
when it is commanded off, as the model's ideal relay does; a thyristor relay that waits for
the current's zero would put the estimate late by up to half a mains period.

A periodic switching leaves the offset ambiguous by whole forcing periods; the pendulums'
reaction on the support (−(Ds θ̈ + Dc θ̇²)/ΣM from the measured angle) is not periodic with
the forcing unless the pendulum locks to it, and picks the period."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate, correlation_lags, fftconvolve, savgol_filter

STEP_WINDOW_S = 0.02  # [s] averaging on each side of an edge (two 100 Hz ripple periods)
# The detector's sample n compares samples ≥ n with those < n: it is centred at n − ½.
DETECTOR_CENTRE = 0.5
MIN_OPENINGS = 8
FINE_SPAN_S = 0.25  # [s] searched about the coarse offset (clock drift over a capture)
BLOCKS = 4
COARSE_RATE_HZ = 500.0  # the coarse search's grid (the detector is 20 ms wide)
RIPPLE_PERIOD_S = 0.01  # the pull's ripple at twice the 50 Hz mains
MAX_RATE_PPM = 6000.0  # an Uno's ceramic resonator: up to ±0.5 %
USE_COUPLING = False
GIVEN_OFFSET_SPAN_S = 0.05  # [s] searched about an offset the user gives
BOOTSTRAP = 200
DECISIVE_Z, DECISIVE_MARGIN = 5.0, 3.0


@dataclass
class Alignment:
    """Laser time = Arduino time + offset, the offset growing at the clocks' rate
    difference: offset_s + 1e-6 rate_ppm (t − reference_time_s) at Arduino time t. The
    reference is the openings' weighted centre, where the offset is known best (its error
    and the rate's are uncorrelated there)."""

    reference_time_s: float  # [s] Arduino time
    offset_s: float  # laser time of an event minus its Arduino time, at the reference time
    offset_stderr_s: float
    rate_ppm: float  # how much faster the laser clock runs [ppm]
    rate_stderr_ppm: float
    edges: int  # relay openings the offset rests on
    method: str
    closing_lag_s: float = math.nan  # how much later the closings' step appears
    closing_lag_stderr_s: float = math.nan
    ambiguous_period_s: float = 0.0  # > 0: the offset is only known modulo this

    def arduino_to_laser(self, arduino_time: np.ndarray) -> np.ndarray:
        return (arduino_time + self.offset_s
                + 1e-6 * self.rate_ppm * (arduino_time - self.reference_time_s))

    @property
    def arduino_clock_ppm(self) -> float:
        """How fast the Arduino's clock runs against the laser's (a quartz) [ppm]."""
        return 1e6 * (1.0 / (1.0 + 1e-6 * self.rate_ppm) - 1.0)

    def as_dict(self) -> dict[str, object]:
        return {"reference_time_s": self.reference_time_s, "offset_s": self.offset_s,
                "offset_stderr_s": self.offset_stderr_s, "rate_ppm": self.rate_ppm,
                "rate_stderr_ppm": self.rate_stderr_ppm, "edges": self.edges,
                "method": self.method, "closing_lag_s": self.closing_lag_s,
                "closing_lag_stderr_s": self.closing_lag_stderr_s,
                "ambiguous_period_s": self.ambiguous_period_s}


def step_response(acceleration: np.ndarray, rate: float) -> np.ndarray:
    """D(t): mean of ÿ just after t minus just before, on the laser grid."""
    width = max(2, round(STEP_WINDOW_S * rate))
    kernel = np.concatenate([np.full(width, 1.0 / width), np.full(width, -1.0 / width)])
    # fftconvolve flips the kernel: after-part first in time order means it comes last here.
    return fftconvolve(acceleration, kernel, mode="same")


def _filled(displacement: np.ndarray) -> np.ndarray:
    """Flagged (NaN) samples bridged linearly."""
    if not np.isnan(displacement).any():
        return displacement
    good = np.flatnonzero(np.isfinite(displacement))
    return np.interp(np.arange(len(displacement)), good, displacement[good])


def acceleration_of(displacement: np.ndarray, rate: float) -> np.ndarray:
    window = max(7, round(0.006 * rate) | 1)
    return savgol_filter(_filled(displacement), window, 2, deriv=2, delta=1.0 / rate)


def _peak(values: np.ndarray) -> float:
    """Sub-sample position of the maximum (parabola through the top three)."""
    k = int(np.argmax(values))
    if 0 < k < len(values) - 1:
        a, b, c = values[k - 1], values[k], values[k + 1]
        denominator = a - 2 * b + c
        if denominator < 0:
            return k + 0.5 * (a - c) / denominator
    return float(k)


def _local_offset(steps: np.ndarray, rate: float, edges: np.ndarray, signs: np.ndarray,
                  around: float, span: float, rng: np.random.Generator) -> tuple[float, float]:
    """Offset near `around` (±span) from these edges, and its bootstrap standard error. The
    detector is read between its samples (linear interpolation), so edges keep their
    fractional position on the laser grid."""
    lags = np.arange(math.floor((around - span) * rate), math.ceil((around + span) * rate) + 1)
    positions = (edges * rate + DETECTOR_CENTRE)[:, None] + lags[None, :]
    inside = (positions >= 0) & (positions <= len(steps) - 1)
    profile = np.where(inside, np.interp(positions, np.arange(len(steps)), steps), 0.0)
    profile *= signs[:, None]
    best = lags[0] + _peak(profile.sum(axis=0))
    boot = []
    for _ in range(BOOTSTRAP):
        pick = rng.integers(0, len(edges), len(edges))
        boot.append(lags[0] + _peak(profile[pick].sum(axis=0)))
    return best / rate, float(np.std(boot)) / rate


def _coupling_choice(offset: float, rate_ppm: float, period: float, centre_s: float,
                     max_offset_s: float,
                     acceleration: np.ndarray, external: np.ndarray, laser_rate: float,
                     coupling: tuple[np.ndarray, np.ndarray]) -> tuple[float, str]:
    """Among offsets a whole forcing period apart (a periodic switching cannot tell them
    apart), the one at which the pendulums' reaction, computed from the angle, best matches
    what the laser says acts on the support besides the springs and the solenoid: the
    external acceleration with its part synchronous with the forcing (the solenoid's pull)
    removed. Compared as z-scores, r·√n, so short overlaps do not win by chance."""
    times, reaction = coupling
    laser_t = np.arange(len(acceleration)) / laser_rate
    scale = 1.0 + 1e-6 * rate_ppm
    # The reaction is slow (the pendulum's swing); noise is not: compare below ~5 Hz.
    external = savgol_filter(external, max(7, round(0.2 * laser_rate) | 1), 2)
    phase = np.mod((laser_t - offset) / scale, period) / period
    bins = np.minimum((phase * 200).astype(np.int64), 199)
    means = np.bincount(bins, weights=external, minlength=200) / np.maximum(
        np.bincount(bins, minlength=200), 1)
    left = external - means[bins]
    count = int(max_offset_s / period) + 1
    candidates, scores = [], []
    for k in range(-count, count + 1):
        trial = offset + k * period * scale
        if abs(trial - centre_s) > max_offset_s:
            continue
        arduino_t = (laser_t - trial) / scale
        inside = (arduino_t >= times[0]) & (arduino_t <= times[-1])
        if inside.sum() < 100:
            continue
        predicted = np.interp(arduino_t[inside], times, reaction)
        r = float(np.corrcoef(predicted, left[inside])[0, 1])
        candidates.append(trial)
        scores.append(r * np.sqrt(inside.sum()))
    order = np.argsort(scores)[::-1]
    if len(candidates) < 2:
        return offset, ""
    best, second = scores[order[0]], scores[order[1]]
    if best > DECISIVE_Z and best - second > DECISIVE_MARGIN:
        return candidates[order[0]], (f"; the offset was ambiguous by whole forcing periods "
                                      f"({period:.4g} s) and the pendulum reaction chose it "
                                      f"(z = {best:.1f} against {second:.1f})")
    return offset, (f"; AMBIGUOUS by whole forcing periods ({period:.4g} s): the switching "
                    f"is periodic over the overlap and the pendulum reaction is too weak to "
                    f"choose (z = {best:.1f} against {second:.1f})")


def _rate_line(centres: np.ndarray, offsets: np.ndarray, errors: np.ndarray
               ) -> tuple[float, float, float, float, float]:
    """(reference time, offset there, slope, their standard errors) of a weighted line
    through the blocks' offsets, about the blocks' weighted centre; one block gives no
    slope."""
    weights = 1.0 / errors**2
    reference = float(np.sum(weights * centres) / np.sum(weights))
    offset = float(np.sum(weights * offsets) / np.sum(weights))
    offset_error = float(1.0 / math.sqrt(np.sum(weights)))
    if len(centres) < 2:
        return reference, offset, 0.0, offset_error, 0.0
    moment = float(np.sum(weights * (centres - reference) ** 2))
    slope = float(np.sum(weights * (centres - reference) * (offsets - offset))) / moment
    return reference, offset, slope, offset_error, 1.0 / math.sqrt(moment)


def ripple_power(acceleration: np.ndarray, rate: float) -> np.ndarray:
    """The acceleration's power above the support's motion, averaged over a mains ripple
    period: the pull ∝ i² ripples at twice the mains frequency while the coil conducts, and
    nothing else on the support does (the springs, the pendulums' reaction and the motion are
    slow), whatever the relay does at its edges. Demodulated at 100 Hz and averaged over two
    ripple periods: the laser's broadband noise mostly falls outside that narrow band."""
    width = max(2, round(2 * RIPPLE_PERIOD_S * rate))
    box = np.full(width, 1.0 / width)
    carrier = np.exp(-2j * math.pi * np.arange(len(acceleration)) / (RIPPLE_PERIOD_S * rate))
    return np.abs(fftconvolve(acceleration * carrier, box, mode="same")) ** 2


def _coarse(power: np.ndarray, rate: float, edge_times: np.ndarray, edge_levels: np.ndarray,
            arduino_end: float, centre_s: float, span_s: float, max_rate_ppm: float,
            period: float) -> tuple[float, float, float]:
    """(offset at the Arduino capture's start [s], rate difference) at which the laser's
    ripple power best follows the switching level the Arduino recorded, over its whole span:
    a laser that shows the coil conducting where the Arduino says off (before the drive
    started, say) counts against an offset, so whole forcing periods are told apart when
    either capture saw the drive start or stop. A grid of offsets within `span_s` of
    `centre_s` and of rate differences within ±max_rate_ppm (the Uno's resonator can be off
    by 0.5 %, which over a long capture moves its end a forcing period). The third value:
    how clearly the offset beats those a forcing `period` either side (a paired z over the
    samples where the two templates differ, their correlation over one ripple period
    allowed for; inf when not periodic)."""
    decimate = max(1, round(rate / COARSE_RATE_HZ))
    coarse = power[: len(power) // decimate * decimate].reshape(-1, decimate).mean(axis=1)
    coarse = coarse - np.median(coarse)
    coarse_rate = rate / decimate
    start = float(edge_times[0])
    duration = max(arduino_end - start, 1.0)
    grid = start + np.arange(int(duration * coarse_rate)) / coarse_rate
    level = edge_levels[np.searchsorted(edge_times, grid, side="right") - 1].astype(float)
    level -= level.mean()
    step_ppm = 1e6 * 0.5 / (coarse_rate * duration)  # half a coarse sample over the capture
    best = (centre_s, 0.0, -math.inf)
    for r in 1e-6 * np.arange(-max_rate_ppm, max_rate_ppm + step_ppm, step_ppm):
        stretched = np.arange(0.0, duration * (1.0 + r), 1.0 / coarse_rate)
        template = np.interp(stretched / (1.0 + r), grid - start, level)
        score = correlate(coarse, template, mode="full", method="fft")
        lags = correlation_lags(len(coarse), len(template), mode="full") / coarse_rate - start
        allowed = np.abs(lags - centre_s) <= span_s
        if not allowed.any():
            continue
        k = int(np.argmax(np.where(allowed, score, -np.inf)))
        if score[k] > best[2]:
            best = (float(lags[k]), float(r), float(score[k]))
    if not math.isfinite(best[2]):
        raise ValueError(
            f"the captures do not overlap at any offset within {span_s:g} s of the "
            f"difference between their starts ({centre_s:.3f} s); give --max-offset or "
            "--offset")
    offset, r = best[0], best[1]
    if period <= 0:
        return offset, r, math.inf
    laser_t = np.arange(len(coarse)) / coarse_rate

    def template(at: float) -> np.ndarray:
        arduino_t = start + (laser_t - at - start) / (1.0 + r)
        inside = (arduino_t >= start) & (arduino_t <= arduino_end)
        return np.where(inside, np.interp(arduino_t, grid, level), 0.0)

    correlated = max(1.0, 2 * RIPPLE_PERIOD_S * coarse_rate)
    chosen = template(offset)
    z = math.inf
    for k in (-1, 1):
        contribution = coarse * (chosen - template(offset + k * period * (1.0 + r)))
        spread = math.sqrt(correlated * float(np.sum(contribution**2)))
        z = min(z, float(np.sum(contribution)) / spread if spread > 0 else 0.0)
    return offset, r, z


def align(edge_times: np.ndarray, edge_levels: np.ndarray, displacement: np.ndarray,
          laser_rate: float, max_offset_s: float, centre_s: float = 0.0, seed: int = 0,
          coupling: tuple[np.ndarray, np.ndarray] | None = None,
          support: tuple[float, float] = (0.0, 0.0),
          max_rate_ppm: float = MAX_RATE_PPM, arduino_end: float | None = None) -> Alignment:
    """Offset and rate of the laser clock against the Arduino's, from the switching edges
    (Arduino time; the first entry is the level at the start) and the laser's displacement
    samples (index / laser_rate = laser time). The offset is searched within `max_offset_s`
    of `centre_s` (the difference between the captures' starts, or the user's offset), the
    rate difference within ±max_rate_ppm. `coupling`: (Arduino times, the support
    acceleration the pendulums' reaction causes), to choose between offsets a forcing period
    apart when the switching is periodic; `support`: (k/ΣM [1/s²], c/ΣM [1/s]) of the
    support, to turn the laser's motion into the acceleration acting on it. Raises
    ValueError, saying why, when the data do not determine the offset."""
    edges, levels = edge_times[1:], edge_levels[1:]
    on = edges[levels == 1]
    opening = levels == 0
    if opening.sum() < MIN_OPENINGS:
        raise ValueError(f"only {int(opening.sum())} relay openings in the Arduino capture: "
                         f"too few (at least {MIN_OPENINGS}) to align the laser capture on "
                         "them")
    rng = np.random.default_rng(seed)
    acceleration = acceleration_of(displacement, laser_rate)
    steps = step_response(acceleration, laser_rate)
    end = float(edges[-1]) if arduino_end is None else arduino_end
    period = float(np.median(np.diff(on))) if len(on) > 2 else 0.0
    periodic = period > 0 and np.ptp(np.diff(on)) < 0.05 * period
    coarse_at_start, coarse_rate, alias_z = _coarse(
        ripple_power(acceleration, laser_rate), laser_rate, edge_times, edge_levels, end,
        centre_s, max_offset_s, max_rate_ppm, period if periodic else 0.0)
    coarse = coarse_at_start + coarse_rate * (float(edges[0]) - float(edge_times[0]))
    # On the coarse rate the edges drift no more than a few ms against the laser; the fine
    # search stays well inside one forcing period, so it cannot slip to an alias.
    fine_span = min(FINE_SPAN_S, 0.3 * period) if periodic else FINE_SPAN_S
    # Edge times as the coarse rate puts them on the laser's clock, about the first edge.
    first_edge = float(edges[0])
    scaled = first_edge + (edges - first_edge) * (1.0 + coarse_rate)
    # Fine: the openings per block, then a line through the blocks (the rate difference).
    # Only openings the laser saw, with the search span around them, count: one outside
    # would add nothing to its block's offset yet move the block's centre.
    seen = ((scaled + coarse - fine_span) * laser_rate >= 0) & (
        (scaled + coarse + fine_span) * laser_rate <= len(steps) - 1)
    openings = scaled[opening & seen]
    if len(openings) < MIN_OPENINGS:
        raise ValueError(f"only {len(openings)} relay openings fall inside the laser capture: "
                         f"too few (at least {MIN_OPENINGS}) to align the captures on them")
    blocks = np.array_split(np.arange(len(openings)),
                            min(BLOCKS, max(1, len(openings) // MIN_OPENINGS)))
    centres, offsets, errors = [], [], []
    for block in blocks:
        offset, error = _local_offset(steps, laser_rate, openings[block],
                                      -np.ones(len(block)), coarse, fine_span, rng)
        centres.append(float(np.mean(openings[block])))
        offsets.append(offset)
        errors.append(max(error, 0.25 / laser_rate))
    reference_s, offset_s, slope_s, offset_error, slope_error = _rate_line(
        *map(np.array, (centres, offsets, errors)))
    # Back from the scaled edges to Arduino time: laser = e + r (e − e0) + offset_s +
    # slope_s·(scaled(e) − reference_s), r the coarse rate and e0 the first edge.
    reference = first_edge + (reference_s - first_edge) / (1.0 + coarse_rate)
    offset = offset_s + coarse_rate * (reference - first_edge)
    slope = coarse_rate + slope_s * (1.0 + coarse_rate)
    slope_error *= 1.0 + coarse_rate
    offset0 = offset - slope * reference  # at Arduino time 0
    # The closings' lag behind the openings, both on the fitted rate (reported, not used).
    scale = 1.0 + slope
    closing_lag, closing_error = math.nan, math.nan
    closings = edges[~opening][seen[~opening]]
    if len(closings) >= MIN_OPENINGS:
        at_close = _local_offset(steps, laser_rate, closings * scale,
                                 np.ones(len(closings)), offset0, min(0.05, fine_span), rng)
        at_open = _local_offset(steps, laser_rate, edges[opening & seen] * scale,
                                -np.ones(int((opening & seen).sum())), offset0,
                                min(0.05, fine_span), rng)
        closing_lag = at_close[0] - at_open[0]
        closing_error = math.hypot(at_close[1], at_open[1])
    note = ""
    # Only an alias inside the span searched can be confused with the offset found.
    alias_searched = any(abs(coarse_at_start + k * period - centre_s) <= max_offset_s
                         for k in (-1, 1))
    ambiguous = periodic and alias_searched and alias_z < DECISIVE_Z
    # The pendulums' reaction picked wrong periods with confidence on captures from other
    # set-ups (a pendulum locked to the forcing reacts periodically too): without the drive's
    # start or stop in the data the import refuses rather than guess.
    if ambiguous and (coupling is None or not USE_COUPLING):
        raise ValueError(
            f"the offset between the captures is ambiguous by whole forcing periods "
            f"({period:.4g} s): the switching is periodic over the overlap and neither "
            "capture saw the drive start or stop; give --offset (the Arduino capture's start "
            f"after the laser's [s], to within {1e3 * GIVEN_OFFSET_SPAN_S:.0f} ms) or start "
            "the drive inside both captures")
    if ambiguous and coupling is not None and USE_COUPLING:
        filled = _filled(displacement)
        window = max(7, round(0.006 * laser_rate) | 1)
        y = savgol_filter(filled, window, 2, delta=1.0 / laser_rate)
        ydot = savgol_filter(filled, window, 2, deriv=1, delta=1.0 / laser_rate)
        external = acceleration + support[0] * (y - np.mean(y)) + support[1] * ydot
        chosen, note = _coupling_choice(offset0, 1e6 * slope, period, centre_s, max_offset_s,
                                        acceleration, external, laser_rate, coupling)
        if "AMBIGUOUS" in note:
            raise ValueError(
                "the offset between the captures is" + note.split("AMBIGUOUS", 1)[1]
                + "; give --offset (the Arduino capture's start after the laser's [s], to "
                f"within {1e3 * GIVEN_OFFSET_SPAN_S:.0f} ms)")
        offset += chosen - offset0
    return Alignment(
        reference, offset, offset_error, 1e6 * slope, 1e6 * slope_error, len(openings),
        closing_lag_s=closing_lag, closing_lag_stderr_s=closing_error,
        ambiguous_period_s=0.0,
        method=f"the support's acceleration step down at {len(openings)} relay openings "
        f"(step detector, {len(blocks)} blocks, bootstrap over edges), assuming the relay "
        "stops conducting when commanded off"
        + (f"; the closings' step comes {1e3 * closing_lag:.2f} ± {1e3 * closing_error:.2f} "
           "ms later (the pull's build-up)" if math.isfinite(closing_lag) else "")
        + note)
