"""The ILD1700's measured-value streams, decoded (docs/instruments.md §2.4-2.6).

Binary (default): two bytes per value, H first, told apart by bit 7: `H = 1 D13..D7`,
`L = 0 D6..D0`, value = ((H & 0x7F) << 7) | (L & 0x7F); 2099 goes as 90 33.
ASCII (ASCII_OUTPUT 1): five characters right-justified with spaces, then CR: " 2099\\r".

Neither format has a check. The decoders resynchronise on the flag bit (binary) or the CR
(ASCII); bytes that are no value (orphans, malformed records, and in binary well-formed pairs
that are no part of a steady run: an isolated jump the sensor cannot make at its rate) are
junk and take no place in the value sequence. Noise inserts bytes as well as replacing them,
so how many of the sensor's values a stretch of junk replaced is not in the bytes: the value
after it is marked `resync`, and the receive times settle it (rig.sync.SlotResync). A value
next to junk is handed out as SUSPECT, not as good: that is where a dropped or inserted byte
leaves a value made of two halves. What they cannot catch, said plainly: a flipped low data
bit (a value still in step), a lost chunk of even length that starts on an L byte (H of one
value + L of a later one) and keeps the run steady, or noise that happens to continue a run.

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
GUARD = 2  # values between a good binary value and junk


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
    suspect: np.ndarray  # bool, next to bytes that were no value: maybe made of two halves
    sample_index: np.ndarray  # int64, count of values handed out before (junk takes no place)
    resync: np.ndarray  # bool, follows bytes that were no value: how many were lost is unknown
    junk_bytes: np.ndarray  # int64, bytes between the previous value handed out and this one

    @classmethod
    def empty(cls) -> LaserValues:
        none = np.zeros(0, dtype=np.int64)
        no = np.zeros(0, dtype=bool)
        return cls(none, none.copy(), no, none.copy(), no.copy(), none.copy())

    @classmethod
    def joined(cls, parts: list[LaserValues]) -> LaserValues:
        """Consecutive pieces as one."""
        if not parts:
            return cls.empty()
        arrays = {
            name: np.concatenate([getattr(p, name) for p in parts])
            for name in ("stream_end", "digits", "suspect", "sample_index", "resync", "junk_bytes")
        }
        return cls(**arrays)

    def __len__(self) -> int:
        return len(self.digits)


class _Sequence:
    """What the two decoders share: numbering the values handed out and measuring the bytes
    between them (a value's own bytes are `record` long)."""

    def __init__(self, record: int) -> None:
        self._record = record
        self._next_index = 0
        self._last_end = -1  # stream index of the last value's last byte handed out

    def values(self, ends: np.ndarray, digits: np.ndarray, suspect: np.ndarray) -> LaserValues:
        previous = np.concatenate([[self._last_end], ends[:-1]])
        junk = ends - previous - self._record
        if len(ends):
            self._last_end = int(ends[-1])
        index = self._next_index + np.arange(len(ends), dtype=np.int64)
        self._next_index += len(ends)
        return LaserValues(ends, digits, suspect, index, junk > 0, junk)

    def skip_to(self, end: int) -> None:
        """Bytes up to stream index `end` are a preamble, not junk between values."""
        self._last_end = end


class BinaryValueDecoder:
    """Incremental decoder of the binary stream.

    A value is a well-formed pair (H then L). Pairs that follow each other directly, each
    within `max_step_digits` of the one before (error codes excepted: the sensor may report
    one at any time), form a run; a run of at least `min_run` values is the sensor's, and
    anything else (orphan bytes, short runs, an isolated jump: a value the sensor cannot
    reach from its neighbours at its rate) is junk that takes no place in the sequence. The
    value after junk is marked `resync`: how many of the sensor's values the junk replaced
    only the receive times can tell (rig.sync). The outer values of a run next to junk are
    SUSPECT (a pair whose H is the sensor's and whose L is noise looks well formed and close).
    A value is decided once `LOOKAHEAD` more bytes are known, so it is handed out that late."""

    def __init__(self, max_step_digits: int = 0, min_run: int = 3) -> None:
        if max_step_digits < 0 or min_run < 1:
            raise ValueError("max_step_digits must be >= 0 (0: no check) and min_run >= 1")
        self.max_step_digits = max_step_digits
        self.min_run = min_run
        self._look = 2 * (min_run + GUARD + 1)  # bytes after a value that decide it
        self._carry = b""
        self._carry_start = 0  # stream index of the carry's first byte
        self._decided = 0  # stream index up to which pair starts were decided
        self._sequence = _Sequence(2)
        self.implausible = 0  # isolated jumps taken out so far

    def feed(self, data: bytes) -> LaserValues:
        buffer = self._carry + data
        decide_to = self._carry_start + len(buffer) - self._look
        if decide_to <= self._decided:
            self._carry = buffer
            return LaserValues.empty()
        b = np.frombuffer(buffer, dtype=np.uint8)
        flag = b >= 0x80
        starts = np.flatnonzero(flag[:-1] & ~flag[1:])  # pairs never overlap
        digits = ((b[starts].astype(np.int64) & 0x7F) << 7) | (b[starts + 1] & 0x7F)
        follows = np.diff(starts) == 2  # the next pair starts right after this one
        steady = follows.copy()
        if self.max_step_digits:
            error = digits >= FIRST_ERROR_VALUE
            jump = np.abs(np.diff(digits)) > self.max_step_digits
            steady &= ~jump | error[:-1] | error[1:]
        run = np.concatenate([[0], np.cumsum(~steady)])  # run number of each pair
        run_length = np.bincount(run)[run]
        trusted = run_length >= self.min_run
        # Isolated jumps: a lone value between two pairs that follow it, which agree.
        lone = ~trusted & (run_length == 1)
        isolated = np.zeros(len(starts), dtype=bool)
        isolated[1:-1] = lone[1:-1] & follows[:-1] & follows[1:]
        # A link joins two trusted values back to back; a value is good with GUARD links on
        # either side (noise next to an H byte can pass as its L, and a noise pair after it
        # can stay in step): nearer to junk it is SUSPECT.
        link = follows & trusted[:-1] & trusted[1:]
        position = self._carry_start + starts
        # The stream's first value has no bytes before it: nothing there to be junk.
        at_start = self._carry_start == 0 and len(starts) > 0 and starts[0] == 0
        padded = np.concatenate([np.full(GUARD, at_start), link, np.zeros(GUARD, dtype=bool)])
        links = np.concatenate([[0], np.cumsum(padded)])
        clean = links[2 * GUARD :] - links[: -2 * GUARD] == 2 * GUARD
        decide = (position >= self._decided) & (position < decide_to)
        keep = decide & trusted
        self.implausible += int(np.count_nonzero(decide & isolated))
        values = self._sequence.values(position[keep] + 1, digits[keep], ~clean[keep])
        self._decided = decide_to
        # Keep context for the next bytes, cut at a pair's start (a lone L would look junk).
        keep_from = max(decide_to - self._look - self._carry_start, 0)
        if 0 < keep_from < len(buffer) and flag[keep_from - 1] and not flag[keep_from]:
            keep_from -= 1
        self._carry = buffer[keep_from:]
        self._carry_start += keep_from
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
    A malformed record takes no place in the sequence (it may be noise with a CR in it); the
    next good one is marked `resync`. A record is handed out once the record after it is
    complete, which tells whether it sits next to a malformed one. (At most 1250 values/s
    come this way: plain Python is enough.)"""

    def __init__(self, starts_on_record: bool = False) -> None:
        self._position = 0  # stream index of the next byte fed
        self._synced = starts_on_record
        self._partial = b""  # the current record's bytes so far (capped: longer is bad anyway)
        self._held: tuple[int, int | None, bool] | None = None  # end, value, bad_before
        self._sequence = _Sequence(_ASCII_RECORD + 1)

    def feed(self, data: bytes) -> LaserValues:
        ends: list[int] = []
        digits: list[int] = []
        suspect: list[bool] = []
        *complete, rest = data.split(b"\r")
        cr_at = self._position - 1
        for piece in complete:
            cr_at += len(piece) + 1
            record, self._partial = self._partial + piece, b""
            if not self._synced:
                self._synced = True
                self._sequence.skip_to(cr_at)
                continue
            value = _parse_ascii_record(record)
            if self._held is not None:
                end, held_value, bad_before = self._held
                if held_value is not None:
                    ends.append(end)
                    digits.append(held_value)
                    suspect.append(bad_before or value is None)
                bad_before = held_value is None
            else:
                bad_before = False
            self._held = (cr_at, value, bad_before)
        self._partial = (self._partial + rest)[: _ASCII_RECORD + 1]
        self._position += len(data)
        return self._sequence.values(
            np.array(ends, dtype=np.int64),
            np.array(digits, dtype=np.int64),
            np.array(suspect, dtype=bool),
        )
