"""Reading a finished rig recording: the block channels into `SessionData` arrays (fast: only
the block chunks are decompressed), a summary for `rig info`, and attachments."""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader, make_reader
from mcap.summary import Summary

from rig.recording.layout import (
    BLOCK_ENCODING,
    EVENTS_TOPIC,
    MCAP_MAGIC,
    RECORDING_METADATA,
    SESSION_METADATA,
    RecordingFormatError,
    StreamLayout,
    delay_key,
)
from rig.recording.writer import PART_SUFFIX
from rig.session_data import (
    LASER_OK,
    AngleStream,
    DisplacementStream,
    Event,
    SessionData,
    SwitchingStream,
)

ClockChoice = Literal["recorded", "refit"]
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length
_CHUNK_FIXED = struct.Struct("<QQQI")  # start time, end time, uncompressed size, CRC
_MESSAGE_FIXED = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
# A step in sample time longer than this many median steps counts as a gap in `session_info`.
GAP_FACTOR = 5.0


class RecordingError(RuntimeError):
    """A recording that cannot be read as it is (unfinished, truncated, not a rig file)."""


@dataclass
class RawRecording:
    """A recording's block columns and records, before they become SessionData."""

    path: Path
    start_time_ns: int
    streams: dict[str, dict[str, np.ndarray]]  # stream name -> column -> array (sorted by time)
    events: list[tuple[int, str, dict[str, Any]]]  # (time_ns, kind, detail)
    metadata: dict[str, dict[str, str]]
    channel_metadata: dict[str, dict[str, str]]
    summary: Summary
    attachments: list[dict[str, Any]] = field(default_factory=list)


@contextmanager
def open_recording(path: str | Path) -> Iterator[tuple[SeekingReader, Summary, IO[bytes]]]:
    """Open a finished recording with the indexed reader; say plainly why if it cannot be."""
    path = Path(path)
    if path.name.endswith(PART_SUFFIX):
        raise RecordingError(
            f"{path} is an unfinished recording (the writer never closed it); "
            f"recover it first: rig recover {path}"
        )
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording")
    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream)
            assert isinstance(reader, SeekingReader)
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError, OSError, struct.error) as error:
            raise RecordingError(f"{path}: {_why_unreadable(path, stream, error)}") from None
        if summary is None:
            raise RecordingError(
                f"{path}: the MCAP file has no summary (not written by "
                f"rig, or truncated); try: rig recover {path}"
            )
        yield reader, summary, stream


def _why_unreadable(path: Path, stream: IO[bytes], error: Exception) -> str:
    """What is wrong with a file the MCAP reader refused, in the user's terms."""
    size = stream.seek(0, 2)
    stream.seek(0)
    head = stream.read(len(MCAP_MAGIC))
    if size == 0:
        return "the file is empty (0 bytes)"
    if head != MCAP_MAGIC:
        return f"not an MCAP file (it starts with {head.hex(' ')})"
    stream.seek(size - len(MCAP_MAGIC))
    if size < 2 * len(MCAP_MAGIC) or stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        return (f"the MCAP file is truncated ({size} bytes, no end); if its writer was "
                f"killed, recover what it holds: rig recover {path}")
    reason = str(error) or type(error).__name__
    return f"a damaged MCAP file ({reason})"


def load_recording(
    path: str | Path, *, attachments: bool = False, skip_columns: frozenset[str] = frozenset()
) -> RawRecording:
    """The block columns (but `skip_columns`), events, metadata (and attachments' index)."""
    path = Path(path)
    with open_recording(path) as (reader, summary, stream):
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
        layouts: dict[int, StreamLayout] = {}
        wanted: dict[str, str] = {}  # block topic -> stream name
        channel_metadata = {}
        for channel in summary.channels.values():
            channel_metadata[channel.topic] = dict(channel.metadata)
            if channel.message_encoding != BLOCK_ENCODING:
                continue
            schema = summary.schemas.get(channel.schema_id)
            if schema is None:
                raise RecordingFormatError(f"{path}: channel {channel.topic} has no schema")
            name = channel.topic.removeprefix("/").removesuffix("/block")
            layouts[channel.id] = StreamLayout.from_block_schema(name, schema.name, schema.data)
            wanted[channel.topic] = name
        payloads: dict[int, list[memoryview]] = {channel_id: [] for channel_id in layouts}
        events: list[tuple[int, str, dict[str, Any]]] = []
        event_channels = {c.id for c in summary.channels.values() if c.topic == EVENTS_TOPIC}
        for channel_id, log_time, data in _chunk_messages(
            stream, summary, set(layouts) | event_channels
        ):
            if channel_id in event_channels:
                events.append(_decode_event(path, log_time, bytes(data)))
            else:
                payloads[channel_id].append(data)
        attachment_list = []
        if attachments:
            attachment_list = [
                {
                    "name": a.name,
                    "media_type": a.media_type,
                    "bytes": len(a.data),
                    "log_time_ns": a.log_time,
                }
                for a in reader.iter_attachments()
            ]
    streams = {}
    for channel_id, layout in layouts.items():
        columns = layout.decode_blocks(payloads[channel_id], skip=skip_columns)
        streams[layout.name] = _sorted_by_time(columns)
    start = metadata.get(RECORDING_METADATA, {}).get("start_time_ns")
    if start is not None:
        start_time_ns = int(start)
    elif summary.statistics is not None:
        start_time_ns = summary.statistics.message_start_time
    else:
        start_time_ns = 0
    events.sort(key=lambda event: event[0])
    return RawRecording(
        path, start_time_ns, streams, events, metadata, channel_metadata, summary, attachment_list
    )


def _chunk_messages(
    stream: IO[bytes],
    summary: Summary,
    channel_ids: set[int],
) -> Iterator[tuple[int, int, memoryview]]:
    """(channel id, log_time, payload) of the messages of `channel_ids`, read straight from
    the chunks the chunk index says hold them. The mcap reader parses every record through
    Python objects; this reads each chunk in one call, decompresses on two threads (zstd
    releases the GIL) and slices the few records, which makes an hour of blocks read in
    seconds."""
    chunks = []
    for index in sorted(summary.chunk_indexes, key=lambda chunk: chunk.chunk_start_offset):
        if not channel_ids & index.message_index_offsets.keys():
            continue
        stream.seek(index.chunk_start_offset)
        record = stream.read(index.chunk_length)
        opcode, _ = _RECORD_HEADER.unpack_from(record, 0)
        if opcode != Opcode.CHUNK or len(record) != index.chunk_length:
            raise RecordingFormatError(f"no chunk at byte {index.chunk_start_offset}")
        uncompressed_size = _CHUNK_FIXED.unpack_from(record, _RECORD_HEADER.size)[2]
        offset = _RECORD_HEADER.size + _CHUNK_FIXED.size
        (compression_length,) = struct.unpack_from("<I", record, offset)
        compression = record[offset + 4 : offset + 4 + compression_length].decode()
        offset += 4 + compression_length + 8  # the records' length, then the records
        chunks.append((compression, memoryview(record)[offset:], uncompressed_size))
    with ThreadPoolExecutor(max_workers=2) as pool:
        for data in pool.map(lambda chunk: _decompress(*chunk), chunks):
            view = memoryview(data)
            position = 0
            while position < len(data):
                opcode, length = _RECORD_HEADER.unpack_from(data, position)
                body = position + _RECORD_HEADER.size
                if opcode == Opcode.MESSAGE:
                    channel_id, _, log_time, _ = _MESSAGE_FIXED.unpack_from(data, body)
                    if channel_id in channel_ids:
                        yield channel_id, log_time, view[body + _MESSAGE_FIXED.size : body + length]
                position = body + length


def _decompress(compression: str, data: memoryview, size: int) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "":
        return bytes(data)
    if compression == "lz4":
        import lz4.frame  # only if a foreign writer used it

        return lz4.frame.decompress(data)
    raise RecordingFormatError(f"unknown chunk compression {compression!r}")


def read_session(path: str | Path, *, clock: ClockChoice = "recorded") -> SessionData:
    """Read a recording into SessionData: times in seconds from `start_time_ns`.

    clock="recorded" gives the synchronized times the recorder wrote (MCAP log_time);
    clock="refit" redoes the clock fit offline over the whole session from the stored device
    and receive times (rig.sync.fit_clock), which is better during the online fit's warm-up."""
    if clock not in ("recorded", "refit"):
        raise ValueError(f"clock must be 'recorded' or 'refit' (got {clock!r})")
    # SessionData has no use for the wrapped angle; receive times only feed a refit.
    unused = {"angle_rad"} | ({"receive_time_ns"} if clock == "recorded" else set())
    raw = load_recording(path, skip_columns=frozenset(unused))
    if clock == "refit":
        refit_clocks(raw)
    return to_session_data(raw)


def to_session_data(raw: RawRecording) -> SessionData:
    start = raw.start_time_ns

    def seconds(ns: np.ndarray) -> np.ndarray:
        # Subtract in integers (ns since 1970 do not fit a float exactly), into one array.
        result = np.empty(len(ns))
        np.subtract(ns, start, out=result)
        result *= 1e-9
        return result

    data = SessionData(start_time_ns=start, metadata=dict(raw.metadata.get(SESSION_METADATA, {})))
    encoder = raw.streams.get("encoder")
    if encoder is not None:
        counts_per_rev = int(
            raw.channel_metadata.get("/encoder/block", {}).get("counts_per_rev", 1024)
        )
        data.angle = AngleStream(
            time=seconds(encoder["sync_time_ns"]),
            device_time=encoder["device_time_s"],
            counts=encoder["counts"].astype(np.int64),
            angle=encoder["angle_unwrapped_rad"],
            counts_per_rev=counts_per_rev,
        )
    switching = raw.streams.get("switching")
    if switching is not None:
        data.switching = SwitchingStream(
            time=seconds(switching["sync_time_ns"]), level=switching["level"]
        )
    laser = raw.streams.get("laser")
    if laser is not None:
        flags = laser["flags"].astype(np.int64)
        displacement = laser["displacement_mm"] * 1e-3
        displacement[flags != LASER_OK] = np.nan  # a flagged sample is never a good value
        data.displacement = DisplacementStream(
            time=seconds(laser["sync_time_ns"]),
            device_time=laser["device_time_s"],
            digits=laser["digits"].astype(np.int64),
            displacement=displacement,
            flags=flags,
        )
    truth = raw.streams.get("truth")
    if truth is not None:
        data.truth = {
            "t": seconds(truth["sync_time_ns"]),
            **{name: values for name, values in truth.items() if name != "sync_time_ns"},
        }
    data.events = [
        Event(time=(time_ns - start) * 1e-9, kind=kind, detail=detail)
        for time_ns, kind, detail in raw.events
    ]
    return data


def refit_clocks(raw: RawRecording) -> dict[str, dict[str, float]]:
    """Replace the recorded sync times by an offline clock fit of device vs receive time, per
    stream that has receive times; the switching signal follows the encoder (same board).
    Returns each refitted stream's fit summary."""
    report = {}
    old_encoder_sync = None
    for name in ("encoder", "laser"):
        columns = raw.streams.get(name)
        if columns is None or not _has_receive_times(columns):
            continue
        sync_ns, device_time_s, report[name] = _offline_clock(name, columns,
                                                              _stream_delay_s(raw, name))
        if name == "encoder":
            old_encoder_sync = columns["sync_time_ns"].copy()
        columns["sync_time_ns"] = sync_ns
        columns["device_time_s"] = device_time_s
    switching = raw.streams.get("switching")
    if switching is not None and old_encoder_sync is not None and len(old_encoder_sync) > 1:
        correction = raw.streams["encoder"]["sync_time_ns"] - old_encoder_sync
        shift = np.interp(
            switching["sync_time_ns"].astype(np.float64),
            old_encoder_sync.astype(np.float64),
            correction.astype(np.float64),
        )
        switching["sync_time_ns"] = switching["sync_time_ns"] + np.round(shift).astype(np.int64)
    return report


def _stream_delay_s(raw: RawRecording, name: str) -> float:
    """The known delay from a stream's sample to its last byte arriving (frame length over
    the baud rate, a measuring cycle), as the session recorded it (`<stream>_delay_s`);
    0 for recordings made before it was stored."""
    value = raw.metadata.get(SESSION_METADATA, {}).get(delay_key(name))
    return float(value) if value is not None else 0.0


def _offline_clock(
    name: str,
    columns: dict[str, np.ndarray],
    delay_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """(sync ns, device time s, fit summary) of one stream, fitted over the whole session,
    the known transport delay `delay_s` taken out. The laser's device time is a sample
    number on a nominal-rate grid: it is renumbered (untraced losses, silences) before its
    clock is fitted."""
    from rig.sync import fit_clock, fit_sample_clock

    device = columns["device_time_s"]
    receive = columns["receive_time_ns"]
    if name == "laser" and len(device) > 2:
        steps = np.diff(device)
        period = float(np.median(steps[steps > 0])) if (steps > 0).any() else 0.0
        on_grid = period > 0 and bool(
            np.allclose(device / period, np.round(device / period), atol=1e-3)
        )
        if on_grid:
            first = float(device[0])
            fit = fit_sample_clock(
                receive,
                1.0 / period,
                initial_index=np.round((device - first) / period).astype(np.int64),
                transport_delay_s=delay_s,
            )
            summary = {
                **fit.clock.summary(),
                "inferred_lost": float(fit.inferred_lost),
                "rate_hz": fit.rate_hz,
            }
            return fit.clock.host_time_ns, first + fit.device_time_s, summary
    fit_result = fit_clock(device, receive, transport_delay_s=delay_s)
    return fit_result.host_time_ns, device, fit_result.summary()


def session_info(path: str | Path) -> dict[str, Any]:
    """What is in a recording: streams (samples, rates, duration, gaps), events, metadata,
    attachments, per-channel message counts, and the offline clock fit where receive times
    were recorded."""
    path = Path(path)
    raw = load_recording(path, attachments=True)
    start = raw.start_time_ns
    statistics = raw.summary.statistics
    channel_counts: dict[str, int] = {}
    if statistics is not None:
        for channel_id, count in statistics.channel_message_counts.items():
            channel_counts[raw.summary.channels[channel_id].topic] = count
    streams = {}
    for name, columns in raw.streams.items():
        streams[name] = _stream_info(columns["sync_time_ns"], start)
        streams[name]["json_messages"] = channel_counts.get(f"/{name}", 0)
    clock_fits = {}
    for name in ("encoder", "laser"):
        columns = raw.streams.get(name)
        if columns is not None and _has_receive_times(columns) and len(columns["sync_time_ns"]):
            clock_fits[name] = _offline_clock(name, columns, _stream_delay_s(raw, name))[2]
    ends = [info["last_s"] for info in streams.values() if info["samples"]]
    return {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "start_time_ns": start,
        "duration_s": max(ends) if ends else 0.0,
        "streams": streams,
        "events": len(raw.events),
        "event_kinds": dict(Counter(kind for _, kind, _ in raw.events)),
        "channels": channel_counts,
        "metadata": raw.metadata,
        "attachments": raw.attachments,
        "clock_fits": clock_fits,
        "chunks": statistics.chunk_count if statistics is not None else 0,
    }


def read_attachment(path: str | Path, name: str) -> bytes:
    """The data of the attachment called `name` (the last one, if several share it)."""
    found = None
    with open_recording(path) as (reader, _, _):
        for attachment in reader.iter_attachments():
            if attachment.name == name:
                found = attachment.data
    if found is None:
        raise KeyError(f"{path}: no attachment named {name!r}")
    return found


def _stream_info(sync_ns: np.ndarray, start_ns: int) -> dict[str, Any]:
    samples = len(sync_ns)
    info: dict[str, Any] = {
        "samples": samples,
        "first_s": 0.0,
        "last_s": 0.0,
        "duration_s": 0.0,
        "rate_hz": 0.0,
        "median_rate_hz": 0.0,
        "gaps": 0,
        "gap_total_s": 0.0,
        "largest_gaps": [],
    }
    if samples == 0:
        return info
    seconds = (sync_ns - start_ns) * 1e-9
    info.update(
        first_s=float(seconds[0]),
        last_s=float(seconds[-1]),
        duration_s=float(seconds[-1] - seconds[0]),
    )
    if samples < 2:
        return info
    steps = np.diff(seconds)
    median_step = float(np.median(steps))
    info["rate_hz"] = (samples - 1) / info["duration_s"] if info["duration_s"] > 0 else 0.0
    info["median_rate_hz"] = 1.0 / median_step if median_step > 0 else 0.0
    if median_step > 0:
        gap_index = np.flatnonzero(steps > GAP_FACTOR * median_step)
        largest = gap_index[np.argsort(steps[gap_index])[::-1][:10]]
        info.update(
            gaps=len(gap_index),
            gap_total_s=float(steps[gap_index].sum()),
            largest_gaps=[
                {"start_s": float(seconds[i]), "duration_s": float(steps[i])}
                for i in sorted(largest)
            ],
        )
    return info


def _has_receive_times(columns: dict[str, np.ndarray]) -> bool:
    return "receive_time_ns" in columns and not np.array_equal(
        columns["receive_time_ns"], columns["sync_time_ns"]
    )


def _sorted_by_time(columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    sync = columns["sync_time_ns"]
    if len(sync) < 2 or bool(np.all(sync[1:] >= sync[:-1])):
        return columns
    order = np.argsort(sync, kind="stable")
    return {name: values[order] for name, values in columns.items()}


def _decode_event(path: Path, time_ns: int, data: bytes) -> tuple[int, str, dict[str, Any]]:
    try:
        body = json.loads(data)
        return time_ns, str(body["kind"]), dict(body.get("detail") or {})
    except (ValueError, KeyError, TypeError) as error:
        raise RecordingFormatError(f"{path}: unreadable event at {time_ns} ns ({error})") from None
