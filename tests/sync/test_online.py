"""The online clock map never hands out a time before one it handed out already, and holds a
sample back no further than that takes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from rig.sync import OnlineClockSync

HOST_EPOCH_NS = 1_765_000_000_000_000_000
SKEW = 1e-3  # the device clock runs 0.1 % fast
RATE_HZ = 1000.0
BATCH = 10  # samples per read: one read every 10 ms


def _stream(
    duration_s: float, latency_s: np.ndarray | float, seed: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """(device s, receive ns) of a device sampling at RATE_HZ, each sample delayed by
    `latency_s` plus up to 0.2 ms of jitter."""
    rng = np.random.default_rng(seed)
    true_s = np.arange(0.0, duration_s, 1 / RATE_HZ)
    device_s = true_s * (1 + SKEW)
    receive_s = true_s + latency_s + rng.uniform(0, 2e-4, len(true_s))
    return device_s, HOST_EPOCH_NS + np.round(receive_s * 1e9).astype(np.int64)


def _feed(
    sync: OnlineClockSync, device_s: np.ndarray, receive_ns: np.ndarray
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per batch: (returned ns, the current line's ns for the batch, device s)."""
    out = []
    for start in range(0, len(device_s), BATCH):
        x, r = device_s[start : start + BATCH], receive_ns[start : start + BATCH]
        returned = sync.update(x, r)
        out.append((returned, sync.to_host_ns(x), x))
    return out


def _latency_drops_at(drop_s: float, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """5 ms of latency (a USB chip holding every byte) that falls to 0.1 ms at `drop_s`: the
    floor moves down 4.9 ms and the line with it, below the times already handed out."""
    true_s = np.arange(0.0, duration_s, 1 / RATE_HZ)
    return _stream(duration_s, np.where(true_s < drop_s, 5e-3, 1e-4))


@pytest.mark.parametrize("min_step_ns", [0, 1])
def test_times_never_run_backwards_when_the_line_is_lowered(min_step_ns: int) -> None:
    device_s, receive_ns = _latency_drops_at(drop_s=3.0, duration_s=6.0)
    sync = OnlineClockSync(min_step_ns=min_step_ns)
    batches = _feed(sync, device_s, receive_ns)
    returned = np.concatenate([b[0] for b in batches])
    steps = np.diff(returned)
    assert steps.min() >= min_step_ns
    # The situation was real: the line of some batch mapped its first sample before the last
    # time handed out in the batch before.
    went_back = [
        int(line[0]) < int(before[0][-1]) for before, (_, line, _) in itertools.pairwise(batches)
    ]
    assert any(went_back)
    # A sample is held by the floor's step (4.9 ms, ± the jitter) less the 1 ms it came
    # after the last one handed out: no more.
    assert 3.6e-3 < sync.max_held_s < 4.2e-3


def test_only_the_samples_that_would_run_back_are_moved() -> None:
    """Each returned time is the current line's, unless that lies before the previous
    returned time: then exactly that time (min_step_ns = 0). Nothing else is changed."""
    device_s, receive_ns = _latency_drops_at(drop_s=3.0, duration_s=6.0)
    sync = OnlineClockSync()
    previous: int | None = None
    held = 0
    for returned, line, _ in _feed(sync, device_s, receive_ns):
        expected = line.copy()
        if previous is not None:
            expected = np.maximum.accumulate(np.maximum(expected, previous))
        assert np.array_equal(returned, expected)
        held += int(np.count_nonzero(returned != line))
        previous = int(returned[-1])
    assert held > 0  # some samples were held, the rest were left exactly on the line
    # After the hold the stream is back on the line: the last second is untouched.
    assert np.array_equal(returned, line)


def test_a_steady_stream_is_not_distorted() -> None:
    device_s, receive_ns = _stream(4.0, 2e-3)
    sync = OnlineClockSync()
    batches = _feed(sync, device_s, receive_ns)
    late = [b for b in batches if b[2][0] > 1.0]  # after the warm-up
    assert all(np.array_equal(returned, line) for returned, line, _ in late)


def test_min_step_must_not_be_negative() -> None:
    with pytest.raises(ValueError, match="min_step_ns"):
        OnlineClockSync(min_step_ns=-1)
