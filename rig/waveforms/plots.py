"""Pictures of switching waveforms: the preview `rig waveform --preview` and `rig upload
--preview` draw (matplotlib is imported only when a picture is drawn)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from rig.waveforms.waveform import SwitchingWaveform

# The preview shows whole periods covering at least this long, so short square waves show
# more than one cycle [s].
PREVIEW_MIN_SECONDS = 2.0


def preview_span_s(waveform: SwitchingWaveform) -> float:
    """Whole periods of the waveform covering at least PREVIEW_MIN_SECONDS [s]."""
    return waveform.period * max(1, math.ceil(PREVIEW_MIN_SECONDS / waveform.period))


def draw_preview(waveform: SwitchingWaveform, path: Path, seconds: float | None = None) -> None:
    """Draw the relay level (off/on) the waveform switches over `seconds` (default:
    `preview_span_s`) from its start, to a PNG at `path`."""
    if seconds is not None and not seconds > 0:
        raise ValueError(f"the preview must cover more than 0 s (got {seconds})")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    span = preview_span_s(waveform) if seconds is None else seconds
    times, levels = waveform.edges(span)
    figure, axes = plt.subplots(figsize=(10, 3.2), layout="constrained")
    axes.step(np.append(times, span), np.append(levels, levels[-1]), where="post", lw=1)
    axes.set_xlim(0, span)
    axes.set_ylim(-0.1, 1.1)
    axes.set_yticks([0, 1], ["off", "on"])
    axes.set_xlabel("time [s]")
    axes.set_title(textwrap.fill(waveform.label, 140), fontsize=8)
    figure.savefig(path, dpi=120)
    plt.close(figure)
