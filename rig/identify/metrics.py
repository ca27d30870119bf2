"""Error figures of a fitted model on a set of windows: RMS of each signal's residual, the
same normalised by the signal's spread, and the short-horizon prediction error: each window's
simulation run on past its end into the next `horizon` seconds of data, which it was not
fitted to (a real prediction from the state at the window's end)."""

from __future__ import annotations

import numpy as np

from rig.identify.evaluation import Point
from rig.identify.study import Study
from rig.identify.windows import Window, make_window

UNIT_SUFFIX = {"angle": "rad", "displacement": "m"}


def _extension(study: Study, window: Window, horizon: float) -> Window | None:
    run = study.runs[window.run]
    if np.any((run.disturbances >= window.t1) & (run.disturbances < window.t1 + horizon)):
        return None
    return make_window(window.run, run, window.t1, window.t1 + horizon, window.index,
                       require_motion=False)


def prediction_errors(study: Study, point: Point, which: list[int],
                      horizon: float) -> dict[str, np.ndarray]:
    """Residuals (measured − predicted) of each signal over the `horizon` after each window."""
    ev = study.evaluator
    conduction = ev.conduction(point)
    out: dict[str, list[np.ndarray]] = {s: [] for s in ev.signals}
    for w in which:
        window = ev.windows[w]
        ahead = _extension(study, window, horizon)
        if ahead is None:
            continue
        times = np.unique(np.concatenate([window.times, ahead.times]))
        try:
            raw = ev.simulate_window(ev.model_for(point.model, window.run,
                                                  point.session(window.run)), window,
                                     ev.initial_state(point, w), conduction[window.run], times,
                                     ahead.t1)
        except (ValueError, ZeroDivisionError, FloatingPointError, OverflowError):
            continue
        prediction = ev.predict(point.model, raw, window, point.offsets, times)
        run = study.runs[window.run]
        for signal in ev.signals:
            rows = ahead.rows[signal]
            at = np.searchsorted(times, run.signals[signal].time[rows])
            out[signal].append(run.signals[signal].value[rows] - prediction[signal][at])
    return {s: np.concatenate(v) if v else np.zeros(0) for s, v in out.items()}


def error_summary(study: Study, point: Point, which: list[int], residuals: list[np.ndarray],
                  horizon: float) -> dict[str, float]:
    """RMS, normalised RMS and prediction RMS per signal over windows `which`
    (`residuals`: their weighted residuals at `point`)."""
    ev = study.evaluator
    pooled: dict[str, list[np.ndarray]] = {s: [] for s in ev.signals}
    measured: dict[str, list[np.ndarray]] = {s: [] for s in ev.signals}
    for w, r in zip(which, residuals, strict=True):
        window = ev.windows[w]
        for signal, values in ev.unweighted(r, window).items():
            pooled[signal].append(values)
            measured[signal].append(study.runs[window.run].signals[signal].value[
                window.rows[signal]])
    ahead = prediction_errors(study, point, which, horizon)
    out: dict[str, float] = {"windows": float(len(which)), "prediction_horizon_s": horizon}
    for signal in ev.signals:
        values = np.concatenate(pooled[signal])
        rms = float(np.sqrt(np.mean(values**2)))
        spread = float(np.std(np.concatenate(measured[signal])))
        suffix = UNIT_SUFFIX[signal]
        out[f"{signal}_rms_{suffix}"] = rms
        out[f"{signal}_nrms"] = rms / spread if spread > 0 else float("nan")
        if len(ahead[signal]):
            out[f"{signal}_prediction_rms_{suffix}"] = float(np.sqrt(np.mean(ahead[signal]**2)))
    return out
