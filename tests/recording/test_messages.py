"""Many messages at once (`rig.recording.messages.add_messages`) make the same file, byte for
byte, as the mcap library's `add_message` one at a time: chunk boundaries inside a batch,
message indexes and statistics included."""

from __future__ import annotations

import io

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from rig.recording.messages import add_messages


def _file(bulk: bool) -> bytes:
    rng = np.random.default_rng(7)
    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=4096, compression=CompressionType.ZSTD)
    writer.start()
    schema = writer.register_schema("s", "jsonschema", b"{}")
    channels = [writer.register_channel(f"/c{n}", "json", schema) for n in range(2)]
    time_ns = 1_000_000_000
    sequence = [0, 0]
    for batch in range(40):
        channel = batch % 2
        count = int(rng.integers(1, 300))
        log = time_ns + np.cumsum(rng.integers(0, 50_000, count))
        publish = log - 1000
        payloads = [f'{{"v":{v:.6g}}}'.encode() for v in rng.normal(size=count)]
        first = sequence[channel] + (0xFFFFFFFF - 150 if batch == 7 else 0)  # wraps
        if bulk:
            add_messages(writer, channels[channel], log, publish, payloads, first)
        else:
            for offset, (at, sent, payload) in enumerate(
                zip(log.tolist(), publish.tolist(), payloads, strict=True)
            ):
                writer.add_message(
                    channels[channel], at, payload, sent, (first + offset) & 0xFFFFFFFF
                )
        sequence[channel] += count
        time_ns = int(log[-1])
        if batch % 9 == 8:
            writer.add_metadata("m", {"batch": str(batch)})  # closes the open chunk
    writer.finish()
    return stream.getvalue()


def test_batches_write_the_same_bytes_as_single_messages() -> None:
    bulk, single = _file(bulk=True), _file(bulk=False)
    assert bulk == single
    reader = make_reader(io.BytesIO(bulk))
    summary = reader.get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 10  # batches crossed chunks
    messages = list(reader.iter_messages())
    assert len(messages) == summary.statistics.message_count > 4000
