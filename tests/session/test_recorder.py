"""The writer side on its own, with a real SessionWriter: batches become samples on the session
clock in stream order, the laser is zeroed from the readings at rest before output-on, and
the session_end event carries the final figures."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from drivers.interfaces import AngleBatch, DisplacementBatch
from rig.recording import SessionWriter, read_session
from rig.session.monitor import SessionMonitor
from rig.session.recorder import LaserMount, Recorder, SessionClock

RATE_HZ = 2500.0


def laser_batch(first: int, count: int, mm: np.ndarray) -> DisplacementBatch:
    now = time.monotonic_ns()
    return DisplacementBatch(
        host_time_ns=np.full(count, now, dtype=np.int64),
        byte_offset=np.arange(count, dtype=np.int64) * 2 + 1,
        digits=np.arange(first, first + count, dtype=np.int64),
        displacement_mm=mm,
        flags=np.zeros(count, dtype=np.int64),
        sample_index=np.arange(first, first + count, dtype=np.int64),
        sample_period_s=1 / RATE_HZ,
        dropped=0,
        resync=np.zeros(count, dtype=bool),
        junk_bytes=np.zeros(count, dtype=np.int64),
    )


def encoder_batch(first: int, count: int) -> AngleBatch:
    now = time.monotonic_ns()
    index = np.arange(first, first + count)
    return AngleBatch(
        host_time_ns=np.full(count, now, dtype=np.int64),
        byte_offset=np.arange(count, dtype=np.int64) * 14 + 13,
        device_time_s=index / 2000.0,
        counts=index % 4096,
        angle_rad=index * 2 * np.pi / 4096,
        switching=(index // 100 % 2).astype(np.uint8),
        sequence=index,
        counts_per_rev=4096,
        dropped=1 if first else 0,
        junk_bytes=np.zeros(count, dtype=np.int64),
    )


def make_recorder(
    writer: SessionWriter, clock: SessionClock, mount: LaserMount, faults: list[str]
) -> Recorder:
    """A recorder of the new firmware's frames and the binary laser stream."""
    return Recorder(
        writer,
        clock,
        SessionMonitor(),
        encoder_baud=1_000_000,
        laser_baud=115200,
        encoder_delay_s=0.29e-3,
        laser_delay_s=0.57e-3,
        laser_mount=mount,
        stall_timeout_s=2.0,
        on_fault=faults.append,
    )


def test_laser_zero_at_rest_stream_order_and_final_figures(tmp_path: Path) -> None:
    clock = SessionClock()
    writer = SessionWriter(
        tmp_path / "r.mcap",
        {"name": "recorder"},
        flush_interval_s=0.5,
        counts_per_rev=4096,
        start_time_ns=clock.start_ns,
    )
    faults: list[str] = []
    recorder = make_recorder(writer, clock, LaserMount(None, -1), faults).start()
    rng = np.random.default_rng(0)
    rest = 7.25 + rng.normal(0, 0.002, 1000)
    for step in range(10):  # at rest, output off
        recorder.put_laser(laser_batch(step * 100, 100, rest[step * 100 : (step + 1) * 100]))
        recorder.put_encoder(encoder_batch(step * 80, 80))
        time.sleep(0.04)
    recorder.put_event("output_on")
    for step in range(10, 20):  # the support moves 2 mm up: the reading falls (direction -1)
        recorder.put_laser(laser_batch(step * 100, 100, np.full(100, 5.25)))
        recorder.put_encoder(encoder_batch(step * 80, 80))
        time.sleep(0.04)
    assert recorder.finish({"reason": "completed"})
    writer.close()
    assert faults == []
    assert recorder.laser_zero_mm == pytest.approx(np.median(rest))

    data = read_session(tmp_path / "r.mcap")
    assert data.displacement is not None and data.angle is not None
    np.testing.assert_array_equal(data.displacement.digits, np.arange(2000))  # stream order
    moved_m = -(5.25 - np.median(rest)) * 1e-3  # y = direction · (reading − zero)
    np.testing.assert_allclose(data.displacement.displacement[1000:], moved_m, atol=1e-12)
    assert abs(np.median(data.displacement.displacement[:1000])) < 1e-6
    np.testing.assert_array_equal(data.angle.counts, np.arange(1600) % 4096)
    assert (np.diff(data.angle.time) > 0).all() and (np.diff(data.displacement.time) > 0).all()
    end = next(e for e in data.events if e.kind == "session_end")
    assert end.detail["encoder_samples"] == 1600 and end.detail["laser_samples"] == 2000
    assert end.detail["encoder_dropped"] == 19  # one per batch after the first
    assert end.detail["reason"] == "completed"


def test_finish_writes_a_backlog_longer_than_its_stall_limit_whole(tmp_path: Path) -> None:
    """A loaded host leaves a backlog at the end: `finish` waits while the writer makes
    progress, however long that is, so the writer is never closed under it (which lost the
    backlog with 'the recording is closed')."""
    clock = SessionClock()
    writer = SessionWriter(  # no fsync, no flush timer: the disk's delays are not the point
        tmp_path / "r.mcap",
        {"name": "backlog"},
        flush_interval_s=None,
        counts_per_rev=4096,
        start_time_ns=clock.start_ns,
        fsync=False,
    )
    faults: list[str] = []
    recorder = make_recorder(writer, clock, LaserMount(0.0, 1), faults)
    batches, size = 600, 100
    for step in range(batches):  # queued before the writer thread starts: a backlog
        recorder.put_encoder(encoder_batch(step * size, size))
        recorder.put_laser(laser_batch(step * size, size, np.zeros(size)))
        recorder.put_event("mark", {"text": str(step)})  # no merging across: many steps
    stall_s = 0.5
    started = time.monotonic()
    recorder.start()
    assert recorder.finish({"reason": "completed"}, stall_s=stall_s)
    elapsed = time.monotonic() - started
    writer.close()
    assert faults == []
    assert elapsed > stall_s, "the backlog was too small to test anything"
    data = read_session(tmp_path / "r.mcap")
    assert data.angle is not None and data.displacement is not None
    assert len(data.angle.counts) == len(data.displacement.digits) == batches * size
    assert sum(event.kind == "mark" for event in data.events) == batches
