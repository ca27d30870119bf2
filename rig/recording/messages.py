"""Many MCAP messages of one channel added at once.

A session writes one JSON message per sample (Foxglove plots them), tens of thousands a
second at ten times the nominal rates. The mcap library's `Writer.add_message` costs about
10 µs a message in Python (a record object, six packed fields, seeks in a BytesIO), which
made the writer thread the part of a session that fell behind on a loaded host. Here the
message records of a whole batch are packed with numpy and handed to the open chunk in one
write, with the chunk's message index and the file's statistics updated as `add_message`
updates them; the file is byte for byte the same (tests/recording/test_round_trip.py).

This reaches into the Writer's private state (mcap 1.x: `_Writer__chunk_builder`,
`_Writer__statistics`); where that is not there (another version, no chunking) each message
goes through `add_message` as before."""

from __future__ import annotations

from itertools import chain
from typing import Any

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

# A Message record: opcode, record length, then channel id, sequence, log and publish time.
_HEADER = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel_id", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
_FIELDS_BYTES = _HEADER.itemsize - 9  # the record's length counts what follows it


def add_messages(
    writer: Writer,
    channel_id: int,
    log_time: np.ndarray,
    publish_time: np.ndarray,
    payloads: list[bytes],
    first_sequence: int,
) -> None:
    """As `writer.add_message` for each payload in turn, sequences from `first_sequence`."""
    chunk = getattr(writer, "_Writer__chunk_builder", None)
    statistics = getattr(writer, "_Writer__statistics", None)
    chunk_size = getattr(writer, "_Writer__chunk_size", None)
    finalize = getattr(writer, "_Writer__maybe_finalize_chunk", None)
    if chunk is None or statistics is None or chunk_size is None or finalize is None:
        for offset, (log, publish, payload) in enumerate(
            zip(log_time.tolist(), publish_time.tolist(), payloads, strict=True)
        ):
            writer.add_message(
                channel_id, log, payload, publish, (first_sequence + offset) & 0xFFFFFFFF
            )
        return
    count = len(payloads)
    if count == 0:
        return
    lengths = np.fromiter(map(len, payloads), np.int64, count)
    header = np.empty(count, _HEADER)
    header["opcode"] = Opcode.MESSAGE
    header["length"] = lengths + _FIELDS_BYTES
    header["channel_id"] = channel_id
    header["sequence"] = (first_sequence + np.arange(count, dtype=np.int64)) & 0xFFFFFFFF
    header["log_time"] = log_time
    header["publish_time"] = publish_time
    packed = header.tobytes()
    size = _HEADER.itemsize
    heads = [packed[start : start + size] for start in range(0, count * size, size)]
    ends = np.cumsum(lengths + size)  # each record's end, from the batch's start
    logs = log_time.tolist()
    done = 0
    while done < count:
        # add_message closes the chunk after the first message that takes it past its size.
        room = chunk_size - chunk.count + (ends[done - 1] if done else 0)
        stop = min(int(np.searchsorted(ends, room, side="right")) + 1, count)
        _append(chunk, statistics, channel_id, logs[done:stop],
                heads[done:stop], payloads[done:stop])
        finalize()
        done = stop


def _append(
    chunk: Any,
    statistics: Any,
    channel_id: int,
    logs: list[int],
    heads: list[bytes],
    payloads: list[bytes],
) -> None:
    """Records into the open chunk, with its index and the file's statistics kept as
    `ChunkBuilder.add_message` and `Writer.add_message` keep them."""
    offsets = []
    position = chunk.record_writer.count
    for head, payload in zip(heads, payloads, strict=True):
        offsets.append(position)
        position += len(head) + len(payload)
    chunk.record_writer.write(b"".join(chain.from_iterable(zip(heads, payloads, strict=True))))
    first, last = min(logs), max(logs)
    if chunk.num_messages == 0:
        chunk.message_start_time = first
    else:
        chunk.message_start_time = min(chunk.message_start_time, first)
    chunk.message_end_time = max(chunk.message_end_time, last)
    if not chunk.message_indices.get(channel_id):
        chunk.message_indices[channel_id] = MessageIndex(channel_id=channel_id, records=[])
    chunk.message_indices[channel_id].records.extend(zip(logs, offsets, strict=True))
    chunk.num_messages += len(logs)
    if statistics.message_count == 0:
        statistics.message_start_time = first
    else:
        statistics.message_start_time = min(first, statistics.message_start_time)
    statistics.message_end_time = max(last, statistics.message_end_time)
    statistics.channel_message_counts[channel_id] += len(logs)
    statistics.message_count += len(logs)
