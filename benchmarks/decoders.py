"""Decoder throughput against each instrument's maximum wire rate, on one core.

Wire rates: the Arduino's 115200 baud is 11520 bytes/s (legacy-a7 lines); the new firmware's
1 000 000 baud is 100000 bytes/s (rigenc-v1 frames); the ILD1700 sends 2.5 kHz binary values,
5000 bytes/s (and at most 7500 bytes/s of ASCII records at 115200 baud). Bytes are fed in
chunks the size of what arrives in 20 ms at the wire rate, as a driver reading every 20 ms
would, so per-call overhead counts; compilation happens before timing. Run:
`python -m benchmarks.decoders`.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from drivers.encoder.legacy import LegacyLineDecoder
from drivers.encoder.rigenc import RigEncDecoder, encode_frame
from drivers.ild1700.values import (
    AsciiValueDecoder,
    BinaryValueDecoder,
    encode_ascii,
    encode_binary,
)
from sim_devices.legacy_sketch import legacy_line, millis

READ_PERIOD_S = 0.02
REPEATS = 5


def legacy_bytes(lines: int) -> bytes:
    """The sketch's lines at its steady pace, millis() counted as the Arduino core counts it."""
    rng = np.random.default_rng(0)
    board_s = 1.0 + np.arange(lines) / 370 + np.cumsum(rng.normal(0.0, 20e-6, lines))
    counts = np.cumsum(rng.integers(-9, 10, lines)) % 1024
    a3 = np.where((board_s // 0.5) % 2 == 0, 0, 1023)
    passes = []
    for t, c, a in zip(board_s, counts, a3, strict=True):
        m = millis(float(t))
        passes.append(legacy_line(m, m, m, int(c), int(a)))
    return b"".join(passes)


def rigenc_bytes(frames: int) -> bytes:
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 4096, frames)
    return b"".join(
        encode_frame(k, 1000 + 500 * k, int(c), bool(k % 50 < 25)) for k, c in enumerate(counts)
    )


def laser_values(n: int) -> np.ndarray:
    return np.random.default_rng(2).integers(161, 16208, n)


def throughput(make_decoder: Callable[[], object], data: bytes, wire_bytes_per_s: float) -> float:
    """Bytes per second decoded, median of REPEATS runs over `data`."""
    chunk = max(1, int(wire_bytes_per_s * READ_PERIOD_S))
    pieces = [data[i : i + chunk] for i in range(0, len(data), chunk)]
    make_decoder().feed(data[: 4 * chunk])  # compile / warm up
    rates = []
    for _ in range(REPEATS):
        decoder = make_decoder()
        start = time.perf_counter()
        for piece in pieces:
            decoder.feed(piece)
        rates.append(len(data) / (time.perf_counter() - start))
    return statistics.median(rates)


def report(name: str, rate: float, wire: float) -> float:
    ratio = rate / wire
    print(f"{name:<22} {rate / 1e6:8.2f} MB/s  = {ratio:8.0f} x wire ({wire:.0f} bytes/s)")
    return ratio


def main() -> None:
    print(
        f"chunks: what arrives in {READ_PERIOD_S * 1000:.0f} ms at each wire rate; "
        f"median of {REPEATS} runs"
    )
    encoder = report(
        "legacy-a7 lines", throughput(LegacyLineDecoder, legacy_bytes(200_000), 11_520), 11_520
    )
    rigenc = report(
        "rigenc-v1 frames", throughput(RigEncDecoder, rigenc_bytes(200_000), 100_000), 100_000
    )
    laser = report(
        "ILD1700 binary",
        throughput(BinaryValueDecoder, encode_binary(laser_values(1_000_000)), 5_000),
        5_000,
    )
    report(
        "ILD1700 ASCII",
        throughput(AsciiValueDecoder, encode_ascii(laser_values(200_000)), 7_500),
        7_500,
    )
    print(f"encoder_x_wire={encoder:.0f} laser_x_wire={laser:.0f} rigenc_x_wire={rigenc:.0f}")


if __name__ == "__main__":
    main()
