"""The Wavetek 75 driver through pyvisa-py against a TCP listener on 127.0.0.1, opened as a
`TCPIP::127.0.0.1::<port>::SOCKET` resource. The listener records every byte that arrives
and answers a configured query."""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from drivers.interfaces import InstrumentError, InstrumentTimeout, WaveformGenerator
from drivers.wavetek75 import CommandSpec, Wavetek75, Wavetek75Config


class Listener(threading.Thread):
    """Accepts connections one after another and records what each one sent."""

    def __init__(self, answer: bytes | None = None) -> None:
        super().__init__(daemon=True)
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.answer = answer
        self.connections: list[bytearray] = []
        self._connection: socket.socket | None = None
        self._lock = threading.Lock()

    def run(self) -> None:
        while True:
            try:
                connection, _ = self.server.accept()
            except OSError:
                return
            self._connection = connection
            received = bytearray()
            with self._lock:
                self.connections.append(received)
            with connection:
                self._serve(connection, received)

    def _serve(self, connection: socket.socket, received: bytearray) -> None:
        while True:
            try:
                data = connection.recv(65536)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                received += data
            if self.answer is not None and b"?" in data:
                connection.sendall(self.answer)

    @property
    def received(self) -> bytes:
        with self._lock:
            return b"".join(self.connections)

    def messages(self, settle_s: float = 0.05) -> list[str]:
        """Every message so far, over all connections, split at the write termination."""
        time.sleep(settle_s)
        return self.received.decode("ascii").split("\n")[:-1]

    def hang_up(self) -> None:
        if self._connection is not None:
            with contextlib.suppress(OSError):
                self._connection.shutdown(socket.SHUT_RDWR)
                self._connection.close()
        with contextlib.suppress(OSError):  # closing alone does not wake a blocked accept()
            self.server.shutdown(socket.SHUT_RDWR)
        self.server.close()
        self.join(timeout=2.0)


@pytest.fixture
def listener() -> Iterator[Listener]:
    peer = Listener()
    peer.start()
    yield peer
    peer.hang_up()


def generator(listener: Listener, **changes: object) -> Wavetek75:
    settings = {"resource": f"TCPIP::127.0.0.1::{listener.port}::SOCKET", "timeout_ms": 500}
    return Wavetek75(Wavetek75Config.model_validate(settings | changes))


def test_upload_writes_the_thesis_point_format_in_chunks(listener: Listener) -> None:
    awg = generator(listener, chunk_points=32)
    assert isinstance(awg, WaveformGenerator)
    levels = (np.arange(100) % 7 < 3).astype(np.uint8)
    progress: list[tuple[int, int]] = []
    awg.open()
    try:
        report = awg.upload(levels, progress=lambda sent, total: progress.append((sent, total)))
    finally:
        awg.close()
    messages = listener.messages()
    assert messages[0] == "A0"  # the (guessed) start address
    points = "".join(messages[1:])
    assert points == "".join("L 1000," if level else "L    0," for level in levels)
    assert [len(m) for m in messages[1:]] == [32 * 7, 32 * 7, 32 * 7, 4 * 7]
    assert progress == [(32, 100), (64, 100), (96, 100), (100, 100)]
    assert report.points == 100 and report.chunks == 4
    assert report.bytes_sent == len(listener.received)
    assert report.verified is None and "not verified" in report.note


def test_commands_go_out_as_configured(listener: Listener) -> None:
    awg = generator(listener)
    awg.open()
    try:
        awg.reset()
        awg.set_point_rate(1250.0)
        awg.execute()
        awg.trigger(True)
        awg.trigger(False)
        awg.display("RIG 45DEG")
        awg.output(True)
        awg.output(False)
    finally:
        awg.close()
    assert listener.messages() == ["Z", "F1250", "I", "J", "H", '"RIG 45DEG"', "O1", "O0"]


def test_unconfirmed_commands_are_logged_once_and_can_be_refused(
    listener: Listener, caplog: pytest.LogCaptureFixture
) -> None:
    awg = generator(listener)
    awg.open()
    try:
        with caplog.at_level(logging.WARNING, logger="drivers.wavetek75.generator"):
            awg.output(True)
            awg.output(True)
        assert sum("unconfirmed output_on" in r.getMessage() for r in caplog.records) == 1
    finally:
        awg.close()
    strict = generator(listener, allow_unconfirmed=False)
    strict.open()
    try:
        with pytest.raises(InstrumentError, match=r"output_off .* not confirmed"):
            strict.output(False)
        strict.execute()  # a confirmed command still goes
    finally:
        strict.close()
    assert listener.messages() == ["O1", "O1", "I"]


def test_bad_waveforms_are_refused_before_anything_is_sent(listener: Listener) -> None:
    awg = generator(listener, memory_points=64)
    awg.open()
    try:
        with pytest.raises(InstrumentError, match="0 or 1"):
            awg.upload(np.array([0, 1, 2]))
        with pytest.raises(InstrumentError, match=r"1\.\.64 points"):
            awg.upload(np.zeros(65, dtype=np.uint8))
        with pytest.raises(InstrumentError, match="point rate"):
            awg.set_point_rate(0.0)
        with pytest.raises(InstrumentError, match="quotes"):
            awg.display('say "hi"')
    finally:
        awg.close()
    assert listener.messages() == []


def test_capabilities_say_what_is_confirmed(listener: Listener) -> None:
    caps = generator(listener).capabilities()
    assert set(caps["confirmed_commands"]) == {
        "execute", "reset", "trigger_on", "trigger_off", "clear_breakpoints", "display",
    }  # fmt: skip
    assert {"point", "point_rate", "output_on", "output_off", "start_address"} <= set(
        caps["unconfirmed_commands"]
    )
    assert caps["upload_verifiable"] is False and caps["memory_points"] == 2048


def test_a_configured_query_is_read_by_count() -> None:
    listener = Listener(answer=b"WAVETEK 75\r\n")
    listener.start()
    query = CommandSpec(text="XQ?", confirmed=False, source="test")
    awg = generator(listener, reply_bytes=12, commands={"identify_query": query.model_dump()})
    awg.open()
    try:
        assert awg.identify() == f"Wavetek 75 at {awg.config.resource}: WAVETEK 75"
    finally:
        awg.close()
        listener.hang_up()


def test_no_reply_to_a_query_is_an_instrument_timeout(listener: Listener) -> None:
    query = CommandSpec(text="XQ?", confirmed=False, source="test")
    awg = generator(listener, commands={"identify_query": query.model_dump()})
    awg.open()
    try:
        with pytest.raises(InstrumentTimeout, match="no reply"):
            awg.identify()
    finally:
        awg.close()


def test_without_a_query_identify_says_it_cannot_ask(listener: Listener) -> None:
    awg = generator(listener)
    awg.open()
    try:
        assert "no identity query known" in awg.identify()
    finally:
        awg.close()
    assert listener.messages() == []  # and it sent nothing


def test_a_lost_connection_is_an_instrument_error(listener: Listener) -> None:
    awg = generator(listener)
    awg.open()
    try:
        awg.execute()
        listener.messages()
        listener.hang_up()
        with pytest.raises(InstrumentError):
            for _ in range(20):  # the first write may still land in the socket buffer
                awg.upload(np.ones(2048, dtype=np.uint8))
    finally:
        awg.close()


def test_nothing_listening_is_an_instrument_error() -> None:
    probe = socket.create_server(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    awg = Wavetek75(Wavetek75Config(resource=f"TCPIP::127.0.0.1::{port}::SOCKET", timeout_ms=300))
    # pyvisa-py opens a SOCKET resource without noticing the refusal; the first write fails.
    with pytest.raises(InstrumentError, match=f"127.0.0.1::{port}"):
        awg.open()
        awg.execute()
    awg.close()
