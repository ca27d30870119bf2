"""Each run's recording classified by the analysis (rig.analysis: regime, (n, r) orbit,
rotation rate), at the switching frequency the run played; and the runs as the sweep's
outcomes, so the campaign's map is written by the same code in the same columns."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rig.analysis.sweep import RunOutcome


def classify_recording(path: Path, frequency_hz: float) -> dict[str, Any]:
    """The summary fields a map needs, from `rig analyze`'s analysis (no Lyapunov exponent:
    it does not enter the map and is the slow part)."""
    from rig.analysis.report import analyze
    from rig.analysis.series import series_from_session
    from rig.analysis.settings import AnalysisSettings
    from rig.recording import read_session

    settings = AnalysisSettings()
    series = series_from_session(read_session(path), settings)
    summary = analyze(series, frequency_hz, settings, lyapunov=False).summary
    return {
        "regime": summary["regime"],
        "kind": summary["kind"],
        "reason": summary["reason"],
        "orbit": summary["orbit"],
        "rotation_rate_rev_per_s": summary["rotation"]["rate_rev_per_s"],
        "rev_per_forcing_period": summary["rotation"]["rev_per_forcing_period"],
    }


def outcome_of(
    angle_deg: float, frequency: float, voltage: float, flick: float, result: dict[str, Any]
) -> RunOutcome:
    return RunOutcome(
        angle_deg, frequency, voltage, flick, result["regime"], result["kind"], result["reason"]
    )


def regime_text(result: dict[str, Any] | None) -> str:
    """A classification in a few characters: `RI (1,1) 4.00 rev/s`."""
    if result is None:
        return "—"
    orbit = result.get("orbit")
    text = str(result["regime"])
    if orbit:
        text += f" ({orbit['n']},{orbit['r']})"
    rate = result.get("rotation_rate_rev_per_s")
    if rate is not None:
        text += f" {rate:+.2f} rev/s"
    return text
