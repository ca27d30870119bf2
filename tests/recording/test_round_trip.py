"""Write a session with SessionWriter, read it back: values, counts, order, no duplicates, the
JSON channels Foxglove plots, metadata and attachments, and the `.part` → final rename."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from rig.recording import (
    RecordingError,
    SessionWriter,
    part_path_for,
    read_attachment,
    read_session,
    session_info,
)

from .streams import COUNTS_PER_REV, START_NS, make_batch, write_batch

BATCHES = [(0, 700), (700, 1), (701, 2299), (3000, 1500)]
TOTAL = 4500


def write_test_session(path: Path, flush_interval_s: float | None = 0.05) -> None:
    writer = SessionWriter(
        path,
        {"operator": "tester", "waveform": "square 2 Hz"},
        [("config.toml", "application/toml", b"[session]\nname = 'x'\n")],
        flush_interval_s=flush_interval_s,
        counts_per_rev=COUNTS_PER_REV,
        start_time_ns=START_NS,
    )
    for index, (first, count) in enumerate(BATCHES):
        write_batch(writer, make_batch(first, count))
        if index == 1:
            time.sleep(0.15)  # let the flush timer write a block chunk mid-session
            writer.write_event(START_NS + 5_000_000, "output_on", {"channel": 1})
    writer.write_event(START_NS + 7_000_000, "mark", {"note": "looks chaotic", "value": np.nan})
    writer.add_attachment("waveform.txt", "text/plain", b"L 1000,L 0,")
    writer.add_metadata("clock_sync", {"encoder_skew_ppm": "2000.0"})
    assert part_path_for(path).exists() and not path.exists()
    assert writer.close() == path
    assert path.exists() and not part_path_for(path).exists()


def test_values_counts_order_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    data = read_session(path)
    expected = make_batch(0, TOTAL)
    assert data.start_time_ns == START_NS
    assert data.angle is not None and data.switching is not None
    assert data.displacement is not None
    assert len(data.angle.time) == len(data.switching.time) == len(data.displacement.time) == TOTAL
    np.testing.assert_array_equal(
        START_NS + np.round(data.angle.time * 1e9).astype(np.int64), expected.sync_ns
    )
    assert (np.diff(data.angle.time) > 0).all() and (np.diff(data.displacement.time) > 0).all()
    np.testing.assert_array_equal(data.angle.counts, expected.counts)
    np.testing.assert_array_equal(data.angle.angle, expected.angle_unwrapped)
    np.testing.assert_array_equal(data.angle.device_time, expected.encoder_device_s)
    assert data.angle.counts_per_rev == COUNTS_PER_REV
    np.testing.assert_array_equal(data.switching.level, expected.level)
    np.testing.assert_array_equal(data.displacement.digits, expected.digits)
    np.testing.assert_array_equal(data.displacement.flags, expected.flags)
    np.testing.assert_allclose(data.displacement.displacement, expected.mm * 1e-3, rtol=1e-15)
    assert np.isnan(data.displacement.displacement[expected.flags != 0]).all()
    assert [e.kind for e in data.events] == ["output_on", "mark"]
    assert data.events[0].time == pytest.approx(0.005)
    assert data.events[1].detail == {"note": "looks chaotic", "value": None}
    assert data.metadata == {"operator": "tester", "waveform": "square 2 Hz"}


def test_per_sample_json_channels_match_blocks(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    expected = make_batch(0, TOTAL)
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {
            summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()
        }
        assert counts["/encoder"] == counts["/switching"] == counts["/laser"] == TOTAL
        assert counts["/events"] == 2
        laser = [
            (m.log_time, m.publish_time, m.sequence, json.loads(m.data))
            for _, _, m in reader.iter_messages(topics=["/laser"], log_time_order=False)
        ]
        encoder = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/encoder"])]
        schema = next(s for s in summary.schemas.values() if s.name == "rig.Laser")
    assert sorted(t for t, _, _, _ in laser) == expected.laser_sync_ns.tolist()
    assert [s for _, _, s, _ in laser] == list(range(TOTAL))  # no duplicates, in order
    log_time, publish_time, _, body = laser[5]  # sample 5 is flagged
    assert log_time == expected.laser_sync_ns[5]
    assert publish_time == round(expected.laser_device_s[5] * 1e9)
    assert body == {
        "device_time_s": pytest.approx(expected.laser_device_s[5]),
        "digits": int(expected.digits[5]),
        "displacement_mm": None,
        "flags": 16370,
    }
    assert laser[6][3]["displacement_mm"] == pytest.approx(expected.mm[6], rel=1e-11)
    assert encoder[123]["counts"] == expected.counts[123]
    assert encoder[123]["angle_unwrapped_rad"] == pytest.approx(expected.angle_unwrapped[123])
    properties = json.loads(schema.data)["properties"]
    assert properties["displacement_mm"]["type"] == ["number", "null"]


def test_blocks_live_in_chunks_of_their_own(tmp_path: Path) -> None:
    """read_session must not have to decompress the per-sample JSON chunks."""
    path = tmp_path / "session.mcap"
    write_test_session(path)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    topics = {c.id: c.topic for c in summary.channels.values()}
    block_chunks = 0
    for chunk in summary.chunk_indexes:
        chunk_topics = {topics[c] for c in chunk.message_index_offsets}
        has_block = any(t.endswith("/block") or t == "/events" for t in chunk_topics)
        has_json = any(not (t.endswith("/block") or t == "/events") for t in chunk_topics)
        assert not (has_block and has_json), chunk_topics
        block_chunks += has_block
    assert block_chunks >= 2  # the timer flushed mid-session, then close() did


def test_metadata_and_attachments(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    info = session_info(path)
    assert info["metadata"]["session"]["operator"] == "tester"
    recording = info["metadata"]["rig.recording"]
    assert recording["start_time_ns"] == str(START_NS)
    assert recording["counts_per_rev"] == str(COUNTS_PER_REV)
    assert recording["rig_version"] and recording["mcap_version"] == "1.6.0"
    assert info["metadata"]["clock_sync"] == {"encoder_skew_ppm": "2000.0"}
    assert info["metadata"]["rig.recording.end"]["laser_samples"] == str(TOTAL)
    assert {a["name"] for a in info["attachments"]} == {"config.toml", "waveform.txt"}
    assert read_attachment(path, "config.toml") == b"[session]\nname = 'x'\n"
    with pytest.raises(KeyError):
        read_attachment(path, "missing.txt")


def test_session_info_rates_gaps_and_clock(tmp_path: Path) -> None:
    path = tmp_path / "gappy.mcap"
    with SessionWriter(path, {}, flush_interval_s=None, start_time_ns=START_NS) as writer:
        write_batch(writer, make_batch(0, 2000))
        write_batch(writer, make_batch(2400, 1600))  # 400 samples missing in every stream
    info = session_info(path)
    encoder = info["streams"]["encoder"]
    assert encoder["samples"] == 3600
    assert encoder["median_rate_hz"] == pytest.approx(2000.0)
    assert encoder["gaps"] == 1
    assert encoder["gap_total_s"] == pytest.approx(401 * 5e-4)
    assert encoder["largest_gaps"][0]["start_s"] == pytest.approx(1999 * 5e-4)
    assert info["streams"]["laser"]["median_rate_hz"] == pytest.approx(2500.0)
    assert info["duration_s"] == pytest.approx(3999 * 5e-4)
    # Receive times were given for the encoder: its device clock (+2000 ppm) is fitted.
    assert info["clock_fits"]["encoder"]["skew_ppm"] == pytest.approx(-1996.0, abs=5)
    assert "laser" not in info["clock_fits"]  # no receive times recorded for it


def test_refit_clock_on_read(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    write_test_session(path)
    recorded = read_session(path)
    refit = read_session(path, clock="refit")
    expected = make_batch(0, TOTAL)
    # The refit maps device time through the floor of the receive times (1 ms latency floor).
    mapped = START_NS + np.round(refit.angle.time * 1e9).astype(np.int64)
    floor_ns = expected.receive_ns - mapped
    assert floor_ns.min() >= 0 and floor_ns.min() < 1000
    assert not np.array_equal(refit.angle.time, recorded.angle.time)
    np.testing.assert_array_equal(refit.displacement.time, recorded.displacement.time)
    with pytest.raises(ValueError, match="clock"):
        read_session(path, clock="guess")  # type: ignore[arg-type]


def test_refuses_to_overwrite_or_read_unfinished(tmp_path: Path) -> None:
    path = tmp_path / "session.mcap"
    writer = SessionWriter(path, {}, flush_interval_s=None)
    write_batch(writer, make_batch(0, 10))
    writer.flush()
    with pytest.raises(FileExistsError, match="unfinished"):
        SessionWriter(path, {})
    with pytest.raises(RecordingError, match="rig recover"):
        read_session(part_path_for(path))
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        write_batch(writer, make_batch(10, 10))
    with pytest.raises(FileExistsError):
        SessionWriter(path, {})
    with pytest.raises(TypeError, match="str"):
        SessionWriter(tmp_path / "other.mcap", {"gain": 2.0})  # type: ignore[dict-item]


def test_rejects_bad_samples(tmp_path: Path) -> None:
    with SessionWriter(tmp_path / "s.mcap", {}, flush_interval_s=None) as writer:
        with pytest.raises(ValueError, match="differ in length"):
            writer.write_switching(np.arange(3) + START_NS, np.array([0, 1]))
        with pytest.raises(ValueError, match="fractional"):
            writer.write_laser(
                np.array([START_NS]),
                np.array([0.0]),
                np.array([1.5]),
                np.array([1.0]),
                np.array([0]),
            )
        with pytest.raises(ValueError, match=">= 0"):
            writer.write_switching(np.array([-1]), np.array([1]))
        writer.write_switching(np.array([START_NS]), np.array([1]))
    assert len(read_session(tmp_path / "s.mcap").switching.time) == 1  # type: ignore[union-attr]


def test_not_a_recording(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all, just some bytes")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_session(junk)
    with pytest.raises(FileNotFoundError):
        read_session(tmp_path / "missing.mcap")


def test_refit_renumbers_the_laser(tmp_path: Path) -> None:
    """A laser recorded with a hidden loss (the online numbering missed 5 samples): the
    offline refit on read finds them from the receive times and times the samples right."""
    period_ns, reads = 400_000, 31
    number = np.arange(40_000)
    number = number[(number < 20_000) | (number >= 20_005)]  # 5 samples never arrived
    true_ns = START_NS + number * period_ns
    rng = np.random.default_rng(1)
    # Each read returns at a USB frame after its last sample; earlier samples in it are
    # back-dated by their bytes (2 per value at 115200 baud), so they look later.
    last = np.arange(len(number)) // reads * reads + reads - 1
    last = np.minimum(last, len(number) - 1)
    frame_delay = rng.uniform(0, 1e6, len(number))[last]
    receive = (
        true_ns[last] + frame_delay.astype(np.int64) - (last - np.arange(len(number))) * 173_611
    )
    recorded_device = np.arange(len(number)) * 4e-4  # the online numbering, without the loss
    path = tmp_path / "laser.mcap"
    with SessionWriter(path, {}, flush_interval_s=None, start_time_ns=START_NS) as writer:
        digits, mm, flags = (
            make_batch(0, len(number)).digits,
            np.zeros(len(number)),
            np.zeros(len(number), dtype=np.int64),
        )
        writer.write_laser(
            START_NS + np.round(recorded_device * 1e9).astype(np.int64),
            recorded_device,
            digits,
            mm,
            flags,
            receive_time_ns=receive,
        )
    refit = read_session(path, clock="refit").displacement
    assert refit is not None
    renumbered = np.round(refit.device_time / 4e-4).astype(np.int64)
    wrong = np.flatnonzero(renumbered != number)
    # Only samples just before the loss can be ambiguous (within the floor's noise).
    assert len(wrong) < 200 and (number[wrong] < 20_000).all() and (number[wrong] > 19_000).all()
    error_s = (START_NS + np.round(refit.time * 1e9).astype(np.int64) - true_ns) * 1e-9
    assert np.percentile(np.abs(error_s), 99.5) < 0.5e-3
    assert session_info(path)["clock_fits"]["laser"]["inferred_lost"] == 5
