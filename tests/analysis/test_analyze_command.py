"""`rig analyze` on a .npz in the layout `rig simulate` writes, built from known signals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rig.cli import app

FORCING_HZ = 5.0


def _write_rotation(path: Path, stop: float = 0.008) -> int:
    """A period-1 rotation; the support touches the stop once per period for 10 ms."""
    t = np.arange(0.0, 50.0, 1e-3)
    omega = 2 * np.pi * FORCING_HZ
    theta = omega * t + 0.3 * np.sin(omega * t)
    phase = (t * FORCING_HZ) % 1.0
    y = np.where(phase < 0.05, stop + 1e-4, 0.004 * np.sin(omega * t) - 0.002)
    relay = (phase < 0.5).astype(np.uint8)
    zeros = np.zeros_like(t)
    np.savez(
        path,
        t=t,
        y=y,
        ydot=zeros,
        theta=theta,
        thetadot=np.gradient(theta, t),
        current=zeros,
        relay=relay,
    )
    return int(np.count_nonzero(np.diff((phase < 0.05).astype(int)) == 1))


def test_analyze_writes_panels_and_summary(tmp_path: Path) -> None:
    session = tmp_path / "rotation.npz"
    touches = _write_rotation(session)
    out = tmp_path / "report"
    result = CliRunner().invoke(
        app, ["analyze", str(session), "--out", str(out), "--stop-position", "0.008"]
    )
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["regime"] == "RI"
    assert summary["orbit"] == {"n": 1, "r": 1}
    assert summary["forcing"]["frequency_hz"] == pytest.approx(FORCING_HZ, rel=1e-3)
    assert summary["rotation"]["direction"] == "positive"
    assert summary["rotation"]["rev_per_forcing_period"] == pytest.approx(1.0, rel=1e-3)
    assert summary["dominant_over_forcing"][0] == pytest.approx(1.0, rel=0.02)
    steady_share = 1 - summary["record"]["steady_from_s"] / 50.0
    assert summary["impacts"]["method"] == "stop height"
    assert abs(summary["impacts"]["count"] - touches * steady_share) <= 2
    assert summary["lyapunov"]["exponent_per_s"] is None  # periodic: no linear region
    for name in summary["panels"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"a_time_history.png", "e_poincare.png"} <= set(summary["panels"])
    assert json.loads(result.stdout[: result.stdout.rindex("}") + 1])["regime"] == "RI"


def test_missing_session_is_a_clean_error(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["analyze", str(tmp_path / "none.npz")])
    assert result.exit_code == 2
    assert "no such session file" in " ".join(result.output.split())


def test_analyze_reads_a_recording(tmp_path: Path) -> None:
    """A measured-looking period-2 oscillation written as a real MCAP recording."""
    from rig.recording import write_session
    from rig.session_data import (
        LASER_OK,
        AngleStream,
        DisplacementStream,
        SessionData,
        SwitchingStream,
    )
    from tests.analysis.measurement import COUNTS_PER_REV, measured

    t = np.arange(0.0, 50.0, 1e-3)
    omega = 2 * np.pi * 3.5
    relay = ((t * 3.5) % 1.0 < 0.5).astype(float)
    stamps, wrapped, level = measured(
        t, 0.9 * np.sin(omega * t / 2), relay, np.random.default_rng(4)
    )
    counts = np.round(wrapped / (2 * np.pi) * COUNTS_PER_REV).astype(np.int64) % COUNTS_PER_REV
    laser_t = np.arange(0.0, 50.0, 1 / 1250)
    y = 0.003 * np.sin(omega * laser_t)
    session = SessionData(
        start_time_ns=1_700_000_000_000_000_000,
        angle=AngleStream(stamps, stamps, counts, np.unwrap(wrapped)),
        switching=SwitchingStream(stamps, level.astype(np.uint8)),
        displacement=DisplacementStream(
            laser_t,
            laser_t,
            np.zeros(laser_t.size, dtype=np.int64),
            y,
            np.full(laser_t.size, LASER_OK, dtype=np.int64),
        ),
        metadata={"note": "synthetic"},
    )
    path = write_session(tmp_path / "oii.mcap", session)
    out = tmp_path / "report"
    result = CliRunner().invoke(app, ["analyze", str(path), "--out", str(out), "--no-lyapunov"])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["regime"] == "OII", summary["reason"]
    assert summary["forcing"]["frequency_hz"] == pytest.approx(3.5, rel=1e-3)
    assert summary["dominant_over_forcing"][0] == pytest.approx(0.5, rel=0.02)
    assert summary["impacts"]["method"] == "deceleration"
    assert summary["impacts"]["count"] == 0  # a smooth sine never decelerates at 40 m/s²
    assert summary["lyapunov"] is None


def test_stretches_without_a_laser_reading_are_marked_not_bridged() -> None:
    """The laser out of range (NaN displacement) shows as missing on the grid, so panel b
    neither draws a line through it nor pretends the support sat at the range's edge."""
    from rig.analysis.series import series_from_session
    from rig.session_data import AngleStream, DisplacementStream, Event, SessionData

    t = np.arange(0.0, 4.0, 1e-3)
    laser_t = np.arange(0.0, 4.0, 4e-4)
    y = 0.002 * np.sin(2 * np.pi * laser_t)
    out = (laser_t >= 2.0) & (laser_t < 2.5)
    y[out] = np.nan
    session = SessionData(
        angle=AngleStream(t, t, np.zeros(t.size, np.int64), 0.1 * np.sin(3 * t)),
        displacement=DisplacementStream(laser_t, laser_t, np.zeros(laser_t.size, np.int64), y,
                                        out.astype(np.int64)),
        events=[Event(1.0, "output_on"), Event(3.0, "mark", {"text": "x"}),
                Event(3.5, "instruments")],
    )
    series = series_from_session(session)
    assert series.y is not None and np.isfinite(series.y).all()
    assert series.y_missing is not None
    inside = (series.t > 2.001) & (series.t < 2.499)
    outside = (series.t < 1.999) | (series.t > 2.501)
    assert series.y_missing[inside].all() and not series.y_missing[outside].any()
    assert series.events == ((1.0, "output_on"), (3.0, "mark"))
