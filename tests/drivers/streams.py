"""Byte streams as the boards send them, for decoder and driver tests."""

from __future__ import annotations

import itertools

import numpy as np

from drivers.encoder.legacy import LegacyLineDecoder
from drivers.encoder.rigenc import RigEncDecoder, encode_frame
from drivers.encoder.samples import EncoderSamples
from sim_devices.legacy_sketch import legacy_line, millis

WRAP = 1 << 32
LINE_PERIOD_S = 1 / 370  # the thesis sketch's loop (thesis 3.4)
LOOP_JITTER_S = 20e-6  # interrupts stretch a pass now and then
MILLIS_LAG_MS = 2  # millis() runs up to 2 ms behind the board's time


def legacy_stream(
    start_ms: int, n: int, seed: int, straddle: bool = True
) -> tuple[bytes, list[bytes], np.ndarray, np.ndarray, np.ndarray]:
    """`n` sketch passes as the twin prints them, at the sketch's steady pace (LINE_PERIOD_S
    apart on the board clock, a little jitter, `millis()` as the Arduino core counts it), the
    first tim() reading `start_ms` or a little more: (stream, passes, tim times, counts, a3).
    With `straddle`, mins() and secs() often read the clock a millisecond or two earlier."""
    rng = np.random.default_rng(seed)
    periods = LINE_PERIOD_S + rng.normal(0.0, LOOP_JITTER_S, n)
    board_s = (start_ms + MILLIS_LAG_MS) / 1000 + np.concatenate([[0.0], np.cumsum(periods[:-1])])
    passes, times, counts, a3s = [], [], [], []
    count = int(rng.integers(0, 1024))
    for t in board_s:
        m = millis(float(t))
        d1, d2 = (int(rng.integers(0, 2)), int(rng.integers(0, 2))) if straddle else (0, 0)
        count = (count + int(rng.integers(-12, 13))) % 1024
        a3 = int(rng.choice([0, 1, 1021, 1023]))
        passes.append(legacy_line(max(m - d1 - d2, 0), max(m - d2, 0), m, count, a3))
        times.append(m)
        counts.append(count)
        a3s.append(a3)
    return b"".join(passes), passes, np.array(times), np.array(counts), np.array(a3s)


def rigenc_frames(
    n: int, first_seq: int = 0, first_t: int = 1000, period: int = 500, seed: int = 0
) -> tuple[list[bytes], list[tuple[int, int, int, int]]]:
    """`n` consecutive frames with a little timing jitter: (frames, (seq, t_us, count, sw))."""
    rng = np.random.default_rng(seed)
    sent = []
    for k in range(n):
        seq = (first_seq + k) % WRAP
        t = (first_t + k * period + int(rng.integers(0, 60))) % WRAP
        sent.append((seq, t, int(rng.integers(0, 4096)), int(rng.integers(0, 2))))
    return [encode_frame(s, t, c, bool(w)) for s, t, c, w in sent], sent


def chunks_at(data: bytes, cuts: list[int]) -> list[bytes]:
    """`data` split at the positions `cuts` (taken modulo its length + 1)."""
    bounds = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in itertools.pairwise(bounds)]


def feed_chunks(decoder: LegacyLineDecoder | RigEncDecoder, chunks: list[bytes]) -> EncoderSamples:
    """Feed the chunks one by one and join what comes out."""
    parts = [decoder.feed(chunk) for chunk in chunks]
    return EncoderSamples(
        stream_end=np.concatenate([p.stream_end for p in parts]),
        device_time_s=np.concatenate([p.device_time_s for p in parts]),
        counts=np.concatenate([p.counts for p in parts]),
        switching=np.concatenate([p.switching for p in parts]),
        sequence=np.concatenate([p.sequence for p in parts]),
        dropped=sum(p.dropped for p in parts),
    )
