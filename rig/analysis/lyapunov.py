"""The largest Lyapunov exponent from one measured series, by Rosenstein's method (1993):
delay-embed, pair every reference point with its nearest neighbour outside a Theiler window,
follow the mean log separation ⟨ln d(k)⟩ over k steps and take the slope of its linear
region. Implemented here with scipy KD-trees because `nolds.lyap_r` builds the full N×N
distance matrix (gigabytes for a minute of 1 kHz data) and nolds 0.6.3 does not import on
Python 3.11 (its datasets module calls importlib.resources.files on a module).

Honest uncertainty: the linear region is found from the curve itself (between fixed shares of
the rise from the first separation to the saturation plateau); the exponent is refitted for
neighbouring region bounds and embedding dimensions, and the reported uncertainty combines
the fits' standard errors, the spread over those variants and a block-jackknife over the
reference points (the sampling error of a finite record). When the separation does not
grow (periodic motion, noise only) there is no linear region and no exponent is claimed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

# Shares of the rise from ⟨ln d(0)⟩ to the plateau that bound the linear region; variants
# around the central one measure how much the answer depends on that choice.
REGION_BOUNDS = ((0.2, 0.7), (0.1, 0.6), (0.3, 0.8))
MIN_GROWTH = np.log(4.0)  # separations must grow at least 4-fold for an exponential region
MIN_REGION_POINTS = 3
MIN_LINEARITY = 0.95  # R² of the fit inside the region
# Chaos separates neighbours until they are as far apart as unrelated points; a plateau far
# below that (here under half, in the geometric mean) is the width of a blurred orbit.
MIN_SATURATION = np.log(0.5)


@dataclass(frozen=True)
class DivergenceCurve:
    steps: np.ndarray  # k [samples]
    mean_log_distance: np.ndarray  # ⟨ln d(k)⟩ over all pairs
    pairs: int  # reference/neighbour pairs averaged
    block_means: np.ndarray  # ⟨ln d(k)⟩ per contiguous block of references (for jackknife)
    random_pair_level: float  # ⟨ln d⟩ between unrelated points: the attractor's size


@dataclass(frozen=True)
class LyapunovEstimate:
    """`exponent` [1/time unit of dt] or None (with `note`) when no linear region exists."""

    exponent: float | None
    uncertainty: float | None
    region: tuple[float, float] | None  # the central fit's time span [time units]
    variants: list[float] = field(default_factory=list)  # exponents over region/embedding
    note: str = ""
    curve: DivergenceCurve | None = None
    fit: tuple[float, float] | None = None  # (slope, intercept) of the central fit, per step
    dt: float = 1.0  # time per step of the curve [time units]


def delay_embed(series: np.ndarray, dimension: int, delay: int) -> np.ndarray:
    """Rows [x(i), x(i+τ), …, x(i+(m−1)τ)], each x possibly a vector (columns stacked)."""
    values = series.reshape(len(series), -1)
    rows = len(values) - (dimension - 1) * delay
    if rows < 10:
        raise ValueError(f"series of {len(values)} points too short to embed m={dimension}")
    return np.hstack([values[j * delay : j * delay + rows] for j in range(dimension)])


def divergence_curve(
    points: np.ndarray,
    horizon: int,
    theiler: int,
    max_references: int = 3000,
    neighbours: int = 24,
    curve_points: int = 240,
    blocks: int = 10,
) -> DivergenceCurve:
    """⟨ln d(k)⟩ for k = 0…horizon (at most `curve_points` values of k) over nearest-neighbour
    pairs at least `theiler` samples apart in time. Identical points (quantised data) are not
    neighbours. Also the curve of each of `blocks` contiguous runs of reference points."""
    usable = len(points) - horizon
    if usable < 20:
        raise ValueError("series too short for this horizon")
    tree = cKDTree(points[:usable])
    references = np.unique(np.linspace(0, usable - 1, min(usable, max_references)).astype(int))
    distance, index = tree.query(points[references], k=min(neighbours, usable))
    far_in_time = np.abs(index - references[:, None]) > theiler
    valid = far_in_time & (distance > 0) & np.isfinite(distance)
    has = valid.any(axis=1)
    first = np.argmax(valid, axis=1)
    reference = references[has]
    partner = index[has, first[has]]
    if reference.size < 2 * blocks:
        raise ValueError(f"only {reference.size} neighbour pairs outside the Theiler window")
    steps = np.unique(np.linspace(0, horizon, min(horizon + 1, curve_points)).astype(int))
    logs = np.empty((reference.size, steps.size))
    for column, k in enumerate(steps):
        separation = np.linalg.norm(points[reference + k] - points[partner + k], axis=1)
        with np.errstate(divide="ignore"):
            logs[:, column] = np.log(separation)
    logs[~np.isfinite(logs)] = np.nan  # pairs that coincide at some k carry no information
    block_means = np.array([np.nanmean(b, axis=0) for b in np.array_split(logs, blocks)])
    shuffled = np.random.default_rng(0).permutation(reference)
    unrelated = np.linalg.norm(points[reference] - points[shuffled], axis=1)
    level = float(np.mean(np.log(unrelated[unrelated > 0])))
    return DivergenceCurve(steps, np.nanmean(logs, axis=0), int(reference.size), block_means, level)


@dataclass(frozen=True)
class _RegionFit:
    slope: float  # per step
    intercept: float
    standard_error: float  # of the slope, per step
    r_squared: float
    start: int  # index into the curve's steps
    end: int


def _fit_region(steps: np.ndarray, y: np.ndarray, low: float, high: float) -> _RegionFit | None:
    """Straight line through ⟨ln d⟩ between the given shares of its rise to the plateau."""
    plateau = float(np.median(y[int(0.7 * y.size) :]))
    rise = plateau - y[0]
    if rise < MIN_GROWTH:
        return None
    above = np.flatnonzero(y >= y[0] + low * rise)
    start = int(above[0]) if above.size else 0
    beyond = np.flatnonzero(y[start:] >= y[0] + high * rise)
    end = start + int(beyond[0]) if beyond.size else y.size - 1
    if end - start + 1 < MIN_REGION_POINTS:
        return None
    k = steps[start : end + 1].astype(float)
    segment = y[start : end + 1]
    (slope, intercept), residuals, *_ = np.polyfit(k, segment, 1, full=True)
    ss_res = float(residuals[0]) if residuals.size else 0.0
    ss_tot = float(np.sum((segment - segment.mean()) ** 2))
    r2 = 1 - ss_res / ss_tot if ss_tot > 0 else 0.0
    dof = max(1, k.size - 2)
    se = float(np.sqrt(ss_res / dof / np.sum((k - k.mean()) ** 2)))
    return _RegionFit(float(slope), float(intercept), se, r2, start, end)


def _jackknife_error(curve: DivergenceCurve, low: float, high: float) -> float:
    """Standard error of the slope [per step] from leaving out one block of references at a
    time: the sampling error of a finite record, which varying the embedding does not show."""
    blocks = curve.block_means.shape[0]
    slopes = []
    for left_out in range(blocks):
        rest = np.nanmean(np.delete(curve.block_means, left_out, axis=0), axis=0)
        fitted = _fit_region(curve.steps, rest, low, high)
        if fitted is not None:
            slopes.append(fitted.slope)
    if len(slopes) < 2:
        return 0.0
    values = np.asarray(slopes)
    return float(np.sqrt((len(values) - 1) / len(values) * np.sum((values - values.mean()) ** 2)))


def largest_lyapunov(
    series: np.ndarray,
    dt: float,
    dimension: int,
    delay: int,
    theiler: int,
    horizon: int,
    dimension_variants: tuple[int, ...] = (-1, 0, 1),
    delay_factors: tuple[float, ...] = (1.0, 0.5, 1.5),
) -> LyapunovEstimate:
    """Rosenstein estimate for embedding `dimension` (varied by `dimension_variants`) and
    `delay` (scaled by `delay_factors`), Theiler window `theiler` [samples], following
    separations for `horizon` samples. The first variant of each is the central one."""
    central_curve: DivergenceCurve | None = None
    central: _RegionFit | None = None
    variants: list[float] = []
    errors: list[float] = []
    embeddings = sorted(
        {
            (dimension + offset, max(1, round(delay * factor)))
            for offset in dimension_variants
            for factor in delay_factors
            if dimension + offset >= 1
        },
        key=lambda md: (md != (dimension, delay), md),
    )
    for m, tau in embeddings:
        curve = divergence_curve(delay_embed(series, m, tau), horizon, theiler)
        is_central = (m, tau) == (dimension, delay)
        if is_central:
            central_curve = curve
        for bounds_index, (low, high) in enumerate(REGION_BOUNDS):
            fitted = _fit_region(curve.steps, curve.mean_log_distance, low, high)
            if fitted is None or fitted.r_squared < MIN_LINEARITY:
                continue
            variants.append(fitted.slope / dt)
            errors.append(fitted.standard_error / dt)
            if is_central and bounds_index == 0:
                central = fitted
    if central_curve is not None and central is not None:
        plateau = float(
            np.median(central_curve.mean_log_distance[int(0.7 * central_curve.steps.size) :])
        )
        if plateau - central_curve.random_pair_level < MIN_SATURATION:
            return LyapunovEstimate(
                None,
                None,
                None,
                variants,
                f"no linear region: separations saturate at {np.exp(plateau):.3g}, only "
                f"{np.exp(plateau - central_curve.random_pair_level):.0%} of the distance "
                "between unrelated points, so what grows is the spread of a blurred orbit or "
                "of noise, not the attractor's stretching",
                central_curve,
                dt=dt,
            )
    if central is None or central_curve is None:
        return LyapunovEstimate(
            None,
            None,
            None,
            variants,
            "no linear region: the mean log separation does not rise at least "
            f"{np.exp(MIN_GROWTH):.0f}-fold along a straight line (periodic or noise-dominated; "
            "the exponent is then not positive or not measurable)",
            central_curve,
            dt=dt,
        )
    spread = float(np.std(variants)) if len(variants) > 1 else 0.0
    sampling = _jackknife_error(central_curve, *REGION_BOUNDS[0]) / dt
    uncertainty = float(np.sqrt(np.median(errors) ** 2 + spread**2 + sampling**2))
    return LyapunovEstimate(
        exponent=central.slope / dt,
        uncertainty=uncertainty,
        region=(
            float(central_curve.steps[central.start] * dt),
            float(central_curve.steps[central.end] * dt),
        ),
        variants=variants,
        note=f"{len(variants)} fits over embedding dimensions {sorted({m for m, _ in embeddings})}"
        f", delays {sorted({tau for _, tau in embeddings})} [samples] and region bounds "
        f"{REGION_BOUNDS}",
        curve=central_curve,
        fit=(central.slope, central.intercept),
        dt=dt,
    )


def angle_lyapunov(
    t: np.ndarray,
    theta: np.ndarray,
    period: float | None,
    samples_per_period: int = 16,
    horizon_periods: float = 12.0,
    max_points: int = 12000,
) -> LyapunovEstimate:
    """Exponent [1/s] of the pendulum from its angle alone. The angle is embedded through
    (cos θ, sin θ), which is bounded and continuous over revolutions, resampled at
    `samples_per_period` per forcing period (or 50 Hz unforced), delay a quarter period,
    Theiler window two periods."""
    step = (period / samples_per_period) if period is not None else 0.02
    grid = np.arange(t[0], t[-1], step)[-max_points:]
    angle = np.interp(grid, t, theta)
    series = np.column_stack((np.cos(angle), np.sin(angle)))
    per_period = samples_per_period if period is not None else 50
    delay = max(1, per_period // 4)
    return largest_lyapunov(
        series,
        dt=step,
        dimension=4,
        delay=delay,
        theiler=2 * per_period,
        horizon=int(horizon_periods * per_period),
    )
