"""The path from a device's UART to the host: bytes leave the UART one byte time apart (10 bits
per byte at the device's baud), pass a USB serial bridge (optionally holding them back like an
FTDI latency timer) and arrive in the pty (queued there while the host reads late). The line
faults act here: dropped bytes, inserted garbage, and bytes garbled while the host's port is
set to another baud than the device's."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_devices.config import Drop, Fault, Garbage, UsbLatency
from sim_devices.pty_port import PtyPort

BITS_PER_BYTE = 10  # start, 8 data, stop


@dataclass
class LinkCounters:
    sent: int = 0  # bytes handed to the pty
    dropped: int = 0  # lost to a Drop fault
    inserted: int = 0  # garbage bytes from a Garbage fault
    garbled: int = 0  # sent while the host's baud was wrong
    cut: int = 0  # lost when the device reset or the cable was pulled mid-transmission
    unheard: int = 0  # sent while no program had the port open (or it was unplugged)


class _UsbBridge:
    """A bridge that sends a packet when `packet_bytes` are buffered or its latency timer
    expires (the timer restarts after every packet, even an empty one)."""

    def __init__(self, fault: UsbLatency, now: float, baud: int) -> None:
        self.fault = fault
        self.baud = baud
        self.buffer = bytearray()
        self.timer_origin = now
        self.filled_at = now

    def _expire(self, time: float, out: bytearray) -> None:
        if not self.buffer:
            return
        period = self.fault.latency_timer_s
        expiry = (
            self.timer_origin
            + (math.floor((self.filled_at - self.timer_origin) / period) + 1) * period
        )
        if expiry <= time:
            out += self.buffer
            self.buffer.clear()
            self.timer_origin = expiry

    def feed(self, data: bytes, time: float, out: bytearray) -> None:
        self._expire(time, out)
        if not self.buffer:
            self.filled_at = time
        self.buffer += data
        size = self.fault.packet_bytes
        while len(self.buffer) >= size:
            out += self.buffer[:size]
            del self.buffer[:size]
            self.timer_origin = self.filled_at = time

    def poll(self, time: float, out: bytearray) -> None:
        self._expire(time, out)


@dataclass
class _Transmission:
    """Bytes queued in the UART, with the plant time each one has fully left it."""

    data: bytes
    done: np.ndarray  # [s], non-decreasing, one per byte
    baud: int


class SerialLink:
    def __init__(
        self, port: PtyPort, baud: int, rng: np.random.Generator, check_host_baud: bool = True
    ) -> None:
        self.port = port
        self.baud = baud  # for what is sent from now on; set it to change the device's rate
        self.check_host_baud = check_host_baud
        self.counters = LinkCounters()
        self._rng = rng
        self._uart: deque[_Transmission] = deque()
        self._uart_free_at = -math.inf
        self._bridge: _UsbBridge | None = None
        self._last_pump: float | None = None
        self._dropped_last_byte = False  # so a run of lost bytes never continues across reads
        self._glitch_last = False  # so glitches on a quiet line never touch across reads

    @property
    def byte_time(self) -> float:
        return BITS_PER_BYTE / self.baud

    @property
    def busy_until(self) -> float:
        """Plant time the UART finishes what is queued."""
        return self._uart_free_at

    def send(self, data: bytes, at: float) -> float:
        """Queue bytes the device writes at plant time `at` (after whatever the UART is still
        sending); returns when the last one has left the UART."""
        return self.send_many(np.frombuffer(data, dtype=np.uint8).reshape(1, -1), np.array([at]))

    def send_many(self, messages: np.ndarray, times: np.ndarray) -> float:
        """Queue equal-length messages, rows of `messages`, written at plant `times`."""
        count, size = messages.shape
        if not count or not size:
            return self._uart_free_at
        span = size * self.byte_time
        # start_i = max(t_i, start_{i-1} + span): a running maximum once shifted by i·span.
        shifted = np.asarray(times, dtype=float) - np.arange(count) * span
        shifted[0] = max(shifted[0], self._uart_free_at)
        starts = np.maximum.accumulate(shifted) + np.arange(count) * span
        done = (starts[:, None] + (np.arange(size) + 1) * self.byte_time).ravel()
        self._uart.append(_Transmission(messages.tobytes(), done, self.baud))
        self._uart_free_at = float(done[-1])
        return self._uart_free_at

    def cut(self, at: float) -> None:
        """The transmitter stops at plant time `at` (a reset): bytes not fully sent by then are
        lost, the rest of the line in progress included."""
        kept: deque[_Transmission] = deque()
        for item in self._uart:
            sent = int(np.searchsorted(item.done, at, side="right"))
            if sent:
                kept.append(_Transmission(item.data[:sent], item.done[:sent], item.baud))
            self.counters.cut += len(item.data) - sent
        self._uart = kept
        self._uart_free_at = min(self._uart_free_at, at)

    def discard(self) -> None:
        """Drop everything in flight, the port's queue included (the cable was pulled, or the
        board reset as the port opened)."""
        self.port.discard_queued()
        self.counters.cut += sum(len(item.data) for item in self._uart)
        self._uart.clear()
        self._uart_free_at = -math.inf
        if self._bridge is not None:
            self.counters.cut += len(self._bridge.buffer)
            self._bridge.buffer.clear()

    def pump(self, now: float, faults: list[Fault]) -> None:
        """Deliver to the pty every byte that has reached the host by plant time `now`. A
        fault acts only on the bytes that reach the host while it is in force: the time since
        the last pump is taken in steps that end where a fault starts or stops (a late pump
        must not lose bytes to a Drop that began after they arrived, nor turn a glitch next to
        a lost byte into a substitution no decoder can see)."""
        since = now if self._last_pump is None else min(self._last_pump, now)
        self._last_pump = now
        edges = {edge for fault in faults for edge in (fault.at_s, fault.end_s)}
        for until in [*sorted(edge for edge in edges if since < edge < now), now]:
            in_force = [fault for fault in faults if fault.in_force_during(since, until)]
            self._deliver(since, until, in_force)
            since = until

    def _deliver(self, since: float, now: float, faults: list[Fault]) -> None:
        """Deliver what reached the host in (since, now], all of it under `faults`."""
        pieces = self._take_transmitted(since, now, faults)
        if not self.port.plugged or not self.port.host_open:
            self.counters.unheard += sum(len(data) for data, _ in pieces)
            return
        out = bytearray()
        for data, baud in pieces:
            out += self._garble_if_misconfigured(data, baud)
        out = self._apply_line_faults(out, since, now, faults)
        if out:
            self.port.write(out)
            self.counters.sent += len(out)

    def _take_transmitted(
        self, since: float, now: float, faults: list[Fault]
    ) -> list[tuple[bytes, int]]:
        """The bytes that have reached the host by `now`, with the baud they were sent at."""
        latency = next((f for f in reversed(faults) if isinstance(f, UsbLatency)), None)
        pieces: list[tuple[bytes, int]] = []
        if latency is None and self._bridge is not None:
            pieces.append((bytes(self._bridge.buffer), self._bridge.baud))  # fault over: flush
            self._bridge = None
        if latency is not None and (self._bridge is None or self._bridge.fault is not latency):
            self._bridge = _UsbBridge(latency, max(since, latency.at_s), self.baud)
        while self._uart:
            item = self._uart[0]
            sent = int(np.searchsorted(item.done, now, side="right"))
            if not sent:
                break
            if self._bridge is not None:
                out = bytearray()
                self._bridge.baud = item.baud
                self._bridge.feed(item.data[:sent], float(item.done[sent - 1]), out)
                pieces.append((bytes(out), item.baud))
            else:
                pieces.append((item.data[:sent], item.baud))
            if sent == len(item.data):
                self._uart.popleft()
            else:
                self._uart[0] = _Transmission(item.data[sent:], item.done[sent:], item.baud)
                break
        if self._bridge is not None:
            out = bytearray()
            self._bridge.poll(now, out)
            pieces.append((bytes(out), self._bridge.baud))
        return pieces

    def _garble_if_misconfigured(self, data: bytes, baud: int) -> bytes:
        if not self.check_host_baud or not data:
            return data
        host = self.port.host_baud()
        if host is None or host == baud:
            return data
        # Framed at the wrong rate, every character is noise (and there are more or fewer).
        count = max(1, round(len(data) * host / baud))
        self.counters.garbled += count
        return self._rng.integers(0, 256, count, dtype=np.uint8).tobytes()

    def _apply_line_faults(
        self, data: bytearray, since: float, now: float, faults: list[Fault]
    ) -> bytes:
        """Apply the line faults in force during (since, now] to what arrived in it."""
        for fault in faults:
            if isinstance(fault, Drop) and data:
                data = self._drop_runs(data, fault)
            elif isinstance(fault, Garbage):
                overlap = max(0.0, min(now, fault.end_s) - max(since, fault.at_s))
                data = self._insert_glitches(data, fault, overlap)
        return bytes(data)

    def _drop_runs(self, data: bytearray, fault: Drop) -> bytearray:
        keep = np.ones(len(data), dtype=bool)
        next_allowed = 1 if self._dropped_last_byte else 0  # a kept byte separates runs
        for start in np.flatnonzero(self._rng.random(len(data)) < fault.probability):
            if start < next_allowed:
                continue
            keep[start : start + fault.burst_bytes] = False
            next_allowed = start + fault.burst_bytes + 1
        self._dropped_last_byte = not keep[-1]
        self.counters.dropped += int(len(data) - keep.sum())
        return bytearray(np.frombuffer(bytes(data), dtype=np.uint8)[keep].tobytes())

    def _insert_glitches(self, data: bytearray, fault: Garbage, elapsed: float) -> bytearray:
        count = int(self._rng.poisson(fault.events_per_s * elapsed))
        if not count or (not data and self._glitch_last):  # no stream byte yet to separate them
            return data
        if len(data) < 2:  # a quiet line: one glitch on its own, after what came
            places = np.array([len(data)])
        else:  # between stream bytes, at distinct places, so glitches never touch
            places = np.unique(self._rng.integers(1, len(data), count))
        self._glitch_last = bool(places[-1] == len(data))
        for place in places[::-1]:
            burst = self._rng.integers(0, 256, fault.burst_bytes, dtype=np.uint8).tobytes()
            data[place:place] = burst
        self.counters.inserted += len(places) * fault.burst_bytes
        return data
