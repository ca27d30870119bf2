"""The thesis's capture formats, written from their specifications (not with the project's
encoders): the table A.7 sketch's text lines, the ILD1700's binary value stream and the
Wavetek point file.

Sketch (ATmega328, `int` 16 bits, initialHours h): each loop pass prints

    mins() " " secs() " " tim() " " dataOut " " val "\\r\\n" then a stray " "

with s = int16(3600 h + millis()/1000), secs = s % 60, mins = (s / 60) % 60 (C division and
remainder, negative for negative s), tim = |int16(millis()) % 1000|, each helper calling
millis() again. An Uno's millis() counts Timer0 overflows of 1.024 ms and adds the missing
3/125 ms in whole steps, so it skips one value about every 42 ms; other boards count every ms.

ILD1700 binary: each value v (14 bits) as the H-byte 0x80 | v >> 7 then the L-byte v & 0x7F;
v = (x/MR + 0.01)·16368/1.02 for x [mm] from the start of the measuring range MR; 16370 means
"no object"."""

from __future__ import annotations

import numpy as np

UNO, EVERY_MS = "uno", "every-ms"
NO_OBJECT = 16370
SMR_DIGIT, EMR_DIGIT = 161, 16207


def _int16(value: np.ndarray) -> np.ndarray:
    value = np.asarray(value, dtype=np.int64) & 0xFFFF
    return np.where(value >= 32768, value - 65536, value)


def _c_rem(a: np.ndarray, b: int) -> np.ndarray:
    return np.sign(a) * (np.abs(a) % b)


def _c_div(a: np.ndarray, b: int) -> np.ndarray:
    return np.sign(a) * (np.abs(a) // b)


def millis(board_seconds: np.ndarray, board: str) -> np.ndarray:
    """The board's millis() at these uptimes [s]."""
    if board == UNO:
        overflows = np.floor(np.asarray(board_seconds) / 1.024e-3).astype(np.int64)
        return overflows + (3 * overflows) // 125
    return np.floor(np.asarray(board_seconds) * 1e3).astype(np.int64)


def sketch_text(millis_mins: np.ndarray, millis_secs: np.ndarray, millis_tim: np.ndarray,
                counts: np.ndarray, a3: np.ndarray, initial_hours: int) -> bytes:
    """The bytes the passes print, given the millis() each helper read."""
    start = 3600 * initial_hours
    s_mins = _int16(start + np.asarray(millis_mins) // 1000)
    s_secs = _int16(start + np.asarray(millis_secs) // 1000)
    mins = _c_rem(_c_div(s_mins, 60), 60)
    secs = _c_rem(s_secs, 60)
    tim = np.abs(_c_rem(_int16(millis_tim), 1000))
    return "".join(
        f"{a} {b} {c} {d} {e}\r\n "
        for a, b, c, d, e in zip(mins.tolist(), secs.tolist(), tim.tolist(),
                                 np.asarray(counts).tolist(), np.asarray(a3).tolist(),
                                 strict=True)
    ).encode("ascii")


def laser_digits(distance_mm: np.ndarray, measuring_range_mm: float) -> np.ndarray:
    """Digital values of readings [mm from SMR]; out of range as the reserve's ends."""
    digits = np.round((np.asarray(distance_mm) / measuring_range_mm + 0.01) * 16368 / 1.02)
    return np.clip(digits, 0, 16368).astype(np.int64)


def laser_bytes(digits: np.ndarray) -> bytes:
    pairs = np.empty((len(digits), 2), dtype=np.uint8)
    pairs[:, 0] = 0x80 | (np.asarray(digits) >> 7)
    pairs[:, 1] = np.asarray(digits) & 0x7F
    return pairs.tobytes()


def point_file_text(levels: np.ndarray, on_level: float = 1000.0) -> str:
    """MATLAB's `fprintf(fid, 'L%5.0f,', z)` over the points (no newline)."""
    on, off = f"L{on_level:5.0f},", f"L{0.0:5.0f},"
    return "".join(on if level else off for level in np.asarray(levels).tolist())
