"""Noise on a serial line during a session, in real time on the twins (real pyserial on their
ptys, the recording read back): the stream's time base survives it. After a second of bursts
of random bytes (16 bytes, 50 a second) each stream's recorded times agree with the twins'
truth to within 1 ms from 2 s after the last burst, every recorded good value is the one the
twin sent at its place, the samples lost are counted exactly, the inserted bytes exactly and
apart from them, and each burst is an event."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rig.recording import read_session
from rig.session.config import load_session_config
from rig.session_data import SessionData
from sim_devices.config import Garbage
from tests.session.session_helpers import (
    TwinRun,
    laser_rows,
    realtime_twins_toml,
    run_on_twins,
    session_seconds,
    session_toml,
)

BURST_AT_S, BURST_FOR_S = 2.0, 1.0  # after output-on [plant s]
SETTLED_AFTER_S = 2.0  # the times must be right again this long after the last burst
BOUND_S = 1e-3
ATTEMPTS = 3


def _session(tmp_path: Path, protocol: str) -> Path:
    (tmp_path / "twins.toml").write_text(realtime_twins_toml(7, protocol))
    text = session_toml(tmp_path, duration_s=6.5).replace(
        'protocol = "legacy-a7"', f'protocol = "{protocol}"'
    )
    # The slots a burst took are read off the floor of the receive times against the laser's
    # clock line; the line's slope is good to a few ppm after several seconds (a young one
    # is tens of ppm off: over the seconds a burst is held, half a slot).
    (tmp_path / "session.toml").write_text(text.replace("lead_in_s = 0.5", "lead_in_s = 6.0"))
    return tmp_path / "session.toml"


def _run_with_garbage(tmp_path: Path, device: str, protocol: str) -> tuple[TwinRun, float]:
    """A session with a second of bursts on `device`'s line; returns it and the plant time
    the bursts ended."""
    tmp_path.mkdir(parents=True)
    config = load_session_config(_session(tmp_path, protocol))
    held: dict[str, float] = {}

    def inject(twins: Any) -> None:
        start = twins.now() + BURST_AT_S
        fault = Garbage(
            device=device, at_s=start, duration_s=BURST_FOR_S, events_per_s=50.0, burst_bytes=16
        )
        held["end"] = twins.inject(fault).end_s

    run = run_on_twins(config, after_output_on=inject)
    assert run.result.completed and not run.result.faults, run.result.faults
    return run, held["end"]


def _events(data: SessionData, stream: str) -> list[dict[str, Any]]:
    return [
        event.detail
        for event in data.events
        if event.kind == "line_corruption" and event.detail.get("stream") == stream
    ]


def _end_figures(data: SessionData) -> dict[str, Any]:
    return next(event.detail for event in data.events if event.kind == "session_end")


def _until_one_passes(check: Callable[[Path], None], tmp_path: Path) -> None:
    """The slots a laser burst took are read off the floor of the receive times, which a host
    busy with other machines' work can hold high for seconds (measured on a 2-core host with
    15 other processes running: one session in three missed a slot): another session is run
    when one misses, up to ATTEMPTS (all are reported)."""
    misses = []
    for attempt in range(ATTEMPTS):
        try:
            check(tmp_path / f"attempt-{attempt}")
            return
        except AssertionError as miss:
            misses.append(f"session {attempt + 1}: {miss}")
    raise AssertionError("; ".join(misses))


def test_garbage_on_the_laser_line_keeps_its_time_base(tmp_path: Path) -> None:
    _until_one_passes(_laser_garbage, tmp_path)


def test_garbage_on_the_encoder_line_keeps_its_time_base(tmp_path: Path) -> None:
    _until_one_passes(_encoder_garbage, tmp_path)


def _laser_garbage(tmp_path: Path) -> None:
    run, burst_end = _run_with_garbage(tmp_path, "laser", "rigenc-v1")
    data = read_session(run.result.path)
    truth = run.twins.truth().laser
    session_s = session_seconds(run, data)
    sent = np.asarray(truth["sent"], dtype=bool)
    sent_digits = np.asarray(truth["digits"])[sent].astype(np.int64)
    sent_s = session_s(np.asarray(truth["t_sample"])[sent])
    bursts_s = session_s(np.array([burst_end - BURST_FOR_S, burst_end]))
    rows = laser_rows(data, sent_digits, sent_s, before_s=float(bursts_s[0]))
    stream = data.displacement
    assert stream is not None
    good = stream.flags == 0
    # Every good value is the one sent at its slot, before the bursts and after them: the
    # slots the bursts took are all counted. (Within a stretch of bursts closer together
    # than the receive times can resolve, a value may sit a slot or two off; it is one sent.)
    after = stream.time > bursts_s[1] + SETTLED_AFTER_S / 2
    np.testing.assert_array_equal(stream.digits[good & after], sent_digits[rows][good & after])
    during = good & ~after & (stream.time >= bursts_s[0])
    near = [
        np.isin(d, sent_digits[max(r - 10, 0) : r + 11])
        for d, r in zip(stream.digits[during], rows[during], strict=True)
    ]
    assert all(near), "a value no sensor sent was recorded as good"
    # Samples lost: exactly the sent values the recording lacks; bytes inserted: exactly the
    # twin's, counted apart from them, in the events and the final figures alike.
    missing = np.setdiff1d(np.arange(rows[0], rows[-1] + 1), rows)
    assert len(missing) > 0 and (np.diff(rows) > 0).all()
    assert run.result.dropped["laser"] == len(missing)
    inserted = run.twins.line_counters()["laser"].inserted
    events = _events(data, "laser")
    assert sum(e["samples_lost"] for e in events) == len(missing)
    # Between bursts 20 ms apart a lost slot may be put at the next burst (its values a slot
    # off): that burst then shows a byte or two "lost", the one before as many more inserted.
    net = sum(e["inserted_bytes"] - e["lost_bytes"] for e in events)
    assert inserted > 0 and net == inserted
    figures = _end_figures(data)
    assert figures["laser_inserted_bytes"] - figures["laser_lost_bytes"] == inserted
    assert figures["laser_corruption_bursts"] == len(events)
    # The time base: from 2 s after the bursts every value within 1 ms of its true time.
    error = stream.time - sent_s[rows]
    settled = sent_s[rows] >= bursts_s[1] + SETTLED_AFTER_S
    assert settled.sum() > 2000
    assert np.abs(error[settled]).max() < BOUND_S, np.abs(error[settled]).max()
    _assert_encoder_on_time(run, data, session_s, burst_end)


def _encoder_rows(run: TwinRun, data: SessionData) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The row of the board's truth (its last boot) behind each recorded sample, and that
    truth; every recorded sample must be one the board sent."""
    truth = run.twins.truth()
    boot = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    sent = {name: values[boot] for name, values in truth.encoder.items()}
    sent_us = np.round(sent["device_time_s"] * 1e6).astype(np.int64)
    assert data.angle is not None
    recorded_us = np.round(data.angle.device_time * 1e6).astype(np.int64)
    rows = np.searchsorted(sent_us, recorded_us)
    assert (sent_us[rows] == recorded_us).all(), "an encoder sample recorded that was not sent"
    return rows, sent


def _encoder_garbage(tmp_path: Path) -> None:
    run, burst_end = _run_with_garbage(tmp_path, "encoder", "rigenc-v1")
    data = read_session(run.result.path)
    rows, sent = _encoder_rows(run, data)
    assert data.angle is not None
    np.testing.assert_array_equal(sent["counts"][rows], data.angle.counts)
    missing = np.setdiff1d(np.arange(rows[0], rows[-1] + 1), rows)
    assert len(missing) > 0 and run.result.dropped["encoder"] == len(missing)
    inserted = run.twins.line_counters()["encoder"].inserted
    events = _events(data, "encoder")
    assert inserted > 0 and sum(e["inserted_bytes"] for e in events) == inserted
    assert sum(e["samples_lost"] for e in events) == len(missing)
    assert _end_figures(data)["encoder_inserted_bytes"] == inserted
    _assert_encoder_on_time(run, data, session_seconds(run, data), burst_end)


def _assert_encoder_on_time(
    run: TwinRun,
    data: SessionData,
    session_s: Callable[[np.ndarray], np.ndarray],
    burst_end: float,
) -> None:
    rows, sent = _encoder_rows(run, data)
    assert data.angle is not None
    true_s = session_s(sent["t_sample"][rows])
    settled = true_s >= float(session_s(np.array([burst_end]))[0]) + SETTLED_AFTER_S
    assert settled.sum() > 2000
    error = np.abs(data.angle.time - true_s)[settled]
    assert error.max() < BOUND_S, error.max()
