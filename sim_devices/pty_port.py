"""A twin's end of a real serial port: a pseudo-terminal whose slave a driver opens with pyserial.

The twin keeps only the master. Like a USB serial adapter under udev, the port is published
under a stable symlink (`/dev/serial/by-id/...` on a real machine), because a replugged pty gets
a new `/dev/pts/N`. Not holding the slave lets the twin see the host open and close the port
(the master reads EIO while no one has the slave open), which is when a real Uno resets (DTR).
The termios settings the host chose, its baud included, are read through the master.

Unplugging closes the master, so a driver holding the port open gets EIO on its next read or
write, as when a real cable is pulled, and the symlink disappears until the replug.

A pty holds only about 20 kB. A real device does not lose bytes when the host reads late (the
Arduino's Serial.write blocks while its TX buffer is full, the host's USB stack buffers), so
bytes the pty does not take yet wait in a queue here and go out as the host drains the port.
The queue is bounded: bytes beyond `queue_limit_bytes` are discarded and counted as an
overflow (`bytes_overflowed`, `overflows`), never lost silently."""

from __future__ import annotations

import contextlib
import errno
import os
import termios
import threading
import tty
from pathlib import Path

# What a host's USB stack and tty layers would hold for a device while the program does not
# read: 1 MiB is about 3.7 s of the fastest twin stream (the new firmware at 10x).
QUEUE_LIMIT_BYTES = 1 << 20

# termios speed constant -> baud, for every rate this platform defines.
_BAUD_OF_SPEED = {
    getattr(termios, name): int(name[1:])
    for name in dir(termios)
    if name.startswith("B") and name[1:].isdigit()
}


class PtyPort:
    """One pseudo-terminal, published as `link_path` (a symlink to the current slave)."""

    def __init__(self, link_path: Path, queue_limit_bytes: int = QUEUE_LIMIT_BYTES) -> None:
        if queue_limit_bytes < 1:
            raise ValueError(f"queue_limit_bytes must be >= 1 (got {queue_limit_bytes})")
        self.link_path = link_path
        self.queue_limit_bytes = queue_limit_bytes
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave_name: str | None = None
        self._queue = bytearray()  # written by the twin, not yet taken by the pty
        self.host_open = False  # a program has the port open (as of the last read())
        self.opens = 0  # how many times the host opened it
        self.bytes_overflowed = 0  # discarded because the queue was full
        self.overflows = 0  # writes that found the queue full
        self.bytes_discarded = 0  # queued when the host closed the port or it was unplugged
        self.most_queued_bytes = 0  # the longest the queue has been since the last reset
        self.plug()

    @property
    def plugged(self) -> bool:
        return self._master is not None

    @property
    def slave_name(self) -> str | None:
        """The current `/dev/pts/N`, or None while unplugged."""
        return self._slave_name

    def plug(self) -> None:
        """Create a fresh pty, raw (so nothing is cooked or echoed before a driver configures
        it), and point the symlink at it."""
        with self._lock:
            if self._master is not None:
                return
            master, slave = os.openpty()
            tty.setraw(slave)
            name = os.ttyname(slave)
            os.close(slave)
            os.set_blocking(master, False)
            temporary = self.link_path.with_name(self.link_path.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()
            temporary.symlink_to(name)
            temporary.replace(self.link_path)  # atomic: a reader never sees a missing link
            self.host_open = False
            self._master, self._slave_name = master, name  # plugged once the path is there

    def unplug(self) -> None:
        with self._lock:
            if self._master is None:
                return
            with contextlib.suppress(FileNotFoundError):
                self.link_path.unlink()
            os.close(self._master)
            self._master = self._slave_name = None
            self.host_open = False
            self._discard_queue()

    def close(self) -> None:
        self.unplug()

    def fileno(self) -> int | None:
        """The master fd for select(), or None while unplugged."""
        return self._master

    def read(self, size: int = 65536) -> bytes:
        """Bytes the host wrote (empty if none), updating `host_open`."""
        with self._lock:
            if self._master is None:
                return b""
            try:
                data = os.read(self._master, size)
                is_open = True
            except BlockingIOError:
                data, is_open = b"", True
            except OSError as error:
                if error.errno != errno.EIO:
                    raise
                data, is_open = b"", False  # no one has the slave open
            if is_open and not self.host_open:
                self.opens += 1
            if not is_open:
                self._discard_queue()  # what the closed port had not delivered is gone
            self.host_open = is_open
            return data

    @property
    def queued_bytes(self) -> int:
        """Bytes written by the twin that the pty has not taken yet."""
        with self._lock:
            return len(self._queue)

    def write(self, data: bytes) -> None:
        """Send bytes to the host: queued behind what is waiting, then as many as the pty takes
        now. Beyond `queue_limit_bytes` in the queue the newest bytes are discarded, and
        counted (`bytes_overflowed`); unplugged, nothing is sent."""
        with self._lock:
            if self._master is None or not data:
                return
            if self._queue:
                self._send_queued()
            room = self.queue_limit_bytes - len(self._queue)
            if len(data) > room:
                self.bytes_overflowed += len(data) - max(room, 0)
                self.overflows += 1
                data = data[: max(room, 0)]
            self._queue += data
            self._send_queued()
            self.most_queued_bytes = max(self.most_queued_bytes, len(self._queue))

    def reset_most_queued(self) -> None:
        """Start `most_queued_bytes` again from what waits now."""
        with self._lock:
            self.most_queued_bytes = len(self._queue)

    def flush(self) -> None:
        """Hand the pty as much of the queue as it takes now (call when it may have drained)."""
        with self._lock:
            if self._master is not None and self._queue:
                self._send_queued()

    def _send_queued(self) -> None:
        assert self._master is not None
        try:
            written = os.write(self._master, self._queue)
        except BlockingIOError:
            return
        except OSError as error:
            if error.errno != errno.EIO:
                raise
            self._discard_queue()  # no one has the slave open
            return
        del self._queue[:written]

    def discard_queued(self) -> None:
        """Drop what the pty has not taken yet (the device reset: it never reaches the host)."""
        with self._lock:
            self._discard_queue()

    def _discard_queue(self) -> None:
        self.bytes_discarded += len(self._queue)
        self._queue.clear()

    def host_baud(self) -> int | None:
        """The baud rate the host last configured on the port, or None while unplugged."""
        with self._lock:
            if self._master is None:
                return None
            attributes = termios.tcgetattr(self._master)
        return _BAUD_OF_SPEED.get(attributes[5])
