"""ILD1700 value streams: the manual's examples, the mm conversion, flags, and corruption."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.ild1700.values import (
    FLAG_EMR_RESERVE,
    FLAG_SMR_RESERVE,
    FLAG_SUSPECT,
    AsciiValueDecoder,
    BinaryValueDecoder,
    LaserValues,
    digits_to_mm,
    encode_ascii,
    encode_binary,
    flags_of,
    mm_to_digits,
)
from tests.drivers.streams import chunks_at


def test_manual_examples() -> None:
    assert encode_binary(np.array([2099])) == b"\x90\x33"  # [1700 p.61]
    assert encode_ascii(np.array([2099])) == b" 2099\r"
    values = BinaryValueDecoder().feed(b"\x90\x33" + b"\x80\x00" * 6)
    assert values.digits[0] == 2099
    values = AsciiValueDecoder().feed(b"\r 2099\r    0\r")
    assert values.digits.tolist() == [2099]
    # Started on a record boundary (output off and drained), the first record counts too.
    values = AsciiValueDecoder(starts_on_record=True).feed(b" 2099\r    0\r   17\r")
    assert values.digits.tolist() == [2099, 0]


@pytest.mark.parametrize(
    ("digits", "mm"),
    [(8184, 5.0), (10261, 6.294), (161, 0.0), (16207, 10.0)],  # MR = 10 [1700 p.58]
)
def test_digits_to_mm_worked_values(digits: int, mm: float) -> None:
    assert digits_to_mm(np.array([digits]), 10.0)[0] == pytest.approx(mm, abs=5e-4)
    assert mm_to_digits(mm, 10.0) == pytest.approx(digits, abs=1)


def test_reserves_and_error_codes_are_flagged_never_numbers() -> None:
    digits = np.array([160, 161, 8184, 16207, 16208, 16368, 16369, 16370, 16378, 16383])
    flags = flags_of(digits, np.zeros(len(digits), bool), 161, 16207)
    assert flags.tolist() == [
        FLAG_SMR_RESERVE, 0, 0, 0, FLAG_EMR_RESERVE, FLAG_EMR_RESERVE,
        16369, 16370, 16378, 16383,
    ]  # fmt: skip
    suspect = np.zeros(len(digits), bool)
    suspect[2] = suspect[7] = True
    flags = flags_of(digits, suspect, 161, 16207)
    assert flags[2] == FLAG_SUSPECT and flags[7] == 16370  # an error code stays what it is


def collect(parts: list[LaserValues]) -> LaserValues:
    return LaserValues.joined(parts)


def feed_each(decoder: BinaryValueDecoder | AsciiValueDecoder, chunks: list[bytes]) -> list:
    return [decoder.feed(chunk) for chunk in chunks]


values_strategy = st.lists(st.integers(0, 16383), min_size=1, max_size=200)


@settings(max_examples=100, deadline=None)
@given(values=values_strategy, cuts=st.lists(st.integers(0, 10**5), max_size=10))
def test_binary_stream_round_trip_in_any_chunks(values: list[int], cuts: list[int]) -> None:
    pad = b"\x80\x00" * 6  # the last value is held until six more are known
    data = encode_binary(np.array(values)) + pad
    got = collect(feed_each(BinaryValueDecoder(), chunks_at(data, cuts)))
    n = len(values)
    assert got.digits.tolist() == values[:n]
    assert not got.suspect.any() and not got.resync.any() and not got.junk_bytes.any()
    assert got.sample_index.tolist() == list(range(n))
    assert got.stream_end.tolist() == list(range(1, 2 * n, 2))


@settings(max_examples=100, deadline=None)
@given(values=values_strategy, cuts=st.lists(st.integers(0, 10**5), max_size=10))
def test_ascii_stream_round_trip_in_any_chunks(values: list[int], cuts: list[int]) -> None:
    data = b"17\r" + encode_ascii(np.array([*values, 0]))  # a partial record first
    got = collect(feed_each(AsciiValueDecoder(), chunks_at(data, cuts)))
    assert got.digits.tolist() == values
    assert not got.suspect.any() and not got.resync.any() and not got.junk_bytes.any()
    assert got.stream_end.tolist() == [3 + 6 * k + 5 for k in range(len(values))]


# Single-byte events the binary format can detect: a byte lost, a byte inserted, bit 7 flipped.
binary_event = st.tuples(
    st.sampled_from(["delete", "insert", "flag"]), st.integers(0, 255), st.integers(0, 10**6)
)


@settings(max_examples=300, deadline=None)
@given(
    values=st.lists(st.integers(0, 16383), min_size=20, max_size=150),
    events=st.lists(binary_event, max_size=5),
    cuts=st.lists(st.integers(0, 10**5), max_size=6),
)
def test_binary_single_byte_faults_never_yield_a_wrong_good_value(
    values: list[int], events: list, cuts: list[int]
) -> None:
    data = bytearray(encode_binary(np.array(values)))
    # Events at least three values apart, applied from the back so positions stay valid.
    slots = sorted({(where % len(values)) // 4 * 4 for _, _, where in events}, reverse=True)
    applied = 0
    for slot, (kind, byte, where) in zip(slots, events, strict=False):
        at = 2 * slot + where % 2
        if kind == "delete":
            del data[at]
        elif kind == "insert":
            data[at:at] = bytes([byte])
        else:
            data[at] ^= 0x80
        applied += 1
    data += b"\x80\x00" * 7
    got = collect(feed_each(BinaryValueDecoder(), chunks_at(bytes(data), cuts)))
    good = got.digits[~got.suspect].tolist()
    # Every value handed out as good is the one sent, in order.
    it = iter([*values, *[0] * 7])
    assert all(any(v == sent for sent in it) for v in good)
    # Each fault leaves junk, and the value after it is marked: its place is not in the bytes.
    assert got.resync.sum() >= (applied > 0)
    assert (got.resync == (got.junk_bytes > 0)).all()
    # Values away from the faults all come through.
    near = {s + d for s in slots[:applied] for d in range(-2, 3)}
    assert len(good) >= len(values) - len(near)


def smooth_values(rng: np.random.Generator, n: int) -> np.ndarray:
    """A target moving as the support does: small steps, far from the range's ends."""
    return 8000 + np.cumsum(rng.integers(-30, 31, n))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), cuts=st.lists(st.integers(0, 10**5), max_size=6))
def test_noise_bursts_take_no_place_and_each_is_marked(seed: int, cuts: list[int]) -> None:
    """Bursts of 1-32 random bytes inserted anywhere (inside a value too), 15-25 values
    apart: no good value that was not sent, and the value after each burst, only those,
    marked `resync`."""
    rng = np.random.default_rng(seed)
    values = np.concatenate([smooth_values(rng, 600), np.full(7, 8000)])  # the last 7 vouch
    data = bytearray(encode_binary(values))
    origin = list(range(len(data)))  # each byte's place in the clean stream, -1 for noise
    count = int(rng.integers(1, 10))
    places = 40 * np.arange(1, count + 1) + rng.integers(-10, 11, count)
    for at in places[::-1].tolist():
        noise = rng.integers(0, 256, int(rng.integers(1, 33)), dtype=np.uint8).tobytes()
        data[at:at] = noise
        origin[at:at] = [-1] * len(noise)
    got = collect(feed_each(BinaryValueDecoder(max_step_digits=400), chunks_at(bytes(data), cuts)))
    # Every good value is two bytes the sensor sent for one value, and that value.
    good = ~got.suspect
    low = np.array(origin)[got.stream_end[good]]
    high = np.array(origin)[got.stream_end[good] - 1]
    assert (high >= 0).all() and (low == high + 1).all() and (high % 2 == 0).all()
    np.testing.assert_array_equal(got.digits[good], values[high // 2])
    assert (got.resync == (got.junk_bytes > 0)).all()
    # Any insertion leaves at least one byte that pairs with nothing (or a pair out of step).
    assert got.resync.sum() == count


def test_an_isolated_jump_is_taken_out_and_its_place_left_open() -> None:
    """A well-formed value the target cannot reach at this rate, between two that agree,
    is no measurement: it is not handed out, two values either side are suspect, and the value after
    it is marked."""
    values = smooth_values(np.random.default_rng(4), 40)
    data = bytearray(encode_binary(values))
    data[40:40] = encode_binary(np.array([values[19] + 5000]))  # after value 19, well formed
    data += encode_binary(values[-1:].repeat(7))
    decoder = BinaryValueDecoder(max_step_digits=400)
    got = decoder.feed(bytes(data))
    assert decoder.implausible == 1
    assert got.digits[:40].tolist() == values.tolist()
    assert np.flatnonzero(got.suspect[:40]).tolist() == [18, 19, 20, 21]
    assert np.flatnonzero(got.resync).tolist() == [20] and got.junk_bytes.sum() == 2


# The ASCII format can detect a byte lost or inserted, a byte turned into a non-digit, and
# noise bursts that contain something other than digits and spaces: one fault per record.
# (A loss and an insertion in the same record are a substitution, which it cannot detect.)
ascii_event = st.one_of(
    st.tuples(st.just("delete"), st.integers(0, 10**6), st.just(b"")),
    st.tuples(st.just("insert"), st.integers(0, 10**6), st.binary(min_size=1, max_size=1)),
    st.tuples(
        st.just("noise"),
        st.integers(0, 10**6),
        st.tuples(
            st.binary(max_size=10), st.sampled_from(b"\x00\xff#xA\n"), st.binary(max_size=10)
        ).map(lambda p: p[0] + bytes([p[1]]) + p[2]),
    ),
)


@settings(max_examples=300, deadline=None)
@given(
    values=st.lists(st.integers(0, 16383), min_size=10, max_size=100),
    events=st.lists(ascii_event, max_size=5),
    cuts=st.lists(st.integers(0, 10**5), max_size=6),
)
def test_ascii_faults_never_yield_a_wrong_good_value(
    values: list[int], events: list, cuts: list[int]
) -> None:
    records = [bytearray(b"%5d\r" % v) for v in values]
    faulted: set[int] = set()
    for kind, where, payload in events:
        k = where % len(records)
        if k in faulted:
            continue
        faulted.add(k)
        at = (where // len(records)) % (len(records[k]) + (kind != "delete"))
        if kind == "delete" and records[k]:
            del records[k][min(at, len(records[k]) - 1)]
        elif kind != "delete":
            records[k][at:at] = payload
    touched = {k for k, v in enumerate(values) if records[k] != b"%5d\r" % v}
    data = b"\r" + b"".join(bytes(r) for r in records) + b"    1\r    2\r    3\r"
    got = collect(feed_each(AsciiValueDecoder(), chunks_at(data, cuts)))
    good = got.digits[~got.suspect].tolist()
    it = iter([*values, 1, 2])
    assert all(any(v == sent for sent in it) for v in good)
    if touched:
        assert got.resync.any()
    # A lost CR merges a record with the next; both neighbours of the bad one are suspect.
    near = {k + d for k in touched for d in (-1, 0, 1, 2)}
    assert len(good) >= len(values) - len(near)
