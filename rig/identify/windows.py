"""Cutting sessions into short windows for multiple shooting, and choosing the held-out ones.

Why windows: over a long stretch a chaotic or rotating trajectory diverges from any model
however good (a tiny error in θ̇ becomes a whole revolution), so one long simulation compared
with the data has a cost surface of narrow pits. Each window is simulated from its own initial
state, fitted with the parameters; over a second or two the divergence stays small and the
least-squares problem stays smooth.

Driven sessions: a window starts at a commanded relay closing. Before it the relay was open,
so the current is exactly 0 there and the circuit is simulated from i = 0: the unmeasured
current never needs a guess. Free experiments have no current and use equal windows.

What is fitted is chosen from the data (`plan_windows`): a session splits at gaps in its
samples (`Run.segments`); in a free experiment each segment is trimmed to its free motion:
a start held still (then released, or lifted by hand from rest up to the release), swings
that grow (energy added from outside: a push, a hand), and the time after the final stop
are left out and listed with the reason. The window length is the setting's, shortened when
the free motion is too short to give `min_windows` windows."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from rig.identify.initial import rest_level, turning_points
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
# A free swing loses energy every half cycle: a peak-to-peak swing larger than the one
# before by more than this fraction (plus SWING_GROWTH_FLOORS noise floors) means energy
# came in from outside.
SWING_GROWTH = 0.03
SWING_GROWTH_FLOORS = 6.0
# A start still for less than this is a record that begins at a turning point, not held.
HELD_MIN_S = 0.1
# A start held this close to the rest (as a fraction of the first swing's amplitude) is the
# pendulum hanging before a hand lifts it; farther, it was held at the release angle.
AT_REST_FRACTION = 0.25
# The shortest window the length may shrink to: [s], and in samples of the sparsest signal.
MIN_WINDOW_S = 0.1
MIN_WINDOW_SAMPLES = 24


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
    left_out: str = ""  # why the window is used neither to fit nor to judge ("": it is used)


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


@dataclass(frozen=True)
class Stretch:
    """A stretch [t0, t1] of a run: fitted, or left out for `reason`."""

    run: int
    t0: float
    t1: float
    reason: str = ""


@dataclass
class WindowPlan:
    """What is fitted: the free stretches of every run, what was left out and why, and the
    window length chosen."""

    length: float
    stretches: list[Stretch]
    left_out: list[Stretch]
    note: str = ""

    def stretch_of(self, run: int, t: float) -> Stretch | None:
        return next((s for s in self.stretches if s.run == run and s.t0 <= t < s.t1), None)


def signal_within(signal: Signal, t0: float, t1: float) -> Signal:
    lo, hi = np.searchsorted(signal.time, [t0, t1], side="left")
    hi = max(hi, int(np.searchsorted(signal.time, t1, side="right")))
    return replace(signal, time=signal.time[lo:hi], value=signal.value[lo:hi])


def _free_start(signal: Signal, run: int) -> tuple[float, Stretch | None]:
    """Where free motion begins in a segment (its signal `signal`), and what before it was
    left out: a start held still ends at the release, or, when it was held at the rest, at
    the first turning point after it moved (a hand lifted it there)."""
    band = max(0.5 * MIN_MOTION_FLOORS * signal.floor,
               signal.resolution + HELD_NOISE_SPAN * signal.reading_noise)
    start = float(np.median(signal.value[:MIN_SAMPLES]))
    away = np.flatnonzero(np.abs(signal.value - start) > band)
    if (len(away) == 0 or away[0] < MIN_SAMPLES
            or signal.time[away[0]] - signal.time[0] < HELD_MIN_S):
        return float(signal.time[0]), None
    release = float(signal.time[away[0] - 1])
    times, values = turning_points(signal_within(signal, release, float(signal.time[-1])))
    rest, _ = rest_level(signal_within(signal, release, float(signal.time[-1])))
    if len(values) and abs(start - rest) < AT_REST_FRACTION * abs(values[0] - rest):
        return float(times[0]), Stretch(run, float(signal.time[0]), float(times[0]),
                                        "held at rest, then moved by hand up to the release")
    return release, Stretch(run, float(signal.time[0]), release, "held still before the "
                            "release")


def _alternating(times: np.ndarray, values: np.ndarray, least: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Turning points with the wiggles taken out: a maximum and minimum closer than `least`
    (quantisation at a slow turn) are dropped as a pair, and of two neighbours of one kind
    the more extreme is kept, so what is left alternates."""
    t, v = list(times), list(values)
    changed = True
    while changed and len(v) > 2:
        changed = False
        for k in range(1, len(v)):
            if abs(v[k] - v[k - 1]) < least:
                del t[k - 1:k + 1], v[k - 1:k + 1]
                changed = True
                break
        k = 1
        while k < len(v) - 1:
            if (v[k] - v[k - 1]) * (v[k + 1] - v[k]) > 0:  # v[k] lies between: not a turn
                del t[k], v[k]
                changed = True
            else:
                k += 1
    return np.array(t), np.array(v)


def _grown_swings(signal: Signal, run: int) -> list[Stretch]:
    """Stretches where the swing grew (energy added from outside): from two turning points
    before the first grown peak-to-peak swing to the last of a run of them."""
    times, values = _alternating(*turning_points(signal), SWING_GROWTH_FLOORS * signal.floor)
    swings = np.abs(np.diff(values))
    grown = np.flatnonzero(swings[1:] > swings[:-1] * (1 + SWING_GROWTH)
                           + SWING_GROWTH_FLOORS * signal.floor) + 1  # index into swings
    out: list[Stretch] = []
    for k in grown:
        # swing k runs from turning point k to k + 1
        t0, t1 = float(times[max(k - 1, 0)]), float(times[k + 1])
        if out and t0 <= out[-1].t1:
            out[-1] = replace(out[-1], t1=t1)
        else:
            out.append(Stretch(run, t0, t1, "the swing grew (energy added from outside: a "
                               "push, a hand)"))
    return out


def _stretches(run_index: int, run: Run, free: bool) -> tuple[list[Stretch], list[Stretch]]:
    """The stretches of a run that are fitted and those left out."""
    fitted: list[Stretch] = []
    left: list[Stretch] = []
    segments = run.segments
    for a, b in segments:
        parts = {name: signal_within(s, a, b) for name, s in run.signals.items()}
        # Informative while anything still moves (a driven support keeps moving after the
        # pendulum has come to rest).
        end = min(b, max(settling_time(s) for s in parts.values()))
        if end < b:
            left.append(Stretch(run_index, end, b, "after the final stop"))
        start, cut = a, []
        if free and len(parts) == 1:
            (signal,) = parts.values()
            start, held = _free_start(signal_within(signal, a, end), run_index)
            cut = [*([held] if held else []), *_grown_swings(signal_within(signal, start, end),
                                                             run_index)]
        left += cut
        for c in cut:
            if c.t0 > start:
                fitted.append(Stretch(run_index, start, min(c.t0, end)))
            start = max(start, c.t1)
        if end > start:
            fitted.append(Stretch(run_index, start, end))
    for (_, b), (c, _) in itertools.pairwise(segments):
        left.append(Stretch(run_index, b, c, "a gap in the samples"))
    return [s for s in fitted if s.t1 > s.t0], sorted(left, key=lambda s: s.t0)


def _count(runs: list[Run], plan: WindowPlan, at_closings: bool) -> int:
    """How many windows the plan gives (those where something moves)."""
    try:
        return len(make_windows(runs, plan.length, at_closings, plan))
    except ValueError:
        return 0


def plan_windows(runs: list[Run], length: float, at_closings: bool, free: bool,
                 min_windows: int) -> WindowPlan:
    """The stretches to fit and the window length: the setting's, or shorter, down to
    MIN_WINDOW_S (and MIN_WINDOW_SAMPLES samples), so the free motion gives at least
    `min_windows` windows (driven windows start at closings and keep the setting's)."""
    fitted, left = [], []
    for k, run in enumerate(runs):
        f, lo = _stretches(k, run, free and not at_closings)
        fitted += f
        left += lo
    if not fitted:
        raise ValueError("no free motion in the data: every stretch was left out ("
                         + "; ".join(f"{runs[s.run].name} {s.t0:.2f}-{s.t1:.2f} s: "
                                     f"{s.reason}" for s in left) + ")")
    plan = WindowPlan(length, fitted, left)
    if not at_closings and _count(runs, plan, at_closings) < min_windows:
        spacing = max(float(np.median(np.diff(s.time))) for run in runs
                      for s in run.signals.values())
        shortest = max(MIN_WINDOW_S, MIN_WINDOW_SAMPLES * spacing)
        while plan.length > shortest and _count(runs, plan, at_closings) < min_windows:
            plan.length = max(shortest, plan.length * 0.9)
        total = sum(s.t1 - s.t0 for s in fitted)
        plan.note = (f"shortened from {length:g} s: the free motion lasts {total:.3g} s, "
                     f"{min_windows} windows wanted")
    return plan


def _boundaries(run: Run, stretch: Stretch, length: float, at_closings: bool) -> np.ndarray:
    start, end = stretch.t0, stretch.t1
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


def make_windows(runs: list[Run], length: float, at_closings: bool,
                 plan: WindowPlan | None = None) -> list[Window]:
    """Contiguous windows of about `length` seconds over every stretch of `plan` (default:
    each run's segments up to its final stop), none across a disturbance such as a hand
    flick, none where nothing moves."""
    if plan is None:
        plan = plan_windows(runs, length, at_closings, free=False, min_windows=0)
    windows: list[Window] = []
    counters = [0] * len(runs)
    for stretch in plan.stretches:
        run = runs[stretch.run]
        for t0, t1 in itertools.pairwise(_boundaries(run, stretch, length, at_closings)):
            k = counters[stretch.run]
            counters[stretch.run] += 1
            if np.any((run.disturbances >= t0) & (run.disturbances < t1)):
                continue
            window = make_window(stretch.run, run, t0, t1, k)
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
        if sum(w.heldout for w in windows) < 2:
            # Many short runs, each too short to hold a window out: count across them.
            for k, w in enumerate(windows):
                w.heldout = k % every == every - 1
            description = (f"every {every}{suffix} window counted across the sessions "
                           "(interleaved; each is too short to hold one out)")
    fit = sum(not w.heldout for w in windows)
    held = len(windows) - fit
    if fit < 2 or held < 2:
        raise ValueError(f"too few windows to fit and to hold out ({fit} and {held}); give a "
                         "longer record of free motion, shorter windows (settings "
                         "windows.*_s) or, with one session, a smaller holdout_every")
    return description
