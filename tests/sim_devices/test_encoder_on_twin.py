"""The encoder board driver (drivers.encoder) against the Arduino twin over a real pty, in both
protocols, with every line fault. Each returned sample is checked against what the twin
really sent."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from drivers.encoder import EncoderBoard, EncoderConfig
from drivers.interfaces import InstrumentError, InstrumentTimeout
from sim_devices.config import Drop, Flick, Garbage, PlantConfig, Reset, Unplug, UsbLatency
from sim_devices.twin_rig import TwinRig
from tests.sim_devices.twin_helpers import (
    concat,
    fast_config,
    found,
    found_in_window,
    host_ns,
    read_for,
    wait_for,
    warm_up_decoders,
)

PROTOCOLS = ("legacy-a7", "rigenc-v1")
# rigenc-v1 sends 28 kB/s; at 2x the driver, the twin and the plant still share two cores.
SPEED = {"legacy-a7": 4.0, "rigenc-v1": 2.0}
ZERO = 1234
CLOCK_PPM = 3000.0  # an Uno's resonator, 0.3 % fast
SPINNING = PlantConfig(flicks=(Flick(at_s=0.05, dtheta_dot_rad_s=12.0),))


@pytest.fixture(scope="module", autouse=True)
def _decoders_compiled() -> None:
    warm_up_decoders()


@contextmanager
def board_on_twin(protocol: str, **encoder: object) -> Iterator[tuple[TwinRig, EncoderBoard]]:
    config = fast_config(
        encoder={"protocol": protocol, "clock_error_ppm": CLOCK_PPM, **encoder},
        speed=SPEED[protocol],
        plant=SPINNING,
    )
    with TwinRig(config) as rig:
        board = EncoderBoard(
            EncoderConfig(port=rig.encoder_port, protocol=protocol, zero_count_12bit=ZERO)
        )
        board.open()
        try:
            yield rig, board
        finally:
            board.close()


def _since_last_boot(rig: TwinRig) -> dict[str, np.ndarray]:
    truth = rig.truth()
    keep = truth.encoder["t_sample"] >= truth.encoder_boots[-1]
    return {name: values[keep] for name, values in truth.encoder.items()}


def _time_keys(device_time_s: np.ndarray, protocol: str) -> np.ndarray:
    """Device time in the stream's own unit (ms lines, µs frames), exact as an integer."""
    return np.round(device_time_s * (1e3 if protocol == "legacy-a7" else 1e6)).astype(np.int64)


def _keys(
    device_time_s: np.ndarray, counts: np.ndarray, switching: np.ndarray, protocol: str
) -> np.ndarray:
    return np.column_stack([_time_keys(device_time_s, protocol), counts, switching])


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_driver_returns_exactly_what_the_board_sent(protocol: str) -> None:
    with board_on_twin(protocol) as (rig, board):
        assert board.identify() == protocol
        batches = read_for(rig, board.read, 1.5, rig.encoder)
        truth = _since_last_boot(rig)
    device_time = concat(batches, "device_time_s")
    counts, switching = concat(batches, "counts"), concat(batches, "switching")
    got = _keys(device_time, counts, switching, protocol)
    truth_keys = _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol)
    assert len(got) > 300
    assert found(got, truth_keys).all()
    # Matched sample by sample: the board clock runs CLOCK_PPM fast against plant time.
    index = {key: i for i, key in enumerate(_time_keys(truth["device_time_s"], protocol))}
    rows = np.array([index[key] for key in _time_keys(device_time, protocol)])
    slope = np.polyfit(truth["t_sample"][rows], device_time, 1)[0]
    assert slope == pytest.approx(1 + CLOCK_PPM * 1e-6, abs=2e-4)
    # The driver's angle is the shaft angle, within what the AEAT allows: one step of the
    # stream's resolution, the reading noise, and the age of the AEAT's latest own sample.
    angle, theta, t = concat(batches, "angle_rad"), truth["theta"][rows], truth["t_sample"][rows]
    assert np.ptp(theta) > 1.0  # it really swung
    lsb = 2 * np.pi / (1024 if protocol == "legacy-a7" else 4096)
    noise = 5 * 0.3 * 2 * np.pi / 4096  # 5 σ of aeat_noise_lsb
    age = np.abs(np.gradient(theta, t)).max() / 10420.0  # f_abs
    assert np.abs(angle - theta).max() < lsb + noise + age
    # Host stamps come after the sample, never before.
    delay = concat(batches, "host_time_ns") - host_ns(rig, truth["t_sample"][rows])
    assert delay.min() > 0


def test_frames_hit_by_garbage_or_drops_are_never_returned() -> None:
    protocol = "rigenc-v1"
    with board_on_twin(protocol) as (rig, board):
        start = rig.now() + 0.2
        rig.inject(Garbage(device="encoder", at_s=start, duration_s=1.0, events_per_s=400.0))
        rig.inject(Drop(device="encoder", at_s=start, duration_s=1.0, probability=0.01))
        batches = read_for(rig, board.read, 1.5, rig.encoder)
        truth = _since_last_boot(rig)
        counters = rig.encoder.link.counters
    got = np.column_stack(
        [
            concat(batches, "sequence"),
            _keys(
                concat(batches, "device_time_s"),
                concat(batches, "counts"),
                concat(batches, "switching"),
                protocol,
            ),
        ]
    )
    truth_keys = np.column_stack(
        [
            truth["sequence"],
            _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol),
        ]
    )
    assert counters.inserted > 50 and counters.dropped > 50  # both faults struck
    assert found(got, truth_keys).all()
    # `dropped` is exact: the sequence numbers missing between the first and last returned.
    sequence = got[:, 0]
    assert sum(b.dropped for b in batches) == (sequence[-1] - sequence[0] + 1) - len(sequence)
    assert sum(b.dropped for b in batches) > 0


def test_legacy_lines_hit_by_garbage_or_drops() -> None:
    """The legacy format has no checksum: a lost or inserted digit in the count or A3 field can
    leave a well-formed, plausible line (drivers/encoder/legacy.py says so). What must hold:
    the driver reports the losses, each faulty byte spoils at most one returned line, and the
    time of every returned line is true (the decoder checks the clock)."""
    protocol = "legacy-a7"
    with board_on_twin(protocol) as (rig, board):
        start = rig.now() + 0.2
        rig.inject(Garbage(device="encoder", at_s=start, duration_s=1.0, events_per_s=60.0))
        rig.inject(Drop(device="encoder", at_s=start, duration_s=1.0, probability=0.002))
        batches = read_for(rig, board.read, 1.5, rig.encoder)
        truth = _since_last_boot(rig)
        counters = rig.encoder.link.counters
    got = _keys(
        concat(batches, "device_time_s"),
        concat(batches, "counts"),
        concat(batches, "switching"),
        protocol,
    )
    truth_keys = _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol)
    assert counters.inserted > 20 and counters.dropped > 5
    assert sum(b.dropped for b in batches) > 0
    assert found(got[:, :1], truth_keys[:, :1]).all()  # every time is a true line's time
    spoiled = int((~found(got, truth_keys)).sum())
    assert spoiled <= counters.inserted + counters.dropped
    assert len(got) > 150


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_usb_latency_delays_but_loses_nothing(protocol: str) -> None:
    with board_on_twin(protocol) as (rig, board):
        read_for(rig, board.read, 0.3)
        rig.inject(UsbLatency(device="encoder", at_s=0.0, latency_timer_s=0.016, packet_bytes=62))
        batches = read_for(rig, board.read, 1.0, rig.encoder)
        truth = _since_last_boot(rig)
    got = _keys(
        concat(batches, "device_time_s"),
        concat(batches, "counts"),
        concat(batches, "switching"),
        protocol,
    )
    truth_keys = _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol)
    assert found(got, truth_keys).all()
    times = _time_keys(concat(batches, "device_time_s"), protocol)
    index = {key: i for i, key in enumerate(_time_keys(truth["device_time_s"], protocol))}
    rows = np.array([index[key] for key in times])
    assert (rows[-1] - rows[0] + 1) == len(rows)  # not one sample lost
    # Samples now wait for a full 62-byte packet or the timer before the host sees them.
    delay_s = (concat(batches, "host_time_ns") - host_ns(rig, truth["t_sample"][rows])) * 1e-9
    packet_fill_s = 62 / (len(got) * (14 if protocol == "rigenc-v1" else 18) / 1.0)
    assert np.median(delay_s) * rig.clock.speed > 0.25 * min(packet_fill_s, 0.016)


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_board_reset_mid_stream(protocol: str) -> None:
    with board_on_twin(protocol) as (rig, board):
        read_for(rig, board.read, 0.3)
        reset = rig.inject(Reset(device="encoder", at_s=rig.now() + 0.2))
        batches = read_for(rig, board.read, 1.5, rig.encoder)
        truth = rig.truth()
    boots = truth.encoder_boots
    assert boots[-1] == pytest.approx(reset.at_s + 0.3, abs=0.05)  # after the bootloader
    device_time = concat(batches, "device_time_s")
    assert np.all(np.diff(device_time) > 0)  # the driver's clock never runs back
    # Every returned sample is one the board sent, around when it was read (the driver
    # re-anchors its clock after the restart, so times are not compared here).
    truth_keys = np.column_stack([truth.encoder["counts"], truth.encoder["switching"]])
    got = np.column_stack([concat(batches, "counts"), concat(batches, "switching")])
    got_host = concat(batches, "host_time_ns")
    assert found_in_window(
        got_host, got, host_ns(rig, truth.encoder["t_sample"]), truth_keys, window_s=1.0
    ).all()
    after_boot = got_host > rig.clock.monotonic_ns_of(boots[-1])
    assert after_boot.sum() > 100  # the stream came back and the driver follows it


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_unplugged_board_is_reported_and_can_be_reopened(protocol: str) -> None:
    with board_on_twin(protocol) as (rig, board):
        read_for(rig, board.read, 0.2)
        fault = rig.inject(Unplug(device="encoder", at_s=rig.now() + 0.1, duration_s=0.6))
        with pytest.raises(InstrumentError, match="vanished"):
            read_for(rig, board.read, 0.5)
        rig.wait_until(fault.at_s + 0.6)
        wait_for(lambda: rig.encoder.port.plugged)
        board.close()
        board.open()  # the same path: the twin's stable symlink, like /dev/serial/by-id
        batches = read_for(rig, board.read, 0.5, rig.encoder)
        truth = _since_last_boot(rig)
    got = _keys(
        concat(batches, "device_time_s"),
        concat(batches, "counts"),
        concat(batches, "switching"),
        protocol,
    )
    truth_keys = _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol)
    assert len(got) > 50 and found(got, truth_keys).all()


def test_a_host_at_the_wrong_baud_gets_noise_not_samples() -> None:
    config = fast_config(encoder={"protocol": "legacy-a7"})
    with TwinRig(config) as rig:
        board = EncoderBoard(
            EncoderConfig(
                port=rig.encoder_port,
                protocol="legacy-a7",
                detect_timeout_s=1.0,
                legacy={"baud": 57600},
            )
        )
        with pytest.raises(InstrumentTimeout, match="no known protocol"):
            board.open()
        assert rig.encoder.link.counters.garbled > 0


def test_a_host_that_stops_reading_loses_no_frame() -> None:
    """The new firmware at ten times its rate (280 kB/s) while the host reads nothing for
    0.5 s: 140 kB, seven times what the pty holds, wait at the twin (a real board and the
    host's USB stack do not lose them either) and every frame arrives, in order."""
    protocol = "rigenc-v1"
    config = fast_config(encoder={"protocol": protocol}, speed=10.0)
    with TwinRig(config) as rig:
        board = EncoderBoard(
            EncoderConfig(port=rig.encoder_port, protocol=protocol, zero_count_12bit=ZERO)
        )
        board.open()
        try:
            batches = read_for(rig, board.read, 1.0)
            time.sleep(0.5)  # host time: the reader is stalled
            queued = rig.encoder.port.queued_bytes
            batches += read_for(rig, board.read, 2.0, rig.encoder)
        finally:
            board.close()
        truth = _since_last_boot(rig)
        port = rig.encoder.port
    assert queued > 100_000
    assert port.bytes_overflowed == 0 and rig.encoder.overflows == []
    sequence = concat(batches, "sequence")
    assert sum(b.dropped for b in batches) == 0
    assert np.array_equal(sequence, np.arange(sequence[0], sequence[0] + len(sequence)))
    device_time = concat(batches, "device_time_s")
    assert device_time[-1] - device_time[0] > 7.5  # 1 + 5 (the stall) + 2 s of plant time
    got = _keys(device_time, concat(batches, "counts"), concat(batches, "switching"), protocol)
    truth_keys = _keys(truth["device_time_s"], truth["counts"], truth["switching"], protocol)
    assert found(got, truth_keys).all()
