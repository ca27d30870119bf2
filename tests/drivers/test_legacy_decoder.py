"""The thesis sketch's line stream: the printing reproduced exactly, and the decoder against it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from drivers.encoder.legacy import LegacyLineDecoder, sketch_line
from sim_devices.legacy_sketch import legacy_line, millis
from tests.drivers.streams import LINE_PERIOD_S, chunks_at, feed_chunks, legacy_stream

# Uptimes where the sketch's 16-bit arithmetic turns: tix at 32.768 s and 65.536 s, seconds()
# at 25568 s (7200 + 25568 = 32768), and its next pattern repeat after 65536 s.
INTERESTING_STARTS_MS = [0, 32_500, 65_300, 25_567_700, 25_600_500, 65_535_800, 90_012_345]


@pytest.mark.parametrize(
    ("millis", "expected"),
    [
        (0, b"0 0 0 5 0\r\n "),
        # tix = int(40000) = -25536 as a 16-bit int; -25536 % 1000 = -536; abs → 536.
        (40_000, b"0 40 536 5 0\r\n "),
        (65_000, b"1 5 536 5 0\r\n "),
        # 70000 & 0xFFFF = 4464.
        (70_000, b"1 10 464 5 0\r\n "),
        # seconds() = int16(7200 + 25568) = -32768: secs = -8, mins = -546 % 60 = -6;
        # 25568000 & 0xFFFF = 8960 → tim 960.
        (25_568_000, b"-6 -8 960 5 0\r\n "),
    ],
)
def test_sketch_prints_with_16_bit_ints(millis: int, expected: bytes) -> None:
    assert sketch_line(5, 0, millis) == expected


def test_sketch_fields_can_straddle_a_second() -> None:
    # secs() read just before the second turned, tim() just after: the line looks 1 s behind.
    assert sketch_line(1, 2, 9_999, 9_999, 10_000) == b"0 9 0 1 2\r\n "
    # mins() before the minute turned (7200 + 59 s → 120 min → 0), secs() after it; tim() of
    # 60001 ms: int16 = -5535 → 535.
    assert sketch_line(1, 2, 59_999, 60_000, 60_001) == b"0 0 535 1 2\r\n "


@pytest.mark.parametrize("start_ms", INTERESTING_STARTS_MS)
def test_regular_stream_decodes_exactly_across_the_sketch_wraps(start_ms: int) -> None:
    # Long enough to cross 32.768 s boundaries of tix and seconds straddles.
    stream, _, times, counts, a3 = legacy_stream(start_ms, 4000, seed=start_ms % 97)
    decoder = LegacyLineDecoder(uptime_hint_ms=start_ms)
    samples = decoder.feed(stream)
    # Every line but the last, which waits for its successor to vouch for it.
    assert samples.dropped == 0
    np.testing.assert_array_equal(np.round(samples.device_time_s * 1000), times[:-1])
    np.testing.assert_array_equal(samples.counts, counts[:-1])
    np.testing.assert_array_equal(samples.switching, (a3[:-1] >= 512).astype(np.uint8))
    np.testing.assert_array_equal(samples.sequence, np.arange(len(times) - 1))
    assert decoder.preamble_bytes == 0


def test_default_decoder_assumes_a_freshly_reset_board() -> None:
    stream, _, times, _, _ = legacy_stream(0, 50, seed=3)
    samples = LegacyLineDecoder().feed(stream)
    np.testing.assert_array_equal(np.round(samples.device_time_s * 1000), times[:-1])


def test_stream_end_points_at_each_line_feed() -> None:
    stream, passes, _, _, _ = legacy_stream(1000, 20, seed=1)
    samples = LegacyLineDecoder().feed(stream)
    ends = np.cumsum([len(p) for p in passes]) - 2  # "\n" is the pass's second-last byte
    np.testing.assert_array_equal(samples.stream_end, ends[:-1])


# -- the first line of a stream ---------------------------------------------------------------


@pytest.mark.parametrize("lead", [b"", b" "])
def test_a_complete_first_line_is_a_sample(lead: bytes) -> None:
    # A board that has just started prints no stray space before its first line; a port opened
    # between two passes sees the stray space first.
    stream, _, times, counts, _ = legacy_stream(0, 30, seed=8)
    decoder = LegacyLineDecoder()
    samples = decoder.feed(lead + stream)
    assert samples.sequence[0] == 0
    assert round(samples.device_time_s[0] * 1000) == times[0]
    np.testing.assert_array_equal(samples.counts, counts[:-1])
    assert samples.dropped == 0 and decoder.preamble_bytes == 0


# Starts where the first field has two digits (12 min) or a sign (-5 min after the 16-bit wrap
# of seconds()), so that a port opened inside it sees a well-formed line with wrong minutes.
@pytest.mark.parametrize("start_ms", [725_300, 25_600_500])
def test_a_stream_opened_mid_line_counts_the_partial_line_as_bytes(start_ms: int) -> None:
    stream, passes, times, counts, _ = legacy_stream(start_ms, 30, seed=9)
    for cut in range(1, len(passes[0]) - 2):  # every place inside the first line
        decoder = LegacyLineDecoder(uptime_hint_ms=start_ms - 60_000)
        samples = decoder.feed(stream[cut:])
        assert decoder.preamble_bytes == len(passes[0]) - 2 - cut, f"cut at {cut}"
        assert samples.dropped == 0, f"cut at {cut}"
        np.testing.assert_array_equal(np.round(samples.device_time_s * 1000), times[1:-1])
        np.testing.assert_array_equal(samples.counts, counts[1:-1])


# -- the 16-bit turns of tix: millis() = k·32768 ----------------------------------------------

# When the twin's sketch reads millis() within a pass [s after the pass starts]: mins(),
# secs(), tim() (sim_devices/arduino.py).
MILLIS_READS_S = (240e-6, 290e-6, 340e-6)


def twin_lines_across(boundary_ms: int, phase_s: float) -> tuple[bytes, np.ndarray]:
    """40 passes of the twin's sketch around `boundary_ms`, the bytes exactly as
    sim_devices.legacy_sketch prints them: (stream, millis() behind each tim())."""
    starts = boundary_ms / 1000 - 0.05 + phase_s + np.arange(40) * LINE_PERIOD_S
    reads = [[millis(t + offset) for offset in MILLIS_READS_S] for t in starts]
    stream = b"".join(legacy_line(*read, 100 + k, 0) for k, read in enumerate(reads))
    return stream, np.array([read[2] for read in reads])


@pytest.mark.parametrize("boundary_ms", [32_768, 65_536, 131_072, 196_608])
def test_lines_at_a_tix_turn_keep_their_true_time(boundary_ms: int) -> None:
    # Next to a turn B of the 16-bit tix, millis() = B - d and B + d print the same line. Seen
    # at 196609 = 3·65536 + 1 between lines at 196605 and 196611: the candidates 196607 and
    # 196609 were as near the neighbours' midpoint, and the decoder took 196607 (a value
    # millis() never returns), so the line at 196609 went missing uncounted.
    mistimed, unaccounted, dropped = [], [], 0
    for phase_us in range(0, 2703, 50):  # every place of the turn within a line period
        stream, times = twin_lines_across(boundary_ms, phase_us * 1e-6)
        samples = LegacyLineDecoder(uptime_hint_ms=boundary_ms - 60_000).feed(stream)
        got = np.round(samples.device_time_s * 1000).astype(np.int64)
        mistimed += [(phase_us, t) for t in times[samples.sequence][got != times[samples.sequence]]]
        if len(samples) + samples.dropped != len(times) - 1:
            unaccounted.append(phase_us)
        dropped += samples.dropped
    assert mistimed == []  # (phase [µs], true millis) of lines handed out with a wrong time
    assert unaccounted == []  # phases [µs] where lines went missing uncounted
    # millis() never returns B - 1, the mirror of B + 1, and the neighbours decide the rest.
    assert dropped == 0


@settings(max_examples=40, deadline=None)
@given(cuts=st.lists(st.integers(1, 10_000), max_size=30))
def test_any_chunking_gives_the_same_samples(cuts: list[int]) -> None:
    stream, _, _, _, _ = legacy_stream(30_000, 300, seed=7)
    whole = LegacyLineDecoder().feed(stream)
    pieces = feed_chunks(LegacyLineDecoder(), chunks_at(stream, cuts))
    np.testing.assert_array_equal(pieces.device_time_s, whole.device_time_s)
    np.testing.assert_array_equal(pieces.counts, whole.counts)
    np.testing.assert_array_equal(pieces.stream_end, whole.stream_end)
    assert pieces.dropped == whole.dropped == 0


def test_garbage_is_dropped_with_its_neighbours() -> None:
    stream, passes, times, counts, _ = legacy_stream(5_000, 40, seed=2, straddle=False)
    at = sum(len(p) for p in passes[:20]) + 4  # inside line 20
    samples = LegacyLineDecoder().feed(stream[:at] + b"\x00\xff#x" + stream[at:])
    # Line 20 is broken; lines 19 and 21 are its neighbours and are dropped with it.
    expected = [i for i in range(39) if i not in (19, 20, 21)]
    np.testing.assert_array_equal(samples.counts, counts[expected])
    np.testing.assert_array_equal(np.round(samples.device_time_s * 1000), times[expected])
    assert samples.dropped == 3


def test_a_cut_line_is_rejected_and_every_lost_line_counted() -> None:
    _stream, passes, _, counts, _ = legacy_stream(5_000, 30, seed=4, straddle=False)
    # Line 10 loses its end and the next whole pass: "…M S T" runs into line 12's body.
    cut = [*passes[:10], passes[10][:7], *passes[12:]]
    samples = LegacyLineDecoder().feed(b"".join(cut))
    kept = [i for i in range(29) if i not in (9, 10, 11, 12, 13)]
    np.testing.assert_array_equal(samples.counts, counts[kept])
    # The spliced line and its two neighbours were rejected; line 11 vanished with the cut.
    assert samples.dropped == 5


def test_reanchors_after_the_board_restarts() -> None:
    before, _, _, counts_before, _ = legacy_stream(600_000, 30, seed=5, straddle=False)
    # A reset: millis() starts again near 0, and the sketch's first line has no leading space.
    after, _, _, counts_after, _ = legacy_stream(1_500, 30, seed=6, straddle=False)
    decoder = LegacyLineDecoder(resync_lines=3)
    samples = decoder.feed(before + after)
    assert decoder.resyncs == 1
    assert np.all(np.diff(samples.device_time_s) > 0)  # device time stays monotonic
    # Everything before the reset but its last line, and the lines after it once the
    # decoder has trusted the new clock, come through unchanged.
    np.testing.assert_array_equal(samples.counts[:29], counts_before[:29])
    np.testing.assert_array_equal(samples.counts[29:], counts_after[4:29])
    # Counted: the last line before the reset and the four the new clock was learned on (how
    # long the board was away is not in the stream).
    assert samples.dropped == 5


# -- bulk byte loss: the drop count is what was lost -------------------------------------------


@pytest.mark.parametrize(("first_line", "lines_lost"), [(100, 20), (100, 5), (150, 200)])
def test_a_run_of_lost_bytes_counts_every_line_it_took(first_line: int, lines_lost: int) -> None:
    stream, passes, times, counts, _ = legacy_stream(5_000, 400, seed=1, straddle=False)
    # The loss starts inside `first_line` and ends inside the line `lines_lost` after it.
    at = sum(len(p) for p in passes[:first_line]) + 7
    end = sum(len(p) for p in passes[: first_line + lines_lost]) + 3
    samples = LegacyLineDecoder().feed(stream[:at] + stream[end:])
    got = np.round(samples.device_time_s * 1000).astype(np.int64)
    assert set(got) <= set(times) and np.all(np.diff(got) > 0)
    np.testing.assert_array_equal(samples.counts, counts[np.searchsorted(times, got)])
    # Every line is a sample or counted, but for the last (its successor has not come yet).
    assert len(samples) + samples.dropped == len(passes) - 1
    assert samples.dropped >= lines_lost


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    runs=st.lists(st.tuples(st.integers(0, 10**6), st.integers(2, 600)), min_size=1, max_size=6),
)
def test_runs_of_lost_bytes_are_counted_to_the_line(seed: int, runs: list) -> None:
    """Bulk loss (an overrun drops whole runs of bytes across line ends, the twin's Drop
    fault): no sample that was not sent, and `dropped` is the number of lines really lost."""
    n = 300
    stream, _, times, counts, a3 = legacy_stream(40_000, n, seed=seed, straddle=False)
    feeds = np.flatnonzero(np.frombuffer(stream, dtype=np.uint8) == 10)
    keep = np.ones(len(stream), dtype=bool)
    for where, length in runs:
        # Across at least one line feed, clear of the last ten lines and of the first 60 (the
        # decoder learns the line pace from them; its count of a gap k lines long is exact
        # once it has seen about k lines, and sharpens as it sees more).
        start = feeds[60] + 1 + where % (feeds[n - 10] - feeds[60] - length)
        if np.any((feeds >= start) & (feeds < start + length)):
            keep[start : start + length] = False
    stream = np.frombuffer(stream, dtype=np.uint8)[keep].tobytes()
    samples = LegacyLineDecoder(uptime_hint_ms=40_000).feed(stream)
    got = np.round(samples.device_time_s * 1000).astype(np.int64)
    index = np.searchsorted(times, got)
    np.testing.assert_array_equal(times[index], got)
    np.testing.assert_array_equal(counts[index], samples.counts)
    np.testing.assert_array_equal(a3[index] >= 512, samples.switching.astype(bool))
    assert len(samples) + samples.dropped == n - 1


# -- property: corruption never yields a sample that was not sent -----------------------------

LINE_ALPHABET = set(b"0123456789 -\r\n")


def noise_burst() -> st.SearchStrategy[bytes]:
    """Random bytes with at least one outside the line alphabet (noise the format can see)."""
    alien = st.integers(0, 255).filter(lambda b: b not in LINE_ALPHABET)
    return st.tuples(st.binary(max_size=12), alien, st.binary(max_size=12)).map(
        lambda parts: parts[0] + bytes([parts[1]]) + parts[2]
    )


corruption = st.one_of(
    st.tuples(
        st.just("cut"),
        st.integers(0, 10**6),
        st.integers(1, 30),
        st.integers(0, 2),
        st.integers(0, 24),
    ),
    st.tuples(st.just("noise"), st.integers(0, 10**6), noise_burst(), st.just(0), st.just(0)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    start=st.sampled_from(INTERESTING_STARTS_MS),
    seed=st.integers(0, 10_000),
    skip=st.integers(0, 25),
    events=st.lists(corruption, max_size=4),
    cuts=st.lists(st.integers(1, 10**6), max_size=8),
)
# Found by hypothesis: a splice 200 ms ahead, 236 ms before a 16-bit turn of tix, where the
# next lines also fit after it at the mirror images of their times (the clock was lost for ten
# lines).
@example(start=65_300, seed=0, skip=0, events=[("cut", 0, 3, 0, 5)], cuts=[])
def test_corrupted_streams_never_yield_a_sample_that_was_not_sent(
    start: int, seed: int, skip: int, events: list, cuts: list[int]
) -> None:
    n = 80
    _, passes, _, _, _ = legacy_stream(start, n, seed=seed, straddle=False)
    pieces: list[bytes] = list(passes)
    touched: set[int] = set()
    for kind, where, argument, extra, head in events:
        i = 3 + where % (n - 6)  # past the preamble, which may take up to two passes
        if kind == "cut":
            if len(pieces[i]) < 2:
                continue  # already cut away
            # Pass i loses its end (from byte `argument` on), the next `extra` passes and the
            # first `head` bytes of the pass after them: pieces of two lines may join into a
            # well-formed line.
            keep = 1 + argument % (len(pieces[i]) - 1)
            pieces[i] = pieces[i][:keep]
            for j in range(i + 1, min(i + 1 + extra, n)):
                pieces[j] = b""
            if (after := i + 1 + extra) < n and pieces[after]:
                pieces[after] = pieces[after][head % len(pieces[after]) :]
            touched.update(range(i, min(i + 2 + extra, n)))
        else:
            at = where % (len(pieces[i]) + 1)
            pieces[i] = pieces[i][:at] + argument + pieces[i][at:]
            touched.update((i, min(i + 1, n - 1)))
    stream = b"".join(pieces)[skip:]
    samples = feed_chunks(LegacyLineDecoder(uptime_hint_ms=start), chunks_at(stream, cuts))

    # Every sample is one that was sent, in order: its line prints exactly as an original.
    originals = [p.rstrip(b" ") for p in passes]
    position = -1
    matched = []
    for ms, count, switching in zip(
        np.round(samples.device_time_s * 1000).astype(int),
        samples.counts,
        samples.switching,
        strict=True,
    ):
        a3_choices = (1021, 1023) if switching else (0, 1)
        candidates = {sketch_line(int(count), a3, int(ms)).rstrip(b" ") for a3 in a3_choices}
        position = next((j for j in range(position + 1, n) if originals[j] in candidates), None)
        assert position is not None, f"sample ({ms} ms, count {count}) was never sent"
        matched.append(position)
    # Lines well away from every corruption all come through.
    near = {j + d for j in touched for d in range(-5, 6)}
    must = [j for j in range(2, n - 2) if j not in near]
    assert set(must) <= set(matched)
    if touched:
        assert samples.dropped >= 1
    else:
        assert samples.dropped == 0
