"""`rig import legacy` on captures of the independent rig (`tests/independent_rig`), which
shares no code with the model or the import: the board's kind is told from the capture, and
driven captures are aligned within their reported uncertainty (the calibration over many
seeds is `python -m benchmarks.legacy_import`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import Result
from typer.testing import CliRunner

from rig.cli import app
from rig.recording import read_session
from tests.independent_rig import EVERY_MS, IDEAL, UNO, Capture, driven, free_decay

RIG = Path(__file__).resolve().parents[2] / "configs" / "rig-45deg.toml"


@pytest.mark.parametrize(("seed", "board"), [(21, UNO), (22, EVERY_MS)])
def test_the_board_kind_is_told_from_the_capture(tmp_path: Path, seed: int, board: str) -> None:
    capture = free_decay(seed, tmp_path, duration_s=8.0, board=board)
    out = tmp_path / "s.mcap"
    result = CliRunner().invoke(app, ["import", "legacy", "--arduino", str(capture.arduino),
                                      "--rig", str(RIG), "-o", str(out)])
    assert result.exit_code == 0, result.output
    data = read_session(out)
    note = data.metadata["import_arduino_board"]
    assert ("counts every millisecond" in note) == (capture.setup.board == EVERY_MS), note
    dropped = json.loads(data.metadata["import_arduino_lines_dropped"])
    # The noise burst takes a few lines; nothing else may go.
    assert dropped < 0.01 * len(data.angle.time), (dropped, note)


def _import_driven(capture: Capture, tmp_path: Path, *extra: str) -> Result:
    return CliRunner().invoke(app, [
        "import", "legacy", "--arduino", str(capture.arduino), "--laser", str(capture.laser),
        "--waveform", str(capture.waveform), "--point-rate", str(capture.point_rate),
        "--laser-range-mm", str(capture.setup.measuring_range_mm), "--rig", str(RIG),
        "-o", str(tmp_path / "driven.mcap"), *extra])


def _alignment(capture: Capture, tmp_path: Path, *extra: str) -> dict:
    result = _import_driven(capture, tmp_path, *extra)
    assert result.exit_code == 0, result.output
    return json.loads(read_session(tmp_path / "driven.mcap").metadata["import_alignment"])


@pytest.mark.parametrize("seed", [0, 2, 11])
def test_driven_captures_are_aligned_within_their_uncertainty(tmp_path: Path, seed: int) -> None:
    """40 s at 5 Hz periodic switching started inside both captures, the Arduino's opened
    seconds after the laser's on a board powered minutes before, its clock up to 0.5 % off;
    the pendulum flicked; dropouts and line noise; seed 0: Uno, zero-crossing relay; 2: a
    board counting every ms, ideal relay; 11: Uno, zero-crossing. The offset must come out
    within 3 of its standard errors and below 1 ms, the rate within 3 of its. (The table over
    20 seeds, refusals included: `python -m benchmarks.legacy_import`.)"""
    capture = driven(seed, tmp_path, duration_s=40.0)
    alignment = _alignment(capture, tmp_path)
    error = alignment["offset_s"] - capture.offset_at(alignment["reference_time_s"])
    assert abs(error) <= 3 * alignment["offset_stderr_s"], (error, alignment)
    assert abs(error) < 1e-3, (error, alignment)
    assert abs(alignment["rate_ppm"] - capture.rate_ppm) <= 3 * alignment["rate_stderr_ppm"]


def test_a_periodic_drive_neither_capture_saw_start_is_refused_unless_the_offset_is_given(
        tmp_path: Path) -> None:
    capture = driven(34, tmp_path, duration_s=15.0, relay=IDEAL, drive_inside_captures=False)
    out = tmp_path / "refused.mcap"
    result = CliRunner().invoke(app, [
        "import", "legacy", "--arduino", str(capture.arduino), "--laser", str(capture.laser),
        "--laser-range-mm", str(capture.setup.measuring_range_mm), "--rig", str(RIG),
        "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert "ambiguous by whole forcing periods" in " ".join(result.output.split())
    assert not out.exists()
    # The user knows when the terminal was opened after the laser's capture (to 20 ms).
    known = float(capture.laser_time(capture.setup.arduino_open_s)) + 0.02
    alignment = _alignment(capture, tmp_path, "--offset", f"{known:.3f}")
    error = alignment["offset_s"] - capture.offset_at(alignment["reference_time_s"])
    # (An ideal relay is not always told from a current-zero one on 15 s: then the offset
    # lies between the two and its error covers both, a few ms.)
    assert abs(error) <= 3 * alignment["offset_stderr_s"], alignment
