"""The ILD1700's binary command protocol (docs/instruments.md §2.7-2.8): 32-bit words, each
sent most significant byte first.

Command: `+++\\r` `ILD1` `[cmd:16][len:16]` data…, where len = data words + 2.
Reply: `ILD1` `[cmd|0x8000:16][len:16]` data… `  \\r\\n` (the end word is not counted in len).
Error reply: cmd | 0xC000, len 3, one data word with the error code, then the end word.

UNCERTAIN: whether the 1700 keeps streaming values around a reply while DAT_OUT is on. The
scanner below therefore looks for `ILD1`, the expected reply word and the end word anywhere in
the input and hands back the bytes around the reply untouched; "ILD1" cannot occur in a binary
value stream (four bytes with bit 7 clear) nor in an ASCII one (letters).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

START_WORD = 0x2B2B2B0D  # "+++\r"
ILD_WORD = 0x494C4431  # "ILD1"
END_WORD = 0x20200D0A  # "  \r\n"
ILD_BYTES = struct.pack(">I", ILD_WORD)
END_BYTES = struct.pack(">I", END_WORD)
_REPLY_BIT = 0x8000
_ERROR_BIT = 0x4000
_MAX_REPLY_LENGTH = 0x200  # words; GET_INFO, the longest known reply, has 0x70

# Command words (docs/instruments.md §2.8, from the ILD1700 manual's overview and command pages).
COMMANDS: dict[str, int] = {
    "GET_INFO": 0x2049,
    "GET_SETTINGS": 0x204A,
    "GET_MEASVALUE": 0x202C,
    "SET_AV0": 0x2070,
    "SET_AV1": 0x2071,
    "SET_AV2": 0x2072,
    "SET_AV3": 0x2073,
    "SET_AVX": 0x2075,
    "SET_AV_T": 0x207D,
    "DAT_OUT_OFF": 0x2076,
    "DAT_OUT_ON": 0x2077,
    "SET_LIMITS": 0x207E,
    "SET_BAUDRATE": 0x2080,
    "SET_ERRORHANDLER": 0x2081,
    "SET_UPPERLIMIT_F1": 0x2083,
    "SET_LOWERLIMIT_F1": 0x2084,
    "SET_SPEED": 0x2085,
    "LASER_OFF": 0x2086,
    "LASER_ON": 0x2087,
    "ASCII_OUTPUT": 0x2088,
    "SET_OUTPUTTYP": 0x2090,
    "SET_ERROROUTPUT": 0x2095,
    "SET_KEYLOCK": 0x2060,
    "SET_ZERO": 0x2066,
    "RESET_BOOT": 0x20F0,
    "SET_DEFAULT": 0x20F1,
}

# Error codes carried by an error reply: from the same-protocol ILD22xx and ILD1402 manuals
# (the ILD1700's own page, §8.4.2, was not available: UNCERTAIN for the 1700).
REPLY_ERRORS: dict[int, str] = {
    1: "command unknown",
    2: "incorrect parameter value",
    3: "invalid parameter",
    4: "time out",
    5: "command failed",
    6: "warning for averaging type and number",
}

# Data words of the commands that take one (docs/instruments.md §2.8).
SPEED_CODES: dict[float, int] = {2500.0: 0, 1250.0: 1, 625.0: 2, 312.5: 3}  # SET_SPEED
BAUD_CODES: dict[int, int] = {115200: 0, 57600: 1, 19200: 2, 9600: 3}  # SET_BAUDRATE
OUTPUT_TYPE_RS422 = 2  # SET_OUTPUTTYP: 0 current 4-20 mA (factory default), 1 voltage, 2 RS422


def encode_command(command: int, data: tuple[int, ...] = ()) -> bytes:
    """The bytes of one command packet."""
    if command & 0xC000:
        raise ValueError(f"command word 0x{command:04X} has a reply/error bit set")
    return struct.pack(
        f">III{len(data)}I", START_WORD, ILD_WORD, (command << 16) | (len(data) + 2), *data
    )


def encode_reply(command: int, data: tuple[int, ...] = (), error: int | None = None) -> bytes:
    """The bytes a sensor answers with (the reference encoder, for tests and twins)."""
    if error is not None:
        word = ((command | _REPLY_BIT | _ERROR_BIT) << 16) | 3
        return struct.pack(">IIII", ILD_WORD, word, error, END_WORD)
    word = ((command | _REPLY_BIT) << 16) | (len(data) + 2)
    return struct.pack(f">II{len(data)}II", ILD_WORD, word, *data, END_WORD)


@dataclass(frozen=True)
class Reply:
    command: int
    data: tuple[int, ...]  # data words; for an error reply, the error code
    error: bool
    raw: bytes

    @property
    def error_text(self) -> str:
        code = self.data[0] if self.data else -1
        return f"error {code} ({REPLY_ERRORS.get(code, 'unknown code')})"

    def data_bytes(self) -> bytes:
        return struct.pack(f">{len(self.data)}I", *self.data)


@dataclass(frozen=True)
class Split:
    """A buffer taken apart into replies and everything else."""

    replies: list[Reply]
    stream: bytes  # the bytes around the replies (values or noise), in order
    tail: bytes  # a possible start of a reply: keep it and add the next input to it


def split_replies(buffer: bytes) -> Split:
    """Cut every complete, well-formed reply out of `buffer`. A reply is `ILD1`, a word with
    the reply bit, its data words and the end word; anything else that starts with `ILD1` is
    left in the stream."""
    replies: list[Reply] = []
    stream = bytearray()
    position = 0
    while True:
        at = buffer.find(ILD_BYTES, position)
        if at < 0:
            # Keep a tail that could be the start of "ILD1".
            keep = next((k for k in (3, 2, 1) if buffer.endswith(ILD_BYTES[:k])), 0)
            keep = min(keep, len(buffer) - position)
            stream += buffer[position : len(buffer) - keep]
            return Split(replies, bytes(stream), buffer[len(buffer) - keep :])
        stream += buffer[position:at]
        if len(buffer) < at + 8:
            return Split(replies, bytes(stream), buffer[at:])
        (word,) = struct.unpack_from(">I", buffer, at + 4)
        code, length = word >> 16, word & 0xFFFF
        end = at + 8 + 4 * (length - 2) + 4
        if not code & _REPLY_BIT or not 2 <= length <= _MAX_REPLY_LENGTH:
            stream += buffer[at : at + 1]
            position = at + 1
            continue
        if len(buffer) < end:
            return Split(replies, bytes(stream), buffer[at:])
        if buffer[end - 4 : end] != END_BYTES:
            stream += buffer[at : at + 1]
            position = at + 1
            continue
        replies.append(
            Reply(
                command=code & ~(_REPLY_BIT | _ERROR_BIT),
                data=struct.unpack_from(f">{length - 2}I", buffer, at + 8),
                error=bool(code & _ERROR_BIT),
                raw=buffer[at:end],
            )
        )
        position = end


def parse_info(data: bytes) -> dict[str, str]:
    """GET_INFO's ASCII block as `name: value` fields. UNCERTAIN: the separators, spacing and
    padding inside the 440 bytes; this accepts lines (CR/LF) or `/`-separated fields, each
    `name : value`, and ignores padding (NUL or spaces)."""
    text = data.replace(b"\x00", b" ").decode("ascii", errors="replace")
    fields: dict[str, str] = {}
    for piece in text.replace("\r", "\n").replace(" / ", "\n").split("\n"):
        name, colon, value = piece.partition(":")
        if colon and name.strip():
            fields[name.strip().lower()] = value.strip()
    return fields
