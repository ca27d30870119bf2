"""One reader thread per streaming instrument: it reads batches and hands them on, and says
clearly when its instrument fails or goes quiet (a stuck or lost instrument stops the session,
the data so far kept)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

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
    ) -> None:
        super().__init__(name=f"read-{name}", daemon=True)
        self.instrument = name
        self._read = read
        self._size = size
        self._deliver = deliver
        self._on_fault = on_fault
        self._stall_timeout_s = stall_timeout_s
        self._stop_requested = threading.Event()
        self.samples = 0
        self.last_sample_monotonic = time.monotonic()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop_requested.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout_s)

    def run(self) -> None:
        while not self._stop_requested.is_set():
            try:
                batch = self._read(READ_TIMEOUT_S)
            except Exception as error:  # any driver failure ends this stream, said plainly
                if not self._stop_requested.is_set():
                    self._on_fault(f"{self.instrument}: {error}")
                return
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
