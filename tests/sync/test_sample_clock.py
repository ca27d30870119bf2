"""The counter-less laser: untraced losses, a silence, driver-reported drops, and a device
clock reset for a counter-based stream (a new clock segment)."""

from __future__ import annotations

import numpy as np
import pytest

from rig.sync import OnlineSampleClock, fit_clock, fit_sample_clock

from .synthetic_streams import LinkModel, drifting_clock, host_times_of_device_ticks, transmit
from .test_alignment import ALIGNMENT_TARGET_S, arrivals, host_ns

LOSSES = ((20_000, 7), (60_000, 30), (61_000, 1), (120_000, 2))  # (sample number, count)
SILENCE_S = (40.0, 43.0)  # the sensor keeps sampling, nothing reaches the host


def lossy_laser(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, LinkModel]:
    true = host_times_of_device_ticks(4e-4, 60.0, -3000.0, wander_ppm=20, boot_s=0.1)
    keep = np.ones(len(true), dtype=bool)
    for first, count in LOSSES:
        keep[first : first + count] = False
    keep &= ~((true > SILENCE_S[0]) & (true < SILENCE_S[1]))
    link = LinkModel(baud=115_200)
    received = transmit(true[keep], 2, link, rng)
    return true[keep], np.flatnonzero(keep), arrivals(received, link), link


def test_untraced_losses_and_a_silence_offline() -> None:
    true, number, arrival, link = lossy_laser(np.random.default_rng(3))
    fit = fit_sample_clock(arrival, 2500.0, transport_delay_s=2 * link.byte_time_s)
    assert fit.inferred_lost == sum(count for _, count in LOSSES)
    assert len(fit.clock.segments) == 2  # the silence starts a new clock segment
    error = (fit.clock.host_time_ns - host_ns(true)) * 1e-9
    assert abs(np.median(error)) < 0.1e-3
    assert np.percentile(np.abs(error), 99.5) < ALIGNMENT_TARGET_S
    # Sample numbers: right for all but the few samples next to a single-sample step, and
    # the flywheel through the silence lands on the exact count.
    wrong = (fit.index - fit.index[0]) != (number - number[0])
    assert wrong.mean() < 0.02
    assert not wrong[-10_000:].any()


def test_a_host_that_stops_reading_is_not_a_silence_of_the_sensor() -> None:
    """The reader held off for 0.8 s (a loaded host): nothing is lost, the samples wait in
    the buffers and arrive in one burst. The arrivals show a silence, but the count must
    not move: every sample keeps its number (the flywheel's lines alone put it 2 samples
    off on the twins under load), and away from the burst the times are on target."""
    rng = np.random.default_rng(5)
    true = host_times_of_device_ticks(4e-4, 30.0, -300.0, wander_ppm=20, boot_s=0.1)
    link = LinkModel(baud=115_200)
    arrival = arrivals(transmit(true, 2, link, rng), link)
    stalled = (arrival >= host_ns(np.array([12.0]))[0]) & (arrival < host_ns(np.array([
        12.8]))[0])
    burst_end = arrival[stalled][-1]
    arrival[stalled] = burst_end + np.arange(stalled.sum()) * 200  # 5 MB/s out of the buffer
    arrival = np.maximum.accumulate(arrival)
    fit = fit_sample_clock(arrival, 2500.0, transport_delay_s=2 * link.byte_time_s)
    assert len(fit.clock.segments) == 2  # seen as a silence
    assert fit.inferred_lost == 0
    assert np.array_equal(fit.index, np.arange(len(true)))
    error = (fit.clock.host_time_ns - host_ns(true)) * 1e-9
    assert np.percentile(np.abs(error[~stalled]), 99) < ALIGNMENT_TARGET_S


def test_untraced_losses_online() -> None:
    true, _, arrival, link = lossy_laser(np.random.default_rng(4))
    clock = OnlineSampleClock(2500.0, transport_delay_s=2 * link.byte_time_s)
    synced = np.empty(len(arrival), dtype=np.int64)
    for read in np.array_split(np.arange(len(arrival)), len(arrival) // 31):
        synced[read] = clock.update(arrival[read])[1]
    # Online, a loss is seen only after a full window; the count may be off by one.
    assert abs(clock.inferred_lost - sum(count for _, count in LOSSES)) <= 2
    error = (synced - host_ns(true)) * 1e-9
    assert abs(np.median(error)) < 0.1e-3
    # Away from warm-up and the two-window wait after each loss or silence, on target.
    settled = true > 5.0
    for start in [number_time * 4e-4 for number_time, _ in LOSSES] + [SILENCE_S[1]]:
        settled &= ~((true > start - 0.1) & (true < start + 2 * clock.loss_window_s + 0.5))
    assert settled.mean() > 0.5
    assert np.percentile(np.abs(error[settled]), 99.5) < ALIGNMENT_TARGET_S


def test_reported_drops_advance_the_index() -> None:
    period_ns = 400_000
    number = np.concatenate([np.arange(0, 5000), np.arange(5010, 9000)])
    arrival = host_ns(number * period_ns * 1e-9 + 1e-3)
    dropped = np.zeros(len(number), dtype=np.int64)
    dropped[5000] = 10
    fit = fit_sample_clock(arrival, 2500.0, dropped_before=dropped)
    np.testing.assert_array_equal(fit.index, number)
    assert fit.reported_lost == 10 and fit.inferred_lost == 0
    np.testing.assert_array_equal(fit.device_time_s, number * 4e-4)


def test_device_reset_starts_a_new_segment() -> None:
    rng = np.random.default_rng(5)
    true = host_times_of_device_ticks(5e-4, 30.0, 2000.0)
    device = drifting_clock(true, 2000.0)
    reset = true > 12.0
    device[reset] = drifting_clock(true[reset], 2000.0, boot_s=12.0)  # the board rebooted
    link = LinkModel(baud=500_000)
    arrival = arrivals(transmit(true, 10, link, rng), link)
    fit = fit_clock(device, arrival, transport_delay_s=10 * link.byte_time_s)
    assert len(fit.segments) == 2
    assert fit.segments[1].first_index == int(np.argmax(reset))
    error = (fit.host_time_ns - host_ns(true)) * 1e-9
    assert np.percentile(np.abs(error), 99.5) < ALIGNMENT_TARGET_S
    with pytest.raises(ValueError, match="finite"):
        fit_clock(np.array([0.0, np.nan]), arrival[:2])
