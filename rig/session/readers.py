"""One reader thread per streaming instrument: it reads batches and hands them on, and says
clearly when its instrument fails or goes quiet (a stuck instrument stops the session, the data
so far kept). A port that vanishes (a USB cable pulled) is reopened by its path when it comes
back, within a time limit; meanwhile the other streams go on."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from drivers.interfaces import InstrumentError, InstrumentTimeout
from rig.session.output import GeneratorLink

BatchT = TypeVar("BatchT")

# Each read waits up to this long for the first byte, then takes every byte waiting. Reading
# as soon as bytes come (not on a timer) is what lets the clock sync find samples read the
# moment they arrived: behind a USB chip that sends 62-byte packets, only a packet that ends
# on a frame's end, read at once, shows the transport's true floor.
READ_TIMEOUT_S = 0.1
# After a read without samples (a driver that does not wait, a partial frame): a pause, so a
# reader can never spin.
IDLE_WAIT_S = 0.001
REOPEN_INTERVAL_S = 0.2  # between attempts to reopen a vanished port [host s]


@dataclass(frozen=True)
class Reconnect:
    """How a reader brings its instrument back after its port vanished, and whom it tells.
    `reopen` raises while the port is not back (or the instrument not answering yet)."""

    reopen: Callable[[], None]
    timeout_s: float  # host seconds; then the loss is a fault
    on_lost: Callable[[str], None]  # the error, as the driver said it
    on_back: Callable[[float], None]  # host seconds without the instrument


def reopen(instrument: Any, start: bool = False) -> Callable[[], None]:
    """Close and open an instrument again (and start its stream, for a laser)."""

    def again() -> None:
        instrument.close()
        instrument.open()
        if start:
            instrument.start()

    return again


class StreamReader(threading.Thread, Generic[BatchT]):
    """Calls `read(timeout)` until stopped; each batch goes to `deliver`. Any exception from
    the driver, or no samples for `stall_timeout_s` of host time, ends the thread through
    `on_fault(message)`."""

    def __init__(
        self,
        name: str,
        read: Callable[[float], BatchT],
        size: Callable[[BatchT], int],
        deliver: Callable[[BatchT], None],
        on_fault: Callable[[str], None],
        stall_timeout_s: float,
        reconnect: Reconnect | None = None,
    ) -> None:
        super().__init__(name=f"read-{name}", daemon=True)
        self.instrument = name
        self._read = read
        self._size = size
        self._deliver = deliver
        self._on_fault = on_fault
        self._stall_timeout_s = stall_timeout_s
        self._reconnect = reconnect
        self._stop_requested = threading.Event()
        self.samples = 0
        self.last_sample_monotonic = time.monotonic()
        self.connected = True  # False while the port is gone and being reopened
        self.reconnections = 0

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop_requested.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout_s)

    def run(self) -> None:
        while not self._stop_requested.is_set():
            try:
                batch = self._read(READ_TIMEOUT_S)
            except Exception as error:  # any driver failure ends this stream, said plainly
                if self._stop_requested.is_set():
                    return
                vanished = isinstance(error, InstrumentError) and not isinstance(
                    error, InstrumentTimeout
                )
                if not vanished or self._reconnect is None:
                    self._on_fault(f"{self.instrument}: {error}")
                    return
                if not self._come_back(error):
                    self._on_fault(
                        f"{self.instrument}: {error}; not back within"
                        f" {self._reconnect.timeout_s:g} s"
                    )
                    return
                continue
            count = self._size(batch)
            now = time.monotonic()
            self._deliver(batch)
            if count:
                self.samples += count
                self.last_sample_monotonic = now
            elif now - self.last_sample_monotonic > self._stall_timeout_s:
                self._on_fault(
                    f"{self.instrument}: no samples for {now - self.last_sample_monotonic:.1f} s "
                    "(stuck or disconnected)"
                )
                return
            else:
                self._stop_requested.wait(IDLE_WAIT_S)

    def _come_back(self, error: Exception) -> bool:
        """Reopen the instrument until it answers (True) or the time limit passes (False)."""
        assert self._reconnect is not None
        self.connected = False
        lost_at = time.monotonic()
        self._reconnect.on_lost(str(error))
        while not self._stop_requested.wait(REOPEN_INTERVAL_S):
            try:
                self._reconnect.reopen()
            except Exception:  # not back yet: the port is missing or the device still booting
                if time.monotonic() - lost_at > self._reconnect.timeout_s:
                    return False
                continue
            self.connected = True
            self.reconnections += 1
            self.last_sample_monotonic = time.monotonic()
            self._reconnect.on_back(time.monotonic() - lost_at)
            return True
        return True  # stopped while waiting: nothing to report


class GeneratorWatch(threading.Thread):
    """The generator streams nothing, so its thread checks the connection every
    `interval_s` with a harmless write (`GeneratorLink.probe`): a pulled cable or a dead
    socket ends the session instead of going unnoticed until the output must go off."""

    def __init__(
        self,
        link: GeneratorLink,
        interval_s: float,
        text: Callable[[], str],
        on_fault: Callable[[str], None],
    ) -> None:
        super().__init__(name="watch-generator", daemon=True)
        self._link = link
        self._interval_s = interval_s
        self._text = text
        self._on_fault = on_fault
        self._stop_requested = threading.Event()
        self.probes = 0

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop_requested.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout_s)

    def run(self) -> None:
        while not self._stop_requested.wait(self._interval_s):
            try:
                if not self._link.probe(self._text()):
                    return  # this generator has nothing harmless to write to
            except Exception as error:  # the connection is gone or the instrument refused
                if not self._stop_requested.is_set():
                    self._on_fault(f"generator: {error}")
                return
            self.probes += 1
