"""Error figures of a fitted model on a set of windows: RMS of each signal's residual, the
same normalised by the signal's spread, and the short-horizon prediction error: each window's
simulation run on past its end into the next `horizon` seconds of data, which it was not
fitted to (a real prediction from the state at the window's end). And the free run
(`free_runs`): the model simulated over a whole stretch of held-out motion from one fitted
state, as long as it stays predictable; short windows restarted from fitted states can look
good locally while the model drifts over a whole decay."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.identify.evaluation import Point
from rig.identify.study import Study
from rig.identify.windows import Window, make_window

UNIT_SUFFIX = {"angle": "rad", "displacement": "m"}


def _extension(study: Study, window: Window, horizon: float) -> Window | None:
    run = study.runs[window.run]
    stretch = study.plan.stretch_of(window.run, window.t0)
    end = window.t1 + horizon if stretch is None else min(window.t1 + horizon, stretch.t1)
    if np.any((run.disturbances >= window.t1) & (run.disturbances < end)):
        return None
    # Not past the stretch of free motion (into a gap, a hand's motion, the final stop).
    return make_window(window.run, run, window.t1, end, window.index, require_motion=False)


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


# The free run counts while it stays predictable: it is cut where its error first exceeds
# this share of the signal's standard deviation over the record (past that, a prediction of
# the wrong phase says nothing more: one of random phase errs by √2 of it).
FREE_RUN_LIMIT = 0.5


@dataclass
class FreeRun:
    """The model simulated from one fitted state over the rest of a stretch of free motion:
    each signal's measured and predicted values on its sample times, and where the
    prediction stopped being predictable (`horizon_end`)."""

    run: int
    t0: float
    t1: float
    horizon_end: float
    time: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]
    predicted: dict[str, np.ndarray]


def free_runs(study: Study, point: Point, which: list[int]) -> list[FreeRun]:
    """For each stretch of free motion holding one of windows `which`: the model run from
    the fitted initial state of the first of them to the end of the stretch (MATLAB's
    `compare`: one state, no restarts), through the windows after it whatever their role."""
    ev = study.evaluator
    conduction = ev.conduction(point)
    firsts: dict[tuple[int, float], int] = {}
    for w in sorted(which, key=lambda k: (ev.windows[k].run, ev.windows[k].t0)):
        window = ev.windows[w]
        stretch = study.plan.stretch_of(window.run, window.t0)
        if stretch is not None:
            firsts.setdefault((stretch.run, stretch.t0), w)
    out = []
    for (run_index, start), w in firsts.items():
        stretch = study.plan.stretch_of(run_index, start)
        assert stretch is not None
        first, run = ev.windows[w], study.runs[run_index]
        span = make_window(run_index, run, first.t0, stretch.t1, first.index,
                           require_motion=False)
        if span is None:
            continue
        try:
            raw = ev.simulate_window(ev.model_for(point.model, run_index,
                                                  point.session(run_index)), span,
                                     ev.initial_state(point, w), conduction[run_index])
        except (ValueError, ZeroDivisionError, FloatingPointError, OverflowError):
            continue
        prediction = ev.predict(point.model, raw, span, point.offsets)
        times, measured, predicted = {}, {}, {}
        end = span.t1
        for signal in ev.signals:
            if signal in first.resting:
                continue  # held still: nothing of it is predicted
            rows = span.rows[signal]
            times[signal] = run.signals[signal].time[rows]
            measured[signal] = run.signals[signal].value[rows]
            predicted[signal] = prediction[signal][span.at[signal]]
            error = np.abs(measured[signal] - predicted[signal])
            lost = np.flatnonzero(~(error <= FREE_RUN_LIMIT * np.std(measured[signal])))
            if len(lost):
                end = min(end, float(times[signal][lost[0]]))
        out.append(FreeRun(run_index, span.t0, span.t1, end, times, measured, predicted))
    return out


def free_run_summary(runs: list[FreeRun]) -> dict[str, float]:
    """RMS of each signal's free-run error over the predictable part of every free run,
    the time that part covers (`horizon_s`) and the time the runs span (`span_s`)."""
    out: dict[str, float] = {"records": float(len(runs)),
                             "horizon_s": float(sum(r.horizon_end - r.t0 for r in runs)),
                             "span_s": float(sum(r.t1 - r.t0 for r in runs))}
    for signal in {s for r in runs for s in r.measured}:
        errors = [r.measured[signal][r.time[signal] < r.horizon_end]
                  - r.predicted[signal][r.time[signal] < r.horizon_end]
                  for r in runs if signal in r.measured]
        pooled = np.concatenate(errors)
        if len(pooled):
            out[f"{signal}_rms_{UNIT_SUFFIX[signal]}"] = float(np.sqrt(np.mean(pooled**2)))
    return out
