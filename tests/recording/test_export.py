"""Export to CSV and NPZ, read back with numpy, and the same through the `rig` CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from rig.cli import app
from rig.recording import export_session, read_session

from .test_round_trip import TOTAL, write_test_session


def test_csv_and_npz_hold_the_streams(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    data = read_session(path)
    written = export_session(path, tmp_path / "csv", "csv")
    assert {p.name for p in written} == {
        "encoder.csv",
        "switching.csv",
        "laser.csv",
        "events.csv",
        "metadata.json",
    }
    laser = np.genfromtxt(tmp_path / "csv" / "laser.csv", delimiter=",", names=True)
    assert len(laser) == TOTAL
    np.testing.assert_array_equal(laser["time_s"], data.displacement.time)
    np.testing.assert_array_equal(laser["digits"], data.displacement.digits)
    np.testing.assert_array_equal(laser["displacement_mm"] * 1e-3, data.displacement.displacement)
    encoder = np.genfromtxt(tmp_path / "csv" / "encoder.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(encoder["angle_unwrapped_rad"], data.angle.angle)
    metadata = json.loads((tmp_path / "csv" / "metadata.json").read_text())
    assert metadata["session"]["operator"] == "tester"
    assert "mark" in (tmp_path / "csv" / "events.csv").read_text()

    [archive] = export_session(path, tmp_path / "all", "npz")
    assert archive == tmp_path / "all" and archive.is_file()  # the name given, nothing added
    with np.load(archive) as arrays:
        np.testing.assert_array_equal(arrays["encoder_counts"], data.angle.counts)
        np.testing.assert_array_equal(arrays["switching_level"], data.switching.level)
        np.testing.assert_array_equal(
            arrays["laser_sync_time_ns"],
            data.start_time_ns + np.round(data.displacement.time * 1e9).astype(np.int64),
        )
        assert [e["kind"] for e in json.loads(str(arrays["events_json"]))] == ["output_on", "mark"]


def test_info_and_export_commands(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    runner = CliRunner()
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    assert "encoder" in result.output and str(TOTAL) in result.output
    assert "config.toml" in result.output
    result = runner.invoke(app, ["info", str(path), "--json"])
    assert json.loads(result.output)["streams"]["laser"]["samples"] == TOTAL
    result = runner.invoke(
        app, ["export", str(path), "--format", "npz", "-o", str(tmp_path / "out.npz")]
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "out.npz").exists()
    result = runner.invoke(app, ["info", str(tmp_path / "missing.mcap")])
    assert result.exit_code == 2 and "no such recording" in " ".join(result.output.split())
