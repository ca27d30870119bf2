"""The twins' bytes against the byte-exact examples of docs/instruments.md and
drivers/firmware/README.md."""

from __future__ import annotations

import binascii
import struct

import numpy as np
import pytest

from sim_devices.ild1700_protocol import (
    Command,
    CommandParser,
    ValueCode,
    ascii_values,
    binary_values,
    command_bytes,
    distance_digits,
    error_reply_bytes,
    output_divider,
    reply_bytes,
)
from sim_devices.rigenc_frames import crc16_ccitt_false, rigenc_frames


def _hex(text: str) -> bytes:
    return bytes.fromhex(text)


# ------------------------------------------------------- ILD1700 (docs/instruments.md §2)
def test_binary_value_example() -> None:
    # [1700 p.61]: 2099 = 0x0833 -> H 0x90, L 0x33
    assert binary_values(np.array([2099])).tobytes() == _hex("90 33")


def test_binary_values_decode_back() -> None:
    digits = np.array([0, 1, 127, 128, 8184, 16383])
    pairs = binary_values(digits)
    assert np.all(pairs[:, 0] & 0x80) and not np.any(pairs[:, 1] & 0x80)
    decoded = ((pairs[:, 0].astype(int) & 0x7F) << 7) | (pairs[:, 1] & 0x7F)
    assert np.array_equal(decoded, digits)


def test_ascii_value_example() -> None:
    # [1700 p.61]: 2099 -> 20 32 30 39 39 0D
    assert ascii_values(np.array([2099])).tobytes() == _hex("20 32 30 39 39 0D")


def test_command_examples() -> None:
    assert command_bytes(Command.GET_INFO) == _hex("2B 2B 2B 0D 49 4C 44 31 20 49 00 02")
    assert command_bytes(Command.SET_SPEED, 1) == _hex(
        "2B 2B 2B 0D 49 4C 44 31 20 85 00 03 00 00 00 01"
    )
    assert command_bytes(Command.SET_AVX, 0xA) == _hex("2B2B2B0D 494C4431 20750003 0000000A")


def test_reply_examples() -> None:
    assert reply_bytes(Command.DAT_OUT_OFF) == _hex("49 4C 44 31 A0 76 00 02 20 20 0D 0A")
    assert reply_bytes(Command.SET_AVX) == _hex("494C4431 A0750002 20200D0A")
    # [1700 p.90] Set_Zero failing with code 5
    assert error_reply_bytes(Command.SET_ZERO, 5) == _hex("494C4431 E0660003 00000005 20200D0A")


def test_digits_of_the_manual_examples() -> None:
    # [1700 p.58], MR = 10 mm: 8184 -> 5 mm, 10261 -> 6.294 mm, 161 -> 0 mm (SMR), converted
    # with x = (digital · 1.02/16368 − 0.01) · MR. The sensor's side of it: the distance each
    # example stands for gives back that example's digits.
    examples = {8184: 5.0, 10261: 6.294, 161: 0.0}
    for digital, quoted_mm in examples.items():
        exact_mm = (digital * 1.02 / 16368 - 0.01) * 10.0
        assert round(exact_mm, 3) == quoted_mm
        assert distance_digits(np.array([exact_mm]), 10.0)[0] == digital


def test_out_of_range_gives_error_codes_not_values() -> None:
    # Reserves (0..160 below SMR, 16208..16368 beyond EMR) are values; beyond them, codes.
    digits = distance_digits(np.array([-0.05, -0.2, 10.1, 10.3]), 10.0)
    assert digits[0] == round((-0.005 + 0.01) * 16368 / 1.02)
    assert digits[1] == ValueCode.TOO_CLOSE
    assert 16207 < digits[2] <= 16368
    assert digits[3] == ValueCode.TOO_FAR


def test_output_divider_examples() -> None:
    # docs/instruments.md §2.3 worked examples: binary 115200 @ 2.5 kHz sends every value,
    # ASCII every 2nd.
    assert output_divider(2500.0, 115200, ascii_output=False) == 1
    assert output_divider(2500.0, 115200, ascii_output=True) == 2
    assert output_divider(2500.0, 9600, ascii_output=False) == int(2 * 11 * 2500 / 9600) + 1


def test_parser_finds_packets_in_garbage_and_pieces() -> None:
    parser = CommandParser()
    stream = (
        b"\x00\x90\x33"
        + command_bytes(Command.SET_SPEED, 2)
        + b"++"
        + command_bytes(Command.GET_INFO)
    )
    packets = []
    for start in range(0, len(stream), 5):  # arrives five bytes at a time
        packets += parser.feed(stream[start : start + 5])
    assert [(p.code, p.data) for p in packets] == [
        (Command.SET_SPEED, (2,)),
        (Command.GET_INFO, ()),
    ]
    assert parser.skipped == 5
    assert not parser.pending


def test_parser_skips_a_header_that_is_not_a_command() -> None:
    parser = CommandParser()
    bad = struct.pack(">III", 0x2B2B2B0D, 0x494C4431, 0xA0760002)  # a reply's header
    assert parser.feed(bad + command_bytes(Command.LASER_ON))[0].code == Command.LASER_ON


# ---------------------------------------------------------------- rigenc-v1 (firmware README)
def test_crc_is_ccitt_false() -> None:
    check = np.frombuffer(b"123456789", dtype=np.uint8).reshape(1, -1)
    assert int(crc16_ccitt_false(check)[0]) == 0x29B1  # the catalogued check value


def test_rigenc_example_frame() -> None:
    # seq 1, t_us 500, count 2048, switching on
    frame = rigenc_frames(np.array([1]), np.array([500]), np.array([2048]), np.array([True]))
    body = _hex("A5 5A 01 00 00 00 F4 01 00 00 00 88")
    crc = binascii.crc_hqx(body, 0xFFFF)
    assert frame.tobytes() == body + struct.pack("<H", crc)


def test_rigenc_fields_wrap_modulo_2_32() -> None:
    frame = rigenc_frames(
        np.array([2**32 + 7]), np.array([2**32 + 3]), np.array([4095]), np.array([False])
    ).tobytes()
    assert struct.unpack("<IIH", frame[2:12]) == (7, 3, 4095)


def test_rigenc_refuses_counts_beyond_12_bits() -> None:
    with pytest.raises(ValueError):
        rigenc_frames(np.array([0]), np.array([0]), np.array([4096]), np.array([False]))
