"""What is left after a fit: each measured signal's residual, how white it is, what it goes
with, and a description of any structure that remains.

- Whiteness: the autocorrelation (pooled within windows, never across their joins) against
  its 95 % band ±1.96/√N, the Ljung–Box Q over the first lags, and the fraction of the
  residual's variance a linear predictor from its own past explains (`predictable`). With
  tens of thousands of samples Ljung–Box rejects even the faint correlation of quantisation
  at slow motion, so the stopping rule uses `predictable` (settings.white_fraction).
- Correlation with states and inputs (θ, θ̇, sgn θ̇, y, ẏ, relay, phase in the forcing
  period, time): Pearson r, and the correlation ratio η² of the binned means, which also
  catches dependence that is not linear (a residual ∝ θ̇|θ̇| has r = 0 with θ̇ but a large
  η²). Each against its chance level for the effective sample size."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from rig.identify.evaluation import Point
from rig.identify.study import Study

UNITS = {"angle": "rad", "displacement": "m"}
BINS = 12
LJUNG_BOX_LAGS = 20
AR_ORDER = 10


@dataclass
class SignalResiduals:
    signal: str
    time: np.ndarray  # [s] within its session
    residual: np.ndarray  # measured − predicted, in the signal's unit
    measured: np.ndarray
    predicted: np.ndarray
    window: np.ndarray  # window index of each sample
    regressors: dict[str, np.ndarray]


def forcing_phase(run_on_edges: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Fraction of the forcing period elapsed since the last relay closing (0 when unforced)."""
    if len(run_on_edges) < 3:
        return np.zeros(len(t))
    period = float(np.median(np.diff(run_on_edges)))
    last = np.searchsorted(run_on_edges, t, side="right") - 1
    since = t - run_on_edges[np.maximum(last, 0)]
    return np.where(last >= 0, np.clip(since / period, 0.0, 1.0), 0.0)


def collect(study: Study, point: Point, which: list[int]) -> dict[str, SignalResiduals]:
    """Residuals of every signal over windows `which`, with the fitted model's states."""
    ev = study.evaluator
    raw = ev.simulate(point, which)
    if raw is None:
        raise RuntimeError("the fitted model cannot be simulated on its own windows")
    conduction = ev.conduction(point)
    parts: dict[str, dict[str, list[np.ndarray]]] = {s: {} for s in ev.signals}
    for w, states in zip(which, raw, strict=True):
        window = ev.windows[w]
        run = study.runs[window.run]
        prediction = ev.predict(point.model, states, window, point.offsets)
        edge_t, edge_l = conduction[window.run]
        for signal in ev.signals:
            at = window.at[signal]
            t = window.times[at]
            measured = run.signals[signal].value[window.rows[signal]]
            relay = edge_l[np.maximum(np.searchsorted(edge_t, t, side="right") - 1, 0)]
            columns = {
                "time": t, "residual": measured - prediction[signal][at],
                "measured": measured, "predicted": prediction[signal][at],
                "window": np.full(len(t), w),
                "theta": states[at, 2], "thetadot": states[at, 3],
                "sign_thetadot": np.sign(states[at, 3]), "y": states[at, 0],
                "ydot": states[at, 1], "relay": relay.astype(float),
                "forcing_phase": forcing_phase(run.on_edges, t),
            }
            for key, value in columns.items():
                parts[signal].setdefault(key, []).append(value)
    out = {}
    for signal, columns in parts.items():
        joined = {k: np.concatenate(v) for k, v in columns.items()}
        regressors = {k: joined[k] for k in ("theta", "thetadot", "sign_thetadot", "y", "ydot",
                                             "relay", "forcing_phase", "time")}
        if study.setup.experiment == "free-decay":
            for key in ("y", "ydot", "relay", "forcing_phase"):
                regressors.pop(key)
        elif study.setup.experiment == "free-vibration":
            for key in ("theta", "thetadot", "sign_thetadot", "relay", "forcing_phase"):
                regressors.pop(key)
        out[signal] = SignalResiduals(signal, joined["time"], joined["residual"],
                                      joined["measured"], joined["predicted"], joined["window"],
                                      regressors)
    return out


def _pieces(values: np.ndarray, window: np.ndarray) -> list[np.ndarray]:
    cuts = np.flatnonzero(np.diff(window)) + 1
    return np.split(values, cuts)


def autocorrelation(values: np.ndarray, window: np.ndarray, max_lag: int) -> np.ndarray:
    """Pooled within-window autocorrelation at lags 0..max_lag."""
    pieces = [p - p.mean() for p in _pieces(values, window)]
    variance = sum(float(np.dot(p, p)) for p in pieces)
    if variance <= 0:
        return np.zeros(max_lag + 1)
    acf = np.empty(max_lag + 1)
    for lag in range(max_lag + 1):
        acf[lag] = sum(float(np.dot(p[lag:], p[: len(p) - lag])) for p in pieces
                       if len(p) > lag) / variance
    return acf


def predictable_fraction(values: np.ndarray, window: np.ndarray, order: int = AR_ORDER) -> float:
    """R² of the best linear predictor of each sample from the `order` before it (within
    windows): 0 for white noise, near 1 for a smooth left-over signal."""
    rows, targets = [], []
    for piece in _pieces(values, window):
        piece = piece - piece.mean()
        if len(piece) <= order + 1:
            continue
        lagged = np.lib.stride_tricks.sliding_window_view(piece, order + 1)
        rows.append(lagged[:, :-1])
        targets.append(lagged[:, -1])
    if not rows:
        return 0.0
    x, y = np.concatenate(rows), np.concatenate(targets)
    total = float(np.dot(y, y))
    if total <= 0:
        return 0.0
    coefficients = np.linalg.lstsq(x, y, rcond=None)[0]
    explained = total - float(np.sum((y - x @ coefficients) ** 2))
    # Remove what `order` free coefficients explain by chance in white noise.
    return max(0.0, explained / total - order / len(y))


def _correlation_ratio(residual: np.ndarray, regressor: np.ndarray) -> float:
    """η²: share of the residual's variance explained by its mean in quantile bins."""
    if np.ptp(regressor) == 0:
        return 0.0
    edges = np.unique(np.quantile(regressor, np.linspace(0, 1, BINS + 1)))
    if len(edges) < 3:
        edges = np.array([regressor.min(), 0.5 * (regressor.min() + regressor.max()),
                          regressor.max()])
    index = np.clip(np.searchsorted(edges, regressor, side="right") - 1, 0, len(edges) - 2)
    counts = np.bincount(index)
    sums = np.bincount(index, weights=residual)
    means = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
    centred = residual - residual.mean()
    total = float(np.dot(centred, centred))
    between = float(np.sum(counts * (means - residual.mean()) ** 2))
    return between / total if total > 0 else 0.0


def spectrum_peak(values: np.ndarray, window: np.ndarray, time: np.ndarray) -> tuple[float,
                                                                                   float]:
    """(frequency [Hz], share of the variance within ±2 bins of it) of the averaged
    periodogram of the windows."""
    pieces = _pieces(values, window)
    times = _pieces(time, window)
    length = min(len(p) for p in pieces)
    if length < 16:
        return 0.0, 0.0
    dt = float(np.median(np.diff(times[0])))
    taper = np.hanning(length)
    power = np.zeros(length // 2 + 1)
    for piece in pieces:
        segment = piece[:length] - piece[:length].mean()
        power += np.abs(np.fft.rfft(segment * taper)) ** 2
    power[0] = 0.0
    k = int(np.argmax(power))
    share = float(power[max(k - 2, 0):k + 3].sum() / max(power.sum(), 1e-300))
    return k / (length * dt), share


@dataclass
class Analysis:
    signal: str
    rms: float
    nrms: float
    acf: np.ndarray
    band: float
    outside_band: float  # share of lags 1..max_lag outside the band
    ljung_box_q: float
    ljung_box_p: float
    predictable: float
    inflation: float  # long-run variance over variance (1 for white noise)
    correlations: dict[str, dict[str, float]]
    peak_frequency_hz: float
    peak_share: float
    when: dict[str, float]

    def white(self, threshold: float) -> bool:
        return self.predictable < threshold

    def as_dict(self) -> dict[str, object]:
        return {
            "rms": self.rms, "unit": UNITS[self.signal], "nrms": self.nrms,
            "acf_band": self.band, "acf_outside_band": self.outside_band,
            "acf": [float(v) for v in self.acf[: min(len(self.acf), 41)]],
            "ljung_box_q": self.ljung_box_q, "ljung_box_p": self.ljung_box_p,
            "predictable_fraction": self.predictable, "variance_inflation": self.inflation,
            "correlations": self.correlations,
            "spectrum_peak_hz": self.peak_frequency_hz, "spectrum_peak_share": self.peak_share,
            "when": self.when,
        }


def analyse(residuals: SignalResiduals, max_lag: int = 60) -> Analysis:
    r, window = residuals.residual, residuals.window
    n = len(r)
    rms = float(np.sqrt(np.mean(r**2)))
    spread = float(np.std(residuals.measured))
    acf = autocorrelation(r, window, max_lag)
    band = 1.96 / math.sqrt(n)
    lags = np.arange(1, LJUNG_BOX_LAGS + 1)
    q = float(n * (n + 2) * np.sum(acf[lags] ** 2 / (n - lags)))
    weights = 1.0 - np.arange(1, len(acf)) / len(acf)  # Bartlett
    inflation = max(1.0, 1.0 + 2.0 * float(np.sum(weights * acf[1:])))
    n_eff = n / inflation
    correlations = {}
    for name, values in residuals.regressors.items():
        if np.ptp(values) == 0:
            continue
        pearson = float(np.corrcoef(r, values)[0, 1])
        eta2 = _correlation_ratio(r, values)
        correlations[name] = {
            "r": pearson, "r_chance": 1.96 / math.sqrt(n_eff),
            "eta2": eta2, "eta2_chance": (BINS - 1) / n_eff,
        }
    frequency, share = spectrum_peak(r, window, residuals.time)
    when = {}
    for name in ("time", "relay", "thetadot", "ydot"):
        values = residuals.regressors.get(name)
        if values is None or np.ptp(values) == 0:
            continue
        key = np.abs(values) if name in ("thetadot", "ydot") else values
        high = key > np.median(key)
        if high.all() or not high.any():
            continue
        when[f"rms_ratio_high_vs_low_{name}"] = float(
            np.sqrt(np.mean(r[high] ** 2)) / max(np.sqrt(np.mean(r[~high] ** 2)), 1e-300))
    return Analysis(residuals.signal, rms, rms / spread if spread > 0 else math.inf, acf, band,
                    float(np.mean(np.abs(acf[1:]) > band)), q, float(chi2.sf(q, len(lags))),
                    predictable_fraction(r, window), inflation, correlations, frequency, share,
                    when)


def describe(analysis: Analysis, floor: float) -> dict[str, object] | None:
    """A plain description of structure left in a residual, or None if there is none to
    speak of (white, or no larger than the noise floor)."""
    structured = analysis.predictable >= 0.05 or analysis.rms > 1.5 * floor
    if not structured:
        return None
    notable = sorted(
        ((name, c) for name, c in analysis.correlations.items()
         if c["eta2"] > 3 * c["eta2_chance"] or abs(c["r"]) > 3 * c["r_chance"]),
        key=lambda item: -item[1]["eta2"])
    parts = [f"{analysis.signal} residual {analysis.rms:.3g} {UNITS[analysis.signal]} RMS "
             f"({analysis.rms / floor:.1f}× the noise floor); a linear predictor explains "
             f"{100 * analysis.predictable:.0f}% of it from its own past"]
    if analysis.peak_share > 0.2:
        parts.append(f"{100 * analysis.peak_share:.0f}% of its power near "
                     f"{analysis.peak_frequency_hz:.3g} Hz")
    if notable:
        parts.append("it goes with " + ", ".join(
            f"{name} (η² = {c['eta2']:.2f}, r = {c['r']:+.2f})" for name, c in notable[:3]))
    for key, ratio in analysis.when.items():
        if ratio > 1.5 or ratio < 1 / 1.5:
            what = key.removeprefix("rms_ratio_high_vs_low_")
            side = "high" if ratio > 1 else "low"
            parts.append(f"it is {max(ratio, 1 / ratio):.1f}× larger where {what} is {side}")
    return {
        "signal": analysis.signal, "rms": analysis.rms, "unit": UNITS[analysis.signal],
        "noise_floor": floor, "predictable_fraction": analysis.predictable,
        "spectrum_peak_hz": analysis.peak_frequency_hz,
        "correlates_with": [{"regressor": n, **c} for n, c in notable[:5]],
        "when": analysis.when, "description": "; ".join(parts) + ".",
    }

