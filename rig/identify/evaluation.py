"""Simulating windows and comparing them with the data: the one place where the model meets
the measurements.

A `Point` is everything the predictions depend on: the model (its values, its relay and sensor
terms), each session's own values (the mains phase at the session's t = 0: a recording starts
anywhere in the mains cycle), the sensor offsets of each session and the initial state of
every window. Predictions
of a signal are the model's sensor terms applied to the simulated state, plus the session's
offset (the encoder's magnet zero, the laser's zero). Residuals are (prediction − measurement)
divided by the signal's weight σ, window by window, signals in a fixed order.

Windows are independent simulations (multiple shooting), so they run on a thread per core:
the integrator releases the GIL."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import TypeVar

import numpy as np

from rig.identify.measured import Run
from rig.identify.windows import Window
from rig.model import RigModel, Tolerances
from rig.model.simulation import integrate_through_edges

STATE_OF_SIGNAL = {"angle": 2, "displacement": 0}
OFFSET_COLUMN = {"angle": 0, "displacement": 1}
_WORKERS = ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                              thread_name_prefix="rig-identify-window")
T = TypeVar("T")
R = TypeVar("R")


def map_windows(function: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """`function` over independent windows, one thread per core. Not nested: a function
    mapped here must only simulate single windows (which run inline)."""
    if len(items) <= 1:
        return [function(item) for item in items]
    return list(_WORKERS.map(function, items))


@dataclass
class Point:
    model: RigModel
    offsets: np.ndarray  # (runs, 2): angle offset [rad], displacement offset [m]
    states: np.ndarray  # (windows, 5): initial state of every window
    # Per run, model values that are the session's own (empty: none); they act on the
    # simulation (dynamics and relay terms), over the model's value.
    sessions: tuple[Mapping[str, float], ...] = ()

    def with_states(self, states: np.ndarray) -> Point:
        return replace(self, states=states)

    def session(self, run: int) -> Mapping[str, float]:
        return self.sessions[run] if self.sessions else {}


class Evaluator:
    """Simulates and measures windows of prepared runs."""

    def __init__(self, runs: list[Run], windows: list[Window], signals: Sequence[str],
                 tolerances: Tolerances, sigma: dict[str, float],
                 ties: Mapping[str, str] | None = None) -> None:
        self.runs = runs
        self.windows = windows
        self.signals = tuple(signals)
        self.tolerances = tolerances
        self.sigma = dict(sigma)
        # tied parameter -> its source: a session's own value carries to what is tied to it
        self.ties = dict(ties or {})
        self.simulations = 0  # window-passes run, for the report's cost figures
        self._last_model: RigModel | None = None
        self._per_run: dict[tuple[int, tuple[tuple[str, float], ...]], RigModel] = {}
        self._lock = threading.Lock()

    def derived(self, runs: list[Run] | None = None,
                windows: list[Window] | None = None) -> Evaluator:
        """An evaluator of other runs or windows, with the same signals, weights and ties."""
        return Evaluator(self.runs if runs is None else runs,
                         self.windows if windows is None else windows, self.signals,
                         self.tolerances, self.sigma, self.ties)

    def model_for(self, model: RigModel, run: int,
                  session: Mapping[str, float] | None = None) -> RigModel:
        """The model with the run's own settings (its supply voltage) and the session's own
        values (`Point.session`) applied."""
        values = {**self.runs[run].values, **(session or {})}
        values.update({tied: values[source] for tied, source in self.ties.items()
                       if source in values and tied in model.values})
        if not values:
            return model
        key = (run, tuple(sorted(values.items())))
        with self._lock:  # windows of several fits may ask at once
            if model is not self._last_model or len(self._per_run) > 64:
                self._last_model, self._per_run = model, {}
            if key not in self._per_run:
                self._per_run[key] = model.with_values(values)
            return self._per_run[key]

    # ------------------------------------------------------------------ simulation
    def conduction(self, point: Point) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each run's commanded edges passed through the model's relay terms."""
        out = []
        for k, run in enumerate(self.runs):
            model = self.model_for(point.model, k, point.session(k))
            times, levels = run.edge_times.astype(float), run.edge_levels.astype(np.int64)
            for term in model.relay_terms:
                times, levels = term.transform(times, levels, model.term_values(term))
            out.append((np.asarray(times, float), np.asarray(levels, np.int64)))
        return out

    def simulate_window(self, model: RigModel, window: Window, initial: np.ndarray,
                        edges: tuple[np.ndarray, np.ndarray], times: np.ndarray | None = None,
                        t_end: float | None = None) -> np.ndarray:
        """States at `times` (default: the window's samples) from `initial` at window.t0.
        The whole window runs in the integrator's edge loop (one call, no Python per relay
        edge: windows are short and many)."""
        times = window.times if times is None else times
        t_end = window.t1 if t_end is None else t_end
        edge_times, edge_levels = edges
        first = max(int(np.searchsorted(edge_times, window.t0, side="right")) - 1, 0)
        inside = np.flatnonzero((edge_times > window.t0) & (edge_times < t_end))
        starts = np.concatenate(([window.t0], edge_times[inside]))
        levels = np.concatenate(([edge_levels[first]], edge_levels[inside])).astype(np.int64)
        state = np.array(initial, dtype=float)
        state[4] = 0.0  # windows start with the current at 0 (at a closing, or relay open)
        out, _, _ = integrate_through_edges(model, state, starts, levels, t_end, times,
                                            self.tolerances)
        with self._lock:
            self.simulations += 1
        return out

    def initial_state(self, point: Point, w: int) -> np.ndarray:
        """Window w's initial state. A signal held still there (`Window.resting`, its
        samples left out) sits at rest where its sensor says, whatever the session's offset:
        nothing else measures it, and an angle left free could wander by whole turns
        unseen. (Its offset's column ignores this: a held pendulum does not move the
        support.)"""
        window = self.windows[w]
        state = point.states[w]
        if window.resting:
            state = state.copy()
            for signal, level in window.resting.items():
                first = STATE_OF_SIGNAL[signal]
                offset = point.offsets[window.run, OFFSET_COLUMN[signal]]
                state[first: first + 2] = level - offset, 0.0
        return state

    def run_models(self, point: Point, runs: Iterable[int]) -> dict[int, RigModel]:
        """The point's model for each of `runs` (`model_for`), compiled here: work mapped
        on the worker threads must not compile."""
        models = {run: self.model_for(point.model, run, point.session(run)) for run in runs}
        for model in models.values():
            model.compiled_terms  # noqa: B018
        return models

    def simulate(self, point: Point, which: Sequence[int]) -> list[np.ndarray] | None:
        """Raw states of windows `which` (indices into self.windows); None if the model
        cannot be simulated there (it blew up or the integrator gave up)."""
        edges = self.conduction(point)
        models = self.run_models(point, {self.windows[w].run for w in which})

        def one(w: int) -> np.ndarray:
            window = self.windows[w]
            return self.simulate_window(models[window.run], window,
                                        self.initial_state(point, w), edges[window.run])

        try:
            out = map_windows(one, which)
        except (ValueError, ZeroDivisionError, FloatingPointError, OverflowError):
            return None
        if not all(np.all(np.isfinite(raw[:, :4])) for raw in out):
            return None
        return out

    # ------------------------------------------------------------------ measurement
    def predict(self, model: RigModel, raw: np.ndarray, window: Window,
                offsets: np.ndarray, times: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What each signal should read on `times` (default: the window's samples)."""
        times = window.times if times is None else times
        out = {}
        for name in self.signals:
            model_signal = "theta" if name == "angle" else "y"
            values = raw[:, STATE_OF_SIGNAL[name]]
            for term in model.sensor_terms:
                values = term.measure(model_signal, times, values, model.term_values(term))
            out[name] = values + offsets[window.run, OFFSET_COLUMN[name]]
        return out

    def residual(self, prediction: dict[str, np.ndarray], window: Window) -> np.ndarray:
        parts = []
        for name in self.signals:
            measured = self.runs[window.run].signals[name].value[window.rows[name]]
            parts.append((prediction[name][window.at[name]] - measured) / self.sigma[name])
        return np.concatenate(parts)

    def segments(self, window: Window) -> list[tuple[int, int]]:
        out, start = [], 0
        for name in self.signals:
            n = len(window.rows[name])
            out.append((start, start + n))
            start += n
        return out

    def residuals(self, point: Point, which: Sequence[int],
                  raw: list[np.ndarray] | None = None) -> list[np.ndarray] | None:
        raw = self.simulate(point, which) if raw is None else raw
        if raw is None:
            return None
        out = []
        for w, states in zip(which, raw, strict=True):
            window = self.windows[w]
            out.append(self.residual(self.predict(point.model, states, window, point.offsets),
                                     window))
        return out

    def unweighted(self, residual: np.ndarray, window: Window) -> dict[str, np.ndarray]:
        """A window's residual split by signal, in the signal's own unit."""
        return {name: residual[lo:hi] * self.sigma[name]
                for name, (lo, hi) in zip(self.signals, self.segments(window), strict=True)}
