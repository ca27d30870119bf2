"""A session prepared for fitting: the measured signals on their own sample times, each with
its noise floor, and the commanded switching edges.

- Angle: the unwrapped encoder angle as recorded. Its zero is wherever the magnet sat, so the
  fit estimates an offset per session. Its noise floor is the quantisation, LSB/√12, with the
  LSB from the counts per revolution (or, for imported CSV, from the data's smallest steps),
  or the reading noise seen in the fourth differences where that is larger.
- Displacement: the laser's samples, flagged ones dropped, block-averaged to about
  `displacement_rate_hz` (the laser is far faster than the support moves). Its floor comes
  from fourth differences of the raw samples (σ² = var(Δ⁴y)/70 for white noise; the motion
  contributes nothing at 2.5 kHz), divided by √(samples per block).
- Switching: an edge between two samples of different level is put at their midpoint, then
  snapped to the generator's point lattice when one fits (`lattice_edges`): the solenoid
  current's start depends on the mains phase at the closing, so a closing known only to half
  a sample (1.35 ms at 370 lines/s: a quarter of a mains period) would blur it. Sessions whose
  metadata says `switching_edges = "exact"` (imports that aligned the waveform file) are
  taken as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig.session_data import SessionData

SIGNALS = ("angle", "displacement")
MODEL_SIGNAL = {"angle": "theta", "displacement": "y"}
# Events that mean the motion was disturbed from outside (a hand flick): no window spans one.
DISTURBANCE_EVENTS = ("flick", "kick", "disturbance")
# Session metadata that sets a model value for that session only (sessions at several
# supply voltages are what separates the circuit's effects from the force scale).
SESSION_VALUES = {"supply_voltage_v": "supply.voltage"}
# A pause in a signal's samples longer than this many of its sample spacings, and than
# GAP_MIN_S, splits its session into segments (a logger that writes packets with seconds
# between them): windows never span one, and each segment is judged on its own. Shorter holes
# (a laser's dropouts, 0.1-0.4 s) stay inside windows, which simulate across them.
GAP_SPACINGS = 20.0
GAP_MIN_S = 0.5


@dataclass
class Signal:
    name: str  # "angle" [rad] or "displacement" [m]
    time: np.ndarray  # [s]
    value: np.ndarray
    floor: float  # noise floor, standard deviation
    resolution: float = 0.0  # quantisation step where known

    @property
    def model_signal(self) -> str:
        return MODEL_SIGNAL[self.name]

    @property
    def reading_noise(self) -> float:
        """The noise on top of the quantisation (all of the floor where there is none)."""
        return math.sqrt(max(self.floor**2 - self.resolution**2 / 12.0, 0.0))


@dataclass(frozen=True)
class EdgeTiming:
    """How well lattice-snapped edges are known: edge n (after the first entry) is at
    t0 + Δ·steps[n], and (t0, Δ) were estimated with `covariance` [s², s²]. Errors of t0 and
    Δ move every edge together, so they do not average out over a session: the fit's
    uncertainties must carry them (`fitting.edge_timing_covariance`)."""

    steps: np.ndarray  # lattice points from the first edge, one per edge
    covariance: np.ndarray  # (2, 2) of (t0 [s], Δ [s])

    def shifted(self, edge_times: np.ndarray, origin: float, spacing: float) -> np.ndarray:
        """`edge_times` (first entry the start) with t0 moved by `origin` and Δ by
        `spacing`."""
        out = edge_times.astype(float).copy()
        out[1:] += origin + spacing * self.steps
        return out


@dataclass
class Run:
    """One session as the fit sees it."""

    name: str
    signals: dict[str, Signal]
    edge_times: np.ndarray  # commanded switching: the level at the start, then each change
    edge_levels: np.ndarray
    disturbances: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [s]
    metadata: dict[str, str] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)  # model values of this session
    edge_timing: EdgeTiming | None = None  # set when the edges were snapped to a lattice

    @property
    def start(self) -> float:
        return max(s.time[0] for s in self.signals.values())

    @property
    def end(self) -> float:
        return min(s.time[-1] for s in self.signals.values())

    @property
    def segments(self) -> list[tuple[float, float]]:
        """Stretches where every signal is sampled without a gap (`segments_of`), in time
        order."""
        out = [(self.start, self.end)]
        for signal in self.signals.values():
            pieces = segments_of(signal.time)
            out = [(max(a, c), min(b, d)) for a, b in out for c, d in pieces
                   if min(b, d) > max(a, c)]
        return out

    @property
    def on_edges(self) -> np.ndarray:
        return self.edge_times[1:][self.edge_levels[1:] == 1]


def segments_of(time: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) sample time of each stretch of sorted `time` without a gap (a pause
    longer than GAP_SPACINGS median spacings and GAP_MIN_S)."""
    if len(time) < 2:
        return [(float(time[0]), float(time[-1]))] if len(time) else []
    spacing = np.diff(time)
    limit = max(GAP_SPACINGS * float(np.median(spacing)), GAP_MIN_S)
    cuts = np.flatnonzero(spacing > limit)
    starts = np.concatenate(([0], cuts + 1))
    ends = np.concatenate((cuts, [len(time) - 1]))
    return [(float(time[a]), float(time[b])) for a, b in zip(starts, ends, strict=True)]


def _changes(level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(0/1 levels, index of the first sample of each new level)."""
    level = (np.asarray(level) > 0).astype(np.int64)
    return level, np.flatnonzero(np.diff(level) != 0) + 1


def switching_edges(time: np.ndarray, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges of a sampled 0/1 signal: first entry the level at the first sample, then one per
    change, each at the midpoint of the two samples around it."""
    level, change = _changes(level)
    times = np.concatenate(([time[0]], 0.5 * (time[change - 1] + time[change])))
    return times, np.concatenate(([level[0]], level[change]))


def lattice_edges(time: np.ndarray, level: np.ndarray, point_rate: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray, str, EdgeTiming | None]:
    """Edges of a sampled 0/1 signal snapped to the lattice the generator plays them on:
    (times, levels, how, timing), first entry the level at the first sample as in
    `switching_edges`; `timing` (None when not snapped) says how well the lattice is known.

    The generator switches only at multiples of its point period, on its own clock, so the
    true edges lie on t0 + n·Δ (Δ absorbs the clock-rate difference). Δ is 1/point_rate when
    that is known, else the shortest interval between edges when every interval is a whole
    multiple of it (a periodic wave). A straight line through the midpoints gives a first
    t0, Δ; then every edge must lie between the last sample still at the old level and the
    first at the new one, and with many edges at all phases of the sampling these brackets
    pin the lattice far below the sample spacing. The refinement maximises the likelihood of
    the brackets with each sampling instant jittered (Gaussian, its spread fitted too, at
    least 1 % of a sample). Kept as midpoints when no lattice fits within the sampling
    error. The covariance of t0, Δ is the inverse Hessian of that likelihood."""
    edge_times, edge_levels = switching_edges(time, level)
    edges = edge_times[1:]
    if len(edges) < 4:
        return edge_times, edge_levels, ("midpoints of the samples around each change (too "
                                         "few edges)"), None
    sample_spacing = float(np.median(np.diff(time)))
    intervals = np.diff(edges)
    if point_rate is not None:
        spacing = 1.0 / point_rate
    else:
        spacing = float(np.median(intervals[intervals < np.quantile(intervals, 0.1)
                                            + sample_spacing]))
    if spacing <= 2.0 * sample_spacing:
        return edge_times, edge_levels, ("midpoints of the samples around each change (the "
                                         "point lattice is finer than the sampling)"), None
    # Whole points between successive edges, each interval on its own (no error builds up).
    steps = np.concatenate(([0.0], np.cumsum(np.round(intervals / spacing))))
    design = np.column_stack([np.ones(len(edges)), steps])
    inliers = np.ones(len(edges), dtype=bool)
    for _ in range(3):  # a robust line: a sample read at a badly jittered instant is dropped
        (origin, fitted), *_ = np.linalg.lstsq(design[inliers], edges[inliers], rcond=None)
        scatter = edges - (origin + fitted * steps)
        inliers = np.abs(scatter) <= 0.75 * sample_spacing
    if inliers.mean() < 0.9:
        return edge_times, edge_levels, ("midpoints of the samples around each change (no "
                                         "lattice fits)"), None
    _, change = _changes(level)
    origin, fitted, cov = _bracketed_lattice(time[change - 1][inliers], time[change][inliers],
                                             steps[inliers], origin, fitted, sample_spacing)
    snapped = np.concatenate(([edge_times[0]], origin + fitted * steps))
    sigma_origin = math.sqrt(max(cov[0, 0], 0.0))
    return snapped, edge_levels, (
        f"snapped to a lattice of {fitted:.9g} s, origin ± {1e6 * sigma_origin:.2g} µs "
        f"(midpoint scatter {1e3 * float(np.std(scatter[inliers])):.3g} ms RMS over "
        f"{int(inliers.sum())} of {len(edges)} edges)"), EdgeTiming(steps, cov)


def _bracketed_lattice(before: np.ndarray, after: np.ndarray, steps: np.ndarray,
                       origin: float, spacing: float, sample_spacing: float
                       ) -> tuple[float, float, np.ndarray]:
    """Maximum-likelihood t0, Δ of edges t0 + n·Δ each lying between the sample times
    `before` and `after` whose true instants scatter with a fitted Gaussian spread, and
    their covariance."""
    from scipy.differentiate import hessian
    from scipy.optimize import minimize
    from scipy.special import log_ndtr

    span = float(steps.max()) or 1.0
    floor = 0.01 * sample_spacing

    def negative_log_likelihood(z: np.ndarray) -> np.ndarray:
        # z[k] may carry trailing batch axes (scipy's Hessian evaluates many points at once).
        z0, z1, z2 = (np.asarray(c)[..., None] for c in z)
        edge = origin + z0 * sample_spacing + (spacing + z1 * sample_spacing / span) * steps
        sigma = floor + sample_spacing * np.exp(z2)
        return -np.sum(log_ndtr((edge - before) / sigma) + log_ndtr((after - edge) / sigma),
                       axis=-1)

    start = np.array([0.0, 0.0, math.log(0.1)])
    simplex = np.vstack([start, start + np.diag([0.1, 0.1, 1.0])])  # tenths of a sample
    best = minimize(lambda z: float(negative_log_likelihood(z)), start, method="Nelder-Mead",
                    options={"initial_simplex": simplex, "xatol": 1e-4, "fatol": 1e-7,
                             "maxiter": 4000})
    scale = np.diag([sample_spacing, sample_spacing / span, 1.0])
    curvature = hessian(negative_log_likelihood, best.x, initial_step=0.02).ddf
    cov_z = np.linalg.pinv(0.5 * (curvature + curvature.T))
    cov = (scale @ cov_z @ scale)[:2, :2]
    return (origin + best.x[0] * sample_spacing,
            spacing + best.x[1] * sample_spacing / span, cov)


def fourth_difference_noise(values: np.ndarray) -> float:
    """Standard deviation of white noise on a smooth, densely sampled signal (robust: from
    the median absolute fourth difference)."""
    if len(values) < 10:
        return 0.0
    d4 = np.diff(values, 4)
    return float(1.4826 * np.median(np.abs(d4 - np.median(d4))) / math.sqrt(70.0))


def trimmed_difference_noise(values: np.ndarray, keep: float = 0.99) -> float:
    """Standard deviation of the noise on a smooth, densely sampled signal from the spread of
    its fourth differences, the largest 1 − `keep` of them left out (wraps, glitches). Unlike
    the median's, it measures quantised noise: the differences of a signal on a lattice are
    mostly whole steps or 0. Where the quantisation error is correlated (slow motion) it
    reads low, never high."""
    d4 = np.diff(np.asarray(values, float), 4)
    if len(d4) < 10:
        return 0.0
    d4 = d4[np.abs(d4) <= np.quantile(np.abs(d4), keep)]
    return float(np.sqrt(np.mean(d4**2) / 70.0))


def lattice_step(values: np.ndarray) -> float:
    """The quantisation step of a signal that only takes values on a lattice (0 if none is
    visible): the smallest step that the nonzero differences are whole multiples of."""
    steps = np.abs(np.diff(values))
    steps = steps[steps > 1e-12 * max(float(np.max(np.abs(values))), 1e-300)]
    if len(steps) < 20:
        return 0.0
    step = float(np.quantile(steps, 0.02))
    ratio = steps / step
    return step if np.mean(np.abs(ratio - np.round(ratio)) < 0.02) > 0.95 else 0.0


def block_average(time: np.ndarray, values: np.ndarray, size: int) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """Means over consecutive blocks of `size` good samples' slots; blocks with fewer than
    half of them good are dropped."""
    if size <= 1:
        good = np.isfinite(values)
        return time[good], values[good]
    n = len(values) // size * size
    t = time[:n].reshape(-1, size)
    v = values[:n].reshape(-1, size)
    good = np.isfinite(v)
    counts = good.sum(axis=1)
    keep = counts * 2 >= size
    safe = np.where(good, v, 0.0)
    mean_t = np.where(good, t, 0.0).sum(axis=1)[keep] / counts[keep]
    mean_v = safe.sum(axis=1)[keep] / counts[keep]
    return mean_t, mean_v


def angle_signal(session: SessionData) -> Signal:
    stream = session.angle
    if stream is None or len(stream.time) < 10:
        raise ValueError("the session has no angle samples (the encoder stream is empty)")
    declared = session.metadata.get("angle_resolution_rad")
    if declared is not None:
        resolution = float(declared)
    elif session.metadata.get("source") == "csv":
        resolution = lattice_step(stream.angle)
    else:
        resolution = 2.0 * math.pi / stream.counts_per_rev
    floor = resolution / math.sqrt(12.0) if resolution > 0 else 0.0
    if floor == 0.0:
        floor = max(fourth_difference_noise(stream.angle), 1e-6)
    else:
        # Reading noise adds to the quantisation (an AEAT's is about 0.3 LSB, which puts
        # the floor 1.4× above LSB/√12), which the median of quantised differences misreads.
        floor = max(floor, trimmed_difference_noise(stream.angle))
    order = np.argsort(stream.time, kind="stable")
    return Signal("angle", stream.time[order], np.asarray(stream.angle, float)[order], floor,
                  resolution)


def displacement_signal(session: SessionData, target_rate_hz: float) -> Signal:
    stream = session.displacement
    if stream is None or np.isfinite(stream.displacement).sum() < 10:
        raise ValueError("the session has no good displacement samples (laser stream empty "
                         "or all flagged)")
    order = np.argsort(stream.time, kind="stable")
    time, values = stream.time[order], np.asarray(stream.displacement, float)[order]
    good = np.isfinite(values)
    raw_floor = fourth_difference_noise(values[good])
    rate = 1.0 / float(np.median(np.diff(time)))
    size = max(1, round(rate / target_rate_hz))
    block_t, block_v = block_average(time, values, size)
    resolution = float(session.metadata.get("displacement_resolution_m", 0.0))
    floor = max(raw_floor, resolution / math.sqrt(12.0)) / math.sqrt(size)
    return Signal("displacement", block_t, block_v, max(floor, 1e-9), resolution)


def prepare_run(session: SessionData, name: str, signals: tuple[str, ...],
                displacement_rate_hz: float = 500.0, point_rate: float | None = None) -> Run:
    """The signals an experiment uses, from one session. `point_rate` [points/s] of the
    switching waveform, if known (else the session's metadata `waveform_point_rate_hz`),
    lets the edges be snapped to the generator's lattice."""
    prepared: dict[str, Signal] = {}
    timing = None
    for signal in signals:
        if signal == "angle":
            prepared[signal] = angle_signal(session)
        elif signal == "displacement":
            prepared[signal] = displacement_signal(session, displacement_rate_hz)
        else:
            raise ValueError(f"unknown signal {signal!r}; known: {SIGNALS}")
    metadata = dict(session.metadata)
    if session.switching is not None and len(session.switching.time):
        if point_rate is None and "waveform_point_rate_hz" in metadata:
            point_rate = float(metadata["waveform_point_rate_hz"])
        if metadata.get("switching_edges") == "exact":
            edge_times, edge_levels = switching_edges(session.switching.time,
                                                      session.switching.level)
        else:
            edge_times, edge_levels, how, timing = lattice_edges(
                session.switching.time, session.switching.level, point_rate)
            metadata["switching_edges"] = how
    else:
        first = min(s.time[0] for s in prepared.values())
        edge_times, edge_levels = np.array([first]), np.array([0], dtype=np.int64)
    disturbances = np.array([e.time for e in session.events if e.kind in DISTURBANCE_EVENTS])
    values = {model_name: float(metadata[key]) for key, model_name in SESSION_VALUES.items()
              if key in metadata}
    return Run(name, prepared, edge_times, edge_levels, disturbances, metadata, values, timing)
