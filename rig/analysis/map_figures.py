"""Regime maps drawn as the thesis's distribution diagrams (Fig. 6.15: switching frequency on
x, supply voltage on y, one marker per regime found), and the cell-by-cell agreement with a
thesis table or a measured map."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rig.analysis.regimes import THESIS_LABELS
from rig.analysis.thesis_tables import TableScore, ThesisTable

MARKERS = {
    "OI": ("o", "tab:blue"),
    "OII": ("s", "tab:green"),
    "RI": ("^", "tab:red"),
    "TC": ("*", "tab:purple"),
}
OTHER = ("x", "tab:grey")
Regimes = Mapping[tuple[float, float], frozenset[str]]  # (frequency, voltage) -> labels


def _offsets(count: int, spread: float) -> np.ndarray:
    return (np.arange(count) - (count - 1) / 2) * spread


def distribution_diagram(regimes: Regimes, angle: float, path: Path, title: str = "") -> Path:
    """Markers per regime at (frequency, voltage); several regimes in a cell sit side by side."""
    figure, axis = plt.subplots(figsize=(8, 4))
    frequencies = sorted({f for f, _ in regimes})
    step = min(np.diff(frequencies)) if len(frequencies) > 1 else 0.5
    used: set[str] = set()
    for (frequency, voltage), labels in regimes.items():
        ordered = sorted(labels, key=lambda x: (x not in THESIS_LABELS, x))
        for offset, label in zip(_offsets(len(ordered), 0.22 * step), ordered, strict=True):
            marker, colour = MARKERS.get(label, OTHER)
            shown = label if label in MARKERS else "other (n,r)"
            axis.plot(
                frequency + offset,
                voltage,
                marker,
                color=colour,
                ms=9,
                label=None if shown in used else shown,
            )
            used.add(shown)
    voltages = sorted({v for _, v in regimes})
    axis.set_yticks(voltages)
    axis.set_xticks(frequencies)
    axis.set(
        xlabel="switching frequency [Hz]",
        ylabel="supply voltage [V]",
        title=title or f"Distribution diagram, 2φ = {angle:g}°",
    )
    handles, labels = axis.get_legend_handles_labels()
    order = sorted(range(len(labels)), key=lambda i: [*MARKERS, labels[i]].index(labels[i]))
    axis.legend(
        [handles[i] for i in order],
        [labels[i] for i in order],
        loc="upper left",
        bbox_to_anchor=(1.0, 1.0),
        fontsize=8,
    )
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def agreement_picture(regimes: Regimes, table: ThesisTable, score: TableScore, path: Path) -> Path:
    """One square per thesis cell, coloured by its Jaccard score, with found | seen written."""
    frequencies = sorted({f for f, _ in table.cells})
    voltages = sorted({v for _, v in table.cells})
    grid = np.full((len(voltages), len(frequencies)), np.nan)
    for (frequency, voltage), value in score.cells.items():
        grid[voltages.index(voltage), frequencies.index(frequency)] = value
    figure, axis = plt.subplots(figsize=(11, 3.6))
    image = axis.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for (frequency, voltage), seen in table.cells.items():
        found = "/".join(sorted(regimes.get((frequency, voltage), frozenset()))) or "–"
        axis.text(
            frequencies.index(frequency),
            voltages.index(voltage),
            f"{found}\n{'/'.join(sorted(seen))}",
            ha="center",
            va="center",
            fontsize=6,
        )
    axis.set_xticks(range(len(frequencies)), [f"{f:g}" for f in frequencies])
    axis.set_yticks(range(len(voltages)), [f"{v:g}" for v in voltages])
    axis.set(
        xlabel="switching frequency [Hz]",
        ylabel="supply voltage [V]",
        title=f"{table.title} (2φ = {table.angle_deg:g}°): Jaccard per cell, "
        f"mean {score.score:.2f}  (top: simulated, bottom: {table.source})",
    )
    figure.colorbar(image, ax=axis, label="Jaccard")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
