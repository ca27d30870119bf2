"""Putting a laser capture on the Arduino capture's clock when nothing recorded both: the two
files start at unrelated moments and their clocks run at slightly different rates.

The physics gives common events. While the coil conducts, the pull ∝ i² ripples at 100 Hz and
nothing else on the support does; when the relay opens the pull stops and the support's
acceleration steps down. The switching signal is in the Arduino text; the acceleration is in
the laser's displacement (a Savitzky–Golay second derivative).

1. Coarse: the laser's 100 Hz ripple power against the Arduino's switching level over its
   whole span, on a grid of offsets (about the captures' start difference, or the user's
   offset) and clock rates (the Uno's resonator: up to ±0.5 %).
2. Periods: a periodic switching fits a forcing period either side as well, except where one
   capture shows the drive start or stop; the likelihood ratio there must be decisive, else
   the import refuses and says why.
3. Fine: the step detector

       S(δ) = Σ_openings −[mean ÿ over (e+δ, e+δ+w) − mean ÿ over (e+δ−w, e+δ)]

   peaks at the true offset; it is found in blocks of the session, and a straight line
   through them gives the offset and the rate. Uncertainties come from a bootstrap over the
   openings of each block. Openings only: at a closing the current builds up over L/R with a
   mains-phase-dependent transient, so the closings' step sits a few ms late (measured and
   reported). Then the relay's kind: one that stops conducting when commanded off, or a
   thyristor/zero-crossing relay that stops at the current's next zero (up to 10 ms later),
   placed from the ripple's phase (`current_zeros`); the hypothesis the openings favour in
   the bootstrap gives the offset, or the offset between the two with an error covering
   both."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate, correlation_lags, fftconvolve, savgol_filter

from rig.identify.imports.current_zeros import CurrentZeros

ACCELERATION_WINDOW_S = 0.006  # [s] the Savitzky–Golay second derivative's window
STEP_WINDOW_S = 0.02  # [s] averaging on each side of an edge (two 100 Hz ripple periods)
# The detector's sample n compares samples ≥ n with those < n: it is centred at n − ½.
DETECTOR_CENTRE = 0.5
MIN_OPENINGS = 8
FINE_SPAN_S = 0.05  # [s] searched about the coarse line (good to a few ms)
BLOCKS = 4
COARSE_RATE_HZ = 500.0  # the coarse search's grid (the detector is 20 ms wide)
RIPPLE_PERIOD_S = 0.01  # the pull's ripple at twice the 50 Hz mains
RELAY_SEARCH_S = 0.012  # [s] a current-zero relay opens up to 10 ms after its command
RELAY_KINDS = ("ideal", "current-zero")  # stops when commanded off; at the next current zero
RELAY_DECISIVE = 0.95  # share of bootstrap replicates that decides the relay's kind
EDGE_JITTER_S = 0.02  # [s] an edge's place against the laser before the fine search
MAX_RATE_PPM = 6000.0  # an Uno's ceramic resonator: up to ±0.5 %
GIVEN_OFFSET_SPAN_S = 0.05  # [s] searched about an offset the user gives
BOOTSTRAP = 200
DECISIVE_Z = 5.0  # likelihood-ratio z that tells a periodic drive's periods apart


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
    window = max(7, round(ACCELERATION_WINDOW_S * rate) | 1)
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


def _zero_placed(steps: np.ndarray, rate: float, zeros: CurrentZeros, openings: np.ndarray,
                 centre: float, around: float, slope: float, rng: np.random.Generator
                 ) -> tuple[float, float, float]:
    """Offset at Arduino time `centre` (laser = e + offset + slope·(e − centre)) with the
    openings placed on the current's next zero, searched from 12 ms before `around` to 3 ms
    after; its error; and the share of bootstrap replicates in which placing them on the
    zeros scores higher than at the commands. Placed on the zeros, the score is a staircase,
    flat wherever no opening's command crosses a zero (over ms when the commands meet the
    mains at few phases): every offset not worse than the best by two bootstrap errors of
    the difference is as likely, the middle of that set is the estimate and its width a
    uniform spread."""
    grid = around + np.arange(-RELAY_SEARCH_S, 0.25 * RELAY_SEARCH_S, 1e-4)
    commands = (openings + slope * (openings - centre))[:, None] + grid[None, :]
    index = np.arange(len(steps))

    def profile(events: np.ndarray) -> np.ndarray:
        positions = events * rate + DETECTOR_CENTRE
        inside = (positions >= 0) & (positions <= len(steps) - 1)
        return -np.where(inside, np.interp(positions, index, steps), 0.0)

    at_command, at_zero = profile(commands), profile(zeros.next_zero(commands))
    picks = [rng.integers(0, len(openings), len(openings)) for _ in range(BOOTSTRAP)]
    boot_command = np.array([at_command[p].sum(axis=0) for p in picks])
    boot_zero = np.array([at_zero[p].sum(axis=0) for p in picks])
    share = float(np.mean(boot_zero.max(axis=1) > boot_command.max(axis=1)))
    best = int(np.argmax(at_zero.sum(axis=0)))
    worse = boot_zero[:, best][:, None] - boot_zero
    alike = np.mean(worse, axis=0) <= 2 * np.std(worse, axis=0)
    alike[best] = True
    lo, hi = best, best
    while lo > 0 and alike[lo - 1]:
        lo -= 1
    while hi < len(grid) - 1 and alike[hi + 1]:
        hi += 1
    return (float(grid[lo] + grid[hi]) / 2, max(float(grid[hi] - grid[lo]), 1e-4)
            / math.sqrt(12), share)


def _relay_at_current_zero(steps: np.ndarray, acceleration: np.ndarray, rate: float,
                           edges: np.ndarray, levels: np.ndarray, offset0: float, slope: float,
                           rng: np.random.Generator
                           ) -> tuple[float, float, float, float, float, float] | None:
    """The openings of a relay that stops conducting at the current's next zero (zeros from
    `CurrentZeros`, on conduction intervals placed by the ideal fit `offset0` + (1 + slope)·e).
    The delays drift as the commands drift against the mains, which biases the ideal fit's
    rate too: the zero-placed offset is found per block and a line through the blocks gives
    offset and rate afresh (twice, the second on the first's rate). Returns (reference,
    offset there, its error, slope, its error, the share of bootstrap replicates in which
    the zero placement scores higher, over all openings on the fitted rate), or None when
    the ripple is too weak to place the zeros."""
    order = np.argsort(edges)
    edges, levels = edges[order], levels[order]
    laser = edges * (1.0 + slope) + offset0
    intervals = [(float(laser[k]), float(laser[k + 1]) - 0.005) for k in range(len(edges) - 1)
                 if levels[k] == 1 and levels[k + 1] == 0]
    zeros = CurrentZeros.measure(acceleration, rate, intervals)
    openings = edges[levels == 0]
    if zeros is None or len(openings) < MIN_OPENINGS:
        return None
    blocks = np.array_split(np.arange(len(openings)),
                            min(BLOCKS, max(1, len(openings) // MIN_OPENINGS)))
    ideal = (offset0, slope)
    fit = ideal
    result: tuple[float, float, float, float, float] | None = None
    for _ in range(2):
        centres, offsets, errors = [], [], []
        for block in blocks:
            centre = float(np.mean(openings[block]))
            offset, error, _ = _zero_placed(steps, rate, zeros, openings[block], centre,
                                            ideal[0] + ideal[1] * centre, fit[1], rng)
            centres.append(centre)
            offsets.append(offset)
            errors.append(error)
        reference, offset, new_slope, offset_error, slope_error = _rate_line(
            *map(np.array, (centres, offsets, errors)))
        fit = (offset - new_slope * reference, new_slope)
        result = (reference, offset, offset_error, new_slope, slope_error)
    assert result is not None
    _, _, share = _zero_placed(steps, rate, zeros, openings, result[0],
                               ideal[0] + ideal[1] * result[0], fit[1], rng)
    return (*result, share)


def _rate_line(centres: np.ndarray, offsets: np.ndarray, errors: np.ndarray
               ) -> tuple[float, float, float, float, float]:
    """(reference time, offset there, slope, their standard errors) of a weighted line
    through the blocks' offsets, about the blocks' weighted centre; one block gives no
    slope. When the blocks scatter about the line more than their errors say, both errors
    grow by the excess (the square root of the reduced χ², never below 1)."""
    weights = 1.0 / errors**2
    reference = float(np.sum(weights * centres) / np.sum(weights))
    offset = float(np.sum(weights * offsets) / np.sum(weights))
    offset_error = float(1.0 / math.sqrt(np.sum(weights)))
    if len(centres) < 2:
        return reference, offset, 0.0, offset_error, 0.0
    moment = float(np.sum(weights * (centres - reference) ** 2))
    slope = float(np.sum(weights * (centres - reference) * (offsets - offset))) / moment
    excess = 1.0
    if len(centres) > 2:
        residual = offsets - offset - slope * (centres - reference)
        excess = max(1.0, math.sqrt(float(np.sum(weights * residual**2)) / (len(centres) - 2)))
    return reference, offset, slope, excess * offset_error, excess / math.sqrt(moment)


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


def _seen(displacement: np.ndarray, rate: float, window_s: float) -> np.ndarray:
    """Samples whose filtered value rests on measured values only: not within the second
    derivative's window and `window_s` of a missing one (bridged gaps put kinks there)."""
    missing = np.isnan(displacement).astype(float)
    reach = round((ACCELERATION_WINDOW_S + window_s) * rate)
    near = fftconvolve(missing, np.ones(2 * reach + 1), mode="same")
    return near < 0.5


def _robust_spread(values: np.ndarray) -> float:
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def _coarse(power: np.ndarray, valid: np.ndarray, rate: float, edge_times: np.ndarray,
            edge_levels: np.ndarray, arduino_end: float, centre_s: float, span_s: float,
            max_rate_ppm: float, period: float) -> tuple[float, float, float]:
    """(offset at the Arduino capture's start [s], rate difference) at which the laser's
    ripple power best follows the switching level the Arduino recorded, over its whole span:
    a laser that shows the coil conducting where the Arduino says off (before the drive
    started, say) counts against an offset, so whole forcing periods are told apart when
    either capture saw the drive start or stop. A grid of offsets within `span_s` of
    `centre_s` and of rate differences within ±max_rate_ppm (the Uno's resonator can be off
    by 0.5 %, which over a long capture moves its end a forcing period). The third value:
    how clearly the offset beats those a forcing `period` either side, as a z (√(2 ln Λ)):
    Λ the likelihood ratio, on the samples where one says the coil conducts and the other
    not, of the ripple power at the on and off levels with their scatter (Gaussian, the
    samples correlated over the power's averaging); inf when not periodic."""
    decimate = max(1, round(rate / COARSE_RATE_HZ))
    coarse = power[: len(power) // decimate * decimate].reshape(-1, decimate).mean(axis=1)
    usable = valid[: len(valid) // decimate * decimate].reshape(-1, decimate).all(axis=1)
    # Samples the laser did not see (dropouts, out of range, bridged) count for nothing.
    coarse = np.where(usable, coarse - np.median(coarse[usable]), 0.0)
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
    # Each edge is known to a line period only: the templates differ around every edge by
    # that jitter, which says nothing about whole periods. Those samples are left out, so
    # what counts is where the switching is not periodic (the drive's start and stop).
    keep = usable.copy()
    edges = edge_times[1:]
    for k in (-1, 0, 1):
        at = start + (edges - start) * (1.0 + r) + offset + k * period * (1.0 + r)
        index = np.round(at * coarse_rate).astype(np.int64)
        reach = math.ceil(EDGE_JITTER_S * coarse_rate)
        for d in range(-reach, reach + 1):
            inside = (index + d >= 0) & (index + d < len(keep))
            keep[index[inside] + d] = False
    high, low = (chosen > 0) & keep, (chosen < 0) & keep
    if not high.any() or not low.any():
        return offset, r, 0.0
    level_on, level_off = float(np.median(coarse[high])), float(np.median(coarse[low]))
    # Robust scatter: impacts and the drive's first pulls put rare large values in both.
    spread_on = max(_robust_spread(coarse[high]), 1e-12)
    spread_off = max(_robust_spread(coarse[low]), 1e-12)

    def log_ratio(values: np.ndarray, said: float, other: float, said_spread: float,
                  other_spread: float) -> float:
        """Σ log p(values | as said) − log p(values | as the other says), Gaussian."""
        return float(np.sum(((values - other) / other_spread) ** 2
                            - ((values - said) / said_spread) ** 2) / 2
                     + len(values) * math.log(other_spread / said_spread))

    z = math.inf
    for k in (-1, 1):
        alias = template(offset + k * period * (1.0 + r))
        # Where one says the coil conducts and the other not: which does the laser show?
        says_on = keep & (chosen > 0) & (alias < 0)
        says_off = keep & (chosen < 0) & (alias > 0)
        ratio = (log_ratio(coarse[says_on], level_on, level_off, spread_on, spread_off)
                 + log_ratio(coarse[says_off], level_off, level_on, spread_off, spread_on))
        ratio /= correlated
        z = min(z, math.copysign(math.sqrt(2 * abs(ratio)), ratio))
    return offset, r, z


def align(edge_times: np.ndarray, edge_levels: np.ndarray, displacement: np.ndarray,
          laser_rate: float, max_offset_s: float, centre_s: float = 0.0, seed: int = 0,
          max_rate_ppm: float = MAX_RATE_PPM, arduino_end: float | None = None,
          relay: str | None = None) -> Alignment:
    """Offset and rate of the laser clock against the Arduino's, from the switching edges
    (Arduino time; the first entry is the level at the start) and the laser's displacement
    samples (index / laser_rate = laser time). The offset is searched within `max_offset_s`
    of `centre_s` (the difference between the captures' starts, or the user's offset), the
    rate difference within ±max_rate_ppm. `coupling`: (Arduino times, the support
    acceleration the pendulums' reaction causes), to choose between offsets a forcing period
    apart when the switching is periodic; `support`: (k/ΣM [1/s²], c/ΣM [1/s]) of the
    support, to turn the laser's motion into the acceleration acting on it. `relay`: the
    relay's kind when the user knows it (`RELAY_KINDS`), else told from the data. Raises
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
    # A step window over a bridged gap carries no evidence (and the gap's kinks look like
    # steps): there the detector reads 0.
    steps = np.where(_seen(displacement, laser_rate, STEP_WINDOW_S),
                     step_response(acceleration, laser_rate), 0.0)
    end = float(edges[-1]) if arduino_end is None else arduino_end
    period = float(np.median(np.diff(on))) if len(on) > 2 else 0.0
    # Periodic when nearly all cycles are (a lost line or a noise burst can break one).
    periodic = period > 0 and float(np.mean(np.abs(np.diff(on) - period) < 0.05 * period)) > 0.9
    if periodic:
        # Over all the cycles, not one: a single interval is only known to a line period.
        period = float(on[-1] - on[0]) / round(float(on[-1] - on[0]) / period)
    coarse_at_start, coarse_rate, alias_z = _coarse(
        ripple_power(acceleration, laser_rate),
        _seen(displacement, laser_rate, 2 * RIPPLE_PERIOD_S), laser_rate,
        edge_times, edge_levels, end,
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
    relay_note = "the relay stops conducting when commanded off (the data do not say)"
    if relay is not None and relay not in RELAY_KINDS:
        raise ValueError(f"unknown relay kind {relay!r}; choose from {', '.join(RELAY_KINDS)}")
    zero_fit = None
    if relay != "ideal":
        zero_fit = _relay_at_current_zero(steps, acceleration, laser_rate, edges, levels,
                                          offset0, slope, rng)
    if relay == "current-zero" and zero_fit is None:
        raise ValueError("the ripple is too weak to place the current's zeros, which a "
                         "current-zero relay's openings need")
    if relay == "ideal":
        relay_note = "the relay stops conducting when commanded off (given)"
    if zero_fit is not None and relay == "current-zero":
        zero_reference, zero_offset, zero_error, zero_slope, zero_slope_error, _ = zero_fit
        reference, offset, offset_error = zero_reference, zero_offset, zero_error
        slope, slope_error = zero_slope, zero_slope_error
        relay_note = "the relay stops conducting at the current's next zero (given)"
    elif zero_fit is not None:
        zero_reference, zero_offset, zero_error, zero_slope, zero_slope_error, share = zero_fit
        ideal_at_reference = offset + slope * (zero_reference - reference)
        if share >= RELAY_DECISIVE:
            reference, offset, offset_error = zero_reference, zero_offset, zero_error
            slope, slope_error = zero_slope, zero_slope_error
            relay_note = (
                "the relay stops conducting at the current's next zero (it scores higher in "
                f"{100 * share:.0f} % of bootstrap replicates; openings placed on the zeros "
                "the ripple shows)")
        elif share > 1.0 - RELAY_DECISIVE:
            # The data do not tell the relays apart: the offset between, with both covered.
            reference = zero_reference
            offset = 0.5 * (ideal_at_reference + zero_offset)
            offset_error = math.sqrt(offset_error**2 + zero_error**2
                                     + (0.5 * (zero_offset - ideal_at_reference)) ** 2)
            slope_error = math.hypot(slope_error, zero_slope_error, 0.5 * (zero_slope - slope))
            slope = 0.5 * (slope + zero_slope)
            relay_note = (
                "the relay could stop when commanded off or at the current's next zero (the "
                f"latter scores higher in {100 * share:.0f} % of bootstrap replicates): the "
                "offset between the two, its error covering both (give --relay if known)")
        else:
            relay_note = (
                "the relay stops conducting when commanded off (at the current's next zero "
                f"it scores higher in only {100 * share:.0f} % of bootstrap replicates)")
        offset0 = offset - slope * reference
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
    # Only an alias inside the span searched can be confused with the offset found.
    alias_searched = any(abs(coarse_at_start + k * period - centre_s) <= max_offset_s
                         for k in (-1, 1))
    ambiguous = periodic and alias_searched and alias_z < DECISIVE_Z
    if ambiguous:
        raise ValueError(
            f"the offset between the captures is ambiguous by whole forcing periods "
            f"({period:.4g} s): the switching is periodic over the overlap and neither "
            "capture shows the drive start or stop clearly enough (z = "
            f"{alias_z:.1f} < {DECISIVE_Z:g}); give --offset (the Arduino capture's start "
            f"after the laser's [s], to within {1e3 * GIVEN_OFFSET_SPAN_S:.0f} ms) or start "
            "the drive inside both captures")
    return Alignment(
        reference, offset, offset_error, 1e6 * slope, 1e6 * slope_error, len(openings),
        closing_lag_s=closing_lag, closing_lag_stderr_s=closing_error,
        ambiguous_period_s=0.0,
        method=f"the support's acceleration step down at {len(openings)} relay openings "
        f"(step detector, {len(blocks)} blocks, bootstrap over edges), {relay_note}"
        + (f"; the closings' step comes {1e3 * closing_lag:.2f} ± {1e3 * closing_error:.2f} "
           "ms later (the pull's build-up)" if math.isfinite(closing_lag) else "")
        + (f"; a forcing period either side fits worse by z = {alias_z:.1f} (the ripple "
           "where one capture shows the drive start or stop)" if periodic else ""))
