"""The ILD1700 driver over a real pseudo-terminal, against a small in-test sensor that answers
commands with correctly framed replies and streams values while DAT_OUT is on."""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from drivers.ild1700 import (
    COMMANDS,
    FLAG_EMR_RESERVE,
    FLAG_SMR_RESERVE,
    ILD1700,
    ILD1700Config,
    digits_to_mm,
    encode_ascii,
    encode_binary,
    encode_reply,
)
from drivers.ild1700.protocol import START_WORD
from drivers.interfaces import DisplacementSource, InstrumentError, InstrumentTimeout
from tests.drivers.ptys import PtyPair
from tests.drivers.test_ild_protocol import info_reply

NAMES = {code: name for name, code in COMMANDS.items()}
START = struct.pack(">I", START_WORD)


class SensorPeer(threading.Thread):
    """Reads command packets from the pty, records them, replies, and streams `values` (in a
    loop) while the output is on: binary or ASCII as last commanded."""

    def __init__(
        self,
        pty: PtyPair,
        values: np.ndarray,
        deaf_s: float = 0.0,
        mute: bool = False,
        refuse: frozenset[str] = frozenset(),
        interleave: bool = True,
    ) -> None:
        super().__init__(daemon=True)
        self.pty, self.values = pty, values
        self.deaf_until = time.monotonic() + deaf_s
        self.mute, self.refuse, self.interleave = mute, refuse, interleave
        self.commands: list[tuple[str, tuple[int, ...]]] = []
        self.streaming = False
        self.ascii = False
        self.sent = 0
        self._halt = threading.Event()

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2)

    def _some_values(self, n: int) -> bytes:
        picked = self.values[np.arange(self.sent, self.sent + n) % len(self.values)]
        self.sent += n
        return encode_ascii(picked) if self.ascii else encode_binary(picked)

    def _answer(self, code: int, data: tuple[int, ...]) -> bytes:
        name = NAMES.get(code)
        self.commands.append((name or f"0x{code:04X}", data))
        if name is None:
            return encode_reply(code, error=1)
        if name in self.refuse:
            return encode_reply(code, error=5)
        if name == "GET_INFO":
            return info_reply()
        if name == "DAT_OUT_OFF":
            self.streaming = False
        elif name == "ASCII_OUTPUT":
            self.ascii = data == (1,)
        reply = encode_reply(code)
        if name == "DAT_OUT_ON":
            self.streaming = True
            if self.interleave:  # values already flowing around the reply (UNCERTAIN on a 1700)
                return self._some_values(3) + reply + self._some_values(2)
        return reply

    def run(self) -> None:
        pending = b""
        while not self._halt.is_set():
            try:
                pending += self.pty.read(0.002)
                while (at := pending.find(START)) >= 0 and len(pending) >= at + 12:
                    (word,) = struct.unpack_from(">I", pending, at + 8)
                    size = 12 + 4 * ((word & 0xFFFF) - 2)
                    if len(pending) < at + size:
                        break
                    data = struct.unpack_from(f">{(size - 12) // 4}I", pending, at + 12)
                    pending = pending[at + size :]
                    if time.monotonic() < self.deaf_until or self.mute:
                        continue  # still booting: commands are ignored [1700 p.67]
                    self.pty.write(self._answer(word >> 16, data))
                if self.streaming:
                    self.pty.write(self._some_values(10))
            except OSError:
                return


VALUES = np.array([161, 2099, 8184, 10261, 16207, 100, 16300, 16370, 16378, 5000, 5001, 5002])


@pytest.fixture
def pty() -> Iterator[PtyPair]:
    pair = PtyPair()
    yield pair
    pair.close()


def sensor(pty: PtyPair, **changes: object) -> ILD1700:
    settings = {
        "port": pty.path,
        "measuring_range_mm": 10.0,
        "reply_timeout_s": 0.3,
        "startup_timeout_s": 1.0,
        "stall_timeout_s": 0.3,
        "max_step_digits": 0,  # VALUES jump across the range on purpose (every flag in turn)
    }
    return ILD1700(ILD1700Config.model_validate(settings | changes))


def running_peer(pty: PtyPair, **options: object) -> SensorPeer:
    peer = SensorPeer(pty, VALUES, **options)
    peer.start()
    return peer


def collect(laser: ILD1700, at_least: int) -> dict[str, np.ndarray]:
    batches = []
    deadline = time.monotonic() + 5
    while sum(len(b.digits) for b in batches) < at_least and time.monotonic() < deadline:
        batches.append(laser.read(0.05))
    names = ("digits", "flags", "displacement_mm", "sample_index", "host_time_ns", "byte_offset")
    out = {name: np.concatenate([getattr(b, name) for b in batches]) for name in names}
    out["dropped"] = np.array(sum(b.dropped for b in batches))
    return out


@pytest.mark.parametrize("output", ["binary", "ascii"])
def test_configures_in_a_safe_order_and_streams_values(pty: PtyPair, output: str) -> None:
    peer = running_peer(pty)
    laser = sensor(pty, output=output, measuring_rate_hz=1250)
    assert isinstance(laser, DisplacementSource)
    try:
        laser.open()
        assert laser.identify() == (
            "ILD1700 Standard (range 10, software 5.005, serial 1234568, article 4120088)"
        )
        laser.start()
        got = collect(laser, 60)
        laser.stop()
        assert not peer.streaming
    finally:
        laser.close()
        peer.stop()
    assert peer.commands[:2] == [("DAT_OUT_OFF", ()), ("GET_INFO", ())]
    assert peer.commands[2:7] == [
        ("DAT_OUT_OFF", ()),
        ("SET_OUTPUTTYP", (2,)),
        ("SET_SPEED", (1,)),
        ("ASCII_OUTPUT", (1 if output == "ascii" else 0,)),
        ("DAT_OUT_ON", ()),
    ]
    n = len(got["digits"])
    sent = VALUES[np.arange(n) % len(VALUES)]
    np.testing.assert_array_equal(got["digits"], sent)  # the values around the reply too
    np.testing.assert_array_equal(got["sample_index"], np.arange(n))
    good = np.isin(sent, [161, 2099, 8184, 10261, 16207, 5000, 5001, 5002])
    assert np.all(got["flags"][good] == 0)
    np.testing.assert_allclose(got["displacement_mm"][good], digits_to_mm(sent[good], 10.0))
    flags = dict(zip(sent[~good].tolist(), got["flags"][~good].tolist(), strict=False))
    assert flags == {100: FLAG_SMR_RESERVE, 16300: FLAG_EMR_RESERVE, 16370: 16370, 16378: 16378}
    assert np.all(np.isnan(got["displacement_mm"][~good]))
    assert int(got["dropped"]) == 0
    assert np.all(np.diff(got["host_time_ns"]) >= 0) and np.all(got["byte_offset"] >= 0)


def test_waits_for_a_booting_sensor(pty: PtyPair) -> None:
    peer = running_peer(pty, deaf_s=0.5)
    laser = sensor(pty, startup_timeout_s=3.0)
    try:
        laser.open()
        assert peer.commands == [("DAT_OUT_OFF", ())]
    finally:
        laser.close()
        peer.stop()


def test_no_reply_is_an_instrument_timeout(pty: PtyPair) -> None:
    peer = running_peer(pty, mute=True)
    laser = sensor(pty, startup_timeout_s=0.5)
    try:
        with pytest.raises(InstrumentTimeout, match="no reply to DAT_OUT_OFF"):
            laser.open()
    finally:
        peer.stop()


def test_an_error_reply_is_an_instrument_error(pty: PtyPair) -> None:
    peer = running_peer(pty, refuse=frozenset({"LASER_ON"}))
    laser = sensor(pty, switch_laser_on=True)
    try:
        laser.open()
        with pytest.raises(InstrumentError, match=r"refused LASER_ON.*error 5 \(command failed\)"):
            laser.start()
    finally:
        laser.close()
        peer.stop()


def test_a_vanishing_port_raises_instrument_error(pty: PtyPair) -> None:
    peer = running_peer(pty)
    laser = sensor(pty)
    try:
        laser.open()
        laser.start()
        collect(laser, 20)
        peer.stop()
        pty.vanish()
        with pytest.raises(InstrumentError, match="vanished"):
            for _ in range(50):
                laser.read(0.05)
    finally:
        laser.close()


def test_a_stream_that_stops_raises_instrument_timeout(pty: PtyPair) -> None:
    peer = running_peer(pty)
    laser = sensor(pty)
    try:
        laser.open()
        laser.start()
        collect(laser, 20)
        peer.streaming = False  # the sensor goes quiet without being told
        with pytest.raises(InstrumentTimeout, match="no values"):
            for _ in range(50):
                laser.read(0.05)
    finally:
        laser.close()
        peer.stop()
