"""ILD1700 command packets and replies against the byte-exact examples of
docs/instruments.md §2.7-2.8."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.ild1700.protocol import (
    COMMANDS,
    encode_command,
    encode_reply,
    parse_info,
    split_replies,
)
from drivers.ild1700.values import encode_ascii, encode_binary

# The manual's GET_INFO example text [1700 p.67], one field per line.
INFO_TEXT = (
    "ILD 1700 : Standard\r\noutput : RS422err\r\nfrequency : 2500 Hz\r\naverage-number : 1\r\n"
    "syncmode : M S off\r\nkeylock: no\r\nrange: 10\r\noption : 0\r\ndate: 06/03/09\r\n"
    "sw type: 0\r\nSoftwareversion : 5.005\r\nspeed : 1\r\naverage-type : moving\r\n"
    "hold value : yes\r\nASCII-output: no\r\nFlash enable: yes\r\nserialnumber: 1234568\r\n"
    "articlenumber : 4120088\r\nbootloaderversion: 1.52\r\n"
).encode("ascii")


def info_reply() -> bytes:
    block = INFO_TEXT.ljust(440, b"\x00")  # 110 data words; the padding is UNCERTAIN
    words = tuple(int.from_bytes(block[i : i + 4], "big") for i in range(0, 440, 4))
    return encode_reply(COMMANDS["GET_INFO"], words)


def test_commands_match_the_manual_bytes() -> None:
    assert encode_command(COMMANDS["GET_INFO"]) == bytes.fromhex("2B2B2B0D 494C4431 20490002")
    assert encode_command(COMMANDS["SET_SPEED"], (1,)) == bytes.fromhex(
        "2B2B2B0D 494C4431 20850003 00000001"
    )
    assert encode_command(COMMANDS["SET_AVX"], (0xA,)) == bytes.fromhex(
        "2B2B2B0D 494C4431 20750003 0000000A"
    )
    assert encode_command(COMMANDS["DAT_OUT_OFF"]) == bytes.fromhex("2B2B2B0D 494C4431 20760002")
    assert encode_command(COMMANDS["SET_OUTPUTTYP"], (2,)) == bytes.fromhex(
        "2B2B2B0D 494C4431 20900003 00000002"
    )


def test_dat_out_off_reply_from_the_manual_is_recognised() -> None:
    raw = bytes.fromhex("49 4C 44 31 A0 76 00 02 20 20 0D 0A")
    assert encode_reply(COMMANDS["DAT_OUT_OFF"]) == raw
    split = split_replies(raw)
    assert [(r.command, r.error, r.data) for r in split.replies] == [(0x2076, False, ())]
    assert split.stream == b"" and split.tail == b""


def test_error_reply_carries_the_code() -> None:
    raw = bytes.fromhex("494C4431 E0660003 00000005 20200D0A")  # Set_Zero refused [1700 p.90]
    (reply,) = split_replies(raw).replies
    assert reply.command == COMMANDS["SET_ZERO"] and reply.error
    assert reply.error_text == "error 5 (command failed)"


def test_reply_between_stream_values_is_cut_out_and_the_values_kept() -> None:
    values = encode_binary(np.array([2099, 161, 16207]))
    raw = values[:4] + encode_reply(COMMANDS["DAT_OUT_OFF"]) + values[4:]
    split = split_replies(raw)
    assert len(split.replies) == 1
    assert split.stream == values


def test_a_reply_split_across_reads_is_completed() -> None:
    raw = encode_binary(np.array([2099])) + encode_reply(COMMANDS["SET_SPEED"])
    first = split_replies(raw[:7])
    assert first.replies == [] and first.stream == raw[:2] and first.tail == raw[2:7]
    second = split_replies(first.tail + raw[7:])
    assert [r.command for r in second.replies] == [COMMANDS["SET_SPEED"]]


def test_ild1_without_a_reply_word_stays_in_the_stream() -> None:
    raw = b"xxILD1\x20\x49\x00\x02yy"  # an echoed command, not a reply
    split = split_replies(raw)
    assert split.replies == [] and split.stream == raw


def test_get_info_text_is_parsed() -> None:
    (reply,) = split_replies(info_reply()).replies
    fields = parse_info(reply.data_bytes())
    assert fields["range"] == "10"
    assert fields["serialnumber"] == "1234568"
    assert fields["softwareversion"] == "5.005"
    assert fields["ild 1700"] == "Standard"


def test_info_fields_separated_by_slashes_are_parsed_too() -> None:
    fields = parse_info(b"ILD 1700 : Standard / range: 20 / serialnumber: 42")
    assert fields == {"ild 1700": "Standard", "range": "20", "serialnumber": "42"}


@settings(max_examples=100, deadline=None)
@given(
    values=st.lists(st.integers(0, 16383), max_size=60),
    at=st.integers(0, 60),
    ascii_stream=st.booleans(),
    command=st.sampled_from(sorted(COMMANDS.values())),
    error=st.one_of(st.none(), st.integers(1, 6)),
)
def test_replies_are_found_in_any_value_stream(
    values: list[int], at: int, ascii_stream: bool, command: int, error: int | None
) -> None:
    width = 6 if ascii_stream else 2
    encoded = (encode_ascii if ascii_stream else encode_binary)(np.array(values, dtype=np.int64))
    cut = width * min(at, len(values))
    reply = encode_reply(command, error=error)
    split = split_replies(encoded[:cut] + reply + encoded[cut:])
    assert [(r.command, r.error) for r in split.replies] == [(command, error is not None)]
    assert split.stream + split.tail == encoded
