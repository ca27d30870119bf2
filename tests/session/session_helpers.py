"""Helpers for the session tests: fast twins and session configs written as TOML (so the
loader is exercised too), and comparisons of a recording with the twins' ground truth."""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig.analysis.rotation import passes_over_top
from rig.session.config import SessionConfig, load_session_config
from rig.session.monitor import TOP_HYSTERESIS_RAD
from rig.session.runner import SessionResult, SessionRunner
from rig.session_data import SessionData

REPO = Path(__file__).resolve().parents[2]
COMMAND_TABLE = REPO / "configs" / "instruments" / "wavetek75.toml"
ENCODER_ZERO_12BIT = 1234
FLICK_RAD_S = 30.0

WAVEFORMS = {
    "periodic": 'kind = "square"\nfrequency = 4.0\npoints_per_period = 6\ncycles = 126',
    "stochastic": 'kind = "stochastic"\npoints = 400\npoint_rate = 24.0\nseed = 3',
    "chaotic": 'kind = "chaotic"\npoints = 400\npoint_rate = 24.0',
}


def twins_toml(speed: float, faults: str = "") -> str:
    """Twins that start quickly (a short laser boot)."""
    return f"""
seed = 1
speed = {speed}
[encoder]
protocol = "legacy-a7"
magnet_zero_counts = {ENCODER_ZERO_12BIT}
[laser]
rest_distance_mm = 50.0
boot_s = 0.3
[awg]
command_table = "{COMMAND_TABLE}"
{faults}
"""


def realtime_twins_toml(seed: int, protocol: str) -> str:
    """Twins in real time (the slots a laser break took are read off receive times, which
    faster twins would blur), a laser 300 ppm slow looking at the support within its range."""
    return f"""
seed = {seed}
speed = 1.0
[encoder]
protocol = "{protocol}"
magnet_zero_counts = {ENCODER_ZERO_12BIT}
[laser]
rest_distance_mm = 40.3
boot_s = 0.3
clock_error_ppm = -300.0
[awg]
command_table = "{COMMAND_TABLE}"
"""


def session_toml(
    folder: Path,
    *,
    waveform: str = WAVEFORMS["periodic"],
    duration_s: float = 10.0,
    encoder: str = "twin",
    laser: str = "twin",
    generator: str = "twin",
    twins: bool = True,
    top: str = "",
    extra: str = "",
) -> str:
    twins_line = 'twins = "twins.toml"' if twins else ""
    return f"""
name = "test"
operator = "pytest"
notes = "an automated session"
{top}
duration_s = {duration_s}
lead_in_s = 0.5
output = "{folder / "session.mcap"}"
{twins_line}
[waveform]
{waveform}
[encoder]
port = "{encoder}"
protocol = "legacy-a7"
zero_count_12bit = {ENCODER_ZERO_12BIT}.0
[laser]
port = "{laser}"
[generator]
resource = "{generator}"
[laser_mount]
zero_mm = 10.0
[thermal]
state_dir = "{folder / "state"}"
[safety]
generator_probe_interval_s = 0.5
{extra}
"""


def write_session(
    folder: Path, speed: float = 5.0, faults: str = "", **session: Any
) -> tuple[Path, SessionConfig]:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "twins.toml").write_text(twins_toml(speed, faults))
    path = folder / "session.toml"
    path.write_text(session_toml(folder, **session))
    return path, load_session_config(path)


@dataclass
class TwinRun:
    result: SessionResult
    runner: SessionRunner
    twins: Any  # the TwinProcess, stopped; its truth and generator state are still readable


def flick(twins: Any) -> None:
    """A hand flick that sends the pendulums over the top."""
    twins.plant.kick(FLICK_RAD_S)


def keep_twins(holder: dict[str, Any]) -> Any:
    """An `on_twins` for SessionRunner: the twins go in `holder["twins"]`, their truth,
    generator state and line counters kept for after the session."""

    def on_twins(twins: Any) -> None:
        twins.keep_at_close("truth", "awg.snapshot", "line_counters")
        holder["twins"] = twins

    return on_twins


def run_on_twins(config: SessionConfig, marks: str = "", after_output_on: Any = None) -> TwinRun:
    """Run a session in-process on its own twins; `after_output_on(twins)` runs on a thread
    once the output is on (to flick the pendulums or inject faults at plant times)."""
    holder: dict[str, Any] = {}
    runner: SessionRunner

    def when_on(twins: Any) -> None:
        while not runner.status.output_on:
            time.sleep(0.01)
        after_output_on(twins)

    def on_twins(twins: Any) -> None:
        keep_twins(holder)(twins)
        if after_output_on is not None:
            threading.Thread(target=when_on, args=(twins,), daemon=True).start()

    runner = SessionRunner(config, live=False, marks=io.StringIO(marks), on_twins=on_twins)
    result = runner.run()
    return TwinRun(result, runner, holder["twins"])


def milliseconds(seconds: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(seconds) * 1000.0).astype(np.int64)


def assert_encoder_matches_truth(data: SessionData, twin_truth: Any) -> int:
    """Every sample the twin's board sent between the first and the last recorded one is
    recorded exactly once, in order, with its counts. Returns how many were compared.
    Opening the port resets the board (an Uno does), so only its last boot counts."""
    assert data.angle is not None
    truth = twin_truth.encoder
    recorded = milliseconds(data.angle.device_time)
    assert (np.diff(recorded) > 0).all(), "encoder samples repeated or out of order"
    this_boot = truth["t_sample"] >= twin_truth.encoder_boots[-1]
    sent = milliseconds(truth["device_time_s"][this_boot])
    window = (sent >= recorded[0]) & (sent <= recorded[-1])
    lost = np.setdiff1d(sent[window], recorded)
    extra = np.setdiff1d(recorded, sent[window])
    assert len(lost) == len(extra) == 0, (
        f"encoder: {len(lost)} sent samples not recorded (board ms {lost[:8]}...), "
        f"{len(extra)} recorded samples never sent (board ms {extra[:8]}...)"
    )
    np.testing.assert_array_equal(data.angle.counts, truth["counts"][this_boot][window])
    return len(recorded)


def assert_laser_matches_truth(data: SessionData, truth: dict[str, np.ndarray]) -> int:
    """The recorded laser values are one unbroken run of what the twin sensor sent."""
    assert data.displacement is not None
    recorded = np.asarray(data.displacement.digits, dtype=np.int64)
    sent = np.asarray(truth["digits"])[np.asarray(truth["sent"], dtype=bool)].astype(np.int64)
    head = recorded[:64]
    windows = np.lib.stride_tricks.sliding_window_view(sent, len(head))
    starts = np.flatnonzero((windows == head).all(axis=1))
    assert len(starts) == 1, f"the first recorded laser values match {len(starts)} places"
    start = int(starts[0])
    np.testing.assert_array_equal(
        recorded, sent[start : start + len(recorded)], "laser values lost, extra or changed"
    )
    return len(recorded)


def event_kinds(data: SessionData) -> list[str]:
    return [event.kind for event in data.events]


def true_rotations(data: SessionData, twin_truth: Any) -> int:
    """Passes over the top of the twin's true angle at the samples that were recorded, with
    the hysteresis the live count uses (a pendulum hovering upright is not passing over)."""
    assert data.angle is not None
    truth = twin_truth.encoder
    this_boot = truth["t_sample"] >= twin_truth.encoder_boots[-1]
    sent = milliseconds(truth["device_time_s"][this_boot])
    theta = truth["theta"][this_boot][np.isin(sent, milliseconds(data.angle.device_time))]
    return len(passes_over_top(np.arange(len(theta)), theta, TOP_HYSTERESIS_RAD).times)


def session_seconds(run: TwinRun, data: SessionData) -> Callable[[np.ndarray], np.ndarray]:
    """Plant times → seconds of the recording's session clock."""
    clock, plant_clock = run.runner.clock, run.twins.clock
    assert clock is not None

    def of(plant_s: np.ndarray) -> np.ndarray:
        ns = clock.from_monotonic(plant_clock.monotonic_ns_of(np.asarray(plant_s, float)))
        return (ns - data.start_time_ns) * 1e-9

    return of


def laser_rows(
    data: SessionData, sent_digits: np.ndarray, sent_s: np.ndarray, before_s: float
) -> np.ndarray:
    """The row of what the sensor sent behind each recorded value, by its recorded slot from
    the first: placed by the values recorded before `before_s` (the first one's time, then
    a few rows either way, keeping the one where they all agree)."""
    stream = data.displacement
    assert stream is not None
    period = 1 / 2500.0
    slots = np.round((stream.device_time - stream.device_time[0]) / period).astype(np.int64)
    nearest = int(np.argmin(np.abs(sent_s - stream.time[0])))
    placing = (stream.flags == 0) & (stream.time < before_s)
    # The first values are recorded while the online fit is young: 0.2 s either way.
    for first in sorted(range(nearest - 500, nearest + 501), key=lambda r: abs(r - nearest)):
        rows = first + slots
        inside = first >= 0 and rows[-1] < len(sent_digits)
        if inside and np.array_equal(sent_digits[rows][placing], stream.digits[placing]):
            return rows
    raise AssertionError("the recorded laser values are not the ones sent at their slots")
