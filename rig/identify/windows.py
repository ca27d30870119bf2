"""Cutting sessions into short windows for multiple shooting, and choosing the held-out ones.

Why windows: over a long stretch a chaotic or rotating trajectory diverges from any model
however good (a tiny error in θ̇ becomes a whole revolution), so one long simulation compared
with the data has a cost surface of narrow pits. Each window is simulated from its own initial
state, fitted with the parameters; over a second or two the divergence stays small and the
least-squares problem stays smooth.

Driven sessions: a window starts at a commanded relay closing. Before it the relay was open,
so the current is exactly 0 there and the circuit is simulated from i = 0: the unmeasured
current never needs a guess. Free experiments have no current and use equal windows."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from rig.identify.initial import turning_points
from rig.identify.measured import Run, Signal

MIN_SAMPLES = 8  # per signal and window
# A window whose signals all move less than this many noise floors is at rest: it only says
# the friction holds (an inequality, not smooth in the parameters), so it is not used.
MIN_MOTION_FLOORS = 12.0
# The same holds for one signal held still while another moves (a pendulum held by friction
# on a driven support), but only for a signal that does not move at all: its readings span
# no more than one quantisation step plus this many standard deviations of reading noise
# over the window (a second of noise spans about 6.5). Its samples are left out and its
# level kept for the window's state.
HELD_NOISE_SPAN = 7.0


def held_still(signal: Signal, values: np.ndarray) -> bool:
    band = signal.resolution + HELD_NOISE_SPAN * signal.reading_noise
    return float(np.ptp(values)) <= band


@dataclass
class Window:
    run: int
    t0: float
    t1: float
    times: np.ndarray  # sorted sample times of all its signals, in [t0, t1)
    rows: dict[str, np.ndarray]  # signal -> indices into the run's samples
    at: dict[str, np.ndarray]  # signal -> positions of those samples in `times`
    heldout: bool = False
    index: int = 0  # position in the session's sequence of windows
    # signals held still while another moves -> the level they sat at (their rows are empty)
    resting: dict[str, float] = field(default_factory=dict)


def settling_time(signal: Signal) -> float:
    """When a decaying record comes to rest for good: one period (two turning-point gaps)
    before the last sample that differs from the final value by more than the motion
    threshold. Around the final stop the model's stick decision flips from one turning point
    to the next as the friction changes, so the cost jumps there; the fit must not see it.
    The end of the record when it never settles."""
    band = 0.5 * MIN_MOTION_FLOORS * signal.floor
    away = np.flatnonzero(np.abs(signal.value - np.median(signal.value[-MIN_SAMPLES:])) > band)
    if len(away) == 0 or away[-1] >= len(signal.value) - MIN_SAMPLES:
        return float(signal.time[-1])
    moving_until = float(signal.time[away[-1]])
    times, _ = turning_points(signal)
    gaps = np.diff(times[times <= moving_until])
    period = 2.0 * float(np.median(gaps[-6:])) if len(gaps) else 0.0
    return moving_until - period


def _boundaries(run: Run, length: float, at_closings: bool) -> np.ndarray:
    start = run.start
    # Informative while anything still moves (a driven support keeps moving after the
    # pendulum has come to rest).
    end = min(run.end, max(settling_time(s) for s in run.signals.values()))
    if at_closings:
        closings = run.on_edges[(run.on_edges >= start) & (run.on_edges <= end)]
        if len(closings) >= 2:
            chosen = [closings[0]]
            for edge in closings[1:]:
                if edge - chosen[-1] >= length * (1 - 1e-9):
                    chosen.append(edge)
            return np.array(chosen)
    count = int(np.floor((end - start) / length + 1e-9))
    return start + length * np.arange(count + 1)


def make_window(run_index: int, run: Run, t0: float, t1: float, index: int,
                require_motion: bool = True) -> Window | None:
    """The window [t0, t1) of a run; None when a signal has too few samples there, or (with
    `require_motion`) when nothing moves; then, too, a signal held still while another
    moves is left out (`Window.resting`)."""
    rows, moving = {}, False
    for name, signal in run.signals.items():
        lo, hi = np.searchsorted(signal.time, [t0, t1], side="left")
        if hi - lo < MIN_SAMPLES:
            return None
        rows[name] = np.arange(lo, hi)
        moving |= float(np.ptp(signal.value[lo:hi])) > MIN_MOTION_FLOORS * signal.floor
    resting = {}
    if require_motion:
        if not moving:
            return None
        for name, signal in run.signals.items():
            values = signal.value[rows[name]]
            if held_still(signal, values):
                resting[name] = float(np.median(values))
                rows[name] = rows[name][:0]
    times = np.unique(np.concatenate([run.signals[name].time[r] for name, r in rows.items()]))
    at = {name: np.searchsorted(times, run.signals[name].time[r]) for name, r in rows.items()}
    return Window(run_index, float(t0), float(t1), times, rows, at, index=index,
                  resting=resting)


def make_windows(runs: list[Run], length: float, at_closings: bool) -> list[Window]:
    """Contiguous windows of about `length` seconds over every run (none across a
    disturbance such as a hand flick, none where nothing moves, none at or after the final
    stop of a decay)."""
    windows: list[Window] = []
    for run_index, run in enumerate(runs):
        edges = _boundaries(run, length, at_closings)
        for k, (t0, t1) in enumerate(itertools.pairwise(edges)):
            if np.any((run.disturbances >= t0) & (run.disturbances < t1)):
                continue
            window = make_window(run_index, run, t0, t1, k)
            if window is not None:
                windows.append(window)
    if not windows:
        raise ValueError(f"no usable window of {length:g} s in the data (sessions too short, "
                         "or too few samples)")
    return windows


def assign_holdout(windows: list[Window], runs: int, mode: str, every: int) -> str:
    """Mark held-out windows; return a description of the choice."""
    if mode == "auto":
        # Interleaved even with several sessions: sessions often differ on purpose (supply
        # voltages), and what separates effects is having every session in the fit.
        mode = "interleaved"
    if mode == "last-session":
        if runs < 2:
            raise ValueError("holdout 'last-session' needs at least two sessions")
        for w in windows:
            w.heldout = w.run == runs - 1
        description = "the last session"
    else:
        for w in windows:
            w.heldout = w.index % every == every - 1
        suffix = {1: "st", 2: "nd", 3: "rd"}.get(every % 10 if every % 100 not in (11, 12, 13)
                                                 else 0, "th")
        description = f"every {every}{suffix} window of each session (interleaved)"
    fit = sum(not w.heldout for w in windows)
    held = len(windows) - fit
    if fit < 2 or held < 2:
        raise ValueError(f"too few windows to fit and to hold out ({fit} and {held}); give a "
                         "longer session or shorter windows")
    return description
