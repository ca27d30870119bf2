"""The ILD1700 driver (drivers.ild1700) against the laser twin over a real pty: configuration,
binary and ASCII streams, and every fault. Returned values are checked against what the twin
measured and sent."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
import serial
from numpy.lib.stride_tricks import sliding_window_view

from drivers.ild1700.config import ILD1700Config
from drivers.ild1700.sensor import ILD1700
from drivers.interfaces import InstrumentError
from sim_devices.config import (
    AwgTwinConfig,
    Drop,
    Garbage,
    PlantConfig,
    Reset,
    SensorError,
    Unplug,
    UsbLatency,
)
from sim_devices.ild1700_protocol import Command, command_bytes
from sim_devices.twin_rig import TwinRig
from tests.sim_devices.twin_helpers import concat, fast_config, host_ns, read_for, wait_for

RATE = {"binary": 2500.0, "ascii": 1250.0}  # ASCII at 115200 baud: every second value
REST_MM, SMR_MM = 50.0, 40.0
DIGIT_MM = 20.0 * 1.02 / 16368


# The generator runs a 3 Hz square wave from power-on, at a supply that keeps the support
# within the sensor's range (about -2..+5 mm): the values change from one to the next, so a
# wrong one stands out.
DRIVEN = {
    "plant": PlantConfig(supply_voltage_v=8.0),
    "awg": AwgTwinConfig.model_validate(
        {"preload": {"kind": "square", "frequency": 3.0, "duty": 0.3}}
    ),
}


@contextmanager
def laser_on_twin(output: str = "binary", **laser: object) -> Iterator[tuple[TwinRig, ILD1700]]:
    with TwinRig(fast_config(laser=laser, **DRIVEN)) as rig:
        sensor = ILD1700(ILD1700Config(port=rig.laser_port, output=output))  # type: ignore[arg-type]
        sensor.open()
        try:
            yield rig, sensor
        finally:
            sensor.close()


def _sent(rig: TwinRig) -> dict[str, np.ndarray]:
    truth = rig.truth().laser
    return {name: values[truth["sent"]] for name, values in truth.items()}


HEAD = 30  # values of a moving support in a row: found once in what the sensor sent


def _places(run: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.all(sliding_window_view(truth, len(run)) == run, axis=1))


def _align(got: np.ndarray, truth: np.ndarray) -> int:
    """Index in `truth` where the run `got` starts, from its first values."""
    matches = _places(got[:HEAD], truth)
    assert len(matches) == 1, f"{len(matches)} places match the first values"
    return int(matches[0])


def _index_offset(
    digits: np.ndarray, index: np.ndarray, good: np.ndarray, truth: np.ndarray
) -> int:
    """Row in `truth` minus the driver's sample_index, read off the first run of HEAD values
    the driver calls good, in consecutive slots, that is found in `truth`. A fault may strike
    before the first HEAD values are out (a loaded host can hold the twin's first send back),
    so the run is not assumed to be the head; a run holding a wrong value is not found and is
    passed over here, and that value is still checked against its place by the caller."""
    clean = good & np.r_[True, np.diff(index) == 1]
    for start in range(len(digits) - HEAD + 1):
        if clean[start + 1 : start + HEAD].all() and good[start]:
            matches = _places(digits[start : start + HEAD], truth)
            if len(matches) == 1:
                return int(matches[0]) - int(index[start])
    raise AssertionError(f"no {HEAD} good values in a row are found in what the sensor sent")


def _good_values_are_true(
    rig: TwinRig, batches: list, first: int = 0, last: int | None = None
) -> np.ndarray:
    """For each value in [first, last) that the driver calls good (flag 0): is it the value
    the sensor sent at that place in its output? The place is known from the driver's
    sample_index, aligned on the first 30 values, to within one slot per faulty byte."""
    sent = _sent(rig)
    digits = concat(batches, "digits")[first:last]
    index = concat(batches, "sample_index")[first:last]
    good = concat(batches, "flags")[first:last] == 0
    offset = _index_offset(digits, index, good, sent["digits"])
    counters = rig.laser.link.counters
    slack = counters.inserted + counters.dropped + 2
    ok = np.zeros(int(good.sum()), dtype=bool)
    for k, i in enumerate(np.flatnonzero(good)):
        place = index[i] + offset
        ok[k] = digits[i] in sent["digits"][max(place - slack, 0) : place + slack + 1]
    return ok


@pytest.mark.parametrize("output", ["binary", "ascii"])
def test_driver_configures_the_sensor_and_reads_exact_values(output: str) -> None:
    with laser_on_twin(output) as (rig, sensor):
        identity = sensor.identify()
        assert rig.laser.settings.output_type == 0  # the factory default: current output
        sensor.start()
        settings = rig.laser.settings
        batches = read_for(rig, sensor.read, 1.0, rig.laser)
        sent = _sent(rig)
    assert "1234568" in identity and "range 20" in identity
    assert settings.output_type == 2 and settings.ascii_output == (output == "ascii")
    digits, flags = concat(batches, "digits"), concat(batches, "flags")
    assert np.all(flags == 0) and sum(b.dropped for b in batches) == 0
    start = _align(digits, sent["digits"])
    rows = start + np.arange(len(digits))
    assert np.array_equal(digits, sent["digits"][rows])  # every value, in order, none lost
    assert np.array_equal(concat(batches, "sample_index"), np.arange(len(digits)))
    span = sent["device_time_s"][rows[-1]] - sent["device_time_s"][rows[0]]
    assert (len(digits) - 1) / span == pytest.approx(RATE[output], rel=1e-6)
    # Millimetres from the start of the range: the support's true height plus the rest
    # distance, within the sensor noise (1.5 µm) and half a digit.
    displacement = concat(batches, "displacement_mm") - (REST_MM - SMR_MM)
    error = displacement - sent["y"][rows] * 1000.0
    assert np.abs(error).max() < 5 * 1.5e-3 + DIGIT_MM / 2
    assert np.std(error) == pytest.approx(1.5e-3, rel=0.2)
    delay = concat(batches, "host_time_ns") - host_ns(rig, sent["t_sample"][rows])
    assert delay.min() > 0  # read after it was measured


def test_every_measuring_rate() -> None:
    with TwinRig(fast_config(**DRIVEN)) as rig:
        for rate in (1250.0, 625.0, 312.5):
            sensor = ILD1700(ILD1700Config(port=rig.laser_port, measuring_rate_hz=rate))
            sensor.open()
            sensor.start()
            batches = read_for(rig, sensor.read, 0.4, rig.laser)
            sensor.close()
            assert rig.laser.measuring_rate_hz == rate
            sent = _sent(rig)
            digits = concat(batches, "digits")
            rows = _align(digits, sent["digits"]) + np.arange(len(digits))
            assert np.array_equal(digits, sent["digits"][rows])
            assert np.allclose(np.diff(sent["device_time_s"][rows]), 1 / rate)


@pytest.mark.parametrize("output", ["binary", "ascii"])
def test_isolated_glitches_and_lost_bytes_never_pass_as_good(output: str) -> None:
    """One byte inserted, or one lost, is always caught (the flag bit or the record length
    shows it). The two faults come one after the other: a byte lost where another is
    inserted would be a substitution, which no decoder of this format can see."""
    with laser_on_twin(output) as (rig, sensor):
        sensor.start()
        start = rig.now() + 0.1
        rig.inject(Garbage(device="laser", at_s=start, duration_s=0.6, events_per_s=300.0))
        rig.inject(Drop(device="laser", at_s=start + 0.6, duration_s=0.6, probability=0.005))
        batches = read_for(rig, sensor.read, 1.4, rig.laser)
        counters = rig.laser.link.counters
        assert counters.inserted > 30 and counters.dropped > 5  # both faults struck
        assert _good_values_are_true(rig, batches).all()
    flags = concat(batches, "flags")
    # Junk seen (its slots are for the session's clock to settle), its neighbours suspect.
    assert concat(batches, "junk_bytes").sum() > 0 and np.sum(flags == 3) > 0
    assert (concat(batches, "resync") == (concat(batches, "junk_bytes") > 0)).all()
    assert np.mean(flags == 0) > 0.7


def test_well_formed_garbage_is_the_binary_formats_limit() -> None:
    """Two glitch bytes together can form a valid H/L pair that no decoder can reject (said in
    drivers/ild1700/values.py). At most one bad value per such burst passes as good."""
    with laser_on_twin() as (rig, sensor):
        sensor.start()
        burst = Garbage(
            device="laser", at_s=rig.now() + 0.1, duration_s=1.0, events_per_s=200.0, burst_bytes=2
        )
        rig.inject(burst)
        batches = read_for(rig, sensor.read, 1.3, rig.laser)
        bursts = rig.laser.link.counters.inserted // 2
        spoiled = int((~_good_values_are_true(rig, batches)).sum())
    assert bursts > 100
    assert spoiled <= bursts


def test_error_codes_are_flagged_not_measured() -> None:
    with laser_on_twin() as (rig, sensor):
        sensor.start()
        fault = rig.inject(SensorError(at_s=rig.now() + 0.1, duration_s=0.3, code=16370))
        batches = read_for(rig, sensor.read, 0.6, rig.laser)
        sensor.command("LASER_OFF")
        off = read_for(rig, sensor.read, 0.2, rig.laser)
        sensor.command("LASER_ON")
        on = read_for(rig, sensor.read, 0.2, rig.laser)
        assert _good_values_are_true(rig, batches).all()
    flags, mm = concat(batches, "flags"), concat(batches, "displacement_mm")
    assert np.sum(flags == 16370) == pytest.approx(fault.duration_s * 2500, abs=3)
    assert np.all(np.isnan(mm[flags != 0])) and not np.any(np.isnan(mm[flags == 0]))
    assert np.any(concat(off, "flags") == 16378)  # laser off (the twin's assumed code)
    assert np.mean(concat(on, "flags")[-100:] == 0) == 1.0


def test_a_support_out_of_range_reads_as_too_far() -> None:
    with laser_on_twin(rest_distance_mm=61.0) as (rig, sensor):  # EMR is at 60 mm
        sensor.start()
        batches = read_for(rig, sensor.read, 0.3, rig.laser)
    flags = concat(batches, "flags")
    assert len(flags) > 500 and np.all(flags == 16374)


def test_usb_latency_delays_but_loses_nothing() -> None:
    with laser_on_twin() as (rig, sensor):
        sensor.start()
        rig.inject(UsbLatency(device="laser", at_s=0.0, latency_timer_s=0.016, packet_bytes=62))
        batches = read_for(rig, sensor.read, 0.8, rig.laser)
        sent = _sent(rig)
    digits = concat(batches, "digits")
    start = _align(digits, sent["digits"])
    assert np.array_equal(digits, sent["digits"][start : start + len(digits)])


def test_a_power_cycle_mid_stream_loses_values_but_returns_no_bad_ones() -> None:
    with laser_on_twin() as (rig, sensor):
        sensor.start()
        read_for(rig, sensor.read, 0.2)
        reset = rig.inject(Reset(device="laser", at_s=rig.now() + 0.1))
        batches = read_for(rig, sensor.read, 1.0, rig.laser)
        sent = _sent(rig)
        assert rig.laser.link.counters.cut > 0  # it went down mid-value
    # The boot's 440-byte info text is no values: junk before the first value after it (how
    # many slots went by is for the receive times to tell), and the output continues after it
    # by itself.
    junk = concat(batches, "junk_bytes")
    gaps = np.flatnonzero(junk >= 400)  # 440 bytes, but for one that may pair with a value
    assert len(gaps) == 1 and concat(batches, "resync")[gaps[0]]
    split = int(gaps[0])
    assert _good_values_are_true(rig, batches, last=split).all()
    assert _good_values_are_true(rig, batches, first=split).all()
    after = concat(batches, "digits")[split:]
    start = _align(after, sent["digits"])
    booted = np.searchsorted(sent["t_sample"], reset.at_s + 0.3 - 1e-9)
    assert start == booted  # from the first value measured once booted...
    assert np.array_equal(after, sent["digits"][start : start + len(after)])  # ...none lost


def test_an_unplugged_converter_is_reported_and_recovers() -> None:
    with laser_on_twin() as (rig, sensor):
        sensor.start()
        read_for(rig, sensor.read, 0.1)
        fault = rig.inject(Unplug(device="laser", at_s=rig.now() + 0.05, duration_s=0.4))
        with pytest.raises(InstrumentError, match="vanished"):
            read_for(rig, sensor.read, 0.5)
        rig.wait_until(fault.at_s + 0.4)
        wait_for(lambda: rig.laser.port.plugged)
        sensor.close()
        sensor.open()
        sensor.start()
        batches = read_for(rig, sensor.read, 0.3, rig.laser)
        assert len(concat(batches, "digits")) > 500
        assert _good_values_are_true(rig, batches).all()


def test_a_new_baud_takes_a_reopen_and_thins_the_stream() -> None:
    with laser_on_twin() as (rig, sensor):
        sensor.command("SET_BAUDRATE", 2)  # 19200: the reply still comes at 115200
        sensor.close()
        assert rig.laser.link.baud == 19200
        slow = ILD1700(ILD1700Config(port=rig.laser_port, baud=19200))
        slow.open()
        slow.start()
        batches = read_for(rig, slow.read, 1.0, rig.laser)
        sent = _sent(rig)
        slow.close()
    digits = concat(batches, "digits")
    start = _align(digits, sent["digits"])
    assert np.array_equal(digits, sent["digits"][start : start + len(digits)])
    every = int(2 * 11 * 2500 / 19200) + 1  # docs/instruments.md §2.3: every 3rd value goes out
    rows = start + np.arange(len(digits))
    period = np.diff(sent["device_time_s"][rows])
    assert np.allclose(period, every / 2500.0)


def test_bad_and_unknown_commands_get_error_replies() -> None:
    with laser_on_twin() as (rig, sensor):
        with pytest.raises(InstrumentError, match="refused SET_SPEED"):
            sensor.command("SET_SPEED", 7)
        sensor.close()
        with serial.Serial(rig.laser_port, 115200, timeout=5.0) as port:
            port.write(command_bytes(0x20AA) + command_bytes(Command.GET_SETTINGS))
            reply = port.read(16 + 8 + 18 * 4 + 4)  # the two replies, output being off
    unknown = bytes.fromhex("494C4431 E0AA0003 00000001 20200D0A")
    assert reply.startswith(unknown)
    assert reply[len(unknown) : len(unknown) + 8] == bytes.fromhex("494C4431 A04A0014")
    assert reply.endswith(bytes.fromhex("20200D0A"))
