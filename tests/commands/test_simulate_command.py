"""`rig simulate` as a user runs it: files written, consistent with each other, readable."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from rig.recording import read_session

ROOT = Path(__file__).resolve().parents[2]


def test_simulate_writes_arrays_plot_session_and_summary(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    started_ns = time.time_ns()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig.cli",
            "simulate",
            "--config",
            str(ROOT / "configs" / "rig-45deg.toml"),
            "--waveform",
            "square:4",
            "--duration",
            "3",
            "--flick",
            "40",
            "--sample-rate",
            "500",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    arrays = np.load(out / "simulation.npz")
    assert len(arrays["t"]) == 1501 and arrays["t"][-1] == 3.0
    assert set(np.unique(arrays["relay"])) == {0, 1}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["support_peak_to_peak_mm"] == np.ptp(arrays["y"]) * 1e3
    assert (out / "simulation.png").stat().st_size > 10_000
    session = read_session(out / "session.mcap")
    # On the host's epoch clock like a recording, not from 1970: every log time in the file.
    with open(out / "session.mcap", "rb") as file:
        statistics = make_reader(file).get_summary().statistics  # type: ignore[union-attr]
    assert abs(statistics.message_start_time - started_ns) < 600e9
    assert statistics.message_end_time - statistics.message_start_time <= 3.01e9
    np.testing.assert_allclose(session.angle.angle, arrays["theta"])
    np.testing.assert_allclose(session.displacement.displacement, arrays["y"])


def test_bad_config_is_one_clear_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[stop]\nposition = 2.0\n")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig.cli",
            "simulate",
            "--config",
            str(bad),
            "--out",
            str(tmp_path / "x"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "stop.position" in done.stderr and str(bad) in done.stderr
