"""What the two serial twins share: a thread that, every few host milliseconds (and whenever
the host drains the port while bytes wait for it), applies the faults due, reads the host's
commands from the pty, lets the device produce what it has measured up to now, and pushes the
bytes down the link. An overflow of the port's queue (the host stopped reading for seconds)
is logged and kept in `overflows`: bytes are never lost without a trace."""

from __future__ import annotations

import contextlib
import logging
import select
import threading
import time
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from sim_devices.clock import PlantClock
from sim_devices.faults import FaultSchedule
from sim_devices.plant import Plant
from sim_devices.pty_port import PtyPort
from sim_devices.serial_link import SerialLink

log = logging.getLogger(__name__)


class SerialTwin(ABC):
    device: str  # the name faults use: "encoder" or "laser"

    def __init__(
        self,
        port_path: Path,
        baud: int,
        plant: Plant,
        faults: FaultSchedule,
        rng: np.random.Generator,
        check_host_baud: bool,
        step_s: float,
    ) -> None:
        self.plant = plant
        self.clock: PlantClock = plant.clock
        self.faults = faults
        self.rng = rng
        self.port = PtyPort(port_path)
        self.link = SerialLink(self.port, baud, rng, check_host_baud)
        self._step_s = step_s
        self._processed = -1.0  # plant time handled up to
        self._opens_seen = 0
        self._overflows_seen = 0
        self._overflowing = False
        self.cable_events: list[tuple[float, bool]] = []  # (plant time, plugged) per change
        # Plant times at which the port's queue began to overflow (bytes discarded: the port's
        # `bytes_overflowed`).
        self.overflows: list[float] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None  # what stopped the thread, if anything

    @property
    def processed(self) -> float:
        """Plant time up to which the twin has measured and sent."""
        return self._processed

    @property
    def port_path(self) -> str:
        """The stable path a driver opens (a symlink to the current /dev/pts/N)."""
        return str(self.port.link_path)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=f"twin-{self.device}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.port.close()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._step(self.clock.now())
                fd = self.port.fileno()
                if fd is None:
                    time.sleep(self._step_s)
                else:
                    # Also woken when the host drains the port while bytes wait for it.
                    waiting = [fd] if self.port.queued_bytes else []
                    with contextlib.suppress(OSError, ValueError):  # fd closed under us
                        select.select([fd], waiting, [], self._step_s)
        except BaseException as error:  # kept for TwinRig to report; the thread must not vanish
            self.error = error
            raise

    def _step(self, now: float) -> None:
        for fault in self.faults.starting(self.device, "reset", self._processed, now):
            at = max(fault.at_s, self._processed)
            self.produce(at)
            self.link.cut(at)
            self.on_reset(at)
        # Cable faults since the last step, even one already over (a starved thread must not
        # miss a short one): unplug at its start, replug once none is in force.
        for fault in self.faults.starting(self.device, "unplug", self._processed, now):
            if self.port.plugged:
                at = max(fault.at_s, self._processed)
                self.produce(at)
                self.link.discard()
                self.port.unplug()
                self.cable_events.append((at, False))
                self.on_unplug(at)
        if not self.port.plugged and not self.faults.active(self.device, now, "unplug"):
            ends = [
                f.at_s + f.duration_s
                for f in self.faults.all()
                if f.kind == "unplug"
                and f.device == self.device
                and f.duration_s is not None
                and f.at_s + f.duration_s <= now
            ]
            at = max([self._processed, *ends])
            self.port.plug()
            self.cable_events.append((at, True))
            self.on_replug(at)
        self.port.flush()
        received = self.port.read()
        if self.port.opens != self._opens_seen:
            self._opens_seen = self.port.opens
            self.on_host_open(now)
        if received:
            self.on_input(received, now)
        self.produce(now)
        # What has left the UART by the time the bytes are handed over (producing took some
        # host time: the host must not get them a step's work late). The link applies each
        # line fault in force since the last step to the bytes that arrived while it lasted.
        pump_at = max(now, self.clock.now())
        self.link.pump(pump_at, self.faults.overlapping(self.device, self._processed, pump_at))
        self._processed = now
        overflowing = self.port.overflows != self._overflows_seen
        if overflowing and not self._overflowing:  # an episode starts: say it once
            self.overflows.append(now)
            log.warning(
                "%s twin: the host has not read %s for a while: its queue of %d bytes is full "
                "and bytes are being discarded (%d so far)",
                self.device,
                self.port_path,
                self.port.queue_limit_bytes,
                self.port.bytes_overflowed,
            )
        self._overflowing = overflowing
        self._overflows_seen = self.port.overflows

    @abstractmethod
    def produce(self, until: float) -> None:
        """Measure and send everything due up to plant time `until`."""

    @abstractmethod
    def on_input(self, data: bytes, now: float) -> None:
        """Bytes the host wrote."""

    @abstractmethod
    def on_reset(self, at: float) -> None:
        """The device restarts at plant time `at`."""

    def on_host_open(self, at: float) -> None:  # noqa: B027 - most devices do not notice
        """A program opened the port (a real Uno resets: DTR)."""

    def on_unplug(self, at: float) -> None:  # noqa: B027 - devices without a reaction keep going
        """The cable was pulled at `at`."""

    def on_replug(self, at: float) -> None:  # noqa: B027
        """The cable is back at `at`."""
