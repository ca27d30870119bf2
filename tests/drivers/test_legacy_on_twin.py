"""The legacy decoder behind the encoder driver, against the Arduino twin printing the thesis
sketch over a real pty (sim_devices): the sketch's 16-bit turns of millis(), bulk byte loss and
the stream's first line, each checked line by line against what the twin really sent."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from drivers.encoder import EncoderBoard, EncoderConfig
from sim_devices.config import Drop, Flick, PlantConfig
from sim_devices.twin_rig import TwinRig
from tests.sim_devices.twin_helpers import concat, fast_config, read_for, warm_up_decoders

SPINNING = PlantConfig(flicks=(Flick(at_s=0.05, dtheta_dot_rad_s=12.0),))
TURN_MS = 3 * 65536  # where the lost line was seen: 196609 ms of uptime


@pytest.fixture(scope="module", autouse=True)
def _decoders_compiled() -> None:
    warm_up_decoders()


@contextmanager
def legacy_board(**encoder: object) -> Iterator[tuple[TwinRig, EncoderBoard]]:
    config = fast_config(encoder={"protocol": "legacy-a7", **encoder}, plant=SPINNING)
    with TwinRig(config) as rig:
        board = EncoderBoard(EncoderConfig(port=rig.encoder_port, protocol="legacy-a7"))
        board.open()
        try:
            yield rig, board
        finally:
            board.close()


def sent_lines(rig: TwinRig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every line the twin's sketch printed since its last start: (millis, counts, switching)."""
    truth = rig.truth()
    keep = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    millis = np.round(truth.encoder["device_time_s"][keep] * 1000).astype(np.int64)
    return millis, truth.encoder["counts"][keep], truth.encoder["switching"][keep]


def match_sent(batches: list, rig: TwinRig) -> tuple[np.ndarray, int]:
    """Check every returned sample against the line the twin sent at its time; returns the
    index of each among the sent lines and the dropped count reported."""
    millis, counts, switching = sent_lines(rig)
    got = np.round(concat(batches, "device_time_s") * 1000).astype(np.int64)
    index = np.searchsorted(millis, got)
    assert np.all(index < len(millis))
    np.testing.assert_array_equal(millis[index], got)  # a true line's time, each
    np.testing.assert_array_equal(counts[index], concat(batches, "counts"))
    np.testing.assert_array_equal(switching[index], concat(batches, "switching"))
    return index, sum(batch.dropped for batch in batches)


def test_the_line_after_a_16_bit_turn_comes_with_its_true_time() -> None:
    # The board's uptime starts just before 3·65536 ms, at a phase of its (jitter-free) loop
    # that puts lines at 196605, 196609 and 196611 ms: the decoder used to hand out 196609 as
    # 196607, which millis() never returns, and the line at 196609 went missing uncounted.
    with legacy_board(millis_at_start_s=196.20056, loop_jitter_s=0.0, reset_on_open=False) as (
        rig,
        board,
    ):
        batches = read_for(rig, board.read, 0.7, rig.encoder)
        millis, _, _ = sent_lines(rig)
        index, dropped = match_sent(batches, rig)
    turn = int(np.searchsorted(millis, TURN_MS))
    np.testing.assert_array_equal(millis[turn - 1 : turn + 2] - TURN_MS, [-3, 1, 3])
    assert turn in index  # the line at 196609 ms came through, with its time
    assert len(index) + dropped == index[-1] - index[0] + 1  # and nothing went missing uncounted


def test_runs_of_dropped_bytes_are_counted_to_the_line() -> None:
    with legacy_board() as (rig, board):
        start = rig.now() + 0.2
        rig.inject(
            Drop(device="encoder", at_s=start, duration_s=0.8, probability=0.004, burst_bytes=64)
        )
        batches = read_for(rig, board.read, 1.3, rig.encoder)
        index, dropped = match_sent(batches, rig)
        lost_bytes = rig.encoder.link.counters.dropped
    # Runs of up to 64 bytes (the twin cuts a run at the end of what it sends at once), each
    # across one to three line ends.
    assert lost_bytes >= 300
    assert dropped == (index[-1] - index[0] + 1) - len(index)  # exactly the lines not returned


def test_a_freshly_reset_board_s_first_line_is_a_sample() -> None:
    # Opening the port resets the Uno: the first bytes are the sketch's first line, with no
    # stray space before it.
    with legacy_board() as (rig, board):
        batches = read_for(rig, board.read, 0.5, rig.encoder)
        index, dropped = match_sent(batches, rig)
    assert index[0] == 0 and concat(batches, "sequence")[0] == 0
    assert dropped == 0 and np.array_equal(index, np.arange(len(index)))
