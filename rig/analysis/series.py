"""The record the analysis works on: angle (and optional displacement and switching) on one
uniform time grid, with θ̇ estimated from θ by a Savitzky–Golay differentiator (robust to the
encoder's 10-bit steps and to timestamp jitter, which resampling averages out)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from rig.analysis.settings import AnalysisSettings
from rig.session_data import SessionData

MARKED_EVENTS = ("output_on", "output_off", "mark", "fault")


@dataclass
class Series:
    """Uniformly sampled record, times in seconds from the session's start. `theta` is
    unwrapped [rad]; `y` [m] and `relay` (0/1) are NaN-free where present, `y` bridging the
    stretches where the laser had no valid reading, which `y_missing` marks. `events` are
    the session's moments worth marking (output on and off, marks, faults)."""

    t: np.ndarray
    theta: np.ndarray
    thetadot: np.ndarray
    y: np.ndarray | None = None
    relay: np.ndarray | None = None
    impact_times: np.ndarray | None = None
    y_missing: np.ndarray | None = None
    events: tuple[tuple[float, str], ...] = ()

    @property
    def sample_rate(self) -> float:
        return 1.0 / float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def window(self, t_start: float, t_end: float | None = None) -> Series:
        """The part of the record in [t_start, t_end]."""
        end = self.t[-1] if t_end is None else t_end
        keep = (self.t >= t_start) & (self.t <= end)
        impacts = self.impact_times
        if impacts is not None:
            impacts = impacts[(impacts >= t_start) & (impacts <= end)]
        return Series(
            t=self.t[keep],
            theta=self.theta[keep],
            thetadot=self.thetadot[keep],
            y=None if self.y is None else self.y[keep],
            relay=None if self.relay is None else self.relay[keep],
            impact_times=impacts,
            y_missing=None if self.y_missing is None else self.y_missing[keep],
            events=tuple((at, kind) for at, kind in self.events if t_start <= at <= end),
        )


def _median_rate(t: np.ndarray) -> float:
    steps = np.diff(t)
    steps = steps[steps > 0]
    if steps.size == 0:
        raise ValueError("time stamps do not increase: cannot analyse")
    return 1.0 / float(np.median(steps))


def _clean_times(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sort by time, drop non-finite values and repeated stamps (keep the first)."""
    good = np.isfinite(t) & np.isfinite(values)
    t, values = t[good], values[good]
    order = np.argsort(t, kind="stable")
    t, values = t[order], values[order]
    first = np.concatenate(([True], np.diff(t) > 0))
    return t[first], values[first]


def differentiate(theta: np.ndarray, sample_rate: float, settings: AnalysisSettings) -> np.ndarray:
    """θ̇ by a Savitzky–Golay derivative over `derivative_window_s`."""
    window = round(settings.derivative_window_s * sample_rate)
    window = max(settings.derivative_polyorder + 2, window)
    window += 1 - window % 2  # odd length
    if window > theta.size:
        raise ValueError(f"record of {theta.size} samples is too short to differentiate")
    return savgol_filter(
        theta, window, settings.derivative_polyorder, deriv=1, delta=1.0 / sample_rate
    )


def series_from_arrays(
    t: np.ndarray,
    theta: np.ndarray,
    *,
    y: tuple[np.ndarray, np.ndarray] | np.ndarray | None = None,
    relay: tuple[np.ndarray, np.ndarray] | np.ndarray | None = None,
    thetadot: np.ndarray | None = None,
    impact_times: np.ndarray | None = None,
    settings: AnalysisSettings | None = None,
    y_missing: tuple[np.ndarray, np.ndarray] | None = None,
    events: tuple[tuple[float, str], ...] = (),
) -> Series:
    """Build a `Series` from arrays. `theta` may be wrapped (it is unwrapped). `y` and `relay`
    are either arrays on `t` or (time, values) pairs of their own streams. A given `thetadot`
    (model truth) is resampled; otherwise θ̇ is estimated from θ. `y_missing` is (time,
    True where the laser had no valid reading) of the laser's own samples."""
    settings = settings or AnalysisSettings()
    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if t.shape != theta.shape or t.ndim != 1:
        raise ValueError("t and theta must be 1-D arrays of one length")
    t_clean, theta_clean = _clean_times(t, theta)
    if t_clean.size < 16:
        raise ValueError(f"only {t_clean.size} usable angle samples: too short to analyse")
    rate = settings.resample_rate or _median_rate(t_clean)
    grid = t_clean[0] + np.arange(int(np.floor((t_clean[-1] - t_clean[0]) * rate)) + 1) / rate
    unwrapped = np.unwrap(theta_clean)
    theta_grid = np.interp(grid, t_clean, unwrapped)
    if thetadot is None:
        rate_grid = differentiate(theta_grid, rate, settings)
    else:
        rate_grid = np.interp(grid, *_clean_times(t, np.asarray(thetadot, dtype=float)))

    def on_grid(stream: tuple[np.ndarray, np.ndarray] | np.ndarray | None) -> np.ndarray | None:
        if stream is None:
            return None
        times, values = stream if isinstance(stream, tuple) else (t, stream)
        times, values = _clean_times(np.asarray(times, float), np.asarray(values, float))
        if times.size < 2:
            return None
        return np.interp(grid, times, values)

    relay_grid = on_grid(relay)
    if relay_grid is not None:
        relay_grid = (relay_grid >= 0.5).astype(float)
    missing_grid = None
    if y_missing is not None and y_missing[0].size:
        # A grid point is missing where the laser sample nearest to it had no reading.
        times, missing = y_missing
        nearest = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
        nearest -= (grid - times[nearest - 1]) < (times[nearest] - grid)
        missing_grid = np.asarray(missing, bool)[nearest]
    return Series(
        t=grid,
        theta=theta_grid,
        thetadot=rate_grid,
        y=on_grid(y),
        relay=relay_grid,
        impact_times=None if impact_times is None else np.asarray(impact_times, dtype=float),
        y_missing=missing_grid if missing_grid is not None and missing_grid.any() else None,
        events=events,
    )


def series_from_session(session: SessionData, settings: AnalysisSettings | None = None) -> Series:
    """The measured angle (or, for a simulated session without an angle stream, the truth)."""
    truth = session.truth or {}
    displacement = missing = None
    laser = session.displacement
    if laser is not None and laser.time.size:
        displacement = (laser.time, laser.displacement)
        order = np.argsort(laser.time, kind="stable")
        missing = (laser.time[order], ~np.isfinite(laser.displacement[order]))
    events = tuple((event.time, event.kind) for event in session.events
                   if event.kind in MARKED_EVENTS)
    switching = None
    if session.switching is not None and session.switching.time.size:
        switching = (session.switching.time, session.switching.level.astype(float))
    impacts = truth.get("impact_times")
    if session.angle is not None and session.angle.time.size:
        return series_from_arrays(
            session.angle.time,
            session.angle.angle,
            y=displacement,
            relay=switching,
            impact_times=impacts,
            settings=settings,
            y_missing=missing,
            events=events,
        )
    if "t" in truth and "theta" in truth:
        if displacement is None and "y" in truth:
            displacement = (truth["t"], truth["y"])
        if switching is None and "relay" in truth:
            switching = (truth["t"], truth["relay"])
        return series_from_arrays(
            truth["t"],
            truth["theta"],
            y=displacement,
            relay=switching,
            thetadot=truth.get("thetadot"),
            impact_times=impacts,
            settings=settings,
            events=events,
        )
    raise ValueError("session has no angle stream and no model truth: nothing to analyse")


def series_from_npz(path: str | Path, settings: AnalysisSettings | None = None) -> Series:
    """A file written by `rig simulate` (keys t, y, ydot, theta, thetadot, current, relay and,
    when present, impact_times). The simulator's exact θ̇ is used when the file has it."""
    with np.load(Path(path)) as data:
        missing = {"t", "theta"} - set(data.files)
        if missing:
            raise ValueError(f"{path}: missing arrays {sorted(missing)}")
        arrays = {name: np.asarray(data[name]) for name in data.files}
    return series_from_arrays(
        arrays["t"],
        arrays["theta"],
        y=arrays.get("y"),
        relay=arrays.get("relay"),
        thetadot=arrays.get("thetadot"),
        impact_times=arrays.get("impact_times"),
        settings=settings,
    )


def series_from_file(path: str | Path, settings: AnalysisSettings | None = None) -> Series:
    """A recorded session (.mcap, read by rig.recording) or a `rig simulate` file (.npz)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such session file")
    if path.suffix == ".npz":
        return series_from_npz(path, settings)
    if path.suffix == ".mcap":
        from rig.recording import read_session

        return series_from_session(read_session(path), settings)
    raise ValueError(f"{path}: expected a .mcap recording or a .npz simulation")
