"""The thesis's figure panels for one record, each as a PNG: (a) angle time history, (b)
vertical displacement, (c) phase plane after the transient, (d) amplitude spectrum of the
angle, (e) Poincaré section once per forcing period, plus the Lyapunov divergence curve."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rig.analysis.report import Analysis
from rig.analysis.series import Series


def _save(figure: plt.Figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _wrap(theta: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * theta))


def _relay_shading(axis: plt.Axes, t: np.ndarray, relay: np.ndarray | None) -> None:
    if relay is not None:
        axis.fill_between(
            t,
            0,
            1,
            where=relay > 0.5,
            color="tab:orange",
            alpha=0.12,
            lw=0,
            transform=axis.get_xaxis_transform(),
            label="relay on",
        )


_EVENT_STYLE = {  # how the session's moments are marked on the time panels
    "output_on": ("tab:green", "--", "output on"),
    "output_off": ("tab:red", "--", "output off"),
    "mark": ("tab:purple", ":", "mark"),
    "fault": ("black", ":", "fault"),
}


def _session_time_axis(axis: plt.Axes, series: Series) -> None:
    """Session time from the session's start (as `rig info` and the exports give it), with
    output on/off, marks and faults drawn where they happened."""
    shown = set()
    for at, kind in series.events:
        color, style, label = _EVENT_STYLE[kind]
        axis.axvline(at, color=color, ls=style, lw=0.8,
                     label=None if kind in shown else label)
        shown.add(kind)
    axis.set_xlim(min(0.0, float(series.t[0])), float(series.t[-1]))
    axis.set_xlabel("session time [s]")


def _out_of_range_shading(axis: plt.Axes, series: Series) -> int:
    """Grey bands where the laser gave no valid reading; returns how many grid points."""
    if series.y_missing is None:
        return 0
    axis.fill_between(series.t, 0, 1, where=series.y_missing, color="0.6", alpha=0.35, lw=0,
                      transform=axis.get_xaxis_transform())
    return int(series.y_missing.sum())


def _title_and_legend(axis: plt.Axes, title: str) -> None:
    """The legend top left, where the session's start before the first sample leaves room."""
    axis.set_title(title)
    if axis.get_legend_handles_labels()[0]:
        axis.legend(loc="upper left", fontsize=7, framealpha=0.9)


def write_panels(analysis: Analysis, directory: Path, title: str = "") -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    series, result = analysis.series, analysis.classification
    steady = series.window(result.steady_start)
    heading = f"{title} — {result.label}" if title else result.label
    written = []

    figure, axis = plt.subplots(figsize=(8, 3.2))
    axis.plot(series.t, series.theta, lw=0.7)
    _relay_shading(axis, series.t, series.relay)
    axis.axvline(result.steady_start, color="grey", ls="--", lw=0.8, label="transient ends")
    _session_time_axis(axis, series)
    axis.set(ylabel="θ [rad]")
    _title_and_legend(axis, f"(a) angular displacement {heading}")
    written.append(_save(figure, directory / "a_time_history.png"))

    figure, axis = plt.subplots(figsize=(8, 3.2))
    if series.y is not None:
        y_mm = series.y * 1e3
        if series.y_missing is not None:  # no line through what the laser did not see
            y_mm = np.where(series.y_missing, np.nan, y_mm)
        axis.plot(series.t, y_mm, lw=0.7, color="tab:green")
        missing = _out_of_range_shading(axis, series)
        if missing:
            axis.plot([], [], color="0.6", alpha=0.5, lw=6,
                      label=f"no laser reading ({missing / series.sample_rate:.2f} s)")
        _session_time_axis(axis, series)
        impacts = analysis.impacts.times
        if impacts.size:
            axis.plot(
                impacts,
                np.interp(impacts, series.t, series.y) * 1e3,
                "rv",
                ms=3,
                label=f"impacts ({analysis.impacts.method})",
            )
    else:
        axis.text(0.5, 0.5, "no displacement recorded", ha="center", transform=axis.transAxes)
        axis.set_xlabel("session time [s]")
    axis.set(ylabel="y [mm]")
    _title_and_legend(axis, "(b) vertical displacement")
    written.append(_save(figure, directory / "b_displacement.png"))

    figure, axis = plt.subplots(figsize=(5, 4.5))
    rotating = result.kind in ("rotation", "mixed", "tumbling")
    angle = _wrap(steady.theta) if rotating else steady.theta
    if rotating:  # break the line where θ wraps so no chords cross the plane
        angle = angle.copy()
        angle[1:][np.abs(np.diff(angle)) > np.pi] = np.nan
    axis.plot(angle, steady.thetadot, lw=0.4)
    axis.set(
        xlabel="θ mod 2π [rad]" if rotating else "θ [rad]",
        ylabel="θ̇ [rad/s]",
        title="(c) phase plane after the transient",
    )
    written.append(_save(figure, directory / "c_phase_plane.png"))

    figure, axis = plt.subplots(figsize=(6, 3.5))
    spectrum = analysis.spectrum
    shown = spectrum.frequency <= max(30.0, 4 * (analysis.forcing.frequency or 0))
    axis.plot(spectrum.frequency[shown], spectrum.amplitude[shown], lw=0.8)
    if analysis.forcing.frequency:
        axis.axvline(analysis.forcing.frequency, color="tab:orange", ls=":", label="forcing")
        axis.legend(fontsize=7)
    axis.set(
        xlabel="frequency [Hz]",
        ylabel="amplitude [rad]",
        title="(d) amplitude spectrum of θ (mean rotation removed)",
    )
    written.append(_save(figure, directory / "d_spectrum.png"))

    figure, axis = plt.subplots(figsize=(5, 4.5))
    samples = result.samples
    if samples is not None and samples.times.size:
        axis.plot(samples.wrapped_theta, samples.thetadot, ".", ms=3)
        axis.set_xlim(-np.pi, np.pi)
    else:
        axis.text(
            0.5,
            0.5,
            f"strobe not defined:\n{analysis.forcing.reason}",
            ha="center",
            va="center",
            fontsize=8,
            wrap=True,
            transform=axis.transAxes,
        )
    axis.set(
        xlabel="θ mod 2π [rad]",
        ylabel="θ̇ [rad/s]",
        title="(e) Poincaré section, once per forcing period",
    )
    written.append(_save(figure, directory / "e_poincare.png"))

    estimate = analysis.lyapunov
    if estimate is not None and estimate.curve is not None:
        figure, axis = plt.subplots(figsize=(6, 3.5))
        curve = estimate.curve
        step = estimate.dt
        times = curve.steps * step
        axis.plot(times, curve.mean_log_distance, lw=0.9, label="⟨ln d⟩")
        if estimate.exponent is not None and estimate.fit is not None and estimate.region:
            span = np.linspace(*estimate.region, 20)
            slope, intercept = estimate.fit
            axis.plot(
                span,
                intercept + slope * span / step,
                "r-",
                label=f"λ = {estimate.exponent:.2f} ± {estimate.uncertainty:.2f} /s",
            )
        else:
            axis.set_title("no linear region", fontsize=8)
        axis.set(xlabel="time [s]", ylabel="mean log separation")
        axis.legend(fontsize=7)
        written.append(_save(figure, directory / "f_lyapunov_divergence.png"))
    return written
