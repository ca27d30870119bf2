"""Time-history plot of a simulation: angle, displacement, current and switching."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rig.model.simulation import SimulationResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

ENVELOPE_WINDOW_S = 0.02  # one mains period at 50 Hz: the current's envelope is taken over it
ZOOM_S = 0.2  # the raw current shown in the inset [s]


def current_envelope(
    t: np.ndarray, current: np.ndarray, window_s: float = ENVELOPE_WINDOW_S
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Window centres, lowest and highest current and the RMS per window of `window_s`: the
    mains-frequency current drawn sample by sample is a solid block at any useful scale."""
    step = float(t[1] - t[0]) if len(t) > 1 else window_s
    size = max(1, round(window_s / step))
    count = len(t) // size
    if count == 0:
        return t, current, current, np.abs(current)
    blocks = current[: count * size].reshape(count, size)
    centres = t[: count * size].reshape(count, size).mean(axis=1)
    return centres, blocks.min(axis=1), blocks.max(axis=1), np.sqrt((blocks**2).mean(axis=1))


def plot_time_histories(
    result: SimulationResult, path: Path, title: str = "", time_offset: float = 0.0
) -> Path:
    """θ [rad] as the analysis panels show it, y [mm], the current's envelope and RMS (the
    raw trace in an inset) and the relay; times shifted by `time_offset` (a prediction of a
    session is drawn on the session's time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = result.t + time_offset
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    axes[0].plot(t, result.theta, lw=0.8)
    axes[0].set_ylabel("θ [rad]")
    axes[1].plot(t, result.y * 1e3, lw=0.8, color="tab:green")
    axes[1].set_ylabel("y [mm]")
    for impact in result.impact_times[:2000]:
        axes[1].axvline(impact + time_offset, color="tab:red", lw=0.3, alpha=0.5)
    centres, low, high, rms = current_envelope(t, result.current)
    axes[2].fill_between(centres, low, high, color="tab:orange", alpha=0.35, lw=0,
                         label=f"envelope per {ENVELOPE_WINDOW_S * 1e3:.0f} ms")
    axes[2].plot(centres, rms, color="tab:orange", lw=0.9, label="RMS")
    axes[2].set_ylabel("i [A]")
    axes[2].legend(loc="upper left", fontsize=7, frameon=False)
    _raw_current_inset(axes[2], t, result.current)
    axes[3].step(t, result.relay, where="post", lw=0.8, color="k")
    axes[3].set_ylabel("relay")
    axes[3].set_xlabel("session time [s]" if time_offset else "t [s]")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _raw_current_inset(axis: Axes, t: np.ndarray, current: np.ndarray) -> None:
    """The sampled current over `ZOOM_S` where it is largest, in an inset of `axis`."""
    if len(t) < 3:
        return
    centre = t[int(np.argmax(np.abs(current)))]
    lo, hi = max(t[0], centre - ZOOM_S / 2), min(t[-1], centre + ZOOM_S / 2)
    keep = (t >= lo) & (t <= hi)
    inset = axis.inset_axes((0.72, 0.52, 0.27, 0.45))
    inset.plot(t[keep], current[keep], lw=0.6, color="tab:orange")
    inset.set_title(f"raw, {hi - lo:.2f} s", fontsize=7, pad=2)
    inset.tick_params(labelsize=6)
