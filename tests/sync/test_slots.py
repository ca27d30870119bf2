"""SlotResync on a modelled fixed-rate stream (a sensor 300 ppm slow, read in bursts every
~2 ms with wake-up jitter): the slots lost at each break are read off the receive times, for
stretches of noise bursts (the decoder marks the value after each) and a 2 s gap (a port
reopened: the decoder numbers from 0 again)."""

from __future__ import annotations

import numpy as np

from rig.sync.online import OnlineClockSync
from rig.sync.slots import SlotResync

RATE = 2500.0
DT = 1 / RATE


def _stream(seed: int, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(true slot, receive ns) of every value the sensor sent."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    slot = np.arange(n)
    sent_ns = 1e9 + slot * DT * (1 + 300e-6) * 1e9
    reads = 1e9 + np.cumsum(rng.exponential(2e6, n))
    read_of = np.minimum(np.searchsorted(reads, sent_ns), len(reads) - 1)
    receive = np.maximum(reads[read_of] + rng.exponential(50e3, n), sent_ns)
    return slot, receive.astype(np.int64)


def _replay(index: np.ndarray, receive: np.ndarray, resync: np.ndarray) -> np.ndarray:
    """The slots SlotResync gives, fed in batches of 7 as a reader would."""
    slots = SlotResync(DT, OnlineClockSync(min_step_ns=1))
    placed = []
    for first in range(0, len(index), 7):
        part = slice(first, first + 7)
        placed += slots.update(index[part], receive[part], resync[part])
    placed += slots.flush()
    assert sum(p.count for p in placed) == len(index)
    return np.round(np.concatenate([p.device_s for p in placed]) / DT).astype(np.int64)


def test_bursts_and_a_gap_take_exactly_their_slots() -> None:
    slot, receive = _stream(2, 20.0)
    keep = np.ones(len(slot), dtype=bool)
    resync = np.zeros(len(slot), dtype=bool)
    rng = np.random.default_rng(5)
    lost = 0
    for start in range(int(5 * RATE), int(6 * RATE), 50):  # a second of bursts, 50 a second
        count = int(rng.integers(0, 5))
        keep[start : start + count] = False
        resync[start + count] = True
        lost += count
    gap = int(12 * RATE)
    keep[gap : gap + 5000] = False  # 2 s unplugged
    kept = slot[keep]
    # The decoder numbers what it hands out; after the reopen it counts from 0 again.
    index = np.cumsum(keep)[keep] - 1
    index[kept >= gap] -= index[kept >= gap][0]
    got = _replay(index, receive[keep], resync[keep])
    np.testing.assert_array_equal(got, kept)
    assert lost > 20


def test_breaks_before_the_clock_has_a_line_cost_no_slot() -> None:
    """At the very start there is no line to read a step off: the numbering is kept."""
    slot, receive = _stream(3, 1.0)
    resync = np.zeros(len(slot), dtype=bool)
    resync[0] = True
    got = _replay(slot, receive, resync)
    np.testing.assert_array_equal(got, slot)
