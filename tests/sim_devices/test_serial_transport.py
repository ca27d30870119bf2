"""The serial path of the twins: a real pty opened with pyserial, the UART's byte timing, the
USB bridge's latency timer and the line faults."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import serial

from sim_devices.config import Drop, Garbage, UsbLatency
from sim_devices.pty_port import PtyPort
from sim_devices.serial_link import SerialLink

BAUD = 115200
BYTE_TIME = 10 / BAUD


@pytest.fixture
def port(tmp_path: Path) -> Iterator[PtyPort]:
    pty = PtyPort(tmp_path / "device")
    yield pty
    pty.close()


def _read_all(host: serial.Serial, settle_s: float = 0.05) -> bytes:
    """Everything the host can read until the port stays quiet for `settle_s`."""
    received = bytearray()
    while True:
        time.sleep(settle_s)
        if not host.in_waiting:
            return bytes(received)
        received += host.read(host.in_waiting)


def _open(port: PtyPort, baud: int = BAUD) -> serial.Serial:
    host = serial.Serial(str(port.link_path), baud, timeout=0.2)
    port.read()  # the twin notices the open on its next read
    return host


def test_a_real_pty_behind_a_stable_symlink(port: PtyPort) -> None:
    assert os.path.realpath(port.link_path) == port.slave_name
    port.read()
    assert not port.host_open
    host = _open(port, 57600)
    assert port.host_open and port.opens == 1
    assert port.host_baud() == 57600
    port.write(b"to host")
    assert host.read(7) == b"to host"
    host.write(b"to twin")
    time.sleep(0.02)
    assert port.read() == b"to twin"
    host.close()
    port.read()
    assert not port.host_open


def test_unplug_fails_the_host_and_replug_keeps_the_path(port: PtyPort) -> None:
    host = _open(port)
    port.unplug()
    assert not port.link_path.exists()
    with pytest.raises(serial.SerialException):
        host.read(1)
    with pytest.raises(serial.SerialException):
        host.write(b"x")
    host.close()
    port.plug()
    assert os.path.realpath(port.link_path) == port.slave_name
    again = _open(port)
    port.write(b"back")
    assert again.read(4) == b"back"
    again.close()


def test_the_uart_sends_one_byte_per_byte_time(port: PtyPort) -> None:
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(0))
    done = link.send(bytes(range(100)), at=1.0)
    assert done == pytest.approx(1.0 + 100 * BYTE_TIME)
    link.pump(1.0 + 40.5 * BYTE_TIME, [])
    assert _read_all(host) == bytes(range(40))
    link.pump(done, [])
    assert _read_all(host) == bytes(range(40, 100))
    # Queued while busy: starts when the UART is free.
    assert link.send(b"ab", at=done - 0.001) == pytest.approx(done + 2 * BYTE_TIME)


def test_equal_messages_queue_behind_each_other(port: PtyPort) -> None:
    link = SerialLink(port, BAUD, np.random.default_rng(0))
    messages = np.arange(12, dtype=np.uint8).reshape(3, 4)
    done = link.send_many(messages, np.array([0.0, 0.0, 1.0]))  # the first two collide
    assert done == pytest.approx(1.0 + 4 * BYTE_TIME)
    assert link.busy_until == done


def test_a_reset_cuts_the_line_in_progress(port: PtyPort) -> None:
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(0))
    link.send(b"0123456789", at=0.0)
    link.cut(at=3.5 * BYTE_TIME)
    link.pump(1.0, [])
    assert _read_all(host) == b"012"
    assert link.counters.cut == 7


def test_usb_latency_timer_sends_full_packets_or_waits(port: PtyPort) -> None:
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(0))
    latency = UsbLatency(device="laser", at_s=0.0, latency_timer_s=0.016, packet_bytes=62)
    link.pump(0.0, [latency])
    link.send(b"x" * 10, at=0.001)
    link.pump(0.010, [latency])
    assert _read_all(host) == b""  # held: neither a full packet nor the timer yet
    link.pump(0.0161, [latency])
    assert _read_all(host) == b"x" * 10  # the timer expired at 16 ms
    link.send(b"y" * 150, at=0.020)
    link.pump(0.020 + 130 * BYTE_TIME, [latency])
    assert _read_all(host) == b"y" * 124  # two full packets
    link.pump(0.200, [])  # the fault is over: the rest is flushed
    assert _read_all(host) == b"y" * 26


def test_dropped_bytes_are_counted_and_never_two_in_a_row(port: PtyPort) -> None:
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(4))
    sent = bytes(range(256)) * 8
    drop = Drop(device="encoder", at_s=0.0, probability=0.1)
    link.send(sent, at=0.0)
    for step in range(1, 11):  # in several reads, as the twin pumps
        link.pump(step * 0.02, [drop])
    received = np.frombuffer(_read_all(host, 0.1), dtype=np.uint8)
    assert len(received) == len(sent) - link.counters.dropped
    assert 0.07 < link.counters.dropped / len(sent) < 0.11  # 0.1 / 1.1: runs are separated
    steps = np.diff(received.astype(int)) % 256
    assert set(steps.tolist()) == {1, 2}  # a lost byte here and there, never two together


def test_a_fault_acts_only_on_the_bytes_that_arrive_while_it_lasts(port: PtyPort) -> None:
    """A late pump (a loaded host) spans a fault's start or end: the bytes that reached the
    host while it was not in force pass untouched (else a glitch could land beside a byte lost
    to a Drop that began later: a substitution no decoder can see)."""
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(7))
    sent = bytes(range(256)) * 4  # out of the UART in 89 ms
    before = int(0.04 / BYTE_TIME)  # the bytes fully sent 40 ms after the first left
    link.pump(0.0, [])
    link.send(sent, at=0.0)
    link.pump(0.1, [Drop(device="laser", at_s=0.04, probability=0.2)])
    received = _read_all(host)
    assert link.counters.dropped > 50 and len(received) == len(sent) - link.counters.dropped
    assert received[:before] == sent[:before]  # nothing lost before the Drop began
    link.send(sent, at=0.2)
    link.pump(0.3, [Garbage(device="laser", at_s=0.0, duration_s=0.24, events_per_s=400.0)])
    received = _read_all(host)
    inserted = link.counters.inserted
    assert inserted > 20 and len(received) == len(sent) + inserted
    assert received[before + inserted :] == sent[before:]  # no glitch after the fault ended


def test_garbage_comes_in_separate_glitches(port: PtyPort) -> None:
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(5))
    link.pump(0.0, [])
    link.send(b"z" * 5000, at=0.0)
    glitches = Garbage(device="laser", at_s=0.0, events_per_s=100.0)
    link.pump(0.5, [glitches])
    received = _read_all(host, 0.1)
    assert len(received) == 5000 + link.counters.inserted
    assert 30 < link.counters.inserted < 70  # Poisson, mean 50 in 0.5 s
    foreign = np.frombuffer(received, dtype=np.uint8) != ord("z")
    assert not np.any(foreign[1:] & foreign[:-1])  # no two inserted bytes side by side
    bursts = Garbage(device="laser", at_s=0.0, events_per_s=100.0, burst_bytes=3)
    before = link.counters.inserted
    link.send(b"z" * 5000, at=0.5)
    link.pump(1.0, [bursts])
    assert (link.counters.inserted - before) % 3 == 0
    assert len(_read_all(host, 0.1)) == 5000 + link.counters.inserted - before


def test_glitches_on_a_quiet_line_never_touch(port: PtyPort) -> None:
    """While the device sends nothing (before a stream starts), reads bring glitches one by
    one; two in a row could form a well-formed value. A stream byte must come between."""
    host = _open(port)
    link = SerialLink(port, BAUD, np.random.default_rng(6))
    glitches = Garbage(device="laser", at_s=0.0, events_per_s=2000.0)
    for step in range(1, 40):  # quiet reads, each long enough for a glitch or more
        link.pump(step * 0.002, [glitches])
    link.send(b"z" * 40, at=0.08)
    for step in range(41, 80):
        link.pump(step * 0.002, [glitches])
    received = np.frombuffer(_read_all(host, 0.1), dtype=np.uint8)
    foreign = received != ord("z")
    assert link.counters.inserted > 10 and len(received) == 40 + link.counters.inserted
    assert not np.any(foreign[1:] & foreign[:-1])


def test_a_host_at_the_wrong_baud_reads_noise(port: PtyPort) -> None:
    host = _open(port, 9600)
    link = SerialLink(port, BAUD, np.random.default_rng(0))
    link.send(b"hello, laser" * 10, at=0.0)
    link.pump(1.0, [])
    noise = _read_all(host)
    assert noise and b"hello" not in noise and link.counters.garbled == len(noise)
    host.baudrate = BAUD
    link.send(b"hello, laser", at=1.0)
    link.pump(2.0, [])
    assert _read_all(host) == b"hello, laser"


def _drain(host: serial.Serial, port: PtyPort) -> bytes:
    """Read as the host while the twin refills the pty from its queue, until both are empty."""
    received = bytearray()
    while port.queued_bytes or host.in_waiting:
        received += host.read(host.in_waiting or 1)
        port.flush()
    return bytes(received + _read_all(host))


def test_bytes_the_pty_cannot_take_wait_for_the_host(port: PtyPort) -> None:
    """A host that reads late loses nothing: what the pty (about 20 kB) cannot take stays
    queued at the twin and follows, in order, as the host drains the port."""
    host = _open(port)
    sent = np.random.default_rng(1).integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    for start in range(0, len(sent), 1000):  # the twin keeps writing; the host reads nothing
        port.write(sent[start : start + 1000])
    assert port.queued_bytes > 150_000  # the pty itself took only a small part
    assert _drain(host, port) == sent
    assert port.bytes_overflowed == 0 and port.overflows == 0 and port.bytes_discarded == 0


def test_a_full_queue_is_an_overflow_counted_not_a_silent_loss(tmp_path: Path) -> None:
    port = PtyPort(tmp_path / "device", queue_limit_bytes=30_000)
    try:
        host = _open(port)
        sent = bytes(range(256)) * 400  # 102 400 bytes, never read while written
        for start in range(0, len(sent), 4096):
            port.write(sent[start : start + 4096])
        assert port.overflows >= 1 and port.bytes_overflowed > 0
        received = _drain(host, port)
        # The oldest bytes got through; the newest, beyond the queue, are the ones counted.
        assert received == sent[: len(sent) - port.bytes_overflowed]
    finally:
        port.close()


def test_closing_the_port_discards_what_waited_for_it(port: PtyPort) -> None:
    host = _open(port)
    port.write(b"q" * 60_000)
    waiting = port.queued_bytes
    assert waiting > 0
    host.close()
    port.read()  # the twin notices the close
    assert not port.host_open
    assert port.queued_bytes == 0 and port.bytes_discarded == waiting
