"""Writing a session to MCAP, crash-safe: the file is `X.mcap.part` until `close()` finishes it
and renames it to `X.mcap`. Every `flush_interval_s` a timer closes the open chunk, writes the
block chunk of the samples since the last flush, and fsyncs, so a SIGKILL or power cut loses at
most about one interval; `recover_session` rebuilds an indexed file from what reached the disk.

Chunk layout (why reading an hour is fast): per-sample JSON messages go into the chunk that is
open while they arrive; at each flush that chunk is closed first and the blocks and events are
written into chunks of their own, so `read_session` decompresses only those."""

from __future__ import annotations

import json
import math
import os
import platform
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

import rig
from rig.recording.layout import (
    BLOCK_ENCODING,
    ENCODER,
    EVENT_SCHEMA,
    EVENT_SCHEMA_NAME,
    EVENTS_TOPIC,
    FORMAT_VERSION,
    JSON_ENCODING,
    RECORDED_STREAMS,
    RECORDING_END_METADATA,
    RECORDING_METADATA,
    SESSION_METADATA,
    StreamLayout,
    truth_layout,
)
from rig.recording.messages import add_messages
from rig.session_data import SessionData

PART_SUFFIX = ".part"
MAX_BLOCK_ROWS = 16_384  # samples per block message
# Pending block rows that force a flush even before the timer fires (bounds memory).
MAX_PENDING_ROWS = 8 * MAX_BLOCK_ROWS
CHUNK_SIZE = 1024 * 1024


def part_path_for(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + PART_SUFFIX)


def software_versions() -> dict[str, str]:
    try:
        rig_version = version("rig")
    except PackageNotFoundError:
        rig_version = rig.__version__
    try:
        mcap_version = version("mcap")
    except PackageNotFoundError:
        mcap_version = "unknown"
    return {
        "rig_version": rig_version,
        "mcap_version": mcap_version,
        "python_version": platform.python_version(),
    }


@dataclass
class _StreamState:
    layout: StreamLayout
    json_channel: int
    block_channel: int
    json_sequence: int = 0
    block_sequence: int = 0
    samples_written: int = 0
    pending: list[dict[str, np.ndarray]] = field(default_factory=list)
    pending_rows: int = 0


class SessionWriter:
    """Write one session. All `write_*` methods take arrays (one element per sample) and are
    safe to call from one thread while the flush timer runs in another.

    `sync_time_ns` is the synchronized host-epoch time of each sample (it becomes the MCAP
    `log_time` on every channel); `device_time_s` is the device's own clock (it goes into the
    payload and, in ns, into `publish_time`). `receive_time_ns`, if given, is the raw host
    arrival time, kept so the clock fit can be redone offline (`read_session(clock="refit")`).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, str],
        attachments: Iterable[tuple[str, str, bytes]] = (),
        flush_interval_s: float | None = 1.0,
        *,
        counts_per_rev: int = 1024,
        start_time_ns: int | None = None,
        fsync: bool = True,
        replace: bool = False,
    ) -> None:
        """`replace`: an existing file at `path` is replaced, once this one is complete (the
        final rename is atomic, so a failed write leaves the old file as it was)."""
        self.path = Path(path)
        self.part_path = part_path_for(self.path)
        if self.path.exists() and not replace:
            raise FileExistsError(f"{self.path} already exists; choose another name")
        if self.part_path.exists():
            raise FileExistsError(
                f"{self.part_path} exists: an unfinished recording. Recover it first with "
                f"`rig recover {self.part_path}`, or move it away"
            )
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be > 0 or None (got {flush_interval_s})")
        _check_str_mapping(metadata, "metadata")
        self.start_time_ns = time.time_ns() if start_time_ns is None else int(start_time_ns)
        if self.start_time_ns < 0:
            raise ValueError(f"start_time_ns must be >= 0 (got {self.start_time_ns})")
        self.counts_per_rev = int(counts_per_rev)
        self._fsync = fsync
        self._flush_interval_s = flush_interval_s
        self._lock = threading.Lock()  # the mcap Writer is not thread-safe
        self._sync_lock = threading.Lock()  # fsync never races close()
        self._closed = False
        self._timer_error: BaseException | None = None
        self._events_pending: list[tuple[int, bytes]] = []
        self._events_sequence = 0
        self._events_written = 0

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.part_path, "xb")  # noqa: SIM115 - closed in close()
        try:
            self._start(metadata, attachments, flush_interval_s)
        except BaseException:
            self._file.close()  # nothing worth keeping was written yet
            self.part_path.unlink(missing_ok=True)
            raise
        self._stop_timer = threading.Event()
        self._timer: threading.Thread | None = None
        if flush_interval_s is not None:
            self._timer = threading.Thread(target=self._run_timer, name="mcap-flush", daemon=True)
            self._timer.start()

    def _start(
        self,
        metadata: Mapping[str, str],
        attachments: Iterable[tuple[str, str, bytes]],
        flush_interval_s: float | None,
    ) -> None:
        """Header, channels, metadata and attachments, on disk before any sample."""
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        versions = software_versions()
        self._writer.start(
            profile="",
            library=f"rig/{versions['rig_version']} mcap-python/{versions['mcap_version']}",
        )
        self._streams = {layout.name: self._register_stream(layout) for layout in RECORDED_STREAMS}
        event_schema = self._writer.register_schema(EVENT_SCHEMA_NAME, "jsonschema", EVENT_SCHEMA)
        self._events_channel = self._writer.register_channel(
            EVENTS_TOPIC, JSON_ENCODING, event_schema
        )
        self._writer.add_metadata(
            RECORDING_METADATA,
            {
                "format_version": FORMAT_VERSION,
                "start_time_ns": str(self.start_time_ns),
                "counts_per_rev": str(self.counts_per_rev),
                "flush_interval_s": str(flush_interval_s),
                "block_encoding": BLOCK_ENCODING,
                "host": platform.node(),
                **versions,
            },
        )
        self._writer.add_metadata(SESSION_METADATA, dict(metadata))
        for name, media_type, data in attachments:
            self.add_attachment(name, media_type, data)
        with self._lock:
            self._flush_locked()
        self._sync_to_disk()

    # -- samples -----------------------------------------------------------------------------

    def write_encoder(
        self,
        sync_time_ns: np.ndarray,
        device_time_s: np.ndarray,
        counts: np.ndarray,
        angle: np.ndarray,
        angle_unwrapped: np.ndarray,
        receive_time_ns: np.ndarray | None = None,
    ) -> None:
        """Encoder samples: `angle` [rad] within one revolution, `angle_unwrapped` [rad]."""
        self._write(
            "encoder",
            {
                "sync_time_ns": sync_time_ns,
                "device_time_s": device_time_s,
                "counts": counts,
                "angle_rad": angle,
                "angle_unwrapped_rad": angle_unwrapped,
                "receive_time_ns": sync_time_ns if receive_time_ns is None else receive_time_ns,
            },
        )

    def write_switching(self, sync_time_ns: np.ndarray, level: np.ndarray) -> None:
        """The relay switching signal, 0 off / 1 on."""
        self._write("switching", {"sync_time_ns": sync_time_ns, "level": level})

    def write_laser(
        self,
        sync_time_ns: np.ndarray,
        device_time_s: np.ndarray,
        digits: np.ndarray,
        mm: np.ndarray,
        flags: np.ndarray,
        receive_time_ns: np.ndarray | None = None,
    ) -> None:
        """Laser samples: `mm` is the support displacement [mm] (NaN where flagged)."""
        self._write(
            "laser",
            {
                "sync_time_ns": sync_time_ns,
                "device_time_s": device_time_s,
                "digits": digits,
                "displacement_mm": mm,
                "flags": flags,
                "receive_time_ns": sync_time_ns if receive_time_ns is None else receive_time_ns,
            },
        )

    def write_truth(self, sync_time_ns: np.ndarray, states: Mapping[str, np.ndarray]) -> None:
        """Model states of a simulated session (the state names are fixed by the first call)."""
        with self._lock:
            if "truth" not in self._streams:
                self._streams["truth"] = self._register_stream(truth_layout(list(states)))
        self._write("truth", {"sync_time_ns": sync_time_ns, **states})

    def write_event(self, time_ns: int, kind: str, detail: Mapping[str, Any] | None = None) -> None:
        """A session event (waveform uploaded, output on/off, fault, mark, ...)."""
        if not kind:
            raise ValueError("an event needs a kind")
        payload = json.dumps(
            {"kind": kind, "detail": _json_safe(dict(detail or {}))},
            separators=(",", ":"),
            allow_nan=False,
        ).encode()
        time_ns = int(time_ns)
        if time_ns < 0:
            raise ValueError(f"event time must be >= 0 ns (got {time_ns})")
        with self._lock:
            self._check_open()
            self._events_pending.append((time_ns, payload))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Another metadata record (e.g. the clock-sync summary at the end of a session)."""
        _check_str_mapping(data, f"metadata {name!r}")
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, dict(data))

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        """A file kept with the session (config TOML, waveform points, ...)."""
        now = time.time_ns()
        with self._lock:
            self._check_open()
            self._writer.add_attachment(
                create_time=now, log_time=now, name=name, media_type=media_type, data=bytes(data)
            )

    # -- durability --------------------------------------------------------------------------

    def flush(self) -> None:
        """Write everything pending (blocks, events, the open chunk) and fsync."""
        with self._lock:
            self._check_open()
            self._flush_locked()
        self._sync_to_disk()

    def close(self) -> Path:
        """Finish the file (summary, indexes, footer), fsync, and rename `.part` away.
        Idempotent; returns the final path."""
        if self._timer is not None:
            self._stop_timer.set()
            self._timer.join()
            self._timer = None
        with self._sync_lock, self._lock:
            if self._closed:
                return self.path
            self._flush_locked()
            self._writer.add_metadata(
                RECORDING_END_METADATA,
                {
                    "end_time_ns": str(time.time_ns()),
                    "events": str(self._events_written),
                    **{
                        f"{name}_samples": str(state.samples_written)
                        for name, state in self._streams.items()
                    },
                },
            )
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._closed = True
            os.replace(self.part_path, self.path)
            _fsync_directory(self.path.parent)
        if self._timer_error is not None:
            raise RuntimeError("a background flush failed earlier") from self._timer_error
        return self.path

    @property
    def samples_written(self) -> dict[str, int]:
        """Samples accepted so far per stream (written or pending the next flush)."""
        return {name: state.samples_written for name, state in self._streams.items()}

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------------------

    def _register_stream(self, layout: StreamLayout) -> _StreamState:
        channel_metadata = {"format_version": FORMAT_VERSION}
        if layout is ENCODER:
            channel_metadata["counts_per_rev"] = str(self.counts_per_rev)
        json_schema = self._writer.register_schema(
            layout.schema_name, "jsonschema", layout.json_schema()
        )
        block_schema = self._writer.register_schema(
            layout.block_schema_name, BLOCK_ENCODING, layout.block_schema()
        )
        return _StreamState(
            layout=layout,
            json_channel=self._writer.register_channel(
                layout.topic, JSON_ENCODING, json_schema, channel_metadata
            ),
            block_channel=self._writer.register_channel(
                layout.block_topic, BLOCK_ENCODING, block_schema, channel_metadata
            ),
        )

    def _write(self, stream: str, raw_columns: Mapping[str, np.ndarray]) -> None:
        layout = self._streams[stream].layout
        columns = {name: np.asarray(raw_columns[name]).reshape(-1) for name in raw_columns}
        rows = layout.check_columns(columns)
        if rows == 0:
            return
        for column in layout.columns:
            columns[column.name] = _as_column(
                columns[column.name], column.numpy_dtype, f"{stream}.{column.name}"
            )
        sync = columns["sync_time_ns"]
        if sync.min() < 0:
            raise ValueError(f"{stream}: sync_time_ns must be >= 0 (host epoch ns)")
        publish = _publish_times(sync, columns.get("device_time_s"))
        payloads = layout.json_payloads(columns)
        with self._lock:
            self._check_open()
            state = self._streams[stream]
            add_messages(
                self._writer, state.json_channel, sync, publish, payloads, state.json_sequence
            )
            state.json_sequence += rows
            state.samples_written += rows
            state.pending.append(columns)
            state.pending_rows += rows
            flushed = state.pending_rows >= MAX_PENDING_ROWS
            if flushed:
                self._flush_locked()
        if flushed:
            self._sync_to_disk()

    def _flush_locked(self) -> None:
        # Close the chunk of JSON messages first so blocks and events get chunks of their own.
        self._writer.flush()
        for state in self._streams.values():
            if not state.pending:
                continue
            layout = state.layout
            columns = {
                c: np.concatenate([part[c] for part in state.pending]) for c in layout.column_names
            }
            sync = columns["sync_time_ns"]
            for start in range(0, len(sync), MAX_BLOCK_ROWS):
                stop = min(start + MAX_BLOCK_ROWS, len(sync))
                first = int(sync[start])
                self._writer.add_message(
                    state.block_channel,
                    first,
                    layout.encode_block(columns, start, stop),
                    first,
                    state.block_sequence & 0xFFFFFFFF,
                )
                state.block_sequence += 1
            state.pending.clear()
            state.pending_rows = 0
        for time_ns, payload in self._events_pending:
            self._writer.add_message(
                self._events_channel, time_ns, payload, time_ns, self._events_sequence & 0xFFFFFFFF
            )
            self._events_sequence += 1
        self._events_written += len(self._events_pending)
        self._events_pending.clear()
        self._writer.flush()
        self._last_flush = time.monotonic()

    def _sync_to_disk(self) -> None:
        """fsync outside the writer lock, so writes go on while the disk catches up."""
        if not self._fsync:
            return
        with self._sync_lock:
            if not self._closed:
                os.fsync(self._file.fileno())

    def _run_timer(self) -> None:
        assert self._flush_interval_s is not None
        while not self._stop_timer.wait(min(self._flush_interval_s / 10, 0.05)):
            try:
                with self._lock:
                    if self._closed:
                        return
                    if time.monotonic() - self._last_flush < self._flush_interval_s:
                        continue
                    self._flush_locked()
                self._sync_to_disk()
            except BaseException as error:  # disk full, ... : report on the next call
                self._timer_error = error
                return

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"{self.path}: the recording is closed")
        if self._timer_error is not None:
            raise RuntimeError(
                f"{self.part_path}: a background flush failed: {self._timer_error}"
            ) from self._timer_error


def write_session(
    path: str | Path,
    data: SessionData,
    metadata: Mapping[str, str] | None = None,
    *,
    slice_s: float = 1.0,
    replace: bool = False,
    attachments: Iterable[tuple[str, str, bytes]] = (),
) -> Path:
    """Write a SessionData (a simulated one with `truth`, or any other) as a rig recording, so
    simulated and recorded sessions are read the same way. `metadata` adds to `data.metadata`;
    `attachments` (name, media type, bytes) are kept as a recording keeps its waveform.
    Data are written in `slice_s` slices of session time, giving the same chunk layout as a
    live recording."""
    if not slice_s > 0:
        raise ValueError(f"slice_s must be > 0 (got {slice_s})")
    counts_per_rev = data.angle.counts_per_rev if data.angle is not None else 1024
    start = int(data.start_time_ns)
    streams = _time_sorted_streams(data)
    events = sorted(data.events, key=lambda event: event.time)
    event_times = np.array([event.time for event in events], dtype=np.float64)
    end_s = max([data.duration, *event_times[-1:].tolist()], default=0.0)
    slice_count = math.floor(end_s / slice_s) + 1
    writer = SessionWriter(
        path,
        {**data.metadata, **(metadata or {})},
        flush_interval_s=None,
        counts_per_rev=counts_per_rev,
        start_time_ns=start,
        fsync=False,
        replace=replace,
        attachments=attachments,
    )
    try:
        for index in range(slice_count):
            # The last slice is open-ended so the final sample (at end_s) is in it.
            lo = index * slice_s
            hi = math.inf if index == slice_count - 1 else (index + 1) * slice_s
            for name, (times, columns) in streams.items():
                first, last = np.searchsorted(times, [lo, hi], side="left")
                if last > first:
                    _write_slice(
                        writer,
                        name,
                        start,
                        times[first:last],
                        {key: value[first:last] for key, value in columns.items()},
                    )
            first, last = np.searchsorted(event_times, [lo, hi], side="left")
            for event in events[first:last]:
                writer.write_event(start + round(event.time * 1e9), event.kind, event.detail)
            writer.flush()
    except BaseException:
        writer.close()
        writer.path.unlink(missing_ok=True)  # a half-written simulated session is no use
        raise
    writer.close()
    return writer.path


def _time_sorted_streams(data: SessionData) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    streams: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    if data.angle is not None:
        a = data.angle
        wrapped = np.asarray(a.counts, dtype=np.float64) * (2 * math.pi / a.counts_per_rev)
        streams["encoder"] = (
            a.time,
            {
                "device_time_s": a.device_time,
                "counts": a.counts,
                "angle_rad": wrapped,
                "angle_unwrapped_rad": a.angle,
            },
        )
    if data.switching is not None:
        streams["switching"] = (data.switching.time, {"level": data.switching.level})
    if data.displacement is not None:
        d = data.displacement
        streams["laser"] = (
            d.time,
            {
                "device_time_s": d.device_time,
                "digits": d.digits,
                "displacement_mm": np.asarray(d.displacement) * 1e3,
                "flags": d.flags,
            },
        )
    if data.truth is not None:
        truth = dict(data.truth)
        if "t" not in truth:
            raise ValueError("SessionData.truth needs a 't' array [s]")
        times = truth.pop("t")
        streams["truth"] = (times, truth)
    sorted_streams = {}
    for name, (times, columns) in streams.items():
        times = np.asarray(times, dtype=np.float64)
        order = np.argsort(times, kind="stable")
        if (times[order] < 0).any():
            raise ValueError(f"{name}: times must be >= 0 s from start_time_ns")
        sorted_streams[name] = (times[order], {k: np.asarray(v)[order] for k, v in columns.items()})
    return sorted_streams


def _write_slice(
    writer: SessionWriter,
    name: str,
    start_ns: int,
    times: np.ndarray,
    columns: dict[str, np.ndarray],
) -> None:
    sync = start_ns + np.round(times * 1e9).astype(np.int64)
    if name == "encoder":
        writer.write_encoder(
            sync,
            columns["device_time_s"],
            columns["counts"],
            columns["angle_rad"],
            columns["angle_unwrapped_rad"],
        )
    elif name == "switching":
        writer.write_switching(sync, columns["level"])
    elif name == "laser":
        writer.write_laser(
            sync,
            columns["device_time_s"],
            columns["digits"],
            columns["displacement_mm"],
            columns["flags"],
        )
    else:
        writer.write_truth(sync, columns)


def _as_column(values: np.ndarray, dtype: np.dtype, name: str) -> np.ndarray:
    if dtype.kind in "iu" and values.dtype.kind == "f":
        if not np.isfinite(values).all():
            raise ValueError(f"{name}: integer column has non-finite values")
        rounded = np.round(values)
        if (rounded != values).any():
            raise ValueError(f"{name}: integer column has fractional values")
        values = rounded
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        if len(values) and (values.min() < info.min or values.max() > info.max):
            raise ValueError(f"{name}: values outside the {dtype} range")
    return values.astype(dtype.newbyteorder("="), copy=False)


def _publish_times(sync: np.ndarray, device_time_s: np.ndarray | None) -> np.ndarray:
    """Device time in ns where it is a valid (finite, >= 0) time; else log_time, as the MCAP
    spec asks for an unknown publish time."""
    if device_time_s is None:
        return sync
    valid = np.isfinite(device_time_s) & (device_time_s >= 0) & (device_time_s < 9.2e9)
    device_ns = np.round(np.where(valid, device_time_s, 0.0) * 1e9).astype(np.int64)
    return np.where(valid, device_ns, sync)


def _json_safe(value: Any) -> Any:
    """Event details as plain JSON: numpy values to Python, non-finite floats to null,
    anything else unknown to its str()."""
    if isinstance(value, Mapping):
        return {str(key): _json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [
            _json_safe(item)
            for item in (value.tolist() if isinstance(value, np.ndarray) else value)
        ]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def _check_str_mapping(data: Mapping[str, str], what: str) -> None:
    for key, value in data.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"{what}: keys and values must be str (got {key!r}: {value!r})")


def _fsync_directory(directory: Path) -> None:
    descriptor = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)
