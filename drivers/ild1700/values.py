"""The ILD1700's measured-value streams, decoded (docs/instruments.md §2.4-2.6).

Binary (default): two bytes per value, H first, told apart by bit 7: `H = 1 D13..D7`,
`L = 0 D6..D0`, value = ((H & 0x7F) << 7) | (L & 0x7F); 2099 goes as 90 33.
ASCII (ASCII_OUTPUT 1): five characters right-justified with spaces, then CR: " 2099\\r".

Neither format has a check. The decoders resynchronise on the flag bit (binary) or the CR
(ASCII) and count what they cannot pair up. A value next to a byte that could not be paired
(binary) or next to a malformed record (ASCII) is handed out as SUSPECT, not as good: that is
where a dropped or inserted byte leaves a value made of two halves. What they cannot catch,
said plainly: a flipped data bit, a lost chunk of even length that starts on an L byte
(H of one value + L of a later one), or garbage that happens to be well formed.

Digits to millimetres: x = (digits · 1.02/16368 − 0.01) · MR, from the start of the measuring
range; 161 is its start (SMR) and 16207 its end (EMR). Values 0..160 and 16208..16368 are the
reserves outside the range, 16369..16383 error codes; they are all kept as flagged values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLAG_SMR_RESERVE = 1  # below the start of the measuring range
FLAG_EMR_RESERVE = 2  # beyond the end of the measuring range
FLAG_SUSPECT = 3  # next to a broken value: maybe made of two halves
# Codes >= 16369 are used as their own flag: the sensor's error values (docs/instruments.md §2.6).
ERROR_CODES: dict[int, str] = {
    16370: "no object detected",
    16372: "too close to sensor",
    16374: "too far from sensor",
    16376: "object cannot be evaluated",
    16378: "external laser off",
    16380: "sensor in trigger mode, trigger pulses come too fast",
}
FIRST_ERROR_VALUE = 16369  # 16369 itself is unexplained, so it is flagged too
MAX_VALUE = 16383  # 14 bits
DIGITS_PER_FULL_SCALE = 16368
MM_FACTOR = 1.02 / DIGITS_PER_FULL_SCALE  # 6.23167e-5 [1700 p.58]

_ASCII_RECORD = 5  # characters before the CR


def digits_to_mm(digits: np.ndarray, measuring_range_mm: float) -> np.ndarray:
    """Distance from the start of the measuring range [mm] (no flag handling)."""
    return (digits * MM_FACTOR - 0.01) * measuring_range_mm


def mm_to_digits(distance_mm: float, measuring_range_mm: float) -> int:
    """The inverse [1700 p.58], rounded to the nearest digit."""
    return round((distance_mm / measuring_range_mm + 0.01) / MM_FACTOR)


def flags_of(
    digits: np.ndarray, suspect: np.ndarray, smr_first_valid: int, emr_last_valid: int
) -> np.ndarray:
    """0 for a good value, else FLAG_* or the error value itself."""
    flags = np.zeros(len(digits), dtype=np.int64)
    flags[digits < smr_first_valid] = FLAG_SMR_RESERVE
    flags[(digits > emr_last_valid) & (digits < FIRST_ERROR_VALUE)] = FLAG_EMR_RESERVE
    errors = digits >= FIRST_ERROR_VALUE
    flags[errors] = digits[errors]
    flags[suspect & (flags == 0)] = FLAG_SUSPECT
    return flags


def encode_binary(values: np.ndarray) -> bytes:
    """Values as the sensor sends them in binary mode (the reference encoder)."""
    values = np.asarray(values, dtype=np.int64)
    if values.size and (values.min() < 0 or values.max() > MAX_VALUE):
        raise ValueError("ILD1700 values are 14-bit")
    pairs = np.empty((len(values), 2), dtype=np.uint8)
    pairs[:, 0] = 0x80 | (values >> 7)
    pairs[:, 1] = values & 0x7F
    return pairs.tobytes()


def encode_ascii(values: np.ndarray) -> bytes:
    """Values as the sensor sends them in ASCII mode: " 2099\\r"."""
    return b"".join(b"%5d\r" % int(v) for v in values)


@dataclass
class LaserValues:
    """Decoded values in stream order. Arrays share one length."""

    stream_end: np.ndarray  # int64, index of each value's last byte from the first byte fed
    digits: np.ndarray  # int64
    suspect: np.ndarray  # bool, next to a broken value
    sample_index: np.ndarray  # int64, place in the output sequence, broken values counted
    dropped: int  # broken values (unpaired bytes or malformed records) in these bytes

    @classmethod
    def empty(cls) -> LaserValues:
        none = np.zeros(0, dtype=np.int64)
        return cls(none, none.copy(), np.zeros(0, dtype=bool), none.copy(), 0)

    def __len__(self) -> int:
        return len(self.digits)


def _sample_indices(first: int, values_at: np.ndarray, broken_at: np.ndarray) -> np.ndarray:
    """Slots of the values at stream positions `values_at` when every value and every broken
    one (at `broken_at`, sorted) takes one slot, numbered from `first`."""
    return first + np.arange(len(values_at)) + np.searchsorted(broken_at, values_at)


class BinaryValueDecoder:
    """Incremental decoder of the binary stream. A value is decided once the two bytes after
    it are known (they tell whether its neighbour is broken), so it is handed out with a
    delay of at most three bytes."""

    def __init__(self) -> None:
        self._carry = b""
        self._carry_start = 0  # stream index of the carry's first byte
        self._context = 0  # leading carry bytes already decided, kept as context
        self._next_index = 0

    def feed(self, data: bytes) -> LaserValues:
        buffer = self._carry + data
        decide_to = len(buffer) - 3
        context = self._context
        if decide_to <= context:
            self._carry = buffer
            return LaserValues.empty()
        b = np.frombuffer(buffer, dtype=np.uint8)
        flag = b >= 0x80
        pair_at = np.zeros(len(b), dtype=bool)
        pair_at[:-1] = flag[:-1] & ~flag[1:]
        in_pair = pair_at.copy()
        in_pair[1:] |= pair_at[:-1]
        orphan = ~in_pair
        starts = np.flatnonzero(pair_at[context:decide_to]) + context
        broken = np.flatnonzero(orphan[context:decide_to]) + context
        # The stream's very first value has no byte before it.
        orphan_before = np.where(starts >= 1, orphan[np.maximum(starts - 1, 0)], False)
        suspect = orphan_before | orphan[starts + 2]
        digits = ((b[starts].astype(np.int64) & 0x7F) << 7) | (b[starts + 1] & 0x7F)
        values = LaserValues(
            stream_end=self._carry_start + starts + 1,
            digits=digits,
            suspect=suspect,
            sample_index=_sample_indices(self._next_index, starts, broken),
            dropped=len(broken),
        )
        self._next_index += len(starts) + len(broken)
        keep_from = max(decide_to - 2, 0)
        self._carry = buffer[keep_from:]
        self._carry_start += keep_from
        self._context = decide_to - keep_from
        return values


def _parse_ascii_record(record: bytes) -> int | None:
    """The value of one record (the bytes before a CR), or None if it is malformed."""
    if len(record) != _ASCII_RECORD:
        return None
    text = record.lstrip(b" ")
    if not text.isdigit() or (text.startswith(b"0") and len(text) > 1):
        return None
    value = int(text)
    return value if value <= MAX_VALUE else None


class AsciiValueDecoder:
    """Incremental decoder of the ASCII stream. A record counts when it is exactly five
    characters, spaces then digits (no leading zero), before a CR. The bytes before the first
    CR are a preamble (the stream may start mid-record) and are not counted, unless
    `starts_on_record` says the first byte starts a record (the output was off and drained).
    A record is handed out once the record after it is complete, which tells whether it sits
    next to a malformed one. (At most 1250 values/s come this way: plain Python is enough.)"""

    def __init__(self, starts_on_record: bool = False) -> None:
        self._position = 0  # stream index of the next byte fed
        self._synced = starts_on_record
        self._partial = b""  # the current record's bytes so far (capped: longer is bad anyway)
        self._held: tuple[int, int | None, int, bool] | None = None  # end, value, index, bad_before
        self._next_index = 0

    def feed(self, data: bytes) -> LaserValues:
        ends: list[int] = []
        digits: list[int] = []
        suspect: list[bool] = []
        indices: list[int] = []
        dropped = 0
        *complete, rest = data.split(b"\r")
        cr_at = self._position - 1
        for piece in complete:
            cr_at += len(piece) + 1
            record, self._partial = self._partial + piece, b""
            if not self._synced:
                self._synced = True
                continue
            value = _parse_ascii_record(record)
            dropped += value is None
            if self._held is not None:
                end, held_value, index, bad_before = self._held
                if held_value is not None:
                    ends.append(end)
                    digits.append(held_value)
                    suspect.append(bad_before or value is None)
                    indices.append(index)
                bad_before = held_value is None
            else:
                bad_before = False
            self._held = (cr_at, value, self._next_index, bad_before)
            self._next_index += 1
        self._partial = (self._partial + rest)[: _ASCII_RECORD + 1]
        self._position += len(data)
        return LaserValues(
            stream_end=np.array(ends, dtype=np.int64),
            digits=np.array(digits, dtype=np.int64),
            suspect=np.array(suspect, dtype=bool),
            sample_index=np.array(indices, dtype=np.int64),
            dropped=dropped,
        )
