"""Rebuilding a valid, indexed MCAP file from a recording whose writer died before `close()`
(a `.mcap.part` left by SIGKILL, a power cut, a full disk).

One linear pass over the records, as `mcap recover` does: every complete record is checked
(chunk and attachment CRCs) and copied into a new file; the pass stops at the first record that
is cut off or damaged. Chunk boundaries are kept, so the recovered file reads as fast as a
finished one. The report says what was recovered and what was lost."""

from __future__ import annotations

import io
import json
import math
import mmap
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, Writer

from rig.recording.layout import (
    BLOCK_ENCODING,
    EVENTS_TOPIC,
    JSON_ENCODING,
    MCAP_MAGIC,
    RecordingFormatError,
    StreamLayout,
)
from rig.recording.writer import CHUNK_SIZE, PART_SUFFIX

RECOVERY_METADATA = "rig.recovery"
_RECORD_HEADER = struct.Struct("<BQ")
_CHUNK_HEADER = struct.Struct("<QQQ")  # message start time, end time, uncompressed size
_KNOWN_OPCODES = {int(opcode) for opcode in Opcode}


@dataclass
class LostChunk:
    """The chunk being written when the file was cut: its header survived, its data did not."""

    message_start_time_ns: int
    message_end_time_ns: int
    uncompressed_bytes: int


@dataclass
class RecoveryReport:
    source: Path
    output: Path
    source_bytes: int
    recovered_bytes: int  # the source up to the end of the last complete record
    complete: bool  # the source was a finished file (footer present): nothing lost
    stop_reason: str
    messages: dict[str, int] = field(default_factory=dict)  # topic -> messages recovered
    block_samples: dict[str, int] = field(default_factory=dict)  # stream -> samples
    first_time_ns: int | None = None
    last_time_ns: int | None = None
    lost_chunk: LostChunk | None = None
    orphan_messages: int = 0  # messages whose channel record was lost (not recoverable)
    # stream -> samples whose block was lost, rebuilt from their per-sample JSON messages
    rebuilt_samples: dict[str, int] = field(default_factory=dict)
    metadata_names: list[str] = field(default_factory=list)
    attachment_names: list[str] = field(default_factory=list)

    @property
    def lost_bytes(self) -> int:
        return self.source_bytes - self.recovered_bytes

    @property
    def lossless(self) -> bool:
        return self.complete and self.orphan_messages == 0

    def lines(self) -> list[str]:
        """The report as plain sentences (what `rig recover` prints)."""
        total = sum(self.messages.values())
        lines = [f"recovered {total} messages from {self.source} into {self.output}"]
        if self.first_time_ns is not None and self.last_time_ns is not None:
            span = (self.last_time_ns - self.first_time_ns) * 1e-9
            lines.append(
                f"time span {span:.3f} s (log_time {self.first_time_ns} .. {self.last_time_ns} ns)"
            )
        for stream, samples in sorted(self.block_samples.items()):
            rebuilt = self.rebuilt_samples.get(stream, 0)
            note = f" ({rebuilt} rebuilt from per-sample messages)" if rebuilt else ""
            lines.append(f"  {stream}: {samples} samples{note}")
        if self.complete:
            lines.append("the source was complete (it had its footer): nothing was lost")
        else:
            lines.append(f"stopped: {self.stop_reason}")
            lines.append(f"lost: the last {self.lost_bytes} bytes of {self.source_bytes}")
        if self.lost_chunk is not None:
            chunk = self.lost_chunk
            span = (chunk.message_end_time_ns - chunk.message_start_time_ns) * 1e-9
            lines.append(
                f"lost: one chunk cut off mid-write, {chunk.uncompressed_bytes} bytes "
                f"uncompressed, messages over {span:.3f} s from log_time "
                f"{chunk.message_start_time_ns} ns"
            )
        if not self.complete:
            lines.append(
                "lost: whatever the writer held in memory since its last flush "
                "(at most one flush interval)"
            )
        if self.orphan_messages:
            lines.append(f"lost: {self.orphan_messages} messages whose channel record was lost")
        return lines


class RecoveryError(RuntimeError):
    """Nothing could be recovered (not an MCAP file, or empty)."""


def default_output_path(source: Path) -> Path:
    name = source.name.removesuffix(PART_SUFFIX)
    candidate = source.with_name(name if name != source.name else f"{name}.recovered.mcap")
    if candidate.exists():
        stem = name.removesuffix(".mcap")
        candidate = source.with_name(f"{stem}.recovered.mcap")
    return candidate


def recover_session(
    part_path: str | Path, out_path: str | Path | None = None, replace: bool = False
) -> RecoveryReport:
    """Rewrite every complete record of `part_path` into a valid indexed file at `out_path`
    (default: the name without `.part`). Raises RecoveryError if nothing is recoverable,
    FileExistsError rather than overwrite unless `replace` (then the old file goes only once
    the new one is complete)."""
    source = Path(part_path)
    output = default_output_path(source) if out_path is None else Path(out_path)
    if output.exists() and not replace:
        raise FileExistsError(f"{output} exists; choose another output with -o")
    if output.resolve() == source.resolve():
        raise ValueError("the output must differ from the source")
    size = source.stat().st_size
    if size < len(MCAP_MAGIC):
        raise RecoveryError(f"{source}: {size} bytes, too short to be an MCAP file")
    temporary = output.with_name(output.name + ".recovering")
    with open(source, "rb") as file, mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data:
        if data[: len(MCAP_MAGIC)] != MCAP_MAGIC:
            raise RecoveryError(f"{source}: not an MCAP file (starts with {data[:8].hex(' ')})")
        with open(temporary, "wb") as out:
            copier = _Copier(Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD))
            report = copier.run(data, source, output)
            copier.writer.add_metadata(
                RECOVERY_METADATA,
                {
                    "source": str(source),
                    "recovered_at_ns": str(time.time_ns()),
                    "source_bytes": str(report.source_bytes),
                    "recovered_bytes": str(report.recovered_bytes),
                    "complete": str(report.complete).lower(),
                    "stop_reason": report.stop_reason,
                },
            )
            copier.writer.finish()
    if not report.messages:
        temporary.unlink()
        raise RecoveryError(
            f"{source}: no complete message could be recovered ({report.stop_reason})"
        )
    temporary.replace(output)
    return report


class _Copier:
    """Copies complete records into a new Writer, mapping schema and channel ids."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.schemas: dict[int, int] = {}
        self.schema_records: dict[int, Schema] = {}
        self.channels: dict[int, int] = {}
        self.channel_records: dict[int, Channel] = {}
        self.block_layouts: dict[int, StreamLayout] = {}
        self.block_channel_of: dict[str, int] = {}  # stream -> its block channel (source id)
        self.json_channel_of: dict[int, str] = {}  # per-sample channel (source id) -> stream
        # Per stream: per-sample messages newer than its last block (log_time, payload).
        self.json_tails: dict[str, list[tuple[int, bytes]]] = {}
        self.started = False

    def run(self, data: mmap.mmap, source: Path, output: Path) -> RecoveryReport:
        size = len(data)
        report = RecoveryReport(
            source=source,
            output=output,
            source_bytes=size,
            recovered_bytes=len(MCAP_MAGIC),
            complete=False,
            stop_reason="",
        )
        position = len(MCAP_MAGIC)
        in_summary = False  # after DataEnd: summary records repeat what was already copied
        while True:
            if position + _RECORD_HEADER.size > size:
                report.stop_reason = (
                    f"the file ends at byte {size} without a footer"
                    if position == size
                    else f"the file ends inside a record header at byte {position}"
                )
                break
            opcode, length = _RECORD_HEADER.unpack_from(data, position)
            if opcode not in _KNOWN_OPCODES:
                report.stop_reason = (
                    f"no valid record at byte {position} (opcode "
                    f"0x{opcode:02x}): garbage or zeros after the last "
                    "complete record"
                )
                break
            body_start = position + _RECORD_HEADER.size
            end = body_start + length
            name = Opcode(opcode).name
            if end > size:
                report.stop_reason = (
                    f"the {name} record at byte {position} is cut off "
                    f"({size - body_start} of {length} bytes present)"
                )
                if opcode == Opcode.CHUNK and size - body_start >= _CHUNK_HEADER.size:
                    start_ns, end_ns, uncompressed = _CHUNK_HEADER.unpack_from(data, body_start)
                    report.lost_chunk = LostChunk(start_ns, end_ns, uncompressed)
                break
            try:
                if not in_summary:
                    self._copy(opcode, data[body_start:end], length, report)
            except (
                McapError,
                CRCValidationError,
                RecordingFormatError,
                ValueError,
                struct.error,
                zstandard.ZstdError,
            ) as error:
                report.stop_reason = f"damaged {name} record at byte {position}: {error}"
                break
            position = end
            report.recovered_bytes = end
            if opcode == Opcode.DATA_END:
                in_summary = True
            if opcode == Opcode.FOOTER:
                report.complete = True
                report.stop_reason = "footer reached"
                if data[end : end + len(MCAP_MAGIC)] == MCAP_MAGIC:
                    report.recovered_bytes = end + len(MCAP_MAGIC)
                break
        if not self.started:
            self.writer.start()
        self._rebuild_block_tails(report)
        return report

    def _rebuild_block_tails(self, report: RecoveryReport) -> None:
        """Per-sample JSON messages newer than the stream's last block (the writer died
        between writing them and their block) become one more block, so `read_session` sees
        every recovered sample."""
        for stream, tail in self.json_tails.items():
            layout_channel = self.block_channel_of.get(stream)
            if not tail or layout_channel is None:
                continue
            layout = self.block_layouts[layout_channel]
            try:
                rows = [(log_time, json.loads(data)) for log_time, data in tail]
            except ValueError:
                continue  # not rig's per-sample JSON: leave those messages as they are
            columns: dict[str, np.ndarray] = {}
            for column in layout.columns:
                if column.name in ("sync_time_ns", "receive_time_ns"):
                    values = [log_time for log_time, _ in rows]
                else:
                    values = [_json_number(body.get(column.name)) for _, body in rows]
                columns[column.name] = np.array(values, dtype=column.numpy_dtype)
            first = int(columns["sync_time_ns"][0])
            self.writer.add_message(
                self.channels[layout_channel],
                first,
                layout.encode_block(columns, 0, len(rows)),
                first,
                0,
            )
            self.writer.flush()
            topic = self.channel_records[layout_channel].topic
            report.messages[topic] = report.messages.get(topic, 0) + 1
            report.block_samples[stream] = report.block_samples.get(stream, 0) + len(rows)
            report.rebuilt_samples[stream] = len(rows)

    def _copy(self, opcode: int, body: bytes, length: int, report: RecoveryReport) -> None:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.HEADER:
            header = Header.read(stream)
            self.writer.start(profile=header.profile, library=header.library)
            self.started = True
            return
        if not self.started:
            self.writer.start()
            self.started = True
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            records = breakup_chunk(chunk, validate_crc=True)  # all checked before any copy
            for record in records:
                self._copy_chunk_record(record, report)
            self.writer.flush()  # keep the source's chunk boundaries
        elif opcode == Opcode.SCHEMA:
            self._copy_chunk_record(Schema.read(stream), report)
        elif opcode == Opcode.CHANNEL:
            self._copy_chunk_record(Channel.read(stream), report)
        elif opcode == Opcode.MESSAGE:
            self._copy_chunk_record(Message.read(stream, length), report)
        elif opcode == Opcode.METADATA:
            metadata = Metadata.read(stream)
            self.writer.add_metadata(metadata.name, dict(metadata.metadata))
            report.metadata_names.append(metadata.name)
        elif opcode == Opcode.ATTACHMENT:
            stored_crc = struct.unpack_from("<I", body, len(body) - 4)[0]
            if stored_crc and zlib.crc32(body[:-4]) != stored_crc:
                raise ValueError("attachment CRC mismatch")
            attachment = Attachment.read(stream)
            self.writer.add_attachment(
                attachment.create_time,
                attachment.log_time,
                attachment.name,
                attachment.media_type,
                attachment.data,
            )
            report.attachment_names.append(attachment.name)
        # Indexes, statistics and summary offsets are rebuilt by the new writer.

    def _copy_chunk_record(self, record: object, report: RecoveryReport) -> None:
        if isinstance(record, Schema):
            if record.id not in self.schemas:
                self.schemas[record.id] = self.writer.register_schema(
                    record.name, record.encoding, record.data
                )
                self.schema_records[record.id] = record
        elif isinstance(record, Channel):
            if record.id not in self.channels:
                self.channels[record.id] = self.writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    self.schemas.get(record.schema_id, 0),
                    dict(record.metadata),
                )
                self.channel_records[record.id] = record
                schema = self.schema_records.get(record.schema_id)
                stream = record.topic.removeprefix("/").removesuffix("/block")
                if record.message_encoding == BLOCK_ENCODING and schema is not None:
                    self.block_layouts[record.id] = StreamLayout.from_block_schema(
                        stream, schema.name, schema.data
                    )
                    self.block_channel_of[stream] = record.id
                elif record.message_encoding == JSON_ENCODING and record.topic != EVENTS_TOPIC:
                    self.json_channel_of[record.id] = stream
        elif isinstance(record, Message):
            channel = self.channels.get(record.channel_id)
            if channel is None:
                report.orphan_messages += 1
                return
            self.writer.add_message(
                channel, record.log_time, record.data, record.publish_time, record.sequence
            )
            topic = self.channel_records[record.channel_id].topic
            report.messages[topic] = report.messages.get(topic, 0) + 1
            layout = self.block_layouts.get(record.channel_id)
            if layout is not None:
                rows = len(record.data) // layout.row_size
                report.block_samples[layout.name] = report.block_samples.get(layout.name, 0) + rows
                if rows:  # its first column is sync_time_ns: drop the JSON samples it covers
                    last_ns = int(np.frombuffer(record.data, "<i8", 1, (rows - 1) * 8)[0])
                    tail = self.json_tails.get(layout.name, [])
                    self.json_tails[layout.name] = [m for m in tail if m[0] > last_ns]
            stream = self.json_channel_of.get(record.channel_id)
            if stream is not None:
                self.json_tails.setdefault(stream, []).append((record.log_time, record.data))
            if report.first_time_ns is None or record.log_time < report.first_time_ns:
                report.first_time_ns = record.log_time
            if report.last_time_ns is None or record.log_time > report.last_time_ns:
                report.last_time_ns = record.log_time


def _json_number(value: object) -> float:
    """A JSON field back to a number; null (a non-finite value when written) is NaN."""
    return math.nan if value is None else float(value)  # type: ignore[arg-type]
