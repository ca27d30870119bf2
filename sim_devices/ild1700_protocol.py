"""The ILD1700's bytes as the sensor produces them (docs/instruments.md §2.4-2.8), written from the
manual's facts, independently of the driver: command packets it parses, replies, the binary
and ASCII value formats and the digits of a distance."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

START_WORD = 0x2B2B2B0D  # "+++\r"
ILD_WORD = 0x494C4431  # "ILD1"
END_WORD = 0x20200D0A  # "  \r\n", not counted in a reply's length
REPLY_FLAG = 0x8000
ERROR_FLAG = 0x4000
GET_INFO_DATA_BYTES = 440  # reply length 0x70 = 112 words, 110 of them data

# Value ranges of the 14-bit digits [1700 p.58].
DIGITS_FULL_SCALE = 16368
SMR_DIGITS = 161
EMR_DIGITS = 16207


class Command(IntEnum):
    GET_INFO = 0x2049
    GET_SETTINGS = 0x204A
    SET_AV0 = 0x2070
    SET_AV1 = 0x2071
    SET_AV2 = 0x2072
    SET_AV3 = 0x2073
    SET_AVX = 0x2075
    SET_AV_T = 0x207D
    DAT_OUT_ON = 0x2077
    DAT_OUT_OFF = 0x2076
    GET_MEASVALUE = 0x202C
    SET_LIMITS = 0x207E
    SET_UPPERLIMIT_F1 = 0x2083
    SET_LOWERLIMIT_F1 = 0x2084
    SET_ERROROUTPUT = 0x2095
    SET_OUTPUTTYP = 0x2090
    SET_SPEED = 0x2085
    SET_BAUDRATE = 0x2080
    SET_ERRORHANDLER = 0x2081
    LASER_OFF = 0x2086
    LASER_ON = 0x2087
    ASCII_OUTPUT = 0x2088
    SET_KEYLOCK = 0x2060
    SET_DEFAULT = 0x20F1
    RESET_BOOT = 0x20F0
    SET_ZERO = 0x2066


class ReplyError(IntEnum):
    """Error codes carried by an error reply (ILD22xx/1402 manuals; same protocol)."""

    UNKNOWN_COMMAND = 1
    BAD_VALUE = 2
    INVALID_PARAMETER = 3
    TIMEOUT = 4
    FAILED = 5
    AVERAGING_WARNING = 6


class ValueCode(IntEnum):
    """Error values sent in place of a measurement, 16370..16383 [1700 p.58]."""

    NO_OBJECT = 16370
    TOO_CLOSE = 16372
    TOO_FAR = 16374
    CANNOT_EVALUATE = 16376
    LASER_OFF = 16378
    TRIGGER_TOO_FAST = 16380


@dataclass(frozen=True)
class CommandPacket:
    code: int  # the 16-bit command, e.g. 0x2085
    data: tuple[int, ...]  # data words


def _words(*words: int) -> bytes:
    return struct.pack(f">{len(words)}I", *words)


def command_bytes(code: int, *data: int) -> bytes:
    """A command packet as a host sends it (for tests of the parser)."""
    return _words(START_WORD, ILD_WORD, (code << 16) | (len(data) + 2), *data)


def reply_bytes(code: int, data: bytes = b"") -> bytes:
    """A successful reply: ILD1, (cmd | 0x8000)[len], data words, end word."""
    if len(data) % 4:
        raise ValueError("reply data must be whole 32-bit words")
    length = len(data) // 4 + 2
    return _words(ILD_WORD, ((code | REPLY_FLAG) << 16) | length) + data + _words(END_WORD)


def error_reply_bytes(code: int, error: int) -> bytes:
    """An error reply: (cmd | 0xC000), len 3, the error code, end word."""
    return _words(ILD_WORD, ((code | REPLY_FLAG | ERROR_FLAG) << 16) | 3, error, END_WORD)


def binary_values(digits: np.ndarray) -> np.ndarray:
    """(n, 2) bytes: H = 1 D13..D7, then L = 0 D6..D0."""
    digits = np.asarray(digits, dtype=np.int64)
    if np.any((digits < 0) | (digits > 0x3FFF)):
        raise ValueError("ILD1700 values are 14-bit")
    return np.column_stack([0x80 | (digits >> 7), digits & 0x7F]).astype(np.uint8)


def ascii_values(digits: np.ndarray) -> np.ndarray:
    """(n, 6) bytes: five digits right-justified with spaces, then CR."""
    text = "".join(f"{int(value):5d}\r" for value in digits)
    return np.frombuffer(text.encode("ascii"), dtype=np.uint8).reshape(-1, 6)


def distance_digits(distance_from_smr_mm: np.ndarray, measuring_range_mm: float) -> np.ndarray:
    """Digits of distances measured from SMR [1700 p.58]:
    digital = (x/MR + 0.01)·16368/1.02; outside 0..16368 the sensor sends "too close" or
    "too far" instead (the reserves 0..160 and 16208..16368 are still values)."""
    exact = (np.asarray(distance_from_smr_mm) / measuring_range_mm + 0.01) * (
        DIGITS_FULL_SCALE / 1.02
    )
    digits = np.round(exact).astype(np.int64)
    too_close, too_far = digits < 0, digits > DIGITS_FULL_SCALE
    digits[too_close] = ValueCode.TOO_CLOSE
    digits[too_far] = ValueCode.TOO_FAR
    return digits


def output_divider(measuring_rate_hz: float, baud: int, ascii_output: bool) -> int:
    """Every n-th value is sent when the line is too slow for all of them. This is the
    ILD1402's formula n = int(b·11·MR/BR) + 1 (b = 2 binary, 6 ASCII); UNCERTAIN for the 1700,
    whose manual section is missing."""
    bytes_per_value = 6 if ascii_output else 2
    return int(bytes_per_value * 11 * measuring_rate_hz / baud) + 1


class CommandParser:
    """Finds command packets in the bytes a host writes. Anything that is not a packet
    (garbage, a cut packet) is skipped up to the next start word."""

    MAX_WORDS = 16

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.skipped = 0  # bytes thrown away while looking for a start word

    @property
    def pending(self) -> bool:
        return bool(self._buffer)

    def clear(self) -> None:
        self._buffer.clear()

    def feed(self, data: bytes) -> list[CommandPacket]:
        self._buffer += data
        packets: list[CommandPacket] = []
        start = _words(START_WORD, ILD_WORD)
        while True:
            at = self._buffer.find(start)
            if at < 0:
                keep = next(  # a start word may be arriving in pieces
                    (n for n in range(len(start) - 1, 0, -1) if self._buffer.endswith(start[:n])),
                    0,
                )
                self.skipped += len(self._buffer) - keep
                del self._buffer[: len(self._buffer) - keep]
                return packets
            self.skipped += at
            del self._buffer[:at]
            if len(self._buffer) < 12:
                return packets
            (header,) = struct.unpack(">I", self._buffer[8:12])
            code, length = header >> 16, header & 0xFFFF
            if code & 0xC000 or not 2 <= length <= self.MAX_WORDS:
                self.skipped += 1  # not a command header: look for the next start word
                del self._buffer[:1]
                continue
            size = 12 + 4 * (length - 2)
            if len(self._buffer) < size:
                return packets
            data = struct.unpack(f">{length - 2}I", self._buffer[12:size])
            packets.append(CommandPacket(code, tuple(data)))
            del self._buffer[:size]
