"""`rig import csv` on what real loggers write: microseconds, encoder counts, settings lines
before the data, a `Done` after it, no time column, packets with gaps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rig.cli import app
from rig.identify.imports import import_csv
from rig.identify.measured import prepare_run
from rig.recording import read_session


def test_microseconds_counts_and_gaps_split_into_segments(tmp_path: Path) -> None:
    rate, counts_per_rev = 200.0, 4000
    packets = [np.arange(300) / rate + start for start in (0.0, 4.0, 9.5)]
    time = np.concatenate(packets)
    angle = 0.8 * np.cos(2 * math.pi * 0.7 * time)
    counts = np.round(angle / (2 * math.pi) * counts_per_rev).astype(int) + counts_per_rev
    path = tmp_path / "log.csv"
    lines = ["packet,time_us, angle"] + [f"{k // 300}, {round(t * 1e6 + 5e8)}, {c}"
                                          for k, (t, c) in enumerate(zip(time, counts,
                                                                         strict=True))]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "log.mcap"
    result = CliRunner().invoke(app, ["import", "csv", str(path), "-o", str(out),
                                      "--time-col", "time_us", "--time-unit", "us",
                                      "--angle-col", "angle", "--angle-unit", "counts:4000"])
    assert result.exit_code == 0, result.output
    assert "3 segments" in result.output
    data = read_session(out)
    assert data.angle is not None
    assert np.allclose(data.angle.time, time, atol=2e-6)
    assert np.allclose(data.angle.angle, counts * 2 * math.pi / counts_per_rev)
    assert float(data.metadata["angle_resolution_rad"]) == pytest.approx(
        2 * math.pi / counts_per_rev)
    run = prepare_run(data, "log", ("angle",))
    assert [(round(a, 3), round(b, 3)) for a, b in run.segments] == [
        (round(p[0], 3), round(p[-1], 3)) for p in packets]


def test_a_logger_with_settings_lines_a_trailer_and_a_fixed_rate(tmp_path: Path) -> None:
    values = np.round(40.0 * np.cos(np.arange(500) / 100.0), 2)
    path = tmp_path / "free_swing.txt"
    path.write_text("trigger_start_deg, sample_rate, duration_sec\n90, 1000, 5 \n"
                    + "\n".join(f"{v:.2f}" for v in values) + "\nDone\n")
    imported = import_csv(path, None, "1", "deg", sample_rate_hz=1000.0, skip_rows=2,
                          header=False)
    assert imported.notes["trailer_left_out"] == ["Done"]
    assert imported.data.angle is not None
    assert np.allclose(imported.data.angle.angle, np.radians(values))
    assert imported.data.angle.time[-1] == pytest.approx(0.499)


@pytest.mark.parametrize(("options", "message"), [
    (["--angle-unit", "counts:x"], "counts:N"),
    (["--angle-unit", "grad"], "counts:N"),
    (["--time-unit", "h"], "--time-unit"),
    (["--sample-rate", "100"], "exactly one of a time column"),
])
def test_bad_units_are_one_line_errors(tmp_path: Path, options: list[str],
                                       message: str) -> None:
    path = tmp_path / "r.csv"
    path.write_text("t,a\n" + "\n".join(f"{k / 10},{k % 7}" for k in range(20)) + "\n")
    result = CliRunner().invoke(app, ["import", "csv", str(path), "-o",
                                      str(tmp_path / "r.mcap"), "--time-col", "t",
                                      "--angle-col", "a", *options])
    assert result.exit_code == 2
    assert message in result.output and "Traceback" not in result.output


def test_a_word_among_the_data_is_still_an_error(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    path.write_text("t,a\n0,1\n0.1,2\nDone\n" + "\n".join(f"{k / 10},{k}"
                                                           for k in range(2, 20)))
    with pytest.raises(ValueError, match=r"r\.csv:4: column 't' is not a number \('Done'\)"):
        import_csv(path, "t", "a")
